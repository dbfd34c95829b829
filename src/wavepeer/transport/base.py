"""The datagram transport interface every backend implements (python-can style).

One small interface lets the runtime, the relay and the tests swap a real UDP socket for an
in-process fake or an impaired link without changing a line: `open()`, a non-blocking
`send()`, a receive callback and counters.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from types import TracebackType
from typing import ClassVar, Self

from wavepeer.errors import TransportError
from wavepeer.logs import get_logger

Address = tuple[str, int]
"""A datagram address: (host, port). Fake transports use any string host."""

DatagramHandler = Callable[[bytes, Address, int], None]
"""Receive callback: (data, source address, receive time in ns of `time.monotonic_ns`)."""

_log = get_logger("wavepeer.transport")


@dataclass(slots=True)
class TransportStats:
    """Counters of one transport; `stats()` returns a copy so callers can diff snapshots."""

    sent: int = 0
    received: int = 0
    bytes_sent: int = 0
    bytes_received: int = 0
    send_errors: int = 0
    receive_errors: int = 0
    callback_errors: int = 0
    dropped: int = 0  # refused locally (buffer full, impairment, closed)

    def as_dict(self) -> dict[str, int]:
        """Plain dict for JSON output."""
        return asdict(self)


def parse_address(text: str | Address, *, what: str = "address") -> Address:
    """Turn "host:port" (or an (host, port) tuple) into an Address; IPv6 as "[::1]:9000"."""
    if isinstance(text, tuple):
        host, port = text
        if not isinstance(host, str) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise TransportError(f"invalid {what}: {text!r}")
        return (host, port)
    s = text.strip()
    if s.startswith("["):
        end = s.find("]")
        if end < 0 or s[end + 1 : end + 2] != ":":
            raise TransportError(f"invalid {what} {text!r}: expected [host]:port")
        host, port_s = s[1:end], s[end + 2 :]
    else:
        host, sep, port_s = s.rpartition(":")
        if not sep or not host:
            raise TransportError(f"invalid {what} {text!r}: expected host:port")
    try:
        port = int(port_s)
    except ValueError:
        raise TransportError(f"invalid {what} {text!r}: port is not a number") from None
    if not 0 <= port <= 65535:
        raise TransportError(f"invalid {what} {text!r}: port out of range 0..65535")
    return (host, port)


def format_address(addr: Address) -> str:
    """Inverse of `parse_address`."""
    host, port = addr[0], addr[1]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


class DatagramTransport(abc.ABC):
    """An unreliable, unordered datagram endpoint driven by an asyncio loop.

    `send` never blocks and never raises for network trouble: failures are counted in
    `stats()`. Received datagrams are handed to `on_datagram` (set it before `open()`);
    an exception escaping the callback is counted and logged, it never breaks the loop.
    """

    name: ClassVar[str] = "abstract"

    def __init__(self) -> None:
        self.on_datagram: DatagramHandler | None = None
        self._stats = TransportStats()
        self._open = False

    # -- lifecycle -----------------------------------------------------------------------
    @abc.abstractmethod
    async def open(self) -> None:
        """Acquire the endpoint (bind the socket, join the hub). Idempotent errors: raise
        TransportError if the endpoint cannot be acquired."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the endpoint; later sends are counted as dropped. Safe to call twice."""

    @property
    def is_open(self) -> bool:
        """True between a successful `open()` and `close()`."""
        return self._open

    async def __aenter__(self) -> Self:
        await self.open()
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- IO ------------------------------------------------------------------------------
    @abc.abstractmethod
    def send(self, data: bytes, addr: Address) -> None:
        """Queue one datagram to `addr`; never blocks, counts failures."""

    @property
    @abc.abstractmethod
    def local_address(self) -> Address:
        """The bound address (raises TransportError before `open()`)."""

    def stats(self) -> TransportStats:
        """A snapshot of the counters."""
        s = self._stats
        return TransportStats(**s.as_dict())

    # -- helpers for backends -------------------------------------------------------------
    def _deliver(self, data: bytes, addr: Address, recv_time_ns: int | None = None) -> None:
        """Count a received datagram and hand it to the callback, containing its errors."""
        st = self._stats
        st.received += 1
        st.bytes_received += len(data)
        cb = self.on_datagram
        if cb is None:
            return
        try:
            cb(data, addr, time.monotonic_ns() if recv_time_ns is None else recv_time_ns)
        except Exception:
            st.callback_errors += 1
            _log.exception("on_datagram callback failed", transport=self.name)

    def _count_sent(self, n: int) -> None:
        self._stats.sent += 1
        self._stats.bytes_sent += n
