"""Clocks, the deadline timer of the control loop and its period accounting.

The timer is plain arithmetic over an injected clock (`now_ns`, `sleep_ns`), so the
catch-up and skip rules are unit-tested with a fake clock; the real clock is
`time.monotonic_ns` plus `time.sleep`. Why sleep-then-spin: waking from a sleep takes
250-500 us on these VMs (/work/shared/realtime-notes.md), so the timer sleeps until
`spin_ns` before the deadline and spins the rest.
"""

from __future__ import annotations

import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from wavepeer.errors import ConfigError

NowFn = Callable[[], int]
SleepFn = Callable[[int], None]

DEFAULT_SPIN_NS = 500_000
OVERRUN_NS = 2_000_000
HIST_BIN_NS = 1_000
YIELD_GUARD_NS = 60_000  # with spin_yield: no GIL release in the last 60 us before a deadline
HIST_BINS = 20_000  # 1 us bins up to 20 ms; later wakes land in the overflow bin


def monotonic_ns() -> int:
    return time.monotonic_ns()


def _yield_gil() -> None:
    time.sleep(0)


def sleep_ns(ns: int) -> None:
    if ns > 0:
        time.sleep(ns / 1e9)


class ManualClock:
    """A clock that moves only when told (tests): `sleep` advances it exactly and every
    reading advances it by `read_ns` (so a spin-wait on it ends)."""

    def __init__(self, start_ns: int = 0, read_ns: int = 1_000) -> None:
        self.t = start_ns
        self.read_ns = read_ns
        self.sleeps: list[int] = []

    def now(self) -> int:
        self.t += self.read_ns
        return self.t

    def sleep(self, ns: int) -> None:
        self.sleeps.append(ns)
        if ns > 0:
            self.t += ns

    def advance(self, ns: int) -> None:
        self.t += ns


class PeriodStats:
    """Histogram of period error (wake time minus absolute deadline) and counters.

    `add` costs one array increment: no allocation on the control thread.
    """

    def __init__(self) -> None:
        self.hist = array("q", bytes(8 * (HIST_BINS + 1)))
        self.count = 0
        self.max_ns = 0
        self.overruns = 0  # episodes of lateness > 2 ms (one stall counts once)
        self.skipped = 0  # slots dropped because the loop was too far behind
        self.caught_up = 0  # steps run back-to-back because their deadline had passed
        self._in_overrun = False

    def add(self, late_ns: int) -> None:
        if late_ns < 0:
            late_ns = 0
        b = late_ns // HIST_BIN_NS
        self.hist[b if b < HIST_BINS else HIST_BINS] += 1
        self.count += 1
        if late_ns > self.max_ns:
            self.max_ns = late_ns
        if late_ns > OVERRUN_NS:
            if not self._in_overrun:
                self.overruns += 1
                self._in_overrun = True
        else:
            self._in_overrun = False

    def percentile_us(self, q: float) -> float:
        """Upper edge of the bin holding quantile q (0..1), in us (1 us resolution)."""
        if self.count == 0:
            return 0.0
        target = q * self.count
        acc = 0
        for b, c in enumerate(self.hist):
            acc += c
            if acc >= target and c:
                if b == HIST_BINS:
                    return self.max_ns / 1e3
                return min(float(b + 1) * HIST_BIN_NS, float(self.max_ns)) / 1e3
        return self.max_ns / 1e3

    def summary(self) -> dict[str, Any]:
        return {
            "period_error_us": {
                "p50": self.percentile_us(0.5),
                "p99": self.percentile_us(0.99),
                "p999": self.percentile_us(0.999),
                "max": round(self.max_ns / 1e3, 3),
            },
            "ticks": self.count,
            "overruns_2ms": self.overruns,
            "skipped": self.skipped,
            "caught_up": self.caught_up,
        }


@dataclass
class TimerConfig:
    period_ns: int
    spin_ns: int = DEFAULT_SPIN_NS
    max_behind: int = 20  # slots the loop may catch up on; beyond that it skips
    # Release the GIL on every spin iteration (time.sleep(0)) until YIELD_GUARD_NS before
    # the deadline: another Python thread of the process (the event loop, the relay, a
    # second control thread) is not locked out for the whole spin.
    spin_yield: bool = False

    def __post_init__(self) -> None:
        if self.period_ns <= 0:
            raise ConfigError(f"period must be > 0 ns, got {self.period_ns}")
        if self.spin_ns < 0:
            raise ConfigError(f"spin margin must be >= 0, got {self.spin_ns}")
        if self.max_behind < 0:
            raise ConfigError(f"max_behind must be >= 0, got {self.max_behind}")


class DeadlineTimer:
    """Absolute deadlines start + k*period (no drift), sleep-then-spin waits.

    `next()` returns the slot (= control step index) to run now. When a wake is late by
    more than a period the following slots are already due and run back-to-back (each a
    nominal dt: never one long step); when more than `max_behind` slots are due the
    oldest are skipped (the step index jumps, the count goes to `stats.skipped`).
    """

    def __init__(self, cfg: TimerConfig, start_ns: int, now: NowFn = monotonic_ns,
                 sleep: SleepFn = sleep_ns, stats: PeriodStats | None = None) -> None:
        self.cfg = cfg
        self.start_ns = start_ns
        self.slot = 0
        self._now = now
        self._sleep = sleep
        self._yield: Callable[[], None] = (lambda: sleep(0)) if sleep is not sleep_ns else _yield_gil
        self.stats = stats if stats is not None else PeriodStats()
        # A loop that spins for most of its period (high rates) would starve every other
        # thread of the process of the GIL (measured at 2 kHz: packets 30 ms late), so it
        # yields while spinning whatever spin_yield says.
        self.yields = cfg.spin_yield or 4 * cfg.spin_ns > 3 * cfg.period_ns

    def deadline(self, slot: int) -> int:
        return self.start_ns + slot * self.cfg.period_ns

    def next(self) -> int:
        cfg = self.cfg
        now = self._now
        deadline = self.start_ns + self.slot * cfg.period_ns
        t = now()
        if t < deadline:
            lead = deadline - t - cfg.spin_ns
            if lead > 0:
                self._sleep(lead)
            t = now()
            if self.yields:
                # release the GIL while far from the deadline, spin hard for the last bit
                yield_ = self._yield
                guard = deadline - YIELD_GUARD_NS
                while t < guard:
                    yield_()
                    t = now()
            while t < deadline:
                t = now()
        late = t - deadline
        self.stats.add(late)
        behind = late // cfg.period_ns  # further slots whose deadline has passed too
        if behind > cfg.max_behind:
            skip = behind - cfg.max_behind
            self.slot += skip
            self.stats.skipped += skip
        if late >= cfg.period_ns:
            self.stats.caught_up += 1
        n = self.slot
        self.slot = n + 1
        return n




def tune_thread(*, fifo_priority: int | None, timer_slack_ns: int = 1) -> str:
    """Timer slack 1 ns and SCHED_FIFO for the calling thread when permitted.

    Returns "SCHED_FIFO" or "SCHED_OTHER" (quiet fallback) for the stats.
    """
    from wavepeer.netem.timing import configure_realtime_thread

    got = configure_realtime_thread(fifo_priority=fifo_priority, timer_slack_ns=timer_slack_ns)
    return "SCHED_FIFO" if got.get("sched_fifo") else "SCHED_OTHER"


def thread_cpu_ns() -> int:
    """CPU time of the calling thread (for the loop's cpu_percent)."""
    return time.thread_time_ns()
