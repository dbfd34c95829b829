"""UDP transport: a thin asyncio DatagramProtocol shell around one socket.

The socket is created here (not by the loop) so that a delivery thread can call the plain
`socket.sendto` on it for sub-millisecond timed sends (see wavepeer.netem.timing); UDP
sendto on one socket from two threads is safe. Socket errors (ICMP port unreachable arrives
as `error_received`) are counted, never raised into the loop.
"""

from __future__ import annotations

import asyncio
import ipaddress
import socket
import time
from collections.abc import Callable

from wavepeer.errors import TransportError
from wavepeer.logs import get_logger
from wavepeer.transport.base import Address, DatagramTransport, parse_address
from wavepeer.transport.loop import install_best_loop, loop_name, new_event_loop, run

__all__ = ["UdpTransport", "install_best_loop", "loop_name", "new_event_loop", "run"]

_log = get_logger("wavepeer.transport.udp")


def _is_ip_literal(host: str) -> bool:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        return False
    return True


class _Protocol(asyncio.DatagramProtocol):
    __slots__ = ("_owner",)

    def __init__(self, owner: UdpTransport) -> None:
        self._owner = owner

    def datagram_received(self, data: bytes, addr: tuple[str | int, ...]) -> None:
        self._owner._deliver(data, (str(addr[0]), int(addr[1])), time.monotonic_ns())

    def error_received(self, exc: Exception) -> None:
        # Linux reports ICMP errors (ECONNREFUSED) for an earlier sendto on the next socket
        # call; they concern sent datagrams, so they are counted with the send errors.
        self._owner._stats.send_errors += 1
        _log.debug("udp error_received", error=repr(exc))

    def connection_lost(self, exc: Exception | None) -> None:
        self._owner._open = False


class UdpTransport(DatagramTransport):
    """UDP on `bind` (default 127.0.0.1:0 = any free port).

    `max_buffer` bounds the bytes the loop may hold when the kernel buffer is full; beyond
    it datagrams are dropped and counted, so a flood cannot grow memory.
    """

    name = "udp"

    def __init__(
        self,
        bind: Address | str = ("127.0.0.1", 0),
        *,
        reuse_port: bool = False,
        recv_buffer: int | None = None,
        send_buffer: int | None = None,
        max_buffer: int = 1 << 20,
    ) -> None:
        super().__init__()
        self._bind = parse_address(bind, what="bind address")
        self._reuse_port = reuse_port
        self._recv_buffer = recv_buffer
        self._send_buffer = send_buffer
        self._max_buffer = max_buffer
        self._sock: socket.socket | None = None
        self._transport: asyncio.DatagramTransport | None = None
        self._addr: Address | None = None
        self._buffered: Callable[[], int] | None = None
        self._family: int = socket.AF_INET
        self._hosts: dict[str, str] = {}

    def _make_socket(self) -> socket.socket:
        host, port = self._bind
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
        except OSError as e:
            raise TransportError(f"cannot resolve bind address {host!r}: {e}") from e
        family, _, _, _, sockaddr = infos[0]
        self._family = family
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            if self._reuse_port and hasattr(socket, "SO_REUSEPORT"):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            if self._recv_buffer:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self._recv_buffer)
            if self._send_buffer:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self._send_buffer)
            sock.bind(sockaddr)
            sock.setblocking(False)
        except OSError as e:
            sock.close()
            raise TransportError(f"cannot bind UDP {host}:{port}: {e}") from e
        return sock

    async def open(self) -> None:
        if self._open:
            return
        loop = asyncio.get_running_loop()
        sock = self._make_socket()
        try:
            transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), sock=sock)
        except OSError as e:
            sock.close()
            raise TransportError(f"cannot open UDP endpoint: {e}") from e
        self._sock = sock
        self._transport = transport
        # Both loops buffer when the kernel refuses; typeshed lacks the method on datagrams.
        self._buffered = getattr(transport, "get_write_buffer_size", None)
        name = sock.getsockname()
        self._addr = (str(name[0]), int(name[1]))
        self._open = True

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None
        self._open = False

    @property
    def local_address(self) -> Address:
        if self._addr is None:
            raise TransportError("UDP transport is not open")
        return self._addr

    @property
    def socket(self) -> socket.socket:
        """The bound socket, for `raw_sendto` from a timing thread."""
        if self._sock is None:
            raise TransportError("UDP transport is not open")
        return self._sock

    def send(self, data: bytes, addr: Address) -> None:
        tr = self._transport
        if tr is None or tr.is_closing():
            self._stats.dropped += 1
            return
        if self._buffered is not None and self._buffered() > self._max_buffer:
            self._stats.dropped += 1
            return
        host, port = addr[0], addr[1]
        if not isinstance(port, int) or not 0 <= port <= 65535:
            # asyncio treats a bad address as a fatal write error and closes the transport.
            self._stats.send_errors += 1
            return
        resolved = self._hosts.get(host)
        if resolved is None:
            resolved = self._resolve(host, port)
            if resolved is None:
                self._stats.send_errors += 1
                return
        if resolved is not host:
            addr = (resolved, port)
        try:
            tr.sendto(data, addr)
        except (OSError, ValueError, TypeError) as e:
            # Bad destination (unresolvable host, wrong family): the caller's datagram is
            # lost, the transport stays up.
            self._stats.send_errors += 1
            _log.debug("udp sendto failed", error=repr(e), addr=addr)
            return
        self._count_sent(len(data))

    def _resolve(self, host: object, port: int) -> str | None:
        """The IP literal for `host`, remembered (bounded) so a send costs one dict lookup.

        A failed lookup inside the loop's sendto would be reported late, after being counted
        as sent, and a non-string host would close the asyncio transport: both are refused here.
        A name is resolved once for the life of the transport.
        """
        if not isinstance(host, str):
            return None
        if _is_ip_literal(host):
            resolved = host
        else:
            try:
                resolved = str(
                    socket.getaddrinfo(host, port, self._family, socket.SOCK_DGRAM)[0][4][0]
                )
            except OSError:
                return None
        if len(self._hosts) >= 1024:
            self._hosts.clear()
        self._hosts[host] = resolved
        return resolved

    def raw_sendto(self, data: bytes, addr: Address) -> bool:
        """Send now on the plain socket, from any thread; False (counted) on failure."""
        sock = self._sock
        if sock is None or not self._open:
            self._stats.dropped += 1
            return False
        try:
            sock.sendto(data, addr)
        except OSError:
            self._stats.send_errors += 1
            return False
        self._count_sent(len(data))
        return True
