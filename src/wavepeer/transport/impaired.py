"""Any transport seen through the network emulator: outgoing datagrams are dropped,
duplicated, corrupted and delayed by a seeded `NetemModel` per destination.

The model is pure and says *when*; this shell reads the real clock (`time.monotonic_ns`)
and sends on time, either with the loop's timers (`timing="loop"`, any inner transport,
about 1 ms resolution) or with a timing thread (`timing="thread"`, sub-millisecond, needs an
inner transport with a thread-safe `raw_sendto`, i.e. `udp`). Only the sending direction is
impaired; received datagrams pass straight through.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Mapping
from typing import Any, Literal

from wavepeer.errors import ConfigError, TransportError
from wavepeer.netem.model import LinkMatrix, NetemModel, derive_seed, flip_bit
from wavepeer.netem.spec import NetemSpec, parse_netem
from wavepeer.netem.timing import DEFAULT_SPIN_NS, DeliveryScheduler
from wavepeer.transport.base import (
    Address,
    DatagramTransport,
    TransportStats,
    format_address,
    parse_address,
)

Timing = Literal["loop", "thread"]

_IMPAIR_KEYS = ("dropped_loss", "dropped_queue", "duplicated", "corrupted", "reordered")


def _as_spec(spec: NetemSpec | str | None) -> NetemSpec:
    if spec is None:
        return parse_netem("")
    if isinstance(spec, str):
        return parse_netem(spec)
    return spec


class ImpairedTransport(DatagramTransport):
    """Wraps `inner` (a transport or a registered name built with `inner_options`).

    `spec` applies to every destination unless `specs` names one. With `links` (a
    LinkMatrix of peer ids), this endpoint is peer `self_id` and `peer_ids` maps addresses to
    peer ids: the link to peer d uses `links.spec(self_id, d)` and the same seed as
    `LinkMatrix.models` (so the simulator and this transport make the same decisions).
    Other destinations get their own model seeded from `seed` and the address.
    `max_pending` bounds datagrams waiting for their due time (beyond: dropped, counted).
    """

    name = "impaired"

    def __init__(
        self,
        inner: DatagramTransport | str = "udp",
        spec: NetemSpec | str | None = None,
        *,
        specs: Mapping[Address | str, NetemSpec | str] | None = None,
        links: LinkMatrix | None = None,
        self_id: int = 0,
        peer_ids: Mapping[Address | str, int] | None = None,
        seed: int = 0,
        timing: Timing = "loop",
        spin_ns: int = DEFAULT_SPIN_NS,
        max_pending: int = 65536,
        **inner_options: Any,
    ) -> None:
        super().__init__()
        if isinstance(inner, str):
            if inner == "impaired":
                raise TransportError("impaired cannot wrap itself by name")
            from wavepeer.transport.registry import create_transport

            inner = create_transport(inner, **inner_options)
        elif inner_options:
            raise TransportError(f"options {sorted(inner_options)} given with a transport object")
        if timing not in ("loop", "thread"):
            raise ConfigError(f"timing must be 'loop' or 'thread', got {timing!r}")
        if max_pending < 1:
            raise ConfigError(f"max_pending must be >= 1, got {max_pending}")
        self.inner = inner
        self.spec = _as_spec(spec)
        self.specs: dict[Address, NetemSpec] = {
            parse_address(k): _as_spec(v) for k, v in (specs or {}).items()
        }
        self.links = links
        self.self_id = self_id
        self.peer_ids: dict[Address, int] = {
            parse_address(k): v for k, v in (peer_ids or {}).items()
        }
        if links is None and self.peer_ids:
            raise ConfigError("peer_ids only make sense with links (a LinkMatrix)")
        self.seed = seed
        self.timing: Timing = timing
        self.max_pending = max_pending
        self._spin_ns = spin_ns
        self._models: dict[Address, NetemModel] = {}
        self._pending = 0
        self._handles: set[asyncio.TimerHandle] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._scheduler: DeliveryScheduler | None = None
        self.inner.on_datagram = self._from_inner

    # -- lifecycle -----------------------------------------------------------------------
    async def open(self) -> None:
        if self._open:
            return
        self._loop = asyncio.get_running_loop()
        await self.inner.open()
        if self.timing == "thread":
            raw = getattr(self.inner, "raw_sendto", None)
            if raw is None:
                self.inner.close()
                raise TransportError(
                    f"timing='thread' needs a transport with raw_sendto (udp), not {self.inner.name!r}"
                )
            self._scheduler = DeliveryScheduler(
                raw, spin_ns=self._spin_ns, capacity=self.max_pending
            )
            self._scheduler.start()
        self._open = True

    def close(self) -> None:
        for h in self._handles:
            h.cancel()
        self._stats.dropped += len(self._handles)
        self._handles.clear()
        self._pending = 0
        if self._scheduler is not None:
            self._scheduler.stop()
            self._stats.dropped += self._scheduler.stats.discarded
            self._scheduler = None
        self.inner.close()
        self._open = False

    @property
    def local_address(self) -> Address:
        return self.inner.local_address

    # -- IO ------------------------------------------------------------------------------
    def model_for(self, addr: Address) -> NetemModel:
        """The model impairing datagrams to `addr` (created on first use)."""
        key = (addr[0], addr[1])
        m = self._models.get(key)
        if m is None:
            peer = self.peer_ids.get(key)
            if key in self.specs:
                spec = self.specs[key]
            elif self.links is not None:
                spec = self.links.default if peer is None else self.links.spec(self.self_id, peer)
            else:
                spec = self.spec
            if self.links is not None and peer is not None:
                seed = derive_seed(self.seed, "link", self.self_id, peer)
            else:
                seed = derive_seed(self.seed, "addr", format_address(key))
            m = NetemModel(spec, seed)
            self._models[key] = m
        return m

    def send(self, data: bytes, addr: Address) -> None:
        if not self._open:
            self._stats.dropped += 1
            return
        payload = bytes(data)
        now = time.monotonic_ns()
        d = self.model_for(addr).decide(now, len(payload))
        self._count_sent(len(payload))
        if not d.deliver_at_ns:
            self._stats.dropped += 1
            return
        for due, bit in zip(d.deliver_at_ns, d.corrupt_bits, strict=True):
            out = payload if bit is None else flip_bit(payload, bit)
            self._emit(due, out, addr, now)

    def _emit(self, due: int, data: bytes, addr: Address, now: int) -> None:
        if self._scheduler is not None:
            if not self._scheduler.schedule(due, data, addr):
                self._stats.dropped += 1
            return
        if due <= now:
            self.inner.send(data, addr)
            return
        if self._pending >= self.max_pending or self._loop is None:
            self._stats.dropped += 1
            return
        self._pending += 1
        handle: asyncio.TimerHandle | None = None

        def fire() -> None:
            self._pending -= 1
            if handle is not None:
                self._handles.discard(handle)
            self.inner.send(data, addr)

        handle = self._loop.call_later((due - now) / 1e9, fire)
        self._handles.add(handle)

    def _from_inner(self, data: bytes, addr: Address, t_ns: int) -> None:
        self._deliver(data, addr, t_ns)

    def stats(self) -> TransportStats:
        """Own counters (sent = offered to the emulator, dropped = lost to it or to bounds);
        received counts come from the inner transport."""
        s = super().stats()
        inner = self.inner.stats()
        s.send_errors += inner.send_errors + inner.dropped
        if self._scheduler is not None:
            s.send_errors += self._scheduler.stats.send_errors
        return s

    def impairment_stats(self) -> dict[str, dict[str, int]]:
        """Model counters per destination ("host:port" -> counters)."""
        out: dict[str, dict[str, int]] = {}
        for addr, m in self._models.items():
            st = m.stats
            out[format_address(addr)] = {k: int(getattr(st, k, 0)) for k in ("sent", *_IMPAIR_KEYS)}
        return out

    @property
    def pending(self) -> int:
        """Datagrams waiting for their due time."""
        return self._scheduler.pending if self._scheduler is not None else self._pending
