"""The rejoin resync hand-off: STATE requests at a running node, the control thread's re-base."""

from __future__ import annotations

import asyncio

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.scenes import build_worlds
from wavepeer.core.world import PeerWorld
from wavepeer.runtime.control import LocalWorld, _resync
from wavepeer.runtime.host import PeerNode, bodies_state, params_hash, state_bodies
from wavepeer.runtime.session import SessionConfig
from wavepeer.runtime.spsc import SpscQueue
from wavepeer.transport.memory import MemoryNetwork, MemoryTransport
from wavepeer.wire import BodyState, StatePacket, decode, encode

CONTROL = ControlParams(reconstruction="hold")


def _cfg(peer: int, remote: int) -> SessionConfig:
    return SessionConfig(peer=peer, remotes=(remote,), session_id=3, control=CONTROL,
                         params_hash=params_hash(CONTROL, PhysicalParams()))


def _request(seq: int, step: int = 1500, dof: int = 1) -> bytes:
    return encode(StatePacket(3, 2, 1, seq, 1, step, dof, ()))


async def test_a_request_is_served_once_per_incarnation_and_resent_when_lost() -> None:
    net = MemoryNetwork()
    t1, t2 = MemoryTransport(net), MemoryTransport(net)
    await t1.open()
    await t2.open()
    got: list[bytes] = []
    t2.on_datagram = lambda data, addr, t: got.append(data)
    node = PeerNode(_cfg(1, 2), t1, {2: t2.local_address})
    node.on_datagram(_request(10), t2.local_address, 1)
    assert node.rejected["state_not_running"] == 1  # not running yet: nothing to give
    world = PeerWorld(build_worlds(CONTROL, PhysicalParams())[0])
    lw = LocalWorld(world, (0.0,), SpscQueue(8))
    node.lw = lw
    node.accepting = True
    node.on_datagram(_request(11), t2.local_address, 2)
    node.on_datagram(_request(12), t2.local_address, 3)  # retried before the tick: still one
    assert list(lw.resync_in) == [2]
    world.X[0][0] += 0.01  # the bodies have moved on since the start
    _resync(lw, 700)
    assert not lw.resync_in and world.resync_floor(2) == 700
    done = lw.resync_out.popleft()
    assert done.step == 700 and done.state == world.shared_state()
    node.send_resynced(done)
    for _ in range(20):
        await asyncio.sleep(0)
    reply = decode(got[-1])
    assert isinstance(reply, StatePacket) and reply.step == 700 and reply.receiver == 2
    assert bodies_state(reply.bodies) == world.shared_state()
    n_before = len(got)
    node.on_datagram(_request(13), t2.local_address, 4)  # our reply was lost: the same again
    for _ in range(20):
        await asyncio.sleep(0)
    assert len(got) == n_before + 1 and decode(got[-1]).step == 700  # type: ignore[union-attr]
    assert not lw.resync_in
    node.on_datagram(_request(14, step=2500), t2.local_address, 5)  # a new incarnation
    assert list(lw.resync_in) == [2]
    # a reply nobody waits for is counted, never adopted
    node.on_datagram(encode(StatePacket(3, 2, 1, 15, 1, 9, 1, (BodyState(0, (0.0,), (0.0,)),))),
                     t2.local_address, 6)
    assert node.rejected["state_unexpected"] == 1
    # a request of another dof is refused by the gate
    node.on_datagram(_request(16, dof=2), t2.local_address, 7)
    assert node.packet_stats()["rejected"]["wrong_dof"] == 1
    t1.close()
    t2.close()


def test_resync_toward_a_peer_without_links_is_skipped() -> None:
    world = PeerWorld(build_worlds(CONTROL, PhysicalParams())[0])
    lw = LocalWorld(world, (0.0,), SpscQueue(8))
    lw.resync_in.extend([5, 2])
    _resync(lw, 10)
    assert [r.remote for r in lw.resync_out] == [2]


def test_state_bodies_round_trip_and_move_on() -> None:
    state = {"object": ((0.5,), (2.0,)), "user2": ((1.0,), (-1.0,)), "user1": ((0.0,), (0.0,))}
    bodies = state_bodies(state)
    assert [b.role for b in bodies] == [0, 1, 2]
    assert bodies_state(bodies) == state
    moved = bodies_state(bodies, 0.25)
    assert moved["object"] == ((1.0,), (2.0,)) and moved["user2"] == ((0.75,), (-1.0,))
