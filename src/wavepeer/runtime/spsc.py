"""Bounded single-producer single-consumer queues and a coalescing loop wake-up.

`collections.deque` append/popleft are atomic under the GIL, so neither side takes a lock:
the control thread never waits on the event loop. A full queue drops its OLDEST item
(fresh waves matter, stale ones do not) and counts it.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Callable
from typing import Generic, TypeVar

from wavepeer.errors import ConfigError

T = TypeVar("T")


class SpscQueue(Generic[T]):
    """Bounded FIFO for one producer thread and one consumer thread.

    `dropped` may over-count by one when the consumer pops while the producer sees the
    queue full (a benign race; the drop itself is done by the deque, atomically).
    """

    __slots__ = ("_q", "capacity", "dropped", "pushed")

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ConfigError(f"queue capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self._q: deque[T] = deque(maxlen=capacity)
        self.dropped = 0
        self.pushed = 0

    def push(self, item: T) -> None:
        q = self._q
        if len(q) >= self.capacity:
            self.dropped += 1
        q.append(item)  # a full deque with maxlen drops the oldest itself
        self.pushed += 1

    def pop(self) -> T | None:
        try:
            return self._q.popleft()
        except IndexError:
            return None

    def peek(self) -> T | None:
        """The oldest item without removing it (the consumer side)."""
        try:
            return self._q[0]
        except IndexError:
            return None

    def drain(self) -> list[T]:
        """Everything queued now (the consumer side)."""
        out: list[T] = []
        q = self._q
        while q:
            try:
                out.append(q.popleft())
            except IndexError:
                break
        return out

    def __len__(self) -> int:
        return len(self._q)

    def __bool__(self) -> bool:
        return bool(self._q)


class LoopWaker:
    """Wake an event loop from another thread with at most one wake-up pending.

    `call_soon_threadsafe` costs the calling thread ~10-20 us; coalescing keeps that at
    the packet rate however many items are queued between two wake-ups.
    """

    __slots__ = ("_callback", "_loop", "_pending", "calls", "wakes")

    def __init__(self, loop: asyncio.AbstractEventLoop, callback: Callable[[], None]) -> None:
        self._loop = loop
        self._callback = callback
        self._pending = False
        self.wakes = 0
        self.calls = 0

    def wake(self) -> None:
        """From the producer thread, after pushing."""
        self.calls += 1
        if self._pending:
            return
        self._pending = True
        self.wakes += 1
        try:
            self._loop.call_soon_threadsafe(self._fire)
        except RuntimeError:  # the loop is closed: nobody to wake
            self._pending = False

    def _fire(self) -> None:
        self._pending = False  # before draining: a push after this schedules a new wake
        self._callback()
