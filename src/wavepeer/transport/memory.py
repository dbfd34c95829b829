"""In-process datagram transport for tests: a hub with fake addresses, no sockets.

Delivery goes through `loop.call_soon` in send order, so a test that drives two peers over a
`MemoryNetwork` sees the same interleaving every run. Like UDP, a datagram to an address
nobody holds is silently lost (counted on the hub), and a receiver that does not keep up
loses datagrams beyond `capacity` instead of growing memory.
"""

from __future__ import annotations

import asyncio
import itertools
import time
from dataclasses import asdict, dataclass

from wavepeer.errors import TransportError
from wavepeer.transport.base import Address, DatagramTransport, parse_address


@dataclass(slots=True)
class MemoryNetworkStats:
    """Hub counters: what went through, what had nowhere to go, what overflowed."""

    delivered: int = 0
    undeliverable: int = 0
    overflow: int = 0

    def as_dict(self) -> dict[str, int]:
        """Plain dict for JSON output."""
        return asdict(self)


class MemoryNetwork:
    """A shared hub joining `MemoryTransport`s by address; one per test, never global."""

    def __init__(self, *, capacity: int = 4096, host: str = "mem") -> None:
        if capacity < 1:
            raise TransportError(f"capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self.host = host
        self._members: dict[Address, MemoryTransport] = {}
        self._ports = itertools.count(1)
        self.stats = MemoryNetworkStats()

    def addresses(self) -> list[Address]:
        """Addresses currently joined, sorted (for assertions and debugging)."""
        return sorted(self._members)

    def _join(self, t: MemoryTransport, addr: Address | None) -> Address:
        if addr is None or addr[1] == 0:
            host = self.host if addr is None else addr[0]
            while True:
                cand = (host, next(self._ports))
                if cand not in self._members:
                    break
            addr = cand
        if addr in self._members:
            raise TransportError(f"memory address {addr!r} already in use")
        self._members[addr] = t
        return addr

    def _leave(self, addr: Address) -> None:
        self._members.pop(addr, None)

    def _route(self, data: bytes, src: Address, dst: Address) -> bool:
        dest = self._members.get(dst)
        if dest is None:
            self.stats.undeliverable += 1
            return True  # sent, lost in the network: not the sender's error
        if dest._pending >= self.capacity:
            self.stats.overflow += 1
            return True
        dest._pending += 1
        dest._loop_or_raise().call_soon(dest._arrive, data, src)
        self.stats.delivered += 1
        return True


class MemoryTransport(DatagramTransport):
    """A transport on a `MemoryNetwork`; `address` defaults to a fresh ("mem", n)."""

    name = "memory"

    def __init__(
        self,
        network: MemoryNetwork | None = None,
        address: Address | str | None = None,
    ) -> None:
        super().__init__()
        self.network = network if network is not None else MemoryNetwork()
        self._want = None if address is None else parse_address(address)
        self._addr: Address | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._pending = 0

    async def open(self) -> None:
        if self._open:
            return
        self._loop = asyncio.get_running_loop()
        self._addr = self.network._join(self, self._want)
        self._open = True

    def close(self) -> None:
        if self._addr is not None:
            self.network._leave(self._addr)
        self._open = False

    @property
    def local_address(self) -> Address:
        if self._addr is None:
            raise TransportError("memory transport is not open")
        return self._addr

    def send(self, data: bytes, addr: Address) -> None:
        if not self._open or self._addr is None:
            self._stats.dropped += 1
            return
        payload = bytes(data)
        self.network._route(payload, self._addr, (addr[0], addr[1]))
        self._count_sent(len(payload))

    def _loop_or_raise(self) -> asyncio.AbstractEventLoop:
        if self._loop is None:
            raise TransportError("memory transport is not open")
        return self._loop

    def _arrive(self, data: bytes, src: Address) -> None:
        self._pending -= 1
        if not self._open:
            self._stats.dropped += 1
            return
        self._deliver(data, src, time.monotonic_ns())
