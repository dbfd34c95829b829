"""Precise timed sends from a thread: sleep until shortly before the due time, spin the rest.

Why not the event loop: asyncio's default loop rounds timer timeouts up to whole
milliseconds (+0.55 ms p50, +1.1 ms p99 late) and uvloop's 1 ms timers fire up to 1.4 ms
early (docs/RELAY.md, /work/shared/realtime-notes.md). A thread that sleeps to `spin_ns`
before the deadline (timer slack lowered to 1 ns) and spins the rest sends within a few
microseconds; SCHED_FIFO, when permitted, keeps the rare wake-up misses short.

This module owns threads and the clock; the emulator model (wavepeer.netem.model) stays pure
and only says *when*.
"""

from __future__ import annotations

import ctypes
import heapq
import itertools
import os
import random
import sys
import threading
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from wavepeer.errors import ConfigError

Address = tuple[str, int]

DEFAULT_SPIN_NS = 200_000
"""Spin margin chosen from benchmarks/bench_relay.py (docs/RELAY.md): with SCHED_FIFO any
margin from 150 us up gives p99 ~50-75 us at 1 kHz; CPU grows with the margin, so 200 us."""

_PR_SET_TIMERSLACK = 29


def configure_realtime_thread(
    *, fifo_priority: int | None = 10, timer_slack_ns: int = 1
) -> dict[str, Any]:
    """Tune the *calling* thread for timing; every step falls back quietly.

    Returns what was achieved ({"sched_fifo": bool, "timer_slack_ns": int | None}) so the
    stats can say under which conditions the figures were measured.
    """
    got: dict[str, Any] = {"sched_fifo": False, "timer_slack_ns": None}
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_TIMERSLACK, int(timer_slack_ns), 0, 0, 0) == 0:
                got["timer_slack_ns"] = int(timer_slack_ns)
        except (OSError, AttributeError):
            pass
    if fifo_priority is not None and hasattr(os, "sched_setscheduler"):
        try:
            # pid 0 is the calling thread on Linux: only the timing thread becomes real-time.
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            got["sched_fifo"] = True
        except (OSError, AttributeError, ValueError):
            pass
    return got


class DelayRecorder:
    """Achieved-minus-requested send time, in ns, of every timed datagram.

    Keeps every sample up to `max_samples`, then a uniform reservoir of that size (seeded,
    so a rerun reports the same percentiles for the same samples); count and extremes stay
    exact. Bounded memory: 8 bytes per kept sample. Not thread-safe: one writer, or a lock.
    """

    def __init__(self, max_samples: int = 1 << 20) -> None:
        if max_samples < 1:
            raise ConfigError(f"max_samples must be >= 1, got {max_samples}")
        self.max_samples = max_samples
        self._samples = array("q")
        self._rng = random.Random(0x5EED)
        self.count = 0
        self.max_abs_ns = 0
        self.min_signed_ns = 0
        self.max_signed_ns = 0
        self.sum_ns = 0

    def add(self, err_ns: int) -> None:
        """Record one signed error (positive = late)."""
        n = self.count
        self.count = n + 1
        self.sum_ns += err_ns
        if n == 0:
            self.min_signed_ns = self.max_signed_ns = err_ns
        elif err_ns < self.min_signed_ns:
            self.min_signed_ns = err_ns
        elif err_ns > self.max_signed_ns:
            self.max_signed_ns = err_ns
        a = -err_ns if err_ns < 0 else err_ns
        if a > self.max_abs_ns:
            self.max_abs_ns = a
        if n < self.max_samples:
            self._samples.append(err_ns)
        else:
            j = self._rng.randrange(n + 1)
            if j < self.max_samples:
                self._samples[j] = err_ns

    def merge(self, other: DelayRecorder) -> DelayRecorder:
        """A new recorder holding both sample sets (for totals over routes)."""
        out = DelayRecorder(max(self.max_samples, other.max_samples) * 2)
        for r in (self, other):
            out._samples.extend(r._samples)
        out.count = self.count + other.count
        out.sum_ns = self.sum_ns + other.sum_ns
        out.max_abs_ns = max(self.max_abs_ns, other.max_abs_ns)
        nonempty = [r for r in (self, other) if r.count]
        if nonempty:
            out.min_signed_ns = min(r.min_signed_ns for r in nonempty)
            out.max_signed_ns = max(r.max_signed_ns for r in nonempty)
        return out

    def summary_us(self) -> dict[str, float | int]:
        """Percentiles of |error| (p50, p99, p999) and exact max, plus signed mean/min/max, in us."""
        import numpy as np

        out: dict[str, float | int] = {"samples": self.count}
        if self.count == 0:
            out.update(
                p50=0.0, p99=0.0, p999=0.0, max=0.0, mean_signed=0.0, min_signed=0.0, max_signed=0.0
            )
            return out
        # Copy first: a buffer view would stop the writer thread from growing the array.
        snap = bytes(self._samples)
        absv = np.abs(np.frombuffer(snap, dtype=np.int64)).astype(np.float64)
        p50, p99, p999 = np.percentile(absv, [50.0, 99.0, 99.9])
        out.update(
            p50=round(float(p50) / 1e3, 3),
            p99=round(float(p99) / 1e3, 3),
            p999=round(float(p999) / 1e3, 3),
            max=round(self.max_abs_ns / 1e3, 3),
            mean_signed=round(self.sum_ns / self.count / 1e3, 3),
            min_signed=round(self.min_signed_ns / 1e3, 3),
            max_signed=round(self.max_signed_ns / 1e3, 3),
        )
        return out


def spin_until(due_ns: int) -> int:
    """Busy-wait to `due_ns`; returns the time read when it was reached."""
    now = time.monotonic_ns
    t = now()
    while t < due_ns:
        t = now()
    return t


@dataclass(slots=True)
class SchedulerStats:
    """Counters of a `DeliveryScheduler`."""

    scheduled: int = 0
    sent: int = 0
    overflow: int = 0
    send_errors: int = 0
    discarded: int = 0


SendFn = Callable[[bytes, Address], bool]
"""Sends one datagram now from any thread; False if it failed (already counted there)."""


class DeliveryScheduler:
    """A send-only timing thread: a bounded heap of (due_ns, data, addr) sent by `send`.

    `schedule` is called from the event loop; an item already due while nothing earlier is
    pending is sent inline (no thread hop, no reordering).
    """

    def __init__(
        self,
        send: SendFn,
        *,
        spin_ns: int = DEFAULT_SPIN_NS,
        capacity: int = 65536,
        realtime: bool = True,
        name: str = "wavepeer-delivery",
    ) -> None:
        if spin_ns < 0 or capacity < 1:
            raise ConfigError("spin_ns must be >= 0 and capacity >= 1")
        self._send = send
        self.spin_ns = spin_ns
        self.capacity = capacity
        self.realtime = realtime
        self._heap: list[tuple[int, int, bytes, Address]] = []
        self._seq = itertools.count()
        self._cond = threading.Condition(threading.Lock())
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._name = name
        self.stats = SchedulerStats()
        self.errors = DelayRecorder()
        self.thread_info: dict[str, Any] = {}

    def start(self) -> None:
        """Start the thread (idempotent)."""
        if self._thread is not None:
            return
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread; datagrams still pending are discarded and counted."""
        with self._cond:
            self._stopping = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        with self._cond:
            self.stats.discarded += len(self._heap)
            self._heap.clear()

    @property
    def pending(self) -> int:
        """Datagrams waiting for their due time."""
        return len(self._heap)

    def schedule(self, due_ns: int, data: bytes, addr: Address) -> bool:
        """Queue `data` for `due_ns` (time.monotonic_ns); False if the heap is full."""
        with self._cond:
            st = self.stats
            if self._stopping or self._thread is None:
                st.discarded += 1
                return False
            heap = self._heap
            if not heap or heap[0][0] > due_ns:
                now = time.monotonic_ns()
                if due_ns <= now:
                    st.scheduled += 1
                    self._send_locked(data, addr, due_ns)
                    return True
            if len(heap) >= self.capacity:
                st.overflow += 1
                return False
            st.scheduled += 1
            heapq.heappush(heap, (due_ns, next(self._seq), data, addr))
            if heap[0][0] == due_ns:
                self._cond.notify()
            return True

    def _send_locked(self, data: bytes, addr: Address, due_ns: int) -> None:
        ok = self._send(data, addr)
        t = time.monotonic_ns()
        if ok:
            self.stats.sent += 1
            self.errors.add(t - due_ns)
        else:
            self.stats.send_errors += 1

    def _run(self) -> None:
        if self.realtime:
            self.thread_info = configure_realtime_thread()
        cond = self._cond
        heap = self._heap
        spin = self.spin_ns
        mono = time.monotonic_ns
        while True:
            with cond:
                while not heap and not self._stopping:
                    cond.wait()
                if self._stopping:
                    return
                due = heap[0][0]
                rem = due - mono()
                if rem > spin:
                    cond.wait((rem - spin) / 1e9)
                    continue
                _, _, data, addr = heapq.heappop(heap)
            spin_until(due)
            with cond:
                self._send_locked(data, addr, due)
