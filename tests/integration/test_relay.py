"""The in-process Relay over real UDP sockets on 127.0.0.1."""

from __future__ import annotations

import asyncio
import socket
import time
from collections.abc import Iterator

import pytest

from wavepeer.errors import ConfigError, TransportError
from wavepeer.netem.relay import Relay, RouteConfig, route_from_text
from wavepeer.netem.spec import parse_netem

LOCAL = ("127.0.0.1", 0)


@pytest.fixture
def rx() -> Iterator[socket.socket]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(LOCAL)
    s.settimeout(0.05)
    yield s
    s.close()


@pytest.fixture
def tx() -> Iterator[socket.socket]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield s
    s.close()


def _recv(sock: socket.socket, n: int, timeout: float) -> list[tuple[bytes, int]]:
    """Up to n datagrams with arrival times, for at most `timeout` seconds."""
    out: list[tuple[bytes, int]] = []
    end = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < end:
        try:
            out.append((sock.recv(65535), time.monotonic_ns()))
        except TimeoutError:
            continue
    return out


def _route(rx: socket.socket, spec: str) -> RouteConfig:
    return RouteConfig(LOCAL, rx.getsockname(), parse_netem(spec))


async def test_forwards_everything_unimpaired(rx: socket.socket, tx: socket.socket) -> None:
    async with Relay([_route(rx, "")], realtime=False) as relay:
        dst = relay.listen_addresses[0]
        for i in range(50):
            tx.sendto(b"%03d" % i, dst)
        got = await asyncio.to_thread(_recv, rx, 50, 3.0)
    assert sorted(d for d, _ in got) == [b"%03d" % i for i in range(50)]
    st = relay.stats()
    assert st["received"] == 50 and st["forwarded"] == 50 and st["dropped"] == 0
    assert st["delay_error_us"]["samples"] == 50
    assert st["routes"][0]["bytes_forwarded"] == 150


async def test_delay_is_applied_and_never_early(rx: socket.socket, tx: socket.socket) -> None:
    async with Relay([_route(rx, "delay 60ms")]) as relay:
        dst = relay.listen_addresses[0]
        sent = []
        for i in range(5):
            sent.append(time.monotonic_ns())
            tx.sendto(bytes([i]), dst)
            await asyncio.sleep(0.002)
        got = await asyncio.to_thread(_recv, rx, 5, 3.0)
    assert [d for d, _ in got] == [bytes([i]) for i in range(5)]
    for (_, arrived), t_sent in zip(got, sent, strict=True):
        assert arrived - t_sent >= 60_000_000
    assert relay.stats()["delay_error_us"]["min_signed"] >= 0.0  # sent at or after the due time


async def test_loss_100_percent(rx: socket.socket, tx: socket.socket) -> None:
    async with Relay([_route(rx, "loss 100%")], realtime=False) as relay:
        for _ in range(30):
            tx.sendto(b"x", relay.listen_addresses[0])
        got = await asyncio.to_thread(_recv, rx, 1, 0.3)
        st = relay.stats()
        for _ in range(100):
            if st["received"] == 30:
                break
            await asyncio.sleep(0.01)
            st = relay.stats()
    assert got == []
    assert st["dropped"] == 30 and st["routes"][0]["dropped_loss"] == 30 and st["forwarded"] == 0


async def test_duplicate_and_corrupt(rx: socket.socket, tx: socket.socket) -> None:
    payload = bytes(range(64))
    async with Relay([_route(rx, "duplicate 100% corrupt 100%")], realtime=False) as relay:
        tx.sendto(payload, relay.listen_addresses[0])
        got = await asyncio.to_thread(_recv, rx, 2, 3.0)
    assert len(got) == 2
    flipped = sorted(
        sum(bin(a ^ b).count("1") for a, b in zip(data, payload, strict=True)) for data, _ in got
    )
    assert flipped == [0, 1]  # the model corrupts the original; the duplicate is a clean clone
    st = relay.stats()
    assert st["duplicated"] == 1 and st["corrupted"] == 1 and st["forwarded"] == 2


async def test_two_routes_carry_both_directions() -> None:
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for s in (a, b):
            s.bind(LOCAL)
            s.settimeout(0.05)
        routes = [
            RouteConfig(LOCAL, b.getsockname(), parse_netem("delay 5ms"), "a->b"),
            RouteConfig(LOCAL, a.getsockname(), parse_netem("delay 10ms"), "b->a"),
        ]
        async with Relay(routes, realtime=False) as relay:
            to_b, to_a = relay.listen_addresses
            a.sendto(b"hello b", to_b)
            b.sendto(b"hello a", to_a)
            got_b = await asyncio.to_thread(_recv, b, 1, 3.0)
            got_a = await asyncio.to_thread(_recv, a, 1, 3.0)
        assert got_b[0][0] == b"hello b" and got_a[0][0] == b"hello a"
        names = [r["name"] for r in relay.stats()["routes"]]
        assert names == ["a->b", "b->a"]
    finally:
        a.close()
        b.close()


async def test_pending_is_bounded_and_discarded_on_stop(
    rx: socket.socket, tx: socket.socket
) -> None:
    relay = Relay([_route(rx, "delay 5s")], capacity=5, realtime=False)
    await relay.start()
    try:
        for _ in range(20):
            tx.sendto(b"x", relay.listen_addresses[0])
        for _ in range(200):
            if relay.stats()["received"] == 20:
                break
            await asyncio.sleep(0.01)
    finally:
        await relay.stop()
    st = relay.stats()
    assert st["received"] == 20 and st["overflow"] == 15 and st["discarded"] == 5
    assert st["forwarded"] == 0 and st["routes"][0]["pending"] == 0
    await relay.stop()  # idempotent


async def test_listen_address_in_use_is_a_transport_error(rx: socket.socket) -> None:
    with pytest.raises(TransportError, match="cannot listen"):
        await Relay([RouteConfig(rx.getsockname(), ("127.0.0.1", 9), parse_netem(""))]).start()


def test_config_errors() -> None:
    spec = parse_netem("")
    with pytest.raises(ConfigError):
        Relay([])
    with pytest.raises(ConfigError, match="two routes"):
        Relay([RouteConfig(("127.0.0.1", 9101), ("127.0.0.1", 1), spec)] * 2)
    r = route_from_text("127.0.0.1:9101=127.0.0.1:9002@delay 200ms loss 1%", spec)
    assert r.listen == ("127.0.0.1", 9101) and r.target == ("127.0.0.1", 9002)
    assert r.spec == parse_netem("delay 200ms loss 1%")
    assert route_from_text("127.0.0.1:1=127.0.0.1:2", spec).spec == spec
    for bad in ("127.0.0.1:9101", "127.0.0.1:9101=nowhere", "x=127.0.0.1:1"):
        with pytest.raises(ConfigError):
            route_from_text(bad, spec)


async def test_garbage_and_empty_datagrams_are_forwarded_as_is(
    rx: socket.socket, tx: socket.socket
) -> None:
    async with Relay([_route(rx, "")], realtime=False) as relay:
        tx.sendto(b"", relay.listen_addresses[0])
        tx.sendto(b"\xff" * 60000, relay.listen_addresses[0])
        got = await asyncio.to_thread(_recv, rx, 2, 3.0)
    assert sorted(len(d) for d, _ in got) == [0, 60000]
