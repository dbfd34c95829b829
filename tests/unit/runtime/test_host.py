"""PeerNode checks every datagram before the control thread sees it; a live run over memory."""

from __future__ import annotations

import asyncio

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.samples import ChannelSample, WaveSample
from wavepeer.runtime.host import LiveRun, PeerNode, TimingOptions, params_hash
from wavepeer.runtime.session import SessionConfig
from wavepeer.transport.memory import MemoryNetwork, MemoryTransport
from wavepeer.wire import WavePacket, encode


def _cfg(peer: int, remote: int, control: ControlParams | None = None) -> SessionConfig:
    c = control or ControlParams(reconstruction="hold")
    return SessionConfig(peer=peer, remotes=(remote,), session_id=3, control=c,
                         params_hash=params_hash(c, PhysicalParams()))


def _wave(session: int = 3, sender: int = 2, receiver: int = 1, dof: int = 1,
          seq: int = 0) -> bytes:
    ch = ChannelSample(0, (0.1,) * dof, (0.2,) * dof, (0.3,) * dof)
    s = WaveSample(sender, receiver, seq, 0, (ch,))
    return encode(WavePacket.from_sample(s, session=session, timestamp_ns=1))


async def test_bad_datagrams_are_counted_by_reason() -> None:
    t = MemoryTransport(MemoryNetwork())
    await t.open()
    node = PeerNode(_cfg(1, 2), t, {2: ("mem", 99)})
    node.accepting = True
    node.on_datagram(b"garbage", ("mem", 9), 1)
    node.on_datagram(_wave()[:-1] + b"\x00", ("mem", 9), 1)
    node.on_datagram(_wave(session=4), ("mem", 9), 1)
    node.on_datagram(_wave(sender=5), ("mem", 9), 1)
    node.on_datagram(_wave(receiver=7), ("mem", 9), 1)
    node.on_datagram(_wave(dof=2), ("mem", 9), 1)
    assert len(node.inbox) == 0
    # counted by the admission gate under its labels
    assert node.packet_stats()["rejected"] == {
        "too_short": 1, "bad_checksum": 1, "wrong_session": 1, "unknown_sender": 1,
        "wrong_receiver": 1, "wrong_dof": 1}
    node.on_datagram(_wave(), ("mem", 9), 1)
    assert len(node.inbox) == 1 and node.received == 1
    node.on_datagram(_wave(), ("mem", 9), 2)  # the same packet again: a replay
    assert node.packet_stats()["rejected"]["replay_duplicate"] == 1
    node.on_datagram(_wave(seq=1), ("mem", 10), 3)  # member 2 is pinned to ("mem", 9) now
    assert node.packet_stats()["rejected"]["source_mismatch"] == 1
    node.accepting = False
    node.on_datagram(_wave(seq=2), ("mem", 9), 4)
    assert node.rejected["not_running"] == 1
    t.close()


async def test_two_nodes_run_live_over_the_memory_transport() -> None:
    net = MemoryNetwork()
    t1, t2 = MemoryTransport(net), MemoryTransport(net)
    await t1.open()
    await t2.open()
    control = ControlParams(reconstruction="hold")
    n1 = PeerNode(_cfg(1, 2, control), t1, {2: t2.local_address})
    n2 = PeerNode(_cfg(2, 1, control), t2, {1: t1.local_address})
    live = LiveRun([n1, n2], control, PhysicalParams(), 0.3,
                   TimingOptions(realtime=False, freeze_gc=False))
    stats = await asyncio.wait_for(live.run(), 10)
    assert stats["steps"] == 300
    p1, p2 = stats["peers"]
    assert p1["session"]["established"] and p2["session"]["established"]
    assert p1["packets"]["sent"] == 39 and p2["packets"]["sent"] == 39  # packet steps below 300
    assert p1["packets"]["received"] > 30
    tr = live.traces()
    assert tr.t.shape[0] == 301
    assert float(tr.state["O2.x_m"][-1]) > 0.0  # peer 1's push reached site 2
    t1.close()
    t2.close()
