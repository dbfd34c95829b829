"""The live peer's defences on the event-loop thread: admission gate, watchdog, memory.

`NodeGuard` bundles what a `PeerNode` runs for every datagram and every ticker round:
`Gate.admit` before anything is decoded for the session (so nothing a stranger sends
reaches the control thread), the liveness `Watchdog` fed by admitted wave packets only (a
flood of forgeries cannot keep a dead peer "alive"), and a VmRSS sampler so that the stats
show memory staying bounded under a flood.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from wavepeer.logs import get_logger
from wavepeer.runtime.watchdog import GainFollower, Watchdog, WatchdogConfig, WatchdogEvent
from wavepeer.security.gate import Admitted, Gate, GateLimits
from wavepeer.transport.base import Address
from wavepeer.wire import Packet, WavePacket

_log = get_logger("wavepeer.runtime.guard")


def rss_kb() -> int:
    """This process's resident set size (kB) from /proc/self/status; 0 where unavailable."""
    try:
        with open("/proc/self/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return 0
    return 0


class RssSampler:
    """Start, maximum and last VmRSS, sampled at most every `every_ns`."""

    def __init__(self, every_ns: int = 100_000_000) -> None:
        self.every_ns = every_ns
        self.start = rss_kb()
        self.max = self.start
        self.last = self.start
        self.samples = 1
        self._next = 0

    def sample(self, now_ns: int) -> None:
        if now_ns < self._next:
            return
        self._next = now_ns + self.every_ns
        v = rss_kb()
        self.last = v
        self.samples += 1
        if v > self.max:
            self.max = v

    def summary(self) -> dict[str, int]:
        return {"start": self.start, "max": self.max, "end": self.last, "samples": self.samples}


class NodeGuard:
    """Gate + watchdog of one local peer (event-loop thread; see the module docstring).

    `members` maps each remote peer to its pinned address or None (learned from its first
    authenticated datagram). `roam` lets a member's address move (after an authenticated,
    new packet): needed when its control and wave packets take different paths (the
    embedded run's relay).
    """

    def __init__(
        self,
        session_id: int,
        peer: int,
        members: Mapping[int, Address | None],
        key: bytes | None,
        *,
        dof: int,
        roam: bool = False,
        watchdog: WatchdogConfig | None = None,
        limits: GateLimits | None = None,
    ) -> None:
        lim = limits if limits is not None else GateLimits(roam=roam)
        self.peer = peer
        self.gate = Gate(session_id, peer, members, key, lim, dof=dof)
        self.watchdog_config = watchdog if watchdog is not None else WatchdogConfig()
        self.watchdog: Watchdog | None = None
        self.remotes = tuple(sorted(int(p) for p in members))
        self.rss = RssSampler()
        self.start_ns: int | None = None

    def admit(self, data: bytes, addr: Address, t_ns: int) -> Packet | None:
        """The packet if the gate admits it (and note its sender alive), else None (counted)."""
        r = self.gate.admit(data, addr, t_ns)
        if type(r) is Admitted:
            p = r.packet
            wd = self.watchdog
            # only waves: a HELLO from a restarted incarnation that is then refused must not
            # count as the link coming back
            if wd is not None and type(p) is WavePacket:
                wd.heard(p.sender, t_ns)
            return p
        return None

    def start(self, start_ns: int) -> Watchdog:
        """Arm the watchdog at the session start (every member counts as heard then)."""
        self.start_ns = start_ns
        self.watchdog = Watchdog(self.remotes, start_ns, self.watchdog_config)
        return self.watchdog

    def follower(self, set_gain: Any) -> GainFollower:
        """The control thread's gain applier for this peer's world (after `start`)."""
        assert self.watchdog is not None, "start() the guard first"
        return GainFollower(self.watchdog, set_gain)

    def poll(self, now_ns: int) -> list[WatchdogEvent]:
        """Ticker round: watchdog transitions (logged here) and a memory sample."""
        self.rss.sample(now_ns)
        wd = self.watchdog
        if wd is None:
            return []
        events = wd.poll(now_ns)
        for e in events:
            t_s = None if self.start_ns is None else round((e.at_ns - self.start_ns) / 1e9, 3)
            if e.kind == "stale":
                _log.warning("peer stale, fading its links out", peer=self.peer, remote=e.peer,
                             silent_ms=round(e.silent_ns / 1e6, 1), t_s=t_s)
            else:
                _log.warning("peer recovered, fading its links back in", peer=self.peer,
                             remote=e.peer, stale_ms=round(e.stale_ns / 1e6, 1), t_s=t_s)
        return events

    def rejected(self) -> dict[str, int]:
        """Gate rejections by reason (non-zero ones only)."""
        return {k: v for k, v in self.gate.counters().items() if k != "accepted" and v}

    def stats(self, now_ns: int) -> dict[str, Any]:
        out: dict[str, Any] = {
            "gate": {"accepted": self.gate.counters()["accepted"],
                     "tracked_sources": self.gate.tracked_sources,
                     "evicted_sources": self.gate.evicted_sources},
            "rss_kb": self.rss.summary(),
        }
        wd = self.watchdog
        if wd is not None:
            s = wd.summary(now_ns)
            if self.start_ns is not None:
                for e in s["events"]:
                    e["t_s"] = round((e["at_ns"] - self.start_ns) / 1e9, 3)
            out["watchdog"] = s
        return out
