"""NodeGuard: the gate decides what reaches the session; only admitted packets feed the watchdog."""

from __future__ import annotations

from wavepeer.core.samples import ChannelSample
from wavepeer.runtime.guard import NodeGuard, RssSampler, rss_kb
from wavepeer.security.blast import Blaster, BlastTarget
from wavepeer.wire import WavePacket, encode

KEY = bytes(range(32))
MS = 1_000_000
A2 = ("127.0.0.1", 9002)


def _wave(seq: int, key: bytes | None = KEY) -> bytes:
    ch = tuple(ChannelSample(c, (0.1,), (0.2,), (0.3,)) for c in (0, 1, 2))
    return encode(WavePacket(7, 2, 1, seq, seq, seq, 1, ch), key)


def test_admits_genuine_and_counts_forgeries_by_reason() -> None:
    g = NodeGuard(7, 1, {2: None}, KEY, dof=1)
    assert g.admit(_wave(1), A2, 1 * MS) is not None
    assert g.admit(_wave(2, None), A2, 2 * MS) is None  # no MAC
    assert g.admit(_wave(1), A2, 3 * MS) is None  # replay
    assert g.admit(_wave(3), ("127.0.0.1", 5555), 4 * MS) is None  # pinned elsewhere
    assert g.rejected() == {"missing_mac": 1, "replay_duplicate": 1, "source_mismatch": 1}
    assert g.stats(5 * MS)["gate"]["accepted"] == 1


def test_a_flood_of_forgeries_does_not_keep_a_silent_peer_alive() -> None:
    g = NodeGuard(7, 1, {2: A2}, KEY, dof=1)
    g.start(0)
    bl = Blaster(BlastTarget(session=7, receiver=1, members=(2,)), seed=0)
    t = 0
    for h in bl.batch(2000):
        t += MS // 2
        assert g.admit(h.data, A2 if h.spoof else ("127.0.0.1", 40000 + t % 999), t) is None
        g.poll(t)
    assert g.watchdog is not None and g.watchdog.is_stale(2)
    assert g.watchdog.gain(2, t) == 0.0
    g.admit(_wave(10), A2, t)
    ev = g.poll(t)
    assert [e.kind for e in ev] == ["recovered"]
    s = g.stats(t + 400 * MS)["watchdog"]
    assert s["peers"]["2"]["gain"] == 1.0 and [e["kind"] for e in s["events"]] == ["stale", "recovered"]
    assert all("t_s" in e for e in s["events"])


def test_rss_is_read_and_sampled_at_most_every_interval() -> None:
    assert rss_kb() > 0
    r = RssSampler(every_ns=100 * MS)
    for t in range(0, 1000 * MS, MS):
        r.sample(t)
    s = r.summary()
    assert s["samples"] == 11 and s["max"] >= s["start"] > 0
