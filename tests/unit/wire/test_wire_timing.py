"""RTT and clock offset from the wire's timing fields, on simulated clocks."""

from __future__ import annotations

from wavepeer.wire import ntp_estimate, rtt_from_echo


def test_ntp_exchange_recovers_offset_and_rtt_on_symmetric_paths() -> None:
    offset = 5_000_000_123  # responder clock = initiator clock + offset
    one_way = 40_000_000
    service = 1_500_000
    t1 = 1_000_000
    t2 = t1 + one_way + offset
    t3 = t2 + service
    t4 = t3 - offset + one_way
    est = ntp_estimate(t1, t2, t3, t4)
    assert est.offset_ns == offset
    assert est.rtt_ns == 2 * one_way


def test_ntp_offset_error_is_bounded_by_half_rtt_on_asymmetric_paths() -> None:
    offset, up, down = -7_000, 10_000_000, 30_000_000
    t1 = 50
    t2 = t1 + up + offset
    t3 = t2 + 1000
    t4 = t3 - offset + down
    est = ntp_estimate(t1, t2, t3, t4)
    assert est.rtt_ns == up + down
    assert abs(est.offset_ns - offset) <= est.rtt_ns / 2
    assert est.offset_ns != offset


def test_rtt_from_echo_subtracts_hold_time() -> None:
    assert rtt_from_echo(sent_ns=1_000, received_ns=81_000, hold_ns=30_000) == 50_000
    assert rtt_from_echo(sent_ns=1_000, received_ns=2_000, hold_ns=5_000) == 0
