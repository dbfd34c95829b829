"""Any transport through the emulator: loss, delay, duplication, corruption, bounds."""

from __future__ import annotations

import asyncio
import time

import pytest

from wavepeer.errors import ConfigError, TransportError
from wavepeer.netem.model import LinkMatrix, NetemModel, derive_seed
from wavepeer.netem.spec import parse_netem
from wavepeer.transport.impaired import ImpairedTransport
from wavepeer.transport.memory import MemoryNetwork, MemoryTransport
from wavepeer.transport.udp import UdpTransport


async def _wait_for(pred: object, timeout: float = 3.0) -> None:
    assert callable(pred)
    for _ in range(int(timeout / 0.005)):
        if pred():
            return
        await asyncio.sleep(0.005)
    raise AssertionError("condition not reached in time")


def _pair(
    spec: str, **kw: object
) -> tuple[ImpairedTransport, MemoryTransport, list[tuple[bytes, int]]]:
    net = MemoryNetwork()
    sender = ImpairedTransport(MemoryTransport(net, ("s", 1)), spec, **kw)  # type: ignore[arg-type]
    receiver = MemoryTransport(net, ("r", 2))
    got: list[tuple[bytes, int]] = []
    receiver.on_datagram = lambda d, src, t: got.append((d, t))
    return sender, receiver, got


async def test_loss_100_percent_drops_everything() -> None:
    s, r, got = _pair("loss 100%")
    async with s, r:
        for i in range(50):
            s.send(b"%d" % i, ("r", 2))
        await asyncio.sleep(0.02)
    assert got == []
    assert s.stats().sent == 50 and s.stats().dropped == 50
    assert s.impairment_stats()["r:2"]["dropped_loss"] == 50


async def test_delay_delays_and_no_delay_does_not() -> None:
    s, r, got = _pair("delay 40ms")
    async with s, r:
        t0 = time.monotonic_ns()
        s.send(b"late", ("r", 2))
        await asyncio.sleep(0.01)
        assert got == []  # well before its time
        assert s.pending == 1
        await _wait_for(lambda: len(got) == 1)
    assert got[0][1] - t0 >= 40_000_000  # loop timers are never early on the default loop


async def test_duplicate_100_percent_duplicates() -> None:
    s, r, got = _pair("duplicate 100%")
    async with s, r:
        for i in range(5):
            s.send(b"%d" % i, ("r", 2))
        await _wait_for(lambda: len(got) == 10)
    assert sorted(d for d, _ in got) == sorted([b"%d" % i for i in range(5)] * 2)
    assert s.impairment_stats()["r:2"]["duplicated"] == 5


async def test_corrupt_flips_exactly_one_bit() -> None:
    s, r, got = _pair("corrupt 100%")
    payload = bytes(range(32))
    async with s, r:
        s.send(payload, ("r", 2))
        await _wait_for(lambda: len(got) == 1)
    diff = sum(bin(a ^ b).count("1") for a, b in zip(got[0][0], payload, strict=True))
    assert diff == 1


async def test_decisions_match_a_model_with_the_same_seed() -> None:
    spec = parse_netem("loss 30%")
    s, r, got = _pair("loss 30%", seed=7)
    async with s, r:
        for i in range(200):
            s.send(b"%d" % i, ("r", 2))
        await _wait_for(lambda: len(got) == s.impairment_stats()["r:2"]["sent"] - s.stats().dropped)
    ref = NetemModel(spec, s.model_for(("r", 2)).seed)
    kept = [b"%d" % i for i in range(200) if ref.decide(i, 3).deliver_at_ns]
    assert [d for d, _ in got] == kept


async def test_link_matrix_uses_the_simulator_seed() -> None:
    links = LinkMatrix(parse_netem(""), {(1, 2): parse_netem("loss 100%")})
    net = MemoryNetwork()
    s = ImpairedTransport(MemoryTransport(net), links=links, self_id=1, peer_ids={"p:2": 2}, seed=3)
    async with s:
        assert s.model_for(("p", 2)).seed == derive_seed(3, "link", 1, 2)
        assert s.model_for(("p", 2)).spec == parse_netem("loss 100%")
        assert s.model_for(("other", 9)).spec == parse_netem("")


async def test_pending_is_bounded() -> None:
    s, r, _ = _pair("delay 1s", max_pending=3)
    async with s, r:
        for _ in range(10):
            s.send(b"x", ("r", 2))
        assert s.pending == 3
        assert s.stats().dropped == 7
    assert s.stats().dropped == 10  # closing discards what was still waiting


async def test_receive_passes_through_unimpaired() -> None:
    net = MemoryNetwork()
    s = ImpairedTransport(MemoryTransport(net, ("s", 1)), "loss 100%")
    other = MemoryTransport(net, ("o", 2))
    got: list[bytes] = []
    s.on_datagram = lambda d, src, t: got.append(d)
    async with s, other:
        other.send(b"in", ("s", 1))
        await _wait_for(lambda: got == [b"in"])
    assert s.stats().received == 1


async def test_thread_timing_over_udp() -> None:
    got: list[int] = []
    async with UdpTransport() as rx:
        rx.on_datagram = lambda d, src, t: got.append(t)
        async with ImpairedTransport("udp", "delay 30ms", timing="thread") as tx:
            t0 = time.monotonic_ns()
            for _ in range(3):
                tx.send(b"x", rx.local_address)
            await _wait_for(lambda: len(got) == 3)
            assert min(got) - t0 >= 30_000_000
            assert tx.stats().sent == 3


async def test_thread_timing_needs_raw_sendto() -> None:
    with pytest.raises(TransportError, match="raw_sendto"):
        await ImpairedTransport(MemoryTransport(), timing="thread").open()


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError):
        ImpairedTransport(MemoryTransport(), timing="sometimes")  # type: ignore[arg-type]
    with pytest.raises(TransportError, match="itself"):
        ImpairedTransport("impaired")
    with pytest.raises(TransportError, match="options"):
        ImpairedTransport(MemoryTransport(), bind="x")
    with pytest.raises(ConfigError, match="peer_ids"):
        ImpairedTransport(MemoryTransport(), peer_ids={"a:1": 1})
