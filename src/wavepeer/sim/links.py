"""Simulated links between peer worlds: when (and whether) a sent packet is used.

A link turns one sent `WaveSample` at step n into zero or more (due step, sample)
deliveries. The constant-delay link is the paper's WANem setting; `NetemLink` plugs the
emulator model in (jitter, loss, reordering, duplication, corruption).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol

from wavepeer.core.params import latency_steps
from wavepeer.core.samples import WaveSample


class SimLink(Protocol):
    """One direction of one peer pair."""

    def schedule(self, sample: WaveSample, n: int) -> Iterable[tuple[int, WaveSample]]:
        """Deliveries of a sample sent at step n: (first step it may be used, sample)."""
        ...


class ConstantDelayLink:
    """Fixed one-way delay: used from step n + L, L = max(1, ceil(T_d/dt))."""

    def __init__(self, delay_ns: int, dt_ns: int) -> None:
        self.delay_ns = delay_ns
        self.latency = latency_steps(delay_ns, dt_ns)
        self.sent = 0

    def schedule(self, sample: WaveSample, n: int) -> Iterable[tuple[int, WaveSample]]:
        self.sent += 1
        return ((n + self.latency, sample),)


def due_step(n: int, delay_ns: int, dt_ns: int) -> int:
    """With a varying delay d per packet: used from step max(n + 1, n + ceil(d/dt))."""
    return max(n + 1, n + -(-delay_ns // dt_ns))
