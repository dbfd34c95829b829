"""`wavepeer run`: N peers, each with its own world and UDP socket on 127.0.0.1, plus the
network emulator, in one process and in real time.

One control thread steps every local world (on 2 cores a thread per peer would only fight
for the GIL). Wave packets go through the emulator: the in-process relay (one engine
thread, one route per directed pair) or each sender's impaired transport. Session packets
(HELLO/ACK/BYE) go straight to the peer, so `--netem "loss 100%"` cuts the haptic data
path without preventing the session itself: the peers then run decoupled.
"""

from __future__ import annotations

import contextlib
from typing import Any

from wavepeer.netem.relay import Relay, RouteConfig
from wavepeer.netem.spec import parse_netem
from wavepeer.runtime.config import RunConfig
from wavepeer.runtime.host import LiveRun, PeerNode, TimingOptions, params_hash
from wavepeer.runtime.session import SessionConfig
from wavepeer.transport.base import Address, DatagramTransport
from wavepeer.transport.impaired import ImpairedTransport
from wavepeer.transport.udp import UdpTransport


def session_config(cfg: Any, peer: int, remotes: tuple[int, ...]) -> SessionConfig:
    control = cfg.control()
    return SessionConfig(
        peer=peer, remotes=remotes, session_id=cfg.session, control=control,
        params_hash=params_hash(control, cfg.physical()),
        rounds=cfg.hello_rounds, stale_timeout_ns=round(cfg.stale_timeout_s * 1e9),
        handshake_timeout_ns=round(cfg.handshake_timeout_s * 1e9),
        start_lead_ns=round(cfg.start_lead_s * 1e9),
    )


def timing_options(cfg: Any, record: bool = True) -> TimingOptions:
    return TimingOptions(spin_ns=round(cfg.spin_us * 1e3), max_behind=cfg.max_behind,
                         spin_yield=cfg.spin_yield,
                         realtime=cfg.realtime, freeze_gc=cfg.freeze_gc, record=record)


class EmbeddedRun:
    """Builds the sockets, the emulator and the nodes; `await run()` returns the stats."""

    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        self.relay: Relay | None = None
        self.live: LiveRun | None = None
        self.transports: list[DatagramTransport] = []

    async def run(self) -> dict[str, Any]:
        cfg = self.cfg
        n = cfg.peers
        peers = list(range(1, n + 1))
        spec = parse_netem(cfg.netem)
        udp: dict[int, UdpTransport] = {}
        try:
            for p in peers:
                u = UdpTransport(("127.0.0.1", 0))
                await u.open()
                udp[p] = u
            addr: dict[int, Address] = {p: udp[p].local_address for p in peers}
            wave_addr: dict[int, dict[int, Address]] = {p: dict(addr) for p in peers}
            sending: dict[int, DatagramTransport] = dict(udp)
            if cfg.emulator == "relay":
                pairs = [(i, j) for i in peers for j in peers if i != j]
                routes = [RouteConfig(("127.0.0.1", 0), addr[j], spec, f"{i}->{j}") for i, j in pairs]
                self.relay = Relay(routes, seed=cfg.seed, realtime=cfg.realtime)
                await self.relay.start()
                for (i, j), listen in zip(pairs, self.relay.listen_addresses, strict=True):
                    wave_addr[i][j] = listen
            else:
                for p in peers:
                    imp = ImpairedTransport(udp[p], spec, seed=cfg.seed + p, timing="thread")
                    await imp.open()
                    sending[p] = imp
            nodes = []
            key = cfg.key_bytes
            for p in peers:
                remotes = tuple(q for q in peers if q != p)
                # every source is known here: pin each member to its socket, and map the
                # relay socket that forwards q's waves to p onto q's own address
                alias = {wave_addr[q][p]: addr[q] for q in remotes if wave_addr[q][p] != addr[p]}
                node = PeerNode(session_config(cfg, p, remotes), sending[p],
                                {q: addr[q] for q in remotes},
                                {q: wave_addr[p][q] for q in remotes},
                                key=key, control_send=udp[p],
                                members={q: addr[q] for q in remotes}, source_alias=alias,
                                roam=False, watchdog=cfg.watchdog())
                if sending[p] is not udp[p]:
                    sending[p].on_datagram = node.on_datagram
                nodes.append(node)
            self.transports = list(sending.values())
            self.live = LiveRun(nodes, cfg.control(), cfg.physical(), cfg.duration_s,
                                timing_options(cfg))
            stats = await self.live.run()
        finally:
            if self.relay is not None:
                await self.relay.stop()
            for t in self.transports or list(udp.values()):
                with contextlib.suppress(Exception):
                    t.close()
            for u in udp.values():
                u.close()
        if self.relay is not None:
            rs = self.relay.stats()
            stats["emulator"] = {"kind": "relay", "netem": cfg.netem,
                                 **{k: rs[k] for k in ("received", "forwarded", "dropped",
                                                       "delay_error_us", "cpu_percent")},
                                 "thread": rs.get("thread")}
        else:
            stats["emulator"] = {"kind": "impaired", "netem": cfg.netem}
        return stats

    def stop(self) -> None:
        if self.live is not None:
            self.live.stop("interrupted")
