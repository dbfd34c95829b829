"""Deadline timer arithmetic with an injected clock: no drift, bounded catch-up, skips counted."""

from __future__ import annotations

import pytest

from wavepeer.errors import ConfigError
from wavepeer.runtime.clock import DeadlineTimer, ManualClock, PeriodStats, TimerConfig

MS = 1_000_000


def _timer(clock: ManualClock, start: int = 10 * MS, spin: int = 500_000, behind: int = 5) -> DeadlineTimer:
    return DeadlineTimer(TimerConfig(MS, spin, behind), start, clock.now, clock.sleep)


def test_deadlines_are_absolute_no_drift() -> None:
    clock = ManualClock(0, read_ns=100)
    timer = _timer(clock)
    wakes = []
    for k in range(2000):
        n = timer.next()
        assert n == k
        wakes.append(clock.t)
        clock.advance(37_000)  # work of the step
    # every wake is within a few clock reads of start + k*period: errors do not accumulate
    for k, t in enumerate(wakes):
        assert 0 <= t - (10 * MS + k * MS) <= 300
    assert timer.stats.count == 2000
    assert timer.stats.skipped == 0
    assert timer.stats.caught_up == 0
    assert timer.stats.overruns == 0


def test_sleeps_until_the_spin_margin_then_spins() -> None:
    clock = ManualClock(0, read_ns=1_000)
    timer = _timer(clock, start=5 * MS, spin=500_000)
    timer.next()
    assert len(clock.sleeps) == 1
    # one sleep, to 500 us before the deadline (minus the read that measured "now")
    assert clock.sleeps[0] == 5 * MS - 1_000 - 500_000
    assert 5 * MS <= clock.t <= 5 * MS + 1_000


def test_late_wake_catches_up_with_nominal_steps() -> None:
    clock = ManualClock(0, read_ns=10)
    timer = _timer(clock, start=MS, behind=5)
    assert timer.next() == 0
    clock.advance(3 * MS + 200_000)  # a 3.2 ms stall: slots 1, 2, 3 are due
    steps = [timer.next() for _ in range(4)]
    assert steps == [1, 2, 3, 4]  # contiguous: each a nominal dt, none skipped
    assert timer.stats.caught_up == 2  # slots 1 and 2 were a whole period late or more
    assert timer.stats.skipped == 0
    assert timer.stats.overruns == 1  # one stall, one overrun episode (>2 ms late)
    # back on the absolute schedule
    assert clock.t >= timer.deadline(4)


def test_far_behind_skips_the_oldest_and_counts() -> None:
    clock = ManualClock(0, read_ns=10)
    timer = _timer(clock, start=MS, behind=5)
    assert timer.next() == 0
    clock.advance(20 * MS)  # slots 1..20 due; only 5 may be caught up
    n = timer.next()
    # 19 ms late: 19 further slots are due, 5 may be caught up, 14 are skipped
    assert timer.stats.skipped == 19 - 5
    assert n == 1 + timer.stats.skipped
    following = [timer.next() for _ in range(6)]
    assert following == list(range(n + 1, n + 7))
    assert timer.stats.overruns == 1


def test_period_stats_percentiles() -> None:
    s = PeriodStats()
    for _ in range(990):
        s.add(1_500)  # 1.5 us
    for _ in range(10):
        s.add(3_000_000)  # 3 ms
    assert s.percentile_us(0.5) == 2.0
    assert s.percentile_us(0.99) == 2.0
    assert s.percentile_us(0.995) == 3000.0
    summary = s.summary()
    assert summary["period_error_us"]["max"] == 3000.0
    assert summary["overruns_2ms"] == 1
    s.add(-5)  # early counts as on time
    assert s.count == 1001


def test_bad_timer_config() -> None:
    with pytest.raises(ConfigError):
        TimerConfig(0)
    with pytest.raises(ConfigError):
        TimerConfig(MS, spin_ns=-1)


def test_spin_yields_only_when_far_from_the_deadline() -> None:
    clock = ManualClock(0, read_ns=10_000)
    yields: list[int] = []
    timer = DeadlineTimer(TimerConfig(MS, 500_000, spin_yield=True), 5 * MS, clock.now, clock.sleep)
    timer._yield = lambda: yields.append(clock.t)
    timer.next()
    assert yields and all(t < 5 * MS - 60_000 for t in yields)
    assert 5 * MS <= clock.t <= 5 * MS + 10_000


def test_a_loop_that_spins_most_of_its_period_always_yields() -> None:
    clock = ManualClock(0)
    at_2khz = DeadlineTimer(TimerConfig(500_000, 500_000), 0, clock.now, clock.sleep)
    at_1khz = DeadlineTimer(TimerConfig(MS, 500_000), 0, clock.now, clock.sleep)
    assert at_2khz.yields and not at_1khz.yields
