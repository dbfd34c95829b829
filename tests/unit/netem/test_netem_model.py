"""NetemModel behaviour: exact delays, drops, ordering, rate limiting, determinism, stream independence."""

from __future__ import annotations

import subprocess
import sys

import pytest

from wavepeer.errors import NetemSpecError
from wavepeer.netem import (
    Decision,
    LinkMatrix,
    NetemModel,
    NetemSpec,
    NetemStats,
    RandomLoss,
    flip_bit,
    parse_netem,
)

MS = 1_000_000
PERIOD = MS  # one packet per millisecond, the haptic packet rate order of magnitude


def run(
    spec: NetemSpec | str, n: int, seed: int = 7, size: int = 100, period: int = PERIOD
) -> list[Decision]:
    if isinstance(spec, str):
        spec = parse_netem(spec)
    model = NetemModel(spec, seed)
    return [model.decide(i * period, size) for i in range(n)]


def lost_pattern(decisions: list[Decision]) -> list[bool]:
    return [d.dropped_by == "loss" for d in decisions]


def test_perfect_link_delivers_at_once() -> None:
    model = NetemModel(NetemSpec(), seed=1)
    assert model.decide(123, 50) == Decision((123,), (None,), None)
    assert model.stats == NetemStats(sent=1, delivered=1)


def test_constant_delay_is_exact() -> None:
    for i, d in enumerate(run("delay 200ms", 50)):
        assert d == Decision((i * PERIOD + 200 * MS,), (None,), None)


def test_uniform_jitter_stays_in_its_band() -> None:
    for i, d in enumerate(run("delay 50ms 10ms", 2000)):
        delay = d.deliver_at_ns[0] - i * PERIOD
        assert 40 * MS <= delay <= 60 * MS


def test_loss_100_percent_drops_everything() -> None:
    decisions = run("loss 100%", 1000)
    assert all(d == Decision((), (), "loss") for d in decisions)
    decisions = run("delay 10ms 5ms loss 100% 50% duplicate 50%", 500)
    assert all(d.deliver_at_ns == () for d in decisions)


def test_zero_probabilities_do_nothing() -> None:
    assert all(
        d.dropped_by is None and len(d.deliver_at_ns) == 1
        for d in run("loss 0% duplicate 0%", 1000)
    )


def test_delay_is_never_negative() -> None:
    # Normal jitter 10x the mean delay: half of the raw samples are negative and are clipped.
    decisions = run("delay 1ms 10ms distribution normal", 2000)
    delays = [d.deliver_at_ns[0] - i * PERIOD for i, d in enumerate(decisions)]
    assert min(delays) == 0
    assert sum(1 for x in delays if x == 0) > 500


def test_same_seed_same_decisions() -> None:
    text = "delay 30ms 10ms 25% distribution paretonormal loss gemodel 5% 30% duplicate 2% corrupt 2% rate 1Mbit"
    assert run(text, 3000, seed=42) == run(text, 3000, seed=42)
    assert run(text, 3000, seed=42) != run(text, 3000, seed=43)


def test_duplication_does_not_change_which_packets_are_lost() -> None:
    base = lost_pattern(run("loss 10%", 5000))
    assert sum(base) > 300
    assert lost_pattern(run("loss 10% duplicate 30%", 5000)) == base
    assert lost_pattern(run("loss 10% corrupt 30% delay 20ms 5ms 50%", 5000)) == base
    assert (
        lost_pattern(
            run("loss 10% duplicate 30% corrupt 5% delay 20ms 5ms distribution pareto", 5000)
        )
        == base
    )


def test_loss_and_duplication_do_not_shift_the_delays() -> None:
    plain = [d.deliver_at_ns[0] for d in run("delay 20ms 5ms 50%", 3000)]
    impaired = run("delay 20ms 5ms 50% loss 20% duplicate 20%", 3000)
    for i, d in enumerate(impaired):
        if d.deliver_at_ns:
            assert d.deliver_at_ns[0] == plain[i]


def test_duplicates_give_two_copies() -> None:
    decisions = run("delay 10ms 2ms duplicate 50%", 2000, size=20)
    doubles = [d for d in decisions if len(d.deliver_at_ns) == 2]
    assert 800 < len(doubles) < 1200
    assert all(len(d.corrupt_bits) == len(d.deliver_at_ns) for d in decisions)
    model = NetemModel(parse_netem("duplicate 100%"), 3)
    assert model.decide(5, 10) == Decision((5, 5), (None, None), None)
    assert model.stats.duplicated == 1 and model.stats.delivered == 2


def test_corruption_flips_one_bit_in_range() -> None:
    size = 13
    decisions = run("corrupt 100%", 500, size=size)
    bits = [d.corrupt_bits[0] for d in decisions]
    assert all(b is not None and 0 <= b < size * 8 for b in bits)
    assert len(set(bits)) > 50
    model = NetemModel(parse_netem("corrupt 100%"), 1)
    assert model.decide(0, 0).corrupt_bits == (None,)  # an empty datagram has no bit to flip
    assert model.stats.corrupted == 0


def test_flip_bit() -> None:
    data = bytes(range(10))
    for bit in (0, 7, 8, 79, 80, 1234):
        out = flip_bit(data, bit)
        assert len(out) == len(data)
        diff = int.from_bytes(out, "little") ^ int.from_bytes(data, "little")
        assert diff == 1 << (bit % 80)
        assert flip_bit(out, bit) == data
    assert flip_bit(b"", 5) == b""


def test_fifo_never_reorders_and_costs_delay() -> None:
    jitter = run("delay 50ms 20ms", 5000)
    fifo = run("delay 50ms 20ms ordering fifo", 5000)
    times = [d.deliver_at_ns[0] for d in fifo]
    assert times == sorted(times)
    jitter_times = [d.deliver_at_ns[0] for d in jitter]
    assert jitter_times != sorted(jitter_times)
    for a, b in zip(fifo, jitter, strict=True):
        assert a.deliver_at_ns[0] >= b.deliver_at_ns[0]  # fifo holds back, never advances
    mean_jitter = sum(t - i * PERIOD for i, t in enumerate(jitter_times)) / len(jitter_times)
    mean_fifo = sum(t - i * PERIOD for i, t in enumerate(times)) / len(times)
    assert mean_fifo > mean_jitter + 5 * MS


def test_reordered_counts_overtaken_packets() -> None:
    spec = parse_netem("delay 50ms 20ms duplicate 10%")
    model = NetemModel(spec, 11)
    delivered: list[int] = []
    for i in range(3000):
        delivered.extend(model.decide(i * PERIOD, 64).deliver_at_ns)
    expected, latest = 0, -1
    for t in delivered:
        if t < latest:
            expected += 1
        latest = max(latest, t)
    assert expected > 100
    assert model.stats.reordered == expected
    fifo = NetemModel(parse_netem("delay 50ms 20ms duplicate 10% ordering fifo"), 11)
    for i in range(3000):
        fifo.decide(i * PERIOD, 64)
    assert fifo.stats.reordered == 0


def test_rate_serializes_back_to_back_packets() -> None:
    # 1000 bytes at 1 Mbit/s take exactly 8 ms on the wire.
    model = NetemModel(parse_netem("rate 1Mbit delay 10ms"), 1)
    times = [model.decide(0, 1000).deliver_at_ns[0] for _ in range(5)]
    assert times == [10 * MS + 8 * MS * k for k in range(1, 6)]
    # After the queue drains, a packet only pays its own serialization time.
    assert model.decide(100 * MS, 1000).deliver_at_ns == (118 * MS,)


def test_queue_limit_tail_drops() -> None:
    model = NetemModel(parse_netem("rate 1Mbit limit 3"), 1)
    outcomes = [model.decide(0, 1000).dropped_by for _ in range(6)]
    assert outcomes == [None, None, None, "queue", "queue", "queue"]
    assert model.stats.dropped_queue == 3 and model.stats.queue_peak == 3
    # One packet has left the serializer by 8 ms: room for exactly one more.
    assert model.decide(8 * MS, 1000).dropped_by is None
    assert model.decide(8 * MS, 1000).dropped_by == "queue"


def test_rate_limited_throughput_matches_the_rate() -> None:
    # Offer 2 Mbit/s to a 1 Mbit/s link for one second: about half gets through.
    model = NetemModel(parse_netem("rate 1Mbit limit 10"), 1)
    sent = [model.decide(i * 500_000, 125) for i in range(2000)]  # 125 B every 0.5 ms
    ok = sum(1 for d in sent if d.deliver_at_ns)
    assert 990 <= ok <= 1010
    last = max(d.deliver_at_ns[0] for d in sent if d.deliver_at_ns)
    assert last <= 1000 * MS + 10 * MS


def test_stats_add_up() -> None:
    model = NetemModel(
        parse_netem("delay 5ms 5ms loss 10% duplicate 10% corrupt 10% rate 2Mbit limit 2"), 9
    )
    for i in range(4000):
        model.decide(i * PERIOD, 100 + (i % 7) * 40)  # 1.8 Mbit/s offered in uneven packets
    s = model.stats
    assert s.sent == 4000
    assert s.dropped == s.dropped_loss + s.dropped_queue
    assert s.delivered == s.sent - s.dropped + s.duplicated
    assert s.dropped_loss > 0 and s.dropped_queue > 0 and s.duplicated > 0 and s.corrupted > 0
    total = s + s
    assert total.sent == 8000 and total.queue_peak == s.queue_peak


def test_model_rejects_non_specs() -> None:
    with pytest.raises(NetemSpecError):
        NetemModel("delay 10ms", 1)  # type: ignore[arg-type]


# ---------------------------------------------------------------- link matrix


def test_link_matrix_is_per_direction() -> None:
    slow = parse_netem("delay 100ms")
    matrix = LinkMatrix(NetemSpec(delay_ns=10 * MS), {(1, 2): slow})
    assert matrix.spec(1, 2) == slow
    assert matrix.spec(2, 1) == NetemSpec(delay_ns=10 * MS)
    models = matrix.models([1, 2, 3], seed=5)
    assert set(models) == {(1, 2), (1, 3), (2, 1), (2, 3), (3, 1), (3, 2)}
    assert models[(1, 2)].decide(0, 10).deliver_at_ns == (100 * MS,)
    assert models[(2, 1)].decide(0, 10).deliver_at_ns == (10 * MS,)


def test_link_seeds_are_deterministic_and_per_pair() -> None:
    matrix = LinkMatrix(parse_netem("delay 10ms 5ms loss 10%"))

    def trace(models: dict[tuple[int, int], NetemModel], key: tuple[int, int]) -> list[Decision]:
        return [models[key].decide(i * PERIOD, 50) for i in range(200)]

    a = matrix.models([1, 2], seed=3)
    b = matrix.models([2, 1, 7], seed=3)  # another order, one more peer
    assert trace(a, (1, 2)) == trace(b, (1, 2))
    c = matrix.models([1, 2], seed=3)
    assert trace(c, (1, 2)) != trace(c, (2, 1))
    d = matrix.models([1, 2], seed=4)
    assert trace(matrix.models([1, 2], seed=3), (1, 2)) != trace(d, (1, 2))


def test_link_matrix_validation() -> None:
    with pytest.raises(NetemSpecError, match="itself"):
        LinkMatrix(NetemSpec(), {(1, 1): NetemSpec()})
    with pytest.raises(NetemSpecError, match="not in"):
        LinkMatrix(NetemSpec(), {(1, 9): NetemSpec()}).models([1, 2], seed=0)
    with pytest.raises(NetemSpecError, match="distinct"):
        LinkMatrix(NetemSpec()).models([1, 1], seed=0)
    with pytest.raises(NetemSpecError):
        LinkMatrix(NetemSpec(), {(1, 2): RandomLoss(0.1)})  # type: ignore[dict-item]


def test_model_imports_stay_pure() -> None:
    code = (
        "import sys, wavepeer.netem, wavepeer.netem.model, wavepeer.netem.spec;"
        "bad = [m for m in ('asyncio', 'socket', 'threading', 'selectors', 'matplotlib') if m in sys.modules];"
        "print(','.join(bad))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == ""
