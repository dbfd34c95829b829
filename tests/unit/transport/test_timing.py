"""The timing helpers behind the relay and timed sends: error statistics and the scheduler."""

from __future__ import annotations

import threading
import time

import pytest

from wavepeer.errors import ConfigError
from wavepeer.netem.timing import DelayRecorder, DeliveryScheduler, spin_until


def test_recorder_exact_percentiles_and_signs() -> None:
    r = DelayRecorder()
    for v in range(-1000, 1001, 10):  # -1 us .. +1 us
        r.add(v * 1000)
    s = r.summary_us()
    assert s["samples"] == 201
    assert s["max"] == 1000.0 and s["min_signed"] == -1000.0 and s["max_signed"] == 1000.0
    assert s["mean_signed"] == 0.0
    assert s["p50"] == pytest.approx(500.0, abs=10.0)  # of |error|


def test_recorder_is_bounded_but_extremes_exact() -> None:
    r = DelayRecorder(max_samples=100)
    for i in range(10_000):
        r.add(i)
    r.add(-50_000)
    assert len(r._samples) == 100
    s = r.summary_us()
    assert s["samples"] == 10_001 and s["max"] == 50.0 and s["max_signed"] == 9.999
    merged = r.merge(DelayRecorder())
    assert merged.count == 10_001 and merged.max_abs_ns == 50_000


def test_empty_recorder() -> None:
    assert DelayRecorder().summary_us()["p99"] == 0.0
    with pytest.raises(ConfigError):
        DelayRecorder(0)


def test_spin_until_never_returns_early() -> None:
    due = time.monotonic_ns() + 200_000
    assert spin_until(due) >= due


def test_scheduler_sends_in_due_order_never_early() -> None:
    sent: list[tuple[bytes, int]] = []
    lock = threading.Lock()

    def send(data: bytes, addr: tuple[str, int]) -> bool:
        with lock:
            sent.append((data, time.monotonic_ns()))
        return True

    sch = DeliveryScheduler(send, realtime=False)
    sch.start()
    try:
        t0 = time.monotonic_ns()
        dues = {b"c": t0 + 30_000_000, b"a": t0 + 10_000_000, b"b": t0 + 20_000_000, b"now": t0}
        for data, due in dues.items():
            assert sch.schedule(due, data, ("h", 1))
        for _ in range(400):
            if len(sent) == 4:
                break
            time.sleep(0.005)
    finally:
        sch.stop()
    assert [d for d, _ in sent] == [b"now", b"a", b"b", b"c"]
    assert all(t >= dues[d] for d, t in sent)
    assert sch.stats.sent == 4 and sch.errors.count == 4


def test_scheduler_bounds_and_discards() -> None:
    sch = DeliveryScheduler(lambda d, a: True, capacity=2, realtime=False)
    assert not sch.schedule(0, b"x", ("h", 1))  # not started
    sch.start()
    far = time.monotonic_ns() + 10_000_000_000
    results = [sch.schedule(far, b"x", ("h", 1)) for _ in range(4)]
    sch.stop()
    assert results == [True, True, False, False]
    assert sch.stats.overflow == 2 and sch.stats.discarded == 3  # 1 before start + 2 pending


def test_scheduler_counts_send_failures() -> None:
    sch = DeliveryScheduler(lambda d, a: False, realtime=False)
    sch.start()
    try:
        sch.schedule(time.monotonic_ns(), b"x", ("h", 1))
    finally:
        sch.stop()
    assert sch.stats.send_errors == 1 and sch.stats.sent == 0
