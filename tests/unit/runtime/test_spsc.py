"""SPSC hand-off: bounded, drops the oldest and counts it; wake-ups coalesce."""

from __future__ import annotations

import asyncio
import threading

import pytest

from wavepeer.errors import ConfigError
from wavepeer.runtime.spsc import LoopWaker, SpscQueue


def test_overflow_drops_oldest_and_counts() -> None:
    q: SpscQueue[int] = SpscQueue(3)
    for i in range(5):
        q.push(i)
    assert q.dropped == 2
    assert q.pushed == 5
    assert q.drain() == [2, 3, 4]
    assert q.pop() is None
    assert not q


def test_fifo_order_and_pop() -> None:
    q: SpscQueue[str] = SpscQueue(8)
    q.push("a")
    q.push("b")
    assert len(q) == 2
    assert q.pop() == "a"
    assert q.drain() == ["b"]
    assert q.dropped == 0


def test_capacity_must_be_positive() -> None:
    with pytest.raises(ConfigError):
        SpscQueue(0)


def test_producer_thread_consumer_loop_no_loss_below_capacity() -> None:
    q: SpscQueue[int] = SpscQueue(100_000)
    n = 20_000

    def produce() -> None:
        for i in range(n):
            q.push(i)

    t = threading.Thread(target=produce)
    t.start()
    got: list[int] = []
    while t.is_alive() or q:
        got.extend(q.drain())
    t.join()
    got.extend(q.drain())
    assert got == list(range(n))
    assert q.dropped == 0


async def test_waker_coalesces_to_one_pending_call() -> None:
    loop = asyncio.get_running_loop()
    fired: list[int] = []
    q: SpscQueue[int] = SpscQueue(1000)
    waker = LoopWaker(loop, lambda: fired.append(len(q.drain())))

    def produce() -> None:
        for i in range(500):
            q.push(i)
            waker.wake()

    t = threading.Thread(target=produce)
    t.start()
    t.join()  # the loop cannot run while we join: every wake after the first coalesces
    assert waker.calls == 500
    assert waker.wakes == 1
    for _ in range(10):
        await asyncio.sleep(0)
    assert fired == [500]
    # after the callback ran, the next push wakes again
    q.push(1)
    waker.wake()
    await asyncio.sleep(0)
    await asyncio.sleep(0)
    assert waker.wakes == 2
    assert fired == [500, 1]


def test_peek_does_not_consume() -> None:
    q: SpscQueue[int] = SpscQueue(2)
    assert q.peek() is None
    q.push(4)
    assert q.peek() == 4 and len(q) == 1
