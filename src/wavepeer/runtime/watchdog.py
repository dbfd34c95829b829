"""Per-peer liveness watchdog: fade a silent peer's links out, and back in when it returns.

A peer that stops sending leaves its links holding the last waves it sent; the coupling to
its proxy keeps pushing on the local hand with stale information. The watchdog records
when each remote was last heard; after `stale_after_ns` of silence it ramps that peer's
link gain (`PeerWorld.set_link_gain`) from its current value to 0 over `fade_ns`, and when
packets return it ramps back to 1 over the same fade. The ramp is linear or a raised
cosine (zero slope at both ends), never a step, whatever the state when it turns around.

Pure (time is an argument, no clock, no thread) and split for the two threads of a live
peer: the event loop calls `heard(peer, now)` for each admitted packet and `poll(now)`
every few milliseconds, which returns `WatchdogEvent`s to log and count; the control
thread reads `ramp(peer)` (an immutable `Ramp`, published by one reference assignment, so
the hand-off is lock-free) and evaluates `Ramp.at(t)` at its own tick time, which costs a
few float operations. Or everything runs on the control thread every few ticks.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Final, NamedTuple

from wavepeer.errors import ConfigError

__all__ = [
    "DEFAULT_FADE_NS",
    "DEFAULT_STALE_AFTER_NS",
    "FadeShape",
    "GainFollower",
    "Ramp",
    "Watchdog",
    "WatchdogConfig",
    "WatchdogEvent",
]

DEFAULT_STALE_AFTER_NS: Final = 500_000_000
DEFAULT_FADE_NS: Final = 300_000_000
_PI: Final = math.pi
_cos = math.cos


class FadeShape(enum.StrEnum):
    """How the gain moves between its start and target values."""

    LINEAR = "linear"
    COSINE = "cosine"  # raised cosine: smooth start and end (no slope step either)


@dataclass(frozen=True, slots=True)
class WatchdogConfig:
    """Silence before a peer counts as stale, and the duration and shape of the fades."""

    stale_after_ns: int = DEFAULT_STALE_AFTER_NS
    fade_ns: int = DEFAULT_FADE_NS
    shape: FadeShape = FadeShape.COSINE

    def __post_init__(self) -> None:
        for name in ("stale_after_ns", "fade_ns"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise ConfigError(f"watchdog {name} must be an integer > 0, got {v!r}")
        try:
            FadeShape(self.shape)
        except ValueError:
            raise ConfigError(
                f"watchdog shape must be one of {[s.value for s in FadeShape]}, got {self.shape!r}"
            ) from None

    @classmethod
    def from_seconds(
        cls, stale_after_s: float = 0.5, fade_s: float = 0.3, shape: str = "cosine"
    ) -> WatchdogConfig:
        """Build from seconds (CLI and config files speak seconds)."""
        for name, v in (("stale_after_s", stale_after_s), ("fade_s", fade_s)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"watchdog {name} must be a finite number > 0, got {v!r}")
        try:
            fs = FadeShape(shape)
        except ValueError:
            raise ConfigError(
                f"watchdog shape must be one of {[s.value for s in FadeShape]}, got {shape!r}"
            ) from None
        return cls(max(1, round(stale_after_s * 1e9)), max(1, round(fade_s * 1e9)), fs)


class Ramp(NamedTuple):
    """Gain from `g0` at `t0_ns` to `target` at `t0_ns + fade_ns`, constant outside.

    Immutable, so the event loop can publish a new one while the control thread reads the
    old one: `at(t)` is a pure function of its fields.
    """

    t0_ns: int
    g0: float
    target: float
    fade_ns: int
    cosine: bool

    def at(self, now_ns: int) -> float:
        """The gain at `now_ns` (any clock the ramp was built in)."""
        dt = now_ns - self.t0_ns
        if dt <= 0:
            return self.g0
        if dt >= self.fade_ns:
            return self.target
        x = dt / self.fade_ns
        if self.cosine:
            x = 0.5 - 0.5 * _cos(_PI * x)
        return self.g0 + (self.target - self.g0) * x

    def done(self, now_ns: int) -> bool:
        """True once the ramp holds its target."""
        return now_ns - self.t0_ns >= self.fade_ns


class WatchdogEvent(NamedTuple):
    """`kind` "stale" (silent for `silent_ns`) or "recovered" (after `stale_ns` stale)."""

    kind: str
    peer: int
    at_ns: int
    silent_ns: int  # silence when detected (stale) / when packets returned (recovered)
    stale_ns: int  # 0 for "stale"; time spent stale for "recovered"
    gain: float  # the gain when the fade started

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly form (ms) for stats and logs."""
        return {
            "kind": self.kind, "peer": self.peer, "at_ns": self.at_ns,
            "silent_ms": round(self.silent_ns / 1e6, 3), "stale_ms": round(self.stale_ns / 1e6, 3),
            "gain": round(self.gain, 6),
        }  # fmt: skip


class _Peer:
    __slots__ = ("last_heard", "ramp", "stale", "stale_count", "stale_since", "stale_total")

    def __init__(self, now_ns: int, fade_ns: int, cosine: bool) -> None:
        self.last_heard = now_ns
        self.ramp = Ramp(now_ns, 1.0, 1.0, fade_ns, cosine)
        self.stale = False
        self.stale_since = 0
        self.stale_total = 0
        self.stale_count = 0


class Watchdog:
    """Last-heard times and gain ramps of every remote peer (see the module docstring).

    Every peer counts as heard at `start_ns` (the session start), so a peer that never
    sends is stale `stale_after_ns` later, not immediately.
    """

    def __init__(
        self, peers: Iterable[int], start_ns: int, config: WatchdogConfig | None = None
    ) -> None:
        self.config = WatchdogConfig() if config is None else config
        ids = sorted({int(p) for p in peers})
        if not ids:
            raise ConfigError("a watchdog needs at least one remote peer")
        self._cos = self.config.shape == FadeShape.COSINE
        self._stale_after = self.config.stale_after_ns
        self._fade = self.config.fade_ns
        self._peers = {p: _Peer(start_ns, self._fade, self._cos) for p in ids}
        self.events: list[WatchdogEvent] = []
        self._max_events = 1024

    @property
    def peers(self) -> tuple[int, ...]:
        return tuple(self._peers)

    def heard(self, peer: int, now_ns: int) -> None:
        """An admitted packet from `peer` arrived at `now_ns` (unknown ids are ignored)."""
        st = self._peers.get(peer)
        if st is not None and now_ns > st.last_heard:
            st.last_heard = now_ns

    def reset(self, peer: int, now_ns: int) -> None:
        """Forget `peer`'s history (it rejoined): heard now, ramp from its current gain to 1."""
        st = self._peers.get(peer)
        if st is None:
            return
        st.last_heard = now_ns
        st.stale = False
        st.ramp = Ramp(now_ns, st.ramp.at(now_ns), 1.0, self._fade, self._cos)

    def fade_in(self, now_ns: int) -> None:
        """Start every link at gain 0 and ramp it to 1 (joining a session already running:
        the others' waves describe a state this site never shared, so couple in gently)."""
        for st in self._peers.values():
            st.last_heard = max(st.last_heard, now_ns)
            st.stale = False
            st.ramp = Ramp(now_ns, 0.0, 1.0, self._fade, self._cos)

    def ramp(self, peer: int) -> Ramp:
        """The current ramp of `peer` (immutable; evaluate with `.at(t)` on any thread)."""
        return self._peers[peer].ramp

    def gain(self, peer: int, now_ns: int) -> float:
        return self._peers[peer].ramp.at(now_ns)

    def is_stale(self, peer: int) -> bool:
        return self._peers[peer].stale

    def poll(self, now_ns: int) -> list[WatchdogEvent]:
        """Detect peers going stale and coming back; start the fades. Returns new events."""
        out: list[WatchdogEvent] = []
        for p, st in self._peers.items():
            silent = now_ns - st.last_heard
            if not st.stale:
                if silent > self._stale_after:
                    g = st.ramp.at(now_ns)
                    st.ramp = Ramp(now_ns, g, 0.0, self._fade, self._cos)
                    st.stale = True
                    st.stale_since = now_ns
                    st.stale_count += 1
                    out.append(WatchdogEvent("stale", p, now_ns, silent, 0, g))
            elif silent <= self._stale_after:
                g = st.ramp.at(now_ns)
                st.ramp = Ramp(now_ns, g, 1.0, self._fade, self._cos)
                st.stale = False
                spent = now_ns - st.stale_since
                st.stale_total += spent
                out.append(WatchdogEvent("recovered", p, now_ns, silent, spent, g))
        if out:
            ev = self.events
            ev.extend(out)
            if len(ev) > self._max_events:  # bounded: keep the newest
                del ev[: len(ev) - self._max_events]
        return out

    def stale_time_ns(self, peer: int, now_ns: int) -> int:
        """Total time `peer` has been stale (including a stale spell still running)."""
        st = self._peers[peer]
        return st.stale_total + (now_ns - st.stale_since if st.stale else 0)

    def summary(self, now_ns: int) -> dict[str, Any]:
        """Per peer: stale now, times stale, total stale time, current gain; and the events."""
        per = {
            str(p): {
                "stale": st.stale,
                "times_stale": st.stale_count,
                "stale_ms": round(self.stale_time_ns(p, now_ns) / 1e6, 3),
                "gain": round(st.ramp.at(now_ns), 6),
                "silent_ms": round((now_ns - st.last_heard) / 1e6, 3),
            }
            for p, st in self._peers.items()
        }
        return {
            "stale_after_ms": self._stale_after / 1e6,
            "fade_ms": self._fade / 1e6,
            "shape": self.config.shape.value if isinstance(self.config.shape, FadeShape) else str(self.config.shape),
            "peers": per,
            "events": [e.as_dict() for e in self.events],
        }


class GainFollower:
    """The control thread's side: apply the watchdog's ramps to one world each tick.

    `set_gain(peer, gain)` is `PeerWorld.set_link_gain`; it is called only when a gain
    changed, so with every peer live a tick costs one `Ramp.at` per peer (a subtraction
    and two comparisons) and touches nothing. Reads `Watchdog.ramp` without a lock: the
    event loop replaces the whole immutable `Ramp`, never mutates it.
    """

    __slots__ = ("_applied", "_peers", "_set", "_watchdog", "changes", "max_change", "min_gain")

    def __init__(self, watchdog: Watchdog, set_gain: Callable[[int, float], None]) -> None:
        self._watchdog = watchdog
        self._set = set_gain
        self._peers = watchdog.peers
        self._applied = dict.fromkeys(self._peers, 1.0)
        self.changes = 0
        self.max_change = 0.0  # largest change of a gain between two applications (a step?)
        self.min_gain = 1.0

    def apply(self, now_ns: int) -> None:
        """Bring every link gain to its ramp's value at `now_ns`.

        Call it with the tick's nominal time (start + n * period), not the wake-up time:
        the gain is then a function of the step index, so a late tick caught up in nominal
        steps changes it by at most the ramp's slope times dt per step.
        """
        applied = self._applied
        ramp_of = self._watchdog.ramp
        for p in self._peers:
            g = ramp_of(p).at(now_ns)
            old = applied[p]
            if g != old:
                self._set(p, g)
                applied[p] = g
                self.changes += 1
                d = g - old if g > old else old - g
                if d > self.max_change:
                    self.max_change = d
                if g < self.min_gain:
                    self.min_gain = g

    def applied(self, peer: int) -> float:
        return self._applied[peer]
