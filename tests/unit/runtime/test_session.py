"""The session state machine over a simulated network (no sockets, no real clock)."""

from __future__ import annotations

import heapq
from dataclasses import replace
from typing import Any

import pytest

from wavepeer.core.params import ControlParams
from wavepeer.runtime.session import (
    Dropped,
    Established,
    HandshakeTimeout,
    PeerLeft,
    PeerResumed,
    PeerStale,
    Refused,
    Send,
    Session,
    SessionConfig,
)
from wavepeer.wire import ByeReason, HelloPacket, decode, encode

MS = 1_000_000
HASH = bytes(range(32))


def cfg(peer: int, remotes: tuple[int, ...], **kw: Any) -> SessionConfig:
    control = kw.pop("control", ControlParams(reconstruction="passive"))
    return SessionConfig(peer=peer, remotes=remotes, session_id=kw.pop("session_id", 7),
                         control=control, params_hash=kw.pop("params_hash", HASH), **kw)


class FakeNet:
    """Peers with their own clock offsets; one-way delays per directed pair; bytes on the wire."""

    def __init__(self, sessions: dict[int, Session], offsets: dict[int, int],
                 delays: dict[tuple[int, int], int], lose: set[tuple[int, int]] | None = None) -> None:
        self.s = sessions
        self.off = offsets  # local clock = true time + offset
        self.delays = delays
        self.lose = lose or set()
        self.t = 0
        self.q: list[tuple[int, int, int, bytes]] = []
        self.n = 0
        self.events: dict[int, list[Any]] = {p: [] for p in sessions}

    def local(self, p: int) -> int:
        return self.t + self.off[p]

    def _do(self, p: int, actions: list[Any]) -> None:
        for a in actions:
            if isinstance(a, Send):
                if (p, a.to) in self.lose:
                    continue
                self.n += 1
                heapq.heappush(self.q, (self.t + self.delays[(p, a.to)], self.n, a.to, encode(a.packet)))
            else:
                self.events[p].append(a)

    def begin(self) -> None:
        for p, s in self.s.items():
            self._do(p, s.begin(self.local(p)))

    def run_until(self, t_end: int, tick: int = 5 * MS) -> None:
        next_tick = self.t
        while self.t < t_end:
            t_next = min(self.q[0][0] if self.q else t_end, next_tick, t_end)
            self.t = t_next
            while self.q and self.q[0][0] <= self.t:
                _, _, to, data = heapq.heappop(self.q)
                self._do(to, self.s[to].handle(decode(data), self.local(to)))
            if self.t >= next_tick:
                for p, s in self.s.items():
                    self._do(p, s.tick(self.local(p)))
                next_tick += tick

    def of(self, p: int, kind: type) -> list[Any]:
        return [e for e in self.events[p] if isinstance(e, kind)]


def pair(c1: SessionConfig | None = None, c2: SessionConfig | None = None, offset2: int = 0,
         d12: int = 5 * MS, d21: int = 5 * MS) -> FakeNet:
    s1 = Session(c1 or cfg(1, (2,)))
    s2 = Session(c2 or cfg(2, (1,)))
    net = FakeNet({1: s1, 2: s2}, {1: 0, 2: offset2}, {(1, 2): d12, (2, 1): d21})
    net.begin()
    return net


def test_matching_hellos_establish_a_common_start() -> None:
    net = pair(offset2=3_000_000_000)  # peer 2's clock reads 3 s more
    net.run_until(2000 * MS)
    e1 = net.of(1, Established)
    e2 = net.of(2, Established)
    assert len(e1) == 1 and len(e2) == 1
    # the same instant in true time (symmetric paths: the offset estimate is exact)
    assert abs((e1[0].start_ns - 0) - (e2[0].start_ns - 3_000_000_000)) <= 1
    assert e1[0].start_ns > 0
    assert net.s[1].rtt_ns(2) == 10 * MS
    assert not net.of(1, Refused) and not net.of(2, Refused)


def test_offset_from_asymmetric_paths_is_within_half_the_rtt() -> None:
    true_offset = 2_500_000_000
    net = pair(offset2=true_offset, d12=30 * MS, d21=10 * MS)
    net.run_until(3000 * MS)
    est = net.s[1].offset_ns(2)
    rtt = net.s[1].rtt_ns(2)
    assert rtt == 40 * MS
    # NTP: the error is exactly the asymmetry / 2, never more than rtt / 2
    assert est - true_offset == pytest.approx((30 * MS - 10 * MS) / 2)
    assert abs(est - true_offset) <= rtt / 2
    e1, e2 = net.of(1, Established)[0], net.of(2, Established)[0]
    # peer 2 maps the leader's start with its own estimate: off by the same asymmetry / 2
    assert abs((e2.start_ns - true_offset) - e1.start_ns) <= 10 * MS + 1


def test_min_rtt_sample_wins_over_a_queued_one() -> None:
    net = pair(d12=5 * MS, d21=5 * MS)
    net.delays[(1, 2)] = 80 * MS  # the first HELLO is stuck in a queue...
    net.run_until(10 * MS)
    net.delays[(1, 2)] = 5 * MS  # ...the later ones are not
    net.run_until(2000 * MS)
    assert net.s[1].rtt_ns(2) == 10 * MS
    assert net.s[1].offset_ns(2) == pytest.approx(0.0)


def test_start_goes_through_a_200ms_relay() -> None:
    net = pair(offset2=123_456_789, d12=200 * MS, d21=200 * MS)
    net.run_until(5000 * MS)
    e1, e2 = net.of(1, Established)[0], net.of(2, Established)[0]
    assert abs(e1.start_ns - (e2.start_ns - 123_456_789)) <= 1
    # the leader's start leaves time for the announcement to arrive before it
    arrival = net.s[1].began_ns or 0
    assert e1.start_ns - arrival >= 2 * 400 * MS


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"scheme": "reference"}, "peer 2 runs scheme=reference, we run proposed"),
        ({"dof": 3}, "peer 2 runs dof=3, we run 1"),
        ({"control_rate_hz": 2000}, "peer 2 runs rate=2000, we run 1000"),
        ({"packet_rate_hz": 64}, "peer 2 runs packet_rate=64, we run 128"),
        ({"reconstruction": "hold"}, "peer 2 runs reconstruction=hold, we run passive"),
        ({"device_link": "bilateral"}, "peer 2 runs device_link=bilateral, we run observer"),
        ({"scenario": "contact"}, "peer 2 runs scenario=contact, we run cooperative"),
        ({"n_peers": 3}, "peer 2 runs peers=3, we run 2"),
    ],
)
def test_each_mismatch_is_named(change: dict[str, Any], words: str) -> None:
    base = ControlParams(reconstruction="passive")
    other = replace(base, **change)
    net = pair(cfg(1, (2,), control=base), cfg(2, (1,), control=other))
    net.run_until(500 * MS)
    refused = net.of(1, Refused)
    assert refused and words in refused[0].message
    assert not net.of(1, Established) and not net.of(2, Established)
    assert net.of(2, Refused)  # the other side knows too


def test_params_hash_and_session_id_mismatch_named() -> None:
    net = pair(cfg(1, (2,)), cfg(2, (1,), params_hash=bytes(32)))
    net.run_until(500 * MS)
    assert "different physical parameters" in net.of(1, Refused)[0].message
    net = pair(cfg(1, (2,)), cfg(2, (1,), session_id=8))
    net.run_until(500 * MS)
    assert "session=8, we run 7" in net.of(1, Refused)[0].message


def test_bye_and_stale() -> None:
    net = pair(c1=cfg(1, (2,), stale_timeout_ns=300 * MS), c2=cfg(2, (1,), stale_timeout_ns=300 * MS))
    net.run_until(1500 * MS)
    assert net.of(1, Established)
    # nothing flows after the handshake: both report the other stale after the timeout
    net.run_until(3000 * MS)
    stale = net.of(1, PeerStale)
    assert [s.peer for s in stale] == [2]
    assert stale[0].silent_ns > 300 * MS
    # a packet from peer 2 brings it back
    assert net.s[1].note_rx(2, net.local(1)) == [PeerResumed(2)]
    # peer 2 leaves
    net._do(2, net.s[2].bye(net.local(2)))
    net.run_until(3100 * MS)
    assert net.of(1, PeerLeft) == [PeerLeft(2, "normal")]
    assert net.s[1].summary()["left"] == {"2": "normal"}


def test_handshake_timeout_names_the_silent_peer() -> None:
    s1 = Session(cfg(1, (2,), handshake_timeout_ns=1000 * MS))
    s2 = Session(cfg(2, (1,)))
    net = FakeNet({1: s1, 2: s2}, {1: 0, 2: 0}, {(1, 2): MS, (2, 1): MS}, lose={(1, 2), (2, 1)})
    net.begin()
    net.run_until(1500 * MS)
    to = net.of(1, HandshakeTimeout)
    assert to and to[0].silent == (2,)
    assert "no answer from peer(s) 2" in to[0].message


def test_three_peers_share_the_leaders_start() -> None:
    sessions = {p: Session(cfg(p, tuple(q for q in (1, 2, 3) if q != p),
                               control=ControlParams(n_peers=3))) for p in (1, 2, 3)}
    offsets = {1: 50 * MS, 2: 7 * MS, 3: 11_000 * MS}
    delays = {(i, j): (3 + i + 2 * j) * MS // 2 * 2 for i in (1, 2, 3) for j in (1, 2, 3) if i != j}
    for i, j in list(delays):
        delays[(j, i)] = delays[(i, j)]  # symmetric per pair
    net = FakeNet(sessions, offsets, delays)
    net.begin()
    net.run_until(3000 * MS)
    starts = {p: net.of(p, Established)[0].start_ns - offsets[p] for p in (1, 2, 3)}
    assert max(starts.values()) - min(starts.values()) <= 1


def test_foreign_packets_are_dropped_not_raised() -> None:
    s = Session(cfg(1, (2,)))
    s.begin(0)
    codes = dict(s.codes)
    hello = HelloPacket(7, 3, 1, 1, 0, params_hash=HASH, **codes)
    assert s.handle(hello, 1) == [Dropped("not_member")]
    to_other = HelloPacket(7, 2, 4, 1, 0, params_hash=HASH, **codes)
    assert s.handle(to_other, 1) == [Dropped("wrong_receiver")]


def test_refusal_bye_from_the_other_side_is_reported() -> None:
    from wavepeer.wire import ByePacket

    s = Session(cfg(1, (2,)))
    s.begin(0)
    out = s.handle(ByePacket(7, 2, 1, 1, 0, ByeReason.CONFIG_MISMATCH), 5)
    assert any(isinstance(a, Refused) and "config mismatch" in a.message for a in out)
