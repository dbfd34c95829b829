"""The in-process transport: deterministic, ordered, bounded, UDP-like losses."""

from __future__ import annotations

import asyncio

import pytest

from wavepeer.errors import TransportError
from wavepeer.transport.memory import MemoryNetwork, MemoryTransport


async def _settle() -> None:
    for _ in range(5):
        await asyncio.sleep(0)


async def test_delivers_in_send_order_with_source_address() -> None:
    net = MemoryNetwork()
    a = MemoryTransport(net, ("a", 1))
    b = MemoryTransport(net, ("b", 2))
    got: list[tuple[bytes, tuple[str, int]]] = []
    b.on_datagram = lambda d, src, t: got.append((d, src))
    async with a, b:
        for i in range(10):
            a.send(bytes([i]), ("b", 2))
        assert got == []  # delivery is via call_soon, never re-entrant
        await _settle()
    assert got == [(bytes([i]), ("a", 1)) for i in range(10)]
    assert a.stats().sent == 10 and b.stats().received == 10
    assert a.stats().bytes_sent == 10


async def test_same_script_gives_same_interleaving() -> None:
    async def script() -> list[tuple[str, bytes]]:
        net = MemoryNetwork()
        log: list[tuple[str, bytes]] = []
        ts = [MemoryTransport(net) for _ in range(3)]
        for t in ts:
            await t.open()
        for i, t in enumerate(ts):
            t.on_datagram = lambda d, src, _t, i=i: log.append((f"{i}<{src[1]}", d))
        for k in range(20):
            src = ts[k % 3]
            src.send(b"%d" % k, ts[(k * 7 + 1) % 3].local_address)
        await _settle()
        for t in ts:
            t.close()
        return log

    assert await script() == await script()


async def test_unknown_address_is_lost_and_counted() -> None:
    net = MemoryNetwork()
    async with MemoryTransport(net) as a:
        a.send(b"x", ("nobody", 9))
        await _settle()
        assert a.stats().sent == 1
    assert net.stats.undeliverable == 1


async def test_overflow_is_bounded_and_counted() -> None:
    net = MemoryNetwork(capacity=4)
    a, b = MemoryTransport(net), MemoryTransport(net)
    got: list[bytes] = []
    b.on_datagram = lambda d, src, t: got.append(d)
    async with a, b:
        for _ in range(10):
            a.send(b"x", b.local_address)
        await _settle()
    assert len(got) == 4
    assert net.stats.overflow == 6


async def test_address_in_use_and_auto_assignment() -> None:
    net = MemoryNetwork()
    async with MemoryTransport(net, "h:5"):
        with pytest.raises(TransportError, match="in use"):
            await MemoryTransport(net, "h:5").open()
        async with MemoryTransport(net, "h:0") as auto:
            assert auto.local_address[0] == "h" and auto.local_address[1] != 0
    assert net.addresses() == []


async def test_callback_error_is_counted_not_raised() -> None:
    net = MemoryNetwork()
    a, b = MemoryTransport(net), MemoryTransport(net)

    def boom(d: bytes, src: tuple[str, int], t: int) -> None:
        raise RuntimeError("user bug")

    b.on_datagram = boom
    async with a, b:
        a.send(b"x", b.local_address)
        a.send(b"y", b.local_address)
        await _settle()
        assert b.stats().callback_errors == 2 and b.stats().received == 2


async def test_send_after_close_is_dropped() -> None:
    t = MemoryTransport()
    with pytest.raises(TransportError):
        _ = t.local_address
    await t.open()
    t.close()
    t.send(b"x", ("mem", 1))
    assert t.stats().dropped == 1 and t.stats().sent == 0
