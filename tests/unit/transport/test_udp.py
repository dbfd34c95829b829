"""UDP on 127.0.0.1 with both event loops: echo, counters, bad destinations."""

from __future__ import annotations

import asyncio
import socket

import pytest

from wavepeer.errors import TransportError
from wavepeer.transport.loop import loop_name, new_event_loop, uvloop_available
from wavepeer.transport.udp import UdpTransport

LOOPS = [False, *([True] if uvloop_available() else [])]


async def _wait_for(pred: object, timeout: float = 2.0) -> None:
    assert callable(pred)
    for _ in range(int(timeout / 0.005)):
        if pred():
            return
        await asyncio.sleep(0.005)
    raise AssertionError("condition not reached in time")


async def _echo_roundtrip() -> tuple[list[bytes], UdpTransport, UdpTransport]:
    server, client = UdpTransport(), UdpTransport("127.0.0.1:0")
    server.on_datagram = lambda d, src, t: server.send(d.upper(), src)
    replies: list[bytes] = []
    client.on_datagram = lambda d, src, t: replies.append(d)
    async with server, client:
        assert server.local_address[0] == "127.0.0.1" and server.local_address[1] > 0
        for i in range(20):
            client.send(b"ping %d" % i, server.local_address)
        await _wait_for(lambda: len(replies) == 20)
    return replies, server, client


@pytest.mark.parametrize("use_uvloop", LOOPS, ids=lambda u: "uvloop" if u else "asyncio")
def test_echo_on_each_loop(use_uvloop: bool) -> None:
    loop = new_event_loop(use_uvloop)
    try:
        assert loop_name(loop) == ("uvloop" if use_uvloop else "asyncio")
        replies, server, client = loop.run_until_complete(_echo_roundtrip())
    finally:
        loop.close()
    assert sorted(replies) == sorted(b"PING %d" % i for i in range(20))
    assert client.stats().sent == 20 and client.stats().received == 20
    assert server.stats().bytes_received == sum(len(b"ping %d" % i) for i in range(20))


async def test_receive_timestamp_is_monotonic_ns() -> None:
    import time

    stamps: list[int] = []
    async with UdpTransport() as a, UdpTransport() as b:
        b.on_datagram = lambda d, src, t: stamps.append(t)
        before = time.monotonic_ns()
        a.send(b"x", b.local_address)
        await _wait_for(lambda: bool(stamps))
        assert before <= stamps[0] <= time.monotonic_ns()


async def test_bad_destination_is_counted_not_raised() -> None:
    got: list[bytes] = []
    async with UdpTransport() as a, UdpTransport() as b:
        b.on_datagram = lambda d, src, t: got.append(d)
        a.send(b"x", ("127.0.0.1", 70000))  # port out of range: refused before the loop sees it
        a.send(b"x", ("not-an-ip.invalid", 9))  # unresolvable: the loop reports it
        assert a.stats().send_errors == 2
        assert a.stats().sent == 0
        a.send(b"still alive", b.local_address)  # the transport survived both
        await _wait_for(lambda: got == [b"still alive"])


async def test_raw_sendto_from_a_thread() -> None:
    got: list[bytes] = []
    async with UdpTransport() as a, UdpTransport() as b:
        b.on_datagram = lambda d, src, t: got.append(d)
        await asyncio.to_thread(a.raw_sendto, b"threaded", b.local_address)
        await _wait_for(lambda: got == [b"threaded"])
        assert a.stats().sent == 1


async def test_bind_in_use_raises_transport_error() -> None:
    async with UdpTransport() as a:
        with pytest.raises(TransportError, match="cannot bind"):
            await UdpTransport(a.local_address).open()


def test_bad_bind_text() -> None:
    with pytest.raises(TransportError, match="host:port"):
        UdpTransport("localhost")
    with pytest.raises(TransportError, match="out of range"):
        UdpTransport("127.0.0.1:99999")


async def test_send_when_closed_is_dropped() -> None:
    t = UdpTransport()
    t.send(b"x", ("127.0.0.1", 9))
    await t.open()
    t.close()
    t.send(b"x", ("127.0.0.1", 9))
    assert t.stats().dropped == 2


async def test_garbage_from_the_network_reaches_the_callback_untouched() -> None:
    got: list[bytes] = []
    async with UdpTransport() as t:
        t.on_datagram = lambda d, src, ts: got.append(d)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            raw.sendto(b"\x00\xff" * 700, t.local_address)
            raw.sendto(b"", t.local_address)
        finally:
            raw.close()
        await _wait_for(lambda: len(got) == 2)
    assert got == [b"\x00\xff" * 700, b""]


async def test_socket_errors_are_counted_and_the_transport_survives() -> None:
    got: list[bytes] = []
    async with UdpTransport() as a, UdpTransport() as b:
        b.on_datagram = lambda d, src, t: got.append(d)
        assert a._transport is not None
        proto = a._transport.get_protocol()
        assert isinstance(proto, asyncio.DatagramProtocol)
        proto.error_received(ConnectionRefusedError(111, "port unreachable"))
        assert a.stats().send_errors == 1
        a.send(b"after", b.local_address)
        await _wait_for(lambda: got == [b"after"])


def test_loop_helpers() -> None:
    from wavepeer.transport.loop import install_best_loop, run

    async def which() -> str:
        return loop_name(asyncio.get_running_loop())

    assert run(which(), use_uvloop=False) == "asyncio"
    if uvloop_available():
        assert run(which()) == "uvloop"
        try:
            assert install_best_loop() == "uvloop"
            loop = asyncio.new_event_loop()
            try:
                assert loop_name(loop) == "uvloop"
            finally:
                loop.close()
        finally:
            asyncio.set_event_loop_policy(None)
