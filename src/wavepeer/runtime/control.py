"""The real-time control thread: steps one or more local peer worlds at the control rate.

Per tick, in physics.md order: drain each world's inbox (everything that has arrived is
due) into `PeerWorld.deliver`, record the state, step every world, push outgoing samples
to the outbox and wake the event loop once. The thread never waits on the event loop:
both directions are lock-free SPSC queues (`wavepeer.runtime.spsc`). A late tick is
caught up with nominal steps, too many are skipped and counted (`clock.DeadlineTimer`).
"""

from __future__ import annotations

import gc
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from wavepeer.core.samples import WaveSample
from wavepeer.core.world import PeerWorld
from wavepeer.errors import ConfigError
from wavepeer.logs import get_logger
from wavepeer.netem.timing import DelayRecorder
from wavepeer.runtime.clock import (
    DeadlineTimer,
    NowFn,
    PeriodStats,
    SleepFn,
    TimerConfig,
    monotonic_ns,
    sleep_ns,
    thread_cpu_ns,
    tune_thread,
)
from wavepeer.runtime.spsc import SpscQueue
from wavepeer.runtime.watchdog import GainFollower

_log = get_logger("wavepeer.runtime.control")

MAX_AGE_STEPS = 4096


class Inbound(NamedTuple):
    """A checked incoming sample, its send time mapped to the local clock and its arrival (ns)."""

    sample: WaveSample
    sent_local_ns: int
    arrived_ns: int = 0


class Outbound(NamedTuple):
    """An outgoing sample and the local time the control thread produced it (ns)."""

    sample: WaveSample
    produced_ns: int


class Snapshot(NamedTuple):
    """An immutable view of one world, published by the control thread every few steps."""

    peer: int
    step: int
    t_s: float
    positions: tuple[tuple[str, tuple[float, ...]], ...]
    velocities: tuple[tuple[str, tuple[float, ...]], ...]
    rendered: tuple[float, ...]


class Resynced(NamedTuple):
    """The control thread re-based its links to `remote` before step `step`; `state` is
    `PeerWorld.shared_state()` then, `clamp_steps` the world's clamp count then."""

    remote: int
    step: int
    state: dict[str, tuple[tuple[float, ...], tuple[float, ...]]]
    clamp_steps: int


@dataclass
class LocalWorld:
    """One peer's world inside a control thread, with its inbox and recording."""

    world: PeerWorld
    human: tuple[float, ...]
    inbox: SpscQueue[Inbound]
    record: bool = True
    state_rows: list[list[Any]] = field(default_factory=list)
    step_rows: list[list[Any]] = field(default_factory=list)
    delivered: int = 0
    stale: int = 0
    age_hist: list[int] = field(default_factory=lambda: [0] * (MAX_AGE_STEPS + 1))
    transit: DelayRecorder = field(default_factory=lambda: DelayRecorder(1 << 16))
    snapshot: Snapshot | None = None
    gains: GainFollower | None = None  # the watchdog's link-gain ramps, applied every tick
    # rejoin resync hand-off (deque append/popleft are atomic): remotes to re-base links to
    # at the next tick (event loop -> control), and what was done (control -> event loop)
    resync_in: deque[int] = field(default_factory=deque)
    resync_out: deque[Resynced] = field(default_factory=deque)

    @property
    def peer(self) -> int:
        return self.world.peer

    def age_summary(self) -> dict[str, int | None]:
        """Steps between a sample's send step and its use (min/p50/max)."""
        total = sum(self.age_hist)
        if total == 0:
            return {"min": None, "p50": None, "max": None}
        lo = next(i for i, c in enumerate(self.age_hist) if c)
        hi = max(i for i, c in enumerate(self.age_hist) if c)
        acc = 0
        med = hi
        for i, c in enumerate(self.age_hist):
            acc += c
            if acc * 2 >= total:
                med = i
                break
        return {"min": lo, "p50": med, "max": hi}


def _snapshot(w: PeerWorld, n: int, dt: float) -> Snapshot:
    names = [b.name for b in w.spec.bodies]
    return Snapshot(
        w.peer, n, n * dt,
        tuple((nm, tuple(float(v) for v in x)) for nm, x in zip(names, w.X, strict=True)),
        tuple((nm, tuple(float(v) for v in x)) for nm, x in zip(names, w.V, strict=True)),
        tuple(float(v) for v in w.rendered),
    )


def _resync(lw: LocalWorld, n: int) -> None:
    """Re-base the links to each requesting remote before step n (control thread only).

    The kernel is regenerated for the new x0 (a few ms, once per rejoin: the timer catches
    the tick up). A remote without links here is skipped, never an exception in the loop.
    """
    w = lw.world
    while lw.resync_in:
        remote = lw.resync_in.popleft()
        try:
            w.resync_links(remote, n)
        except ConfigError as err:
            _log.warning("resync skipped", peer=w.peer, remote=remote, error=str(err))
            continue
        lw.resync_out.append(Resynced(remote, n, w.shared_state(), int(w.clamp_steps)))


class ControlLoop:
    """Steps `worlds` from `start_ns` for `n_steps` steps of `period_ns` each.

    `outbox` receives every outgoing sample; `wake` (coalescing) is called once per tick
    that produced any. `fifo_priority` asks for SCHED_FIFO (quiet fallback); `freeze_gc`
    moves everything allocated so far out of the collector and disables it for the run
    (a full collection pauses for milliseconds).
    """

    def __init__(
        self,
        worlds: Sequence[LocalWorld],
        *,
        n_steps: int,
        period_ns: int,
        start_ns: int,
        outbox: SpscQueue[Outbound],
        wake: Callable[[], None],
        spin_ns: int = 500_000,
        max_behind: int = 20,
        spin_yield: bool = False,
        fifo_priority: int | None = 10,
        freeze_gc: bool = True,
        snapshot_every: int = 16,
        now: NowFn = monotonic_ns,
        sleep: SleepFn = sleep_ns,
    ) -> None:
        self.worlds = list(worlds)
        self.n_steps = n_steps
        self.period_ns = period_ns
        self.start_ns = start_ns
        self.outbox = outbox
        self._wake = wake
        self.stats = PeriodStats()
        self.timer = DeadlineTimer(TimerConfig(period_ns, spin_ns, max_behind, spin_yield), start_ns,
                                   now, sleep, self.stats)
        self._now = now
        self.fifo_priority = fifo_priority
        self.freeze_gc = freeze_gc
        self.snapshot_every = max(1, snapshot_every)
        self.sched = "SCHED_OTHER"
        self.steps = 0  # steps actually run
        self.last_step = -1
        self.first_step = -1
        self.step_cost = PeriodStats()  # time spent in the tick's work (same histogram)
        self.cpu_ns = 0
        self.wall_ns = 0
        self.error: BaseException | None = None
        self.stopped_early = False
        self._stop = False
        self._thread: threading.Thread | None = None
        self._done = threading.Event()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self._thread = threading.Thread(target=self._main, name="wavepeer-control", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Ask the thread to end after the current tick (any thread)."""
        self._stop = True

    def join(self, timeout: float | None = None) -> bool:
        return self._done.wait(timeout)

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def _main(self) -> None:
        gc_was = gc.isenabled()
        try:
            self.sched = tune_thread(fifo_priority=self.fifo_priority)
            if self.freeze_gc:
                gc.collect()
                gc.freeze()
                gc.disable()
            self.run()
        except BaseException as err:  # reported by the host, never lost
            self.error = err
            _log.error("control thread failed", error=repr(err))
        finally:
            if self.freeze_gc:
                if gc_was:
                    gc.enable()
                gc.unfreeze()
            self._done.set()

    # ------------------------------------------------------------------ the loop
    def run(self) -> None:
        """The loop body (called on the control thread; tests may call it directly)."""
        worlds = self.worlds
        outbox = self.outbox
        timer = self.timer
        now = self._now
        cost = self.step_cost
        N = self.n_steps
        every = self.snapshot_every
        wall0 = time.monotonic_ns()
        cpu0 = thread_cpu_ns()
        last = -1
        for lw in worlds:
            lw.snapshot = _snapshot(lw.world, 0, lw.world.dt)
        while not self._stop:
            n = timer.next()
            if n >= N:
                break
            t_wake = now()
            sent = False
            if last < 0:
                self.first_step = n  # recorded row k is step first_step + k
            # A step takes what arrived by its scheduled time, not by when it ran: a late or
            # caught-up tick sees the same packets it would have seen on time.
            due = timer.deadline(n)
            for lw in worlds:
                w = lw.world
                if lw.resync_in:  # a restarted peer asked to rejoin: before this step's packets
                    _resync(lw, n)
                    sent = True
                box = lw.inbox
                while box:
                    head = box.peek()
                    if head is None or head.arrived_ns > due:
                        break
                    item = box.pop()
                    if item is None:
                        break
                    s = item.sample
                    lw.delivered += 1
                    age = n - s.step
                    lw.age_hist[age if 0 <= age < MAX_AGE_STEPS else MAX_AGE_STEPS] += 1
                    lw.transit.add(t_wake - item.sent_local_ns)
                    if not w.deliver(s):
                        lw.stale += 1
                gains = lw.gains
                if gains is not None:  # at the nominal time: a function of the step index
                    gains.apply(due)
                if lw.record:
                    rows = lw.state_rows
                    if n > last + 1 and rows:  # skipped slots: hold the last rows
                        for _ in range(n - last - 1):
                            rows.append(rows[-1])
                            lw.step_rows.append(lw.step_rows[-1])
                    rows.append(w.state_values())
            for lw in worlds:
                w = lw.world
                out = w.step(n, lw.human)
                if lw.record:
                    lw.step_rows.append(w.step_values())
                if out:
                    t_out = now()
                    for s in out:
                        outbox.push(Outbound(s, t_out))
                    sent = True
                if n % every == 0:
                    lw.snapshot = _snapshot(w, n + 1, w.dt)
            if sent:
                self._wake()
            last = n
            self.steps += 1
            cost.add(now() - t_wake)
        self.last_step = last
        self.stopped_early = last < N - 1
        for lw in worlds:
            if lw.record and lw.state_rows:
                lw.state_rows.append(lw.world.state_values())
            lw.snapshot = _snapshot(lw.world, last + 1, lw.world.dt)
        self.cpu_ns = thread_cpu_ns() - cpu0
        self.wall_ns = time.monotonic_ns() - wall0

    # ------------------------------------------------------------------ stats
    def timing(self) -> dict[str, Any]:
        out = self.stats.summary()
        out["sched"] = self.sched
        out["cpu_percent"] = round(100.0 * self.cpu_ns / self.wall_ns, 1) if self.wall_ns else 0.0
        out["rate_hz"] = round(1e9 / self.period_ns, 3)
        out["step_cost_us"] = {k: v for k, v in self.step_cost.summary()["period_error_us"].items()}
        out["gc_frozen"] = self.freeze_gc
        return out
