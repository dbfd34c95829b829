"""The asyncio side of live runs: one `PeerNode` per local peer, one control thread.

A `PeerNode` owns a datagram transport and a `Session`. Every datagram passes the
admission gate (`wavepeer.runtime.guard.NodeGuard`: size, rate buckets, session, receiver,
member, source pinning, replay window, MAC, full decode, dof) on the event-loop thread,
and only admitted WAVE samples reach the control thread's inbox; bad bytes become a
counted drop by reason, never an exception. Admitted packets feed the liveness watchdog,
whose link-gain ramps the control thread applies every tick. `LiveRun` handshakes every node, starts the control
thread at the common start time, sends outgoing samples as the thread produces them
(coalesced wake-ups) and, at the end, says BYE and collects the stats.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import structlog

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.scenes import build_worlds, human_force
from wavepeer.core.world import PeerWorld, WorldSpec
from wavepeer.errors import SessionError
from wavepeer.logs import get_logger
from wavepeer.netem.timing import DelayRecorder
from wavepeer.runtime.control import ControlLoop, Inbound, LocalWorld, Outbound, Resynced, Snapshot
from wavepeer.runtime.guard import NodeGuard
from wavepeer.runtime.session import (
    Action,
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
from wavepeer.runtime.spsc import LoopWaker, SpscQueue
from wavepeer.runtime.watchdog import WatchdogConfig
from wavepeer.sim.runner import AXES, Traces, _link_energy_columns, _state_columns, _step_columns
from wavepeer.transport.base import Address, DatagramTransport
from wavepeer.wire import BodyState, StatePacket, WavePacket, encode, params_digest, rtt_from_echo

_log = get_logger("wavepeer.runtime")

MAX_HOLD_NS = 2**32 - 1
TICK_S = 0.01
RESYNC_WAIT_S = 1.0  # a rejoining peer waits this long for the running peers' STATE
RESYNC_RETRY_S = 0.05
RESYNC_WINDOW_S = 0.6  # the stats' look at the rendered force after a resync: fade + 0.3 s

SharedState = dict[str, tuple[tuple[float, ...], tuple[float, ...]]]


def state_bodies(state: SharedState) -> tuple[BodyState, ...]:
    """`PeerWorld.shared_state()` as STATE bodies: role 0 the object, j user j."""
    out = []
    for name, (x, v) in state.items():
        role = 0 if name == "object" else int(name.removeprefix("user"))
        out.append(BodyState(role, x, v))
    return tuple(sorted(out))


def bodies_state(bodies: Sequence[BodyState], ahead_s: float = 0.0) -> SharedState:
    """STATE bodies back to a shared state, each position moved on by v * `ahead_s`."""
    return {("object" if b.role == 0 else f"user{b.role}"):
            (tuple(x + v * ahead_s for x, v in zip(b.x, b.v, strict=True)), b.v) for b in bodies}


def seq_epoch() -> int:
    """First sequence number of this process: microseconds of the wall clock.

    Every packet to a remote (HELLO, WAVE, BYE alike) takes the next number of one counter
    per link, so the receiver's replay window sees one increasing stream; starting at the
    wall clock in microseconds makes a restarted process continue above everything its
    previous incarnation sent (it sends far fewer than 10**6 packets per second), so the
    other peers' replay windows accept it without being reset (DTLS epochs serve the same
    purpose). A wall clock stepped backwards across a restart defeats this: the new
    process is then refused as `replay_too_old` until it catches up, never accepted twice.
    """
    return time.time_ns() // 1_000


def params_hash(control: ControlParams, phys: PhysicalParams) -> bytes:
    """The HELLO params hash: every physical parameter (the control ones travel as fields)."""
    from dataclasses import asdict

    return params_digest({"physical": asdict(phys), "topology": control.topology})


@dataclass
class TimingOptions:
    spin_ns: int = 500_000
    max_behind: int = 20
    spin_yield: bool = False
    realtime: bool = True
    freeze_gc: bool = True
    record: bool = True
    inbox_capacity: int = 256
    outbox_capacity: int = 1024


class PeerNode:
    """One local peer's network side (event-loop thread only)."""

    def __init__(
        self,
        cfg: SessionConfig,
        transport: DatagramTransport,
        control_addr: Mapping[int, Address],
        wave_addr: Mapping[int, Address] | None = None,
        *,
        key: bytes | None = None,
        control_send: DatagramTransport | None = None,
        inbox_capacity: int = 256,
        members: Mapping[int, Address | None] | None = None,
        source_alias: Mapping[Address, Address] | None = None,
        roam: bool = False,
        watchdog: WatchdogConfig | None = None,
    ) -> None:
        """`members`: each remote's pinned source address, or None to learn it from its first
        authenticated datagram (the default: with a relay in between, packets do not come
        from the address we send to). `source_alias` maps extra source addresses to the
        member address they stand for (the embedded relay forwards from its own sockets).
        `roam` lets a member's address move after an authenticated new packet (a peer
        restarted on another port could then rejoin); off by default: pinning refuses a
        member's id from any other address before the MAC is even computed."""
        self.peer = cfg.peer
        self.cfg = cfg
        self.session = Session(cfg)
        self.transport = transport
        self.control_send = control_send or transport
        self.control_addr = dict(control_addr)
        self.wave_addr = dict(wave_addr if wave_addr is not None else control_addr)
        self.key = key
        self.dof = cfg.control.dof
        self.inbox: SpscQueue[Inbound] = SpscQueue(inbox_capacity)
        self.sent = 0
        self.received = 0
        self.control_sent = 0
        self.rejected: Counter[str] = Counter()
        self.rtt = DelayRecorder(1 << 14)
        self.arrival = DelayRecorder(1 << 16)  # remote control thread -> decoded here
        self.accepting = False
        self.established: asyncio.Future[Established] | None = None
        self.events: list[str] = []
        self._sent_at: dict[tuple[int, int], int] = {}
        self._last_rx: dict[int, tuple[int, int]] = {}  # remote -> (seq, local rx time)
        pinned = members if members is not None else dict.fromkeys(cfg.remotes)
        self.guard = NodeGuard(cfg.session_id, cfg.peer, pinned, key, dof=self.dof,
                               roam=roam,
                               watchdog=watchdog)
        self._alias = dict(source_alias or {})
        # rejoin resync: as a running peer (requests served, last STATE sent per remote) and
        # as a rejoining one (STATE replies received while waiting to start)
        self.lw: LocalWorld | None = None
        self.resync_served: dict[int, int] = {}
        self.resync_sent: dict[int, StatePacket] = {}
        self.resync_requests: Counter[int] = Counter()
        self.resync_log: dict[int, dict[str, Any]] = {}
        self.want_state = False
        self.state_got: dict[int, tuple[StatePacket, int]] = {}
        epoch = seq_epoch()
        self._tx_seq = dict.fromkeys(cfg.remotes, epoch)
        transport.on_datagram = self.on_datagram

    # ------------------------------------------------------------------ receive
    def on_datagram(self, data: bytes, addr: Address, t_ns: int) -> None:
        if self._alias:
            addr = self._alias.get(addr, addr)
        p = self.guard.admit(data, addr, t_ns)
        if p is None:  # refused and counted by the gate
            return
        if isinstance(p, WavePacket):
            self._on_wave(p, t_ns)
            return
        if isinstance(p, StatePacket):
            self._on_state(p, t_ns)
            return
        self.perform(self.session.handle(p, t_ns))

    def _on_state(self, p: StatePacket, t_ns: int) -> None:
        """A STATE request (no bodies) from a restarted member, or the reply we wait for.

        A request is served once per incarnation (its `step` is the incarnation's joined
        step): the control thread re-bases the links at its next tick and the flush sends
        the snapshot; a repeated request of the same incarnation gets the same STATE again.
        """
        if not p.bodies:
            lw = self.lw
            if not self.accepting or lw is None:
                self.rejected["state_not_running"] += 1
                return
            self.resync_requests[p.sender] += 1
            if self.resync_served.get(p.sender) == p.step:
                sent = self.resync_sent.get(p.sender)
                if sent is not None:  # our STATE was lost: the same again
                    self.perform([Send(p.sender, sent._replace(timestamp_ns=time.monotonic_ns()))])
                return
            self.resync_served[p.sender] = p.step
            self.resync_sent.pop(p.sender, None)
            lw.resync_in.append(p.sender)
            return
        if not self.want_state or p.sender in self.state_got:
            self.rejected["state_unexpected"] += 1
            return
        self.state_got[p.sender] = (p, t_ns)

    def send_resynced(self, r: Resynced) -> None:
        """Event loop: send the snapshot the control thread took when it re-based links."""
        pkt = StatePacket(self.cfg.session_id, self.peer, r.remote, 0, time.monotonic_ns(), r.step,
                          self.dof, state_bodies(r.state))
        self.resync_sent[r.remote] = pkt
        self.resync_log[r.remote] = {"step": r.step, "clamp_steps_before": r.clamp_steps,
                                     "bodies": len(pkt.bodies)}
        _log.warning("rejoin: links re-based, state sent", peer=self.peer, remote=r.remote, step=r.step)
        self.events.append(f"peer {r.remote} resynchronised at step {r.step}")
        self.perform([Send(r.remote, pkt)])

    def _on_wave(self, p: WavePacket, t_ns: int) -> None:
        # session, receiver, sender membership, source, replay, MAC and dof: checked by the gate
        sess = self.session
        if not self.accepting:
            self.rejected["not_running"] += 1
            return
        self.received += 1
        self.perform(sess.note_rx(p.sender, t_ns))
        if p.echo_seq is not None:
            sent = self._sent_at.pop((p.sender, p.echo_seq), None)
            if sent is not None:
                self.rtt.add(rtt_from_echo(sent, t_ns, p.hold_ns))
        prev = self._last_rx.get(p.sender)
        if prev is None or p.seq > prev[0]:
            self._last_rx[p.sender] = (p.seq, t_ns)
        sent_local = p.timestamp_ns - round(sess.offset_ns(p.sender))
        self.arrival.add(t_ns - sent_local)
        self.inbox.push(Inbound(p.sample, sent_local, t_ns))

    # ------------------------------------------------------------------ send
    def send_wave(self, item: Outbound) -> None:
        s = item.sample
        addr = self.wave_addr.get(s.receiver)
        if addr is None:
            self.rejected["no_route"] += 1
            return
        now = time.monotonic_ns()
        echo: int | None = None
        hold = 0
        last = self._last_rx.get(s.receiver)
        if last is not None and now - last[1] <= MAX_HOLD_NS:
            echo, hold = last[0], now - last[1]
        pkt = WavePacket.from_sample(s, session=self.cfg.session_id, timestamp_ns=item.produced_ns,
                                     echo_seq=echo, hold_ns=hold, dof=self.dof)
        seq = self._next_seq(s.receiver)
        self.transport.send(encode(pkt._replace(seq=seq), self.key), addr)
        self.sent += 1
        sent_at = self._sent_at
        sent_at[(s.receiver, seq)] = now
        if len(sent_at) > 512:  # bounded: forget the oldest
            for k in list(sent_at)[:256]:
                del sent_at[k]

    def _next_seq(self, remote: int) -> int:
        seq = self._tx_seq.get(remote, 0) + 1
        self._tx_seq[remote] = seq
        return seq

    def perform(self, actions: Sequence[Action]) -> None:
        for a in actions:
            if isinstance(a, Send):
                addr = self.control_addr.get(a.to)
                if addr is not None:
                    pkt = a.packet._replace(seq=self._next_seq(a.to))
                    self.control_send.send(encode(pkt, self.key), addr)
                    self.control_sent += 1
            elif isinstance(a, Established):
                _log.info("session established", peer=self.peer, start_ns=a.start_ns,
                          offsets_ns=a.offsets_ns, rtts_ns=a.rtts_ns)
                if self.established is not None and not self.established.done():
                    self.established.set_result(a)
            elif isinstance(a, Refused | HandshakeTimeout):
                msg = a.message
                _log.warning("session refused", peer=self.peer, reason=msg)
                self.events.append(msg)
                if self.established is not None and not self.established.done():
                    self.established.set_exception(SessionError(msg))
            elif isinstance(a, PeerStale):
                msg = f"peer {a.peer} is stale (silent for {a.silent_ns / 1e6:.0f} ms)"
                _log.warning("peer stale", peer=self.peer, remote=a.peer, silent_ms=a.silent_ns / 1e6)
                self.events.append(msg)
            elif isinstance(a, PeerResumed):
                self.events.append(f"peer {a.peer} resumed")
            elif isinstance(a, PeerLeft):
                _log.info("peer left", peer=self.peer, remote=a.peer, reason=a.reason)
                self.events.append(f"peer {a.peer} left ({a.reason})")
            elif isinstance(a, Dropped):
                self.rejected[a.reason] += 1

    @property
    def all_left(self) -> bool:
        return all(r.left is not None for r in self.session.remotes.values())

    def poll_guard(self, now_ns: int) -> None:
        """Ticker round of the gate/watchdog side: events into the session's event list."""
        for e in self.guard.poll(now_ns):
            if e.kind == "stale":
                self.events.append(f"watchdog: peer {e.peer} stale after "
                                   f"{e.silent_ns / 1e6:.0f} ms, links fading out")
            else:
                self.events.append(f"watchdog: peer {e.peer} recovered after "
                                   f"{e.stale_ns / 1e6:.0f} ms stale, links fading in")

    def packet_stats(self) -> dict[str, Any]:
        rejected = Counter(self.rejected)
        rejected.update(self.guard.rejected())
        return {
            "sent": self.sent,
            "received": self.received,
            "control_sent": self.control_sent,
            "rejected": dict(sorted(rejected.items())),
            "inbox_dropped": self.inbox.dropped,
            "transport": self.transport.stats().as_dict(),
            "rtt_ms": _ms(self.rtt),
            "arrival_ms": _ms(self.arrival),
        }


def _ms(rec: DelayRecorder) -> dict[str, float | int]:
    s = rec.summary_us()
    return {"samples": s["samples"], "p50": round(float(s["p50"]) / 1e3, 4),
            "p99": round(float(s["p99"]) / 1e3, 4), "max": round(float(s["max"]) / 1e3, 4)}


def traces_of(worlds: Sequence[LocalWorld], specs: Sequence[WorldSpec], dt: float) -> Traces:
    """The recorded rows as simulator-style traces (same column names as `run_single`)."""
    tr = Traces(dt)
    n_state = min(len(lw.state_rows) for lw in worlds)
    n_rows = max(0, n_state)
    tr.state["t_s"] = np.arange(n_rows, dtype=np.float64) * np.float64(dt)
    for lw, spec in zip(worlds, specs, strict=True):
        sarr = np.asarray(lw.state_rows[:n_rows], dtype=np.float64).reshape(n_rows, -1)
        for k, col in enumerate(_state_columns(spec)):
            tr.state[col] = sarr[:, k]
        n_step = max(0, n_rows - 1)
        parr = np.asarray(lw.step_rows[:n_step], dtype=np.float64).reshape(n_step, -1)
        for k, col in enumerate(_step_columns(spec)):
            tr.per_step[col] = parr[:, k]
    return tr


def full_traces(worlds: Sequence[LocalWorld], specs: Sequence[WorldSpec], dt: float) -> Traces:
    """Traces of every local world plus the link energy columns (both endpoints local)."""
    tr = traces_of(worlds, specs, dt)
    _link_energy_columns(list(specs), tr)
    return tr


def final_state(lw: LocalWorld) -> dict[str, Any]:
    w = lw.world
    return {
        "positions_m": {b.name: [float(v) for v in w.X[i]] for i, b in enumerate(w.spec.bodies)},
        "velocities_m_s": {b.name: [float(v) for v in w.V[i]] for i, b in enumerate(w.spec.bodies)},
        "link_energy_j": {k: float(v) for k, v in w.link_energy_parts().items()},
        "clamp_steps": int(w.clamp_steps),
        "non_finite": bool(w.has_non_finite()),
        "axes": AXES[: w.dof],
    }


class LiveRun:
    """Handshake every node, run the control thread in real time, collect stats."""

    def __init__(
        self,
        nodes: Sequence[PeerNode],
        control: ControlParams,
        phys: PhysicalParams,
        duration_s: float | None,
        timing: TimingOptions | None = None,
    ) -> None:
        if not structlog.is_configured():  # quiet by default: warnings and errors only
            from wavepeer.runtime.logs import configure_logging

            configure_logging()
        self.nodes = list(nodes)
        self.control = control
        self.phys = phys
        self.duration_s = duration_s
        self.timing = timing or TimingOptions()
        all_specs = build_worlds(control, phys)
        self.specs = [all_specs[n.peer - 1] for n in self.nodes]
        self.worlds: list[LocalWorld] = []
        self.loop_thread: ControlLoop | None = None
        self.start_ns: int | None = None
        self.started = asyncio.Event()
        self._stop_requested = False
        self._stop_event = asyncio.Event()
        self.error: BaseException | None = None
        self.handshake_s: float | None = None
        self.ended_by = "duration"
        self._cpu0 = (time.monotonic_ns(), time.process_time_ns())
        self.joined_step: int | None = None  # set when joining a session already running
        self.resync_wait_s: float | None = None

    @property
    def n_steps(self) -> int:
        if self.duration_s is None:
            return 2**62
        return round(self.duration_s * self.control.control_rate_hz)

    def stop(self, why: str = "stopped") -> None:
        """End the run early (SIGINT, API close); safe to call from the loop thread."""
        if not self._stop_requested:
            self.ended_by = why
        self._stop_requested = True
        if self.loop_thread is not None:
            self.loop_thread.stop()
        self._stop_event.set()

    def snapshot(self, peer: int) -> Snapshot | None:
        for lw in self.worlds:
            if lw.peer == peer:
                return lw.snapshot
        return None

    async def _ticker(self) -> None:
        while True:
            now = time.monotonic_ns()
            for node in self.nodes:
                node.perform(node.session.tick(now))
                node.poll_guard(now)
            await asyncio.sleep(TICK_S)

    async def run(self) -> dict[str, Any]:
        loop = asyncio.get_running_loop()
        for node in self.nodes:
            node.established = loop.create_future()
        ticker = asyncio.create_task(self._ticker())
        try:
            t0 = time.monotonic()
            now = time.monotonic_ns()
            for node in self.nodes:
                node.perform(node.session.begin(now))
            futs = [n.established for n in self.nodes if n.established is not None]
            stop_wait: asyncio.Future[Any] = asyncio.ensure_future(self._stop_event.wait())
            agreed: asyncio.Future[Any] = asyncio.gather(*futs)
            done, _ = await asyncio.wait([agreed, stop_wait], return_when=asyncio.FIRST_COMPLETED)
            if stop_wait in done:
                agreed.cancel()
                raise SessionError("stopped before the session was established")
            stop_wait.cancel()
            results = list(agreed.result())
            self.handshake_s = time.monotonic() - t0
            self.start_ns = max(r.start_ns for r in results)
            await self._run_control(loop)
        except BaseException as err:
            self.error = err
            raise
        finally:
            ticker.cancel()
            await self._goodbye()
        return self.stats()

    async def _run_control(self, loop: asyncio.AbstractEventLoop) -> None:
        t = self.timing
        control = self.control
        outbox: SpscQueue[Outbound] = SpscQueue(t.outbox_capacity)
        by_peer = {n.peer: n for n in self.nodes}

        def flush() -> None:
            for item in outbox.drain():
                node = by_peer.get(item.sample.sender)
                if node is not None:
                    node.send_wave(item)
            for lw in self.worlds:
                while lw.resync_out:
                    done = lw.resync_out.popleft()
                    by_peer[lw.peer].send_resynced(done)

        waker = LoopWaker(loop, flush)
        assert self.start_ns is not None
        self.worlds = []
        for spec, node in zip(self.specs, self.nodes, strict=True):
            world = PeerWorld(spec)
            node.guard.start(self.start_ns)
            self.worlds.append(LocalWorld(world, human_force(control, self.phys, spec.peer),
                                          node.inbox, record=t.record,
                                          gains=node.guard.follower(world.set_link_gain)))
            node.lw = self.worlds[-1]
        ctl = ControlLoop(self.worlds, n_steps=self.n_steps, period_ns=control.dt_ns,
                          start_ns=self.start_ns, outbox=outbox, wake=waker.wake,
                          spin_ns=t.spin_ns, max_behind=t.max_behind, spin_yield=t.spin_yield,
                          fifo_priority=10 if t.realtime else None, freeze_gc=t.freeze_gc)
        self.loop_thread = ctl
        self.waker = waker
        late = time.monotonic_ns() - self.start_ns
        if late > 2 * control.dt_ns:
            # Joining a session that already runs (this peer restarted): take the running
            # peers' state and re-base the links with them, then adopt the session's
            # current step instead of racing through the missed ones, and fade every link in.
            await self._resync_before_join(late // control.dt_ns + 1)
            late = time.monotonic_ns() - self.start_ns
            first = late // control.dt_ns + 1
            self._adopt_states(int(first))
            ctl.timer.slot = first
            self.joined_step = int(first)
            for node in self.nodes:
                if node.guard.watchdog is not None:
                    node.guard.watchdog.fade_in(self.start_ns + first * control.dt_ns)
            _log.warning("joined a running session", step=int(first), late_s=round(late / 1e9, 3))
        for node in self.nodes:
            node.accepting = True
        ctl.start()
        self.started.set()
        if self._stop_requested:
            ctl.stop()
        while not ctl.done:
            if all(n.all_left for n in self.nodes) and not self._stop_requested:
                self.stop("all peers left")
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop_event.wait(), 0.02)
        flush()
        if ctl.error is not None:
            raise SessionError(f"control thread failed: {ctl.error!r}") from ctl.error

    async def _resync_before_join(self, step: int) -> None:
        """Ask every running member for its STATE (retried; at most RESYNC_WAIT_S).

        No wave is sent before the answer: every wave of this incarnation is then on the
        re-based links. A member that does not answer is joined without a resync (warned).
        """
        t0 = time.monotonic_ns()
        for node in self.nodes:
            node.want_state = True
        deadline = t0 + round(RESYNC_WAIT_S * 1e9)
        while True:
            now = time.monotonic_ns()
            waiting = [(node, r) for node in self.nodes for r in node.cfg.remotes
                       if r not in node.state_got and node.session.remotes[r].left is None]
            if not waiting or now >= deadline:
                break
            for node, r in waiting:
                node.perform([Send(r, StatePacket(node.cfg.session_id, node.peer, r, 0, now, step,
                                                  node.dof, ()))])
            # retry every RESYNC_RETRY_S, but notice an answer within a millisecond or two
            retry = now + round(RESYNC_RETRY_S * 1e9)
            while time.monotonic_ns() < min(retry, deadline) and any(
                    r not in node.state_got for node, r in waiting):
                await asyncio.sleep(0.001)
        for node, r in ((n, r) for n in self.nodes for r in n.cfg.remotes if r not in n.state_got):
            _log.warning("rejoin: no state from a running peer, joining without resync",
                         peer=node.peer, remote=r)
            node.events.append(f"no state from peer {r}: joined without resync")
        for node in self.nodes:
            node.want_state = False
        self.resync_wait_s = (time.monotonic_ns() - t0) / 1e9

    def _adopt_states(self, first: int) -> None:
        """Adopt the received snapshots (moved on to step `first`) and re-base the links.

        The lowest member id gives the object copy and proxies; each member gives its own
        device (authoritative). The control thread has not started: no hand-off needed.
        """
        dt = self.control.dt
        for lw, node in zip(self.worlds, self.nodes, strict=True):
            w = lw.world
            got = node.state_got
            order = sorted(got, reverse=True)
            adopted: set[str] = set()
            for r in order:
                pkt, _ = got[r]
                adopted.update(w.adopt(bodies_state(pkt.bodies, (first - pkt.step) * dt), device=True))
            for r in order:
                pkt, _ = got[r]
                own = [b for b in pkt.bodies if b.role == r]
                adopted.update(w.adopt(bodies_state(own, (first - pkt.step) * dt)))
            for r in order:
                pkt, _ = got[r]
                w.resync_links(r, pkt.step)
                node.resync_log[r] = {"step": pkt.step, "adopted_at_step": first, "clamp_steps_before": 0,
                                      "moved_on_steps": first - pkt.step, "bodies": len(pkt.bodies)}
            if got:
                _log.warning("rejoin: adopted the running session's state", peer=node.peer,
                             bodies=sorted(adopted), from_peers=order)
                node.events.append(f"adopted the state of peer(s) {sorted(got)} "
                                   f"({', '.join(sorted(adopted))})")

    async def _goodbye(self) -> None:
        now = time.monotonic_ns()
        for node in self.nodes:
            node.accepting = False
            if not node.session.closed and node.session.failed is None:
                node.perform(node.session.bye(now))
        await asyncio.sleep(0.02)  # let the BYEs leave before sockets close

    # ------------------------------------------------------------------ results
    def traces(self) -> Traces:
        return full_traces(self.worlds, self.specs, self.control.dt)

    def peer_stats(self, index: int) -> dict[str, Any]:
        node = self.nodes[index]
        out: dict[str, Any] = {"peer": node.peer}
        ctl = self.loop_thread
        out["steps"] = ctl.steps if ctl is not None else 0
        out["timing"] = ctl.timing() if ctl is not None else {}
        out["packets"] = node.packet_stats()
        if index < len(self.worlds):
            lw = self.worlds[index]
            out["packets"]["delivered"] = lw.delivered
            out["packets"]["stale_ignored"] = lw.stale
            out["packets"]["age_steps"] = lw.age_summary()
            out["packets"]["transit_ms"] = _ms(lw.transit)
            out["final"] = final_state(lw)
        sess = node.session.summary()
        sess["handshake_s"] = None if self.handshake_s is None else round(self.handshake_s, 3)
        sess["events"] = list(node.events)
        sess["joined_step"] = self.joined_step
        out["session"] = sess
        guard = node.guard.stats(time.monotonic_ns())
        wall = time.monotonic_ns() - self._cpu0[0]
        proc = time.process_time_ns() - self._cpu0[1]
        ctl_cpu = ctl.cpu_ns if ctl is not None else 0
        # everything but the control thread: the event loop (gate, session, sends) and the rest
        out["cpu_percent"] = {"process": round(100 * proc / wall, 1) if wall else 0.0,
                              "outside_control": round(100 * (proc - ctl_cpu) / wall, 1) if wall else 0.0}
        out["packets"]["gate"] = guard["gate"]
        out["rss_kb"] = guard["rss_kb"]
        if "watchdog" in guard:
            out["watchdog"] = guard["watchdog"]
        if node.resync_log or node.resync_requests:
            out["resync"] = self._resync_stats(index)
        g = self.worlds[index].gains if index < len(self.worlds) else None
        if g is not None:
            out["gain"] = {"min": round(g.min_gain, 6), "max_change_per_step": round(g.max_change, 9),
                           "changes": g.changes}
        return out

    def _resync_stats(self, index: int) -> dict[str, Any]:
        """Per remote: the resync step, and the largest rendered force and the clamp steps
        from then on (what a rejoin without resync made bind)."""
        node = self.nodes[index]
        out: dict[str, Any] = {"wait_s": None if self.resync_wait_s is None else round(self.resync_wait_s, 3),
                               "requests": {str(p): c for p, c in node.resync_requests.items()},
                               "peers": {}}
        lw = self.worlds[index] if index < len(self.worlds) else None
        for r, entry in node.resync_log.items():
            e = dict(entry)
            if lw is not None and lw.record and lw.step_rows:
                spec = lw.world.spec
                nc = len(spec.contacts)
                d = spec.dof
                ctl = self.loop_thread
                row0 = max(0, ctl.first_step) if ctl is not None else 0
                k0 = max(0, e.get("adopted_at_step", e["step"]) - row0)
                rows = lw.step_rows[k0:k0 + round(RESYNC_WINDOW_S * self.control.control_rate_hz)]
                if len(rows) > 1:
                    arr = np.asarray(rows, dtype=np.float64)[:, 2 * nc: 2 * nc + d]
                    e["window_s"] = RESYNC_WINDOW_S
                    e["first_recorded_step"] = row0
                    e["rendered_max_n"] = round(float(np.sqrt((arr * arr).sum(axis=1)).max()), 4)
                    e["rendered_max_change_n"] = round(float(np.abs(np.diff(arr, axis=0)).max()), 4)
            if "clamp_steps_before" in e:
                e["clamp_steps_after"] = int(lw.world.clamp_steps) - e["clamp_steps_before"] if lw else None
            out["peers"][str(r)] = e
        return out

    def stats(self) -> dict[str, Any]:
        ctl = self.loop_thread
        return {
            "ended_by": self.ended_by,
            "steps": ctl.steps if ctl is not None else 0,
            "last_step": ctl.last_step if ctl is not None else -1,
            "peers": [self.peer_stats(i) for i in range(len(self.nodes))],
        }
