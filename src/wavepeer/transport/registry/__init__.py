"""Transport backends chosen by name, discovered through the `wavepeer.transports` entry
points and imported only when asked for (so `udp` users never import the emulator).

A built-in table backs the entry points up when the package metadata is missing (running
from a source tree); a third-party package can add a backend by declaring an entry point.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points
from typing import Any

from wavepeer.errors import TransportError
from wavepeer.transport.base import DatagramTransport

GROUP = "wavepeer.transports"

BUILTIN: dict[str, str] = {
    "udp": "wavepeer.transport.udp:UdpTransport",
    "memory": "wavepeer.transport.memory:MemoryTransport",
    "impaired": "wavepeer.transport.impaired:ImpairedTransport",
}


def _table() -> dict[str, str]:
    table = dict(BUILTIN)
    try:
        for ep in entry_points(group=GROUP):
            table[ep.name] = ep.value
    except Exception:  # broken metadata must not hide the built-in backends
        pass
    return table


def available_transports() -> list[str]:
    """Names `create_transport` accepts, sorted."""
    return sorted(_table())


def transport_class(name: str) -> type[DatagramTransport]:
    """Import and return the class registered as `name`."""
    table = _table()
    target = table.get(name)
    if target is None:
        known = ", ".join(sorted(table))
        raise TransportError(f"unknown transport {name!r}; known: {known}")
    module_name, _, attr = target.partition(":")
    try:
        obj = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as e:
        raise TransportError(f"transport {name!r} ({target}) cannot be loaded: {e}") from e
    if not (isinstance(obj, type) and issubclass(obj, DatagramTransport)):
        raise TransportError(f"transport {name!r} ({target}) is not a DatagramTransport")
    return obj


def create_transport(name: str, **options: Any) -> DatagramTransport:
    """Build (not open) the backend `name` with its keyword options."""
    cls = transport_class(name)
    try:
        return cls(**options)
    except TypeError as e:
        raise TransportError(f"bad options for transport {name!r}: {e}") from e
