"""Backends by name: entry points, the built-in fallback, unknown names."""

from __future__ import annotations

import pytest

from wavepeer.errors import TransportError
from wavepeer.transport import available_transports, create_transport, registry
from wavepeer.transport.impaired import ImpairedTransport
from wavepeer.transport.memory import MemoryNetwork, MemoryTransport
from wavepeer.transport.udp import UdpTransport


def test_builtin_names_and_classes() -> None:
    assert {"udp", "memory", "impaired"} <= set(available_transports())
    assert isinstance(create_transport("udp"), UdpTransport)
    net = MemoryNetwork()
    m = create_transport("memory", network=net, address="x:1")
    assert isinstance(m, MemoryTransport) and m.network is net
    imp = create_transport("impaired", inner="memory", spec="delay 1ms", network=net)
    assert isinstance(imp, ImpairedTransport) and isinstance(imp.inner, MemoryTransport)


def test_unknown_name_lists_known_ones() -> None:
    with pytest.raises(TransportError) as info:
        create_transport("carrier-pigeon")
    msg = str(info.value)
    assert "carrier-pigeon" in msg and "udp" in msg and "memory" in msg and "impaired" in msg


def test_bad_options_are_transport_errors() -> None:
    with pytest.raises(TransportError, match="bad options"):
        create_transport("udp", no_such_option=1)


def test_fallback_when_metadata_is_missing(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(**kw: object) -> list[object]:
        raise RuntimeError("no metadata")

    monkeypatch.setattr(registry, "entry_points", broken)
    assert registry.available_transports() == ["impaired", "memory", "udp"]
    assert registry.transport_class("memory") is MemoryTransport


def test_entry_point_that_is_not_a_transport(monkeypatch: pytest.MonkeyPatch) -> None:
    class EP:
        name = "weird"
        value = "wavepeer.errors:TransportError"

    monkeypatch.setattr(registry, "entry_points", lambda **kw: [EP()])
    with pytest.raises(TransportError, match="not a DatagramTransport"):
        registry.transport_class("weird")
    EP.value = "wavepeer.nonexistent_module:X"
    with pytest.raises(TransportError, match="cannot be loaded"):
        registry.transport_class("weird")
