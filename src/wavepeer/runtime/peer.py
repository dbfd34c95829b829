"""`wavepeer.Peer`: one live peer for embedding in an asyncio program.

    async with wavepeer.Peer(PeerConfig(peer=1, remotes={2: "127.0.0.1:9002"})) as peer:
        async for snap in peer.snapshots(hz=60):
            draw(snap)                      # positions of this site's bodies
        stats = await peer.wait_closed()

Snapshots are immutable tuples the control thread publishes every 16 steps; reading one
takes no lock and never stalls the control thread.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Mapping
from types import TracebackType
from typing import Any, Self

from wavepeer.errors import ConfigError
from wavepeer.runtime.config import PeerConfig
from wavepeer.runtime.control import Snapshot
from wavepeer.runtime.embedded import session_config, timing_options
from wavepeer.runtime.host import LiveRun, PeerNode
from wavepeer.sim.runner import Traces
from wavepeer.transport.base import DatagramTransport
from wavepeer.transport.udp import UdpTransport


class _Live(LiveRun):
    def traces_local(self) -> Traces:
        """This peer's traces only (no link totals: the other endpoint is remote)."""
        from wavepeer.runtime.host import traces_of

        return traces_of(self.worlds, self.specs, self.control.dt)


class Peer:
    """One peer of a live session; `config` is a PeerConfig or a mapping of its fields."""

    def __init__(self, config: PeerConfig | Mapping[str, Any], *,
                 transport: DatagramTransport | None = None, record: bool | None = None) -> None:
        self.config = config if isinstance(config, PeerConfig) else PeerConfig(**dict(config))
        self._transport = transport
        # Recording keeps every step's rows in memory: by default only for bounded runs.
        self._record = record if record is not None else self.config.duration_s is not None
        self.live: _Live | None = None
        self._task: asyncio.Task[dict[str, Any]] | None = None
        self._stats: dict[str, Any] | None = None

    # ------------------------------------------------------------------ lifecycle
    async def run(self) -> dict[str, Any]:
        """Handshake, run until the duration ends, `close()` or every peer left; the stats."""
        cfg = self.config
        tr = self._transport or UdpTransport(cfg.listen_address)
        await tr.open()
        try:
            remotes = cfg.remote_addresses()
            node = PeerNode(session_config(cfg, cfg.peer, tuple(remotes)), tr, remotes,
                            key=cfg.key_bytes, watchdog=cfg.watchdog())
            self.live = _Live([node], cfg.control(), cfg.physical(), cfg.duration_s,
                              timing_options(cfg, self._record))
            stats = await self.live.run()
        finally:
            tr.close()
        out = dict(stats["peers"][0])
        out["ended_by"] = stats["ended_by"]
        self._stats = out
        return out

    async def __aenter__(self) -> Self:
        if self._task is not None:
            raise ConfigError("this Peer is already running")
        self._task = asyncio.create_task(self.run())
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                        tb: TracebackType | None) -> None:
        if exc is not None:
            self.close()
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._task

    def close(self, why: str = "closed") -> None:
        """Stop after the current control step (BYE to every peer)."""
        if self.live is not None:
            self.live.stop(why)
        elif self._task is not None:
            self._task.cancel()

    async def wait_closed(self) -> dict[str, Any]:
        """Wait for the end of the run; its stats (raises SessionError if it failed)."""
        if self._task is None:
            raise ConfigError("the Peer is not running (use `async with Peer(...)`)")
        return await asyncio.shield(self._task)

    async def wait_started(self) -> None:
        """Wait until the session is established and the control thread runs."""
        while self.live is None:
            if self._task is not None and self._task.done():
                await self._task
            await asyncio.sleep(0.005)
        started = asyncio.ensure_future(self.live.started.wait())
        assert self._task is not None
        await asyncio.wait([started, self._task], return_when=asyncio.FIRST_COMPLETED)
        if not started.done():
            started.cancel()
            await self._task

    # ------------------------------------------------------------------ read-outs
    def snapshot(self) -> Snapshot | None:
        """The latest published state of this peer's world (None before the start)."""
        return None if self.live is None else self.live.snapshot(self.config.peer)

    async def snapshots(self, hz: float = 60.0) -> AsyncIterator[Snapshot]:
        """Snapshots at about `hz` per second until the run ends (for a renderer)."""
        if not hz > 0:
            raise ConfigError(f"hz must be > 0, got {hz!r}")
        await self.wait_started()
        last = -1
        while self._task is not None and not self._task.done():
            snap = self.snapshot()
            if snap is not None and snap.step != last:
                last = snap.step
                yield snap
            await asyncio.sleep(1.0 / hz)
        snap = self.snapshot()
        if snap is not None and snap.step != last:
            yield snap

    def stats(self) -> dict[str, Any]:
        """Live stats now (or the final ones after the end)."""
        if self._stats is not None:
            return self._stats
        if self.live is None:
            return {"peer": self.config.peer, "state": "starting"}
        s = self.live.peer_stats(0)
        s["ended_by"] = None
        return s
