"""A restarted member rejoins a running session (pure session protocol, simulated network):
matching parameters are acknowledged with the running start, a mismatch is refused naming
the field without ending the session, and a restarted leader adopts the running start."""

from __future__ import annotations

from test_session import MS, FakeNet, cfg

from wavepeer.core.params import ControlParams
from wavepeer.runtime.session import Established, PeerLeft, Refused, Session


def _running_pair() -> tuple[FakeNet, int]:
    s1, s2 = Session(cfg(1, (2,))), Session(cfg(2, (1,)))
    net = FakeNet({1: s1, 2: s2}, {1: 0, 2: 0}, {(1, 2): 5 * MS, (2, 1): 5 * MS})
    net.begin()
    net.run_until(2000 * MS)
    start = net.of(1, Established)[0].start_ns
    assert net.t > start  # the session runs
    return net, start


def _restart(net: FakeNet, peer: int, session: Session) -> None:
    net.s[peer] = session
    net.events[peer] = []
    net._do(peer, session.begin(net.local(peer)))


def test_a_restarted_follower_is_acknowledged_with_the_running_start() -> None:
    net, start = _running_pair()
    net.events[1] = []
    _restart(net, 2, Session(cfg(2, (1,))))
    net.run_until(3000 * MS)
    e2 = net.of(2, Established)
    assert len(e2) == 1 and abs(e2[0].start_ns - start) <= 5 * MS  # same instant (offset 0)
    assert not net.of(1, Refused) and net.s[1].failed is None
    assert net.s[1].summary()["rejoin_hellos"]["2"] >= 1
    assert len(net.of(1, Established)) == 0  # peer 1 did not start over


def test_a_mismatching_incarnation_is_refused_naming_the_field_and_the_session_goes_on() -> None:
    net, start = _running_pair()
    _restart(net, 2, Session(cfg(2, (1,), control=ControlParams(reconstruction="passive",
                                                                 packet_rate_hz=64))))
    net.run_until(3000 * MS)
    r2 = net.of(2, Refused)
    assert r2 and "packet_rate" in r2[0].message and not net.of(2, Established)
    r1 = net.of(1, Refused)
    assert r1 and r1[0].message.startswith("rejoin refused") and "packet_rate" in r1[0].message
    s1 = net.s[1]
    assert s1.failed is None and s1.remotes[2].left is None and not net.of(1, PeerLeft)
    # a correct incarnation afterwards is accepted
    _restart(net, 2, Session(cfg(2, (1,))))
    net.run_until(4000 * MS)
    assert len(net.of(2, Established)) == 1
    assert abs(net.of(2, Established)[0].start_ns - start) <= 5 * MS


def test_a_restarted_leader_adopts_the_running_start() -> None:
    net, start = _running_pair()
    net.events[2] = []
    _restart(net, 1, Session(cfg(1, (2,))))
    net.run_until(3000 * MS)
    e1 = net.of(1, Established)
    assert len(e1) == 1 and abs(e1[0].start_ns - start) <= 5 * MS
    assert not net.of(2, Established)  # peer 2 kept its session
