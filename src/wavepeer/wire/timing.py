"""Clock arithmetic on the wire's timing fields, without synchronised clocks.

Pure functions: the caller passes its own clock readings (integer nanoseconds). Two tools:
the RTCP LSR/DLSR style echo carried in every packet (RTT only), and the NTP four-timestamp
exchange of HELLO / HELLO_ACK (RTT and clock offset, for a common start time).
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["ClockEstimate", "ntp_estimate", "rtt_from_echo"]


class ClockEstimate(NamedTuple):
    """Result of one NTP-style exchange.

    `offset_ns` is the responder's clock minus the initiator's (add it to an initiator time
    to get the responder's reading); its error is at most rtt_ns / 2 when paths are asymmetric.
    """

    offset_ns: float
    rtt_ns: int


def rtt_from_echo(sent_ns: int, received_ns: int, hold_ns: int) -> int:
    """Round-trip time from an echoed sequence number, on the local clock only.

    `sent_ns`: when this side sent the packet whose seq was echoed; `received_ns`: when the
    echoing packet arrived; `hold_ns`: the peer's hold time carried in that packet. Clamped
    at 0, because a peer's hold measured on its own clock can exceed a tiny loopback RTT.
    """
    return max(0, received_ns - sent_ns - hold_ns)


def ntp_estimate(t1: int, t2: int, t3: int, t4: int) -> ClockEstimate:
    """Offset and RTT from t1 (HELLO sent), t2 (HELLO received), t3 (ACK sent), t4 (ACK received).

    t1 and t4 are the initiator's clock, t2 and t3 the responder's (HELLO_ACK carries t1, t2
    and, in its header timestamp, t3).
    """
    offset = ((t2 - t1) + (t3 - t4)) / 2
    rtt = max(0, (t4 - t1) - (t3 - t2))
    return ClockEstimate(offset, rtt)
