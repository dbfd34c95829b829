"""Anti-replay sliding window on a link's u64 sequence numbers (RFC 4303 3.4.3 / RFC 6347 4.1.2.6).

A valid MAC proves who made a datagram, not that it is new: an attacker on the path can
record a genuine packet and send it again. The window remembers which of the last `size`
sequence numbers were seen, so each seq is accepted at most once, anything newer moves the
window forward, and anything older than the window is refused. The window never moves
backwards. Pure: no clock, O(1) per packet (one Python int used as a bit set).

Update the window only with datagrams whose MAC verified: otherwise a forged packet with a
huge seq would push the window past the genuine stream (`check` peeks without updating,
for a cheap early rejection before the MAC).
"""

from __future__ import annotations

import enum
from typing import Final

__all__ = ["DEFAULT_WINDOW", "MAX_SEQ", "ReplayWindow", "Verdict"]

DEFAULT_WINDOW: Final = 128
MAX_SEQ: Final = (1 << 64) - 1
_MAX_WINDOW: Final = 4096


class Verdict(enum.StrEnum):
    """What the window says about one sequence number (values are stable counter labels)."""

    ACCEPTED = "accepted"  # new: deliver it
    DUPLICATE = "duplicate"  # inside the window and already seen: a replay or a network duplicate
    TOO_OLD = "too_old"  # below the window: cannot tell, so refuse


class ReplayWindow:
    """Which of the last `size` sequence numbers of one directed link were accepted.

    `highest` is the largest accepted seq (-1 before the first); bit i of the mask stands
    for seq `highest - i`.
    """

    __slots__ = ("_bits", "_full", "_highest", "size")

    def __init__(self, size: int = DEFAULT_WINDOW) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or not 1 <= size <= _MAX_WINDOW:
            raise ValueError(f"replay window size must be an integer 1..{_MAX_WINDOW}, got {size!r}")
        self.size = size
        self._full = (1 << size) - 1
        self._highest = -1
        self._bits = 0

    @property
    def highest(self) -> int:
        """The highest accepted sequence number, or -1 before the first."""
        return self._highest

    def check(self, seq: int) -> Verdict:
        """The verdict `check_and_update(seq)` would give, without changing the window."""
        top = self._highest
        if seq > top:
            if seq > MAX_SEQ:
                raise ValueError(f"sequence number {seq} is not a u64")
            return Verdict.ACCEPTED
        if seq < 0:
            raise ValueError(f"sequence number {seq} is not a u64")
        off = top - seq
        if off >= self.size:
            return Verdict.TOO_OLD
        return Verdict.DUPLICATE if self._bits >> off & 1 else Verdict.ACCEPTED

    def check_and_update(self, seq: int) -> Verdict:
        """Judge `seq` and, when it is accepted, remember it (moving the window forward if newer)."""
        top = self._highest
        if seq > top:
            if seq > MAX_SEQ:
                raise ValueError(f"sequence number {seq} is not a u64")
            shift = seq - top
            self._bits = ((self._bits << shift) | 1) & self._full if shift < self.size else 1
            self._highest = seq
            return Verdict.ACCEPTED
        if seq < 0:
            raise ValueError(f"sequence number {seq} is not a u64")
        off = top - seq
        if off >= self.size:
            return Verdict.TOO_OLD
        bit = 1 << off
        if self._bits & bit:
            return Verdict.DUPLICATE
        self._bits |= bit
        return Verdict.ACCEPTED

    def reset(self) -> None:
        """Forget everything (a new session; sequence numbers restart at 0)."""
        self._highest = -1
        self._bits = 0

    def __repr__(self) -> str:
        return f"ReplayWindow(size={self.size}, highest={self._highest})"
