"""The session protocol as a pure object (sans-IO): packets and `now` in, actions out.

Every peer sends HELLO to every other member until it has `rounds` HELLO_ACK round trips
with each (NTP-style clock offset, the minimum-RTT sample is kept) and has seen that every
member runs the same configuration. The lowest peer id (the leader) then picks a common
start time in its own clock and announces it in HELLO/HELLO_ACK; every other peer maps it
into its own clock with its offset estimate. So the scenario starts at the same instant
at every site, even through a 200 ms relay. BYE ends a session; a member that is silent
for `stale_timeout_ns` is reported stale. No socket, no clock, no thread here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from wavepeer.core.params import ControlParams
from wavepeer.errors import ConfigError
from wavepeer.wire import (
    ByePacket,
    ByeReason,
    ClockEstimate,
    DeviceLink,
    HelloAckPacket,
    HelloPacket,
    Packet,
    Reconstruction,
    Scenario,
    Scheme,
    ntp_estimate,
)

# ----------------------------------------------------------------------------- actions


@dataclass(frozen=True, slots=True)
class Send:
    """Send `packet` to member `to`."""

    to: int
    packet: Packet


@dataclass(frozen=True, slots=True)
class Established:
    """Everyone agrees; step 0 of the scenario is at `start_ns` on the local clock."""

    start_ns: int
    offsets_ns: dict[int, float]
    rtts_ns: dict[int, int]


@dataclass(frozen=True, slots=True)
class Refused:
    """The session cannot run with `peer`: `message` says what differs."""

    peer: int
    message: str


@dataclass(frozen=True, slots=True)
class PeerStale:
    peer: int
    silent_ns: int


@dataclass(frozen=True, slots=True)
class PeerResumed:
    peer: int


@dataclass(frozen=True, slots=True)
class PeerLeft:
    peer: int
    reason: str


@dataclass(frozen=True, slots=True)
class HandshakeTimeout:
    """No agreement within the handshake timeout; `silent` never answered at all."""

    silent: tuple[int, ...]
    message: str


@dataclass(frozen=True, slots=True)
class Dropped:
    """A control packet that does not belong to this session (counted by reason)."""

    reason: str


Action = Send | Established | Refused | PeerStale | PeerResumed | PeerLeft | HandshakeTimeout | Dropped

# ----------------------------------------------------------------------------- config


@dataclass(frozen=True, slots=True)
class SessionConfig:
    peer: int
    remotes: tuple[int, ...]
    session_id: int
    control: ControlParams
    params_hash: bytes
    hello_interval_ns: int = 20_000_000
    rounds: int = 5
    stale_timeout_ns: int = 1_000_000_000
    handshake_timeout_ns: int = 10_000_000_000
    start_lead_ns: int = 300_000_000

    def __post_init__(self) -> None:
        if not self.remotes:
            raise ConfigError("a session needs at least one remote peer")
        if self.peer in self.remotes:
            raise ConfigError(f"peer {self.peer} cannot be its own remote")
        if len(set(self.remotes)) != len(self.remotes):
            raise ConfigError(f"remote peers listed twice: {self.remotes}")
        if self.rounds < 1:
            raise ConfigError(f"rounds must be >= 1, got {self.rounds}")
        for name in ("hello_interval_ns", "stale_timeout_ns", "handshake_timeout_ns"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0")
        if self.start_lead_ns < 0:
            raise ConfigError("start_lead_ns must be >= 0")

    @property
    def leader(self) -> int:
        return min(self.peer, *self.remotes)


def wire_codes(control: ControlParams) -> dict[str, Any]:
    """The HELLO fields of a configuration."""
    return {
        "scheme": Scheme[control.scheme.upper()],
        "device_link": DeviceLink[control.device_link.upper()],
        "reconstruction": Reconstruction[control.reconstruction.upper()],
        "scenario": Scenario[control.scenario.upper()],
        "dof": control.dof,
        "n_peers": control.n_peers,
        "control_rate_hz": control.control_rate_hz,
        "packet_rate_hz": control.packet_rate_hz,
    }


_FIELD_NAMES = {"control_rate_hz": "rate", "packet_rate_hz": "packet_rate", "n_peers": "peers"}


def _show(value: Any) -> str:
    name = getattr(value, "name", None)
    return name.lower() if isinstance(name, str) else str(value)


def describe_mismatch(remote: int, ours: dict[str, Any], ours_hash: bytes, ours_session: int,
                      p: HelloPacket | HelloAckPacket) -> str | None:
    """None when `p` agrees with our configuration, else what differs, in words."""
    diffs: list[str] = []
    if p.session != ours_session:
        diffs.append(f"peer {remote} runs session={p.session}, we run {ours_session}")
    for key, mine in ours.items():
        theirs = getattr(p, key)
        if theirs != mine:
            label = _FIELD_NAMES.get(key, key)
            diffs.append(f"peer {remote} runs {label}={_show(theirs)}, we run {_show(mine)}")
    if p.params_hash != ours_hash:
        diffs.append(f"peer {remote} runs different physical parameters (params hash "
                     f"{p.params_hash.hex()[:12]}, ours {ours_hash.hex()[:12]})")
    return "; ".join(diffs) if diffs else None


# ----------------------------------------------------------------------------- state


@dataclass
class _Remote:
    peer: int
    agreed: bool = False  # an ACK of ours came back with a matching configuration
    samples: list[ClockEstimate] = field(default_factory=list)
    last_hello_ns: int | None = None
    last_rx_ns: int | None = None
    stale: bool = False
    left: str | None = None
    refused: bool = False
    has_start: bool = False  # (leader) this member acknowledged the start time
    running_start_ns: int = 0  # a member already running advertised its start (its clock)
    rejoins: int = 0  # matching HELLOs from a fresh incarnation while we run

    @property
    def best(self) -> ClockEstimate | None:
        return min(self.samples, key=lambda e: e.rtt_ns) if self.samples else None


class Session:
    """One peer's view of a session. Call `begin`, then `handle` per control packet and
    `tick` periodically (e.g. every 10 ms); perform the returned actions."""

    def __init__(self, cfg: SessionConfig) -> None:
        self.cfg = cfg
        self.codes = wire_codes(cfg.control)
        self.remotes = {r: _Remote(r) for r in cfg.remotes}
        self.began_ns: int | None = None
        self.start_ns: int | None = None  # local clock
        self.leader_start_ns: int | None = None  # the leader's clock
        self.established = False
        self.failed: str | None = None
        self.closed = False
        self._seq = 0

    # ---------------------------------------------------------------- helpers
    @property
    def is_leader(self) -> bool:
        return self.cfg.peer == self.cfg.leader

    def offset_ns(self, remote: int) -> float:
        """Remote clock minus ours (0 before any estimate)."""
        best = self.remotes[remote].best
        return best.offset_ns if best is not None else 0.0

    def rtt_ns(self, remote: int) -> int | None:
        best = self.remotes[remote].best
        return best.rtt_ns if best is not None else None

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def _start_field(self) -> int:
        """The start time we advertise (our clock), 0 = not known yet."""
        return self.start_ns if self.start_ns is not None and self.start_ns > 0 else 0

    def _hello(self, to: int, now: int) -> Send:
        self.remotes[to].last_hello_ns = now
        c = self.cfg
        return Send(to, HelloPacket(c.session_id, c.peer, to, self._next_seq(), now,
                                    params_hash=c.params_hash, start_time_ns=self._start_field(),
                                    **self.codes))

    def _ack(self, hello: HelloPacket, now: int) -> Send:
        c = self.cfg
        return Send(hello.sender, HelloAckPacket(
            c.session_id, c.peer, hello.sender, self._next_seq(), now,
            params_hash=c.params_hash, hello_timestamp_ns=hello.timestamp_ns,
            hello_received_ns=now, start_time_ns=self._start_field(), **self.codes))

    def _bye(self, to: int, now: int, reason: ByeReason) -> Send:
        c = self.cfg
        return Send(to, ByePacket(c.session_id, c.peer, to, self._next_seq(), now, reason))

    def _refuse(self, r: _Remote, message: str, now: int, out: list[Action]) -> None:
        if self.established:
            # A restarted member with other parameters: refuse it (our HELLO, so it can name
            # the difference, then BYE), but keep running with everyone else, and accept it
            # later if it comes back with matching parameters.
            out.append(self._hello(r.peer, now))
            out.append(self._bye(r.peer, now, ByeReason.CONFIG_MISMATCH))
            out.append(Refused(r.peer, f"rejoin refused: {message}"))
            return
        if r.refused:
            return
        r.refused = True
        self.failed = message
        # Our HELLO first, so the other side can name the difference too, then the BYE.
        out.append(self._hello(r.peer, now))
        out.append(self._bye(r.peer, now, ByeReason.CONFIG_MISMATCH))
        out.append(Refused(r.peer, message))

    # ---------------------------------------------------------------- inputs
    def begin(self, now: int) -> list[Action]:
        """Start the handshake: a HELLO to every member."""
        self.began_ns = now
        return [self._hello(r, now) for r in self.cfg.remotes]

    def note_rx(self, remote: int, now: int) -> list[Action]:
        """Any valid packet from `remote` (waves too) proves it is alive."""
        r = self.remotes.get(remote)
        if r is None:
            return []
        r.last_rx_ns = now
        if r.stale and r.left is None:
            r.stale = False
            return [PeerResumed(remote)]
        return []

    def handle(self, p: Packet, now: int) -> list[Action]:
        """A decoded HELLO, HELLO_ACK or BYE that arrived at `now` (local clock)."""
        c = self.cfg
        if p.receiver != c.peer:
            return [Dropped("wrong_receiver")]
        r = self.remotes.get(p.sender)
        if r is None:
            return [Dropped("not_member")]
        out: list[Action] = list(self.note_rx(p.sender, now))
        if isinstance(p, ByePacket):
            if p.session != c.session_id:
                return [Dropped("wrong_session")]
            reason = p.reason.name.lower()
            if self.established and p.reason == ByeReason.CONFIG_MISMATCH:
                # a restarted incarnation refusing our parameters: it never joined, the
                # member's old links are still ours to keep (faded by the watchdog)
                return out
            if r.left is None:
                r.left = reason
                if not self.established and p.reason != ByeReason.NORMAL and not r.refused:
                    r.refused = True
                    msg = f"peer {p.sender} refused the session ({reason.replace('_', ' ')})"
                    self.failed = msg
                    out.append(Refused(p.sender, msg))
                else:
                    out.append(PeerLeft(p.sender, reason))
            return out
        if not isinstance(p, HelloPacket | HelloAckPacket):
            return [Dropped("unexpected_kind")]
        mismatch = describe_mismatch(p.sender, self.codes, c.params_hash, c.session_id, p)
        if mismatch is not None:
            self._refuse(r, mismatch, now, out)
            return out
        if p.start_time_ns and p.sender != c.leader and not self.established:
            r.running_start_ns = p.start_time_ns  # only a running member advertises one
        if isinstance(p, HelloPacket):
            out.append(self._ack(p, now))
            if p.sender == c.leader and p.start_time_ns:
                self.leader_start_ns = p.start_time_ns
            if self.established and not p.start_time_ns and self.start_ns is not None \
                    and now > self.start_ns:
                # a member (re)starting while we run: it learns our start from the ACKs
                if r.left is not None or r.stale:
                    r.left = None
                r.rejoins += 1
        else:
            r.agreed = True
            if len(r.samples) < 64:
                r.samples.append(ntp_estimate(p.hello_timestamp_ns, p.hello_received_ns,
                                              p.timestamp_ns, now))
            if p.sender == c.leader and p.start_time_ns:
                self.leader_start_ns = p.start_time_ns
            if self.is_leader and p.start_time_ns:
                r.has_start = True
        out.extend(self._progress(now))
        return out

    def tick(self, now: int) -> list[Action]:
        """Retransmit HELLOs, decide/convert the start time, detect stale members."""
        if self.closed or self.failed is not None:
            return []
        c = self.cfg
        out: list[Action] = []
        if not self.established and self.began_ns is not None \
                and now - self.began_ns > c.handshake_timeout_ns:
            silent = tuple(r.peer for r in self.remotes.values() if r.last_rx_ns is None)
            msg = (f"no session after {c.handshake_timeout_ns / 1e9:g} s: "
                   + (f"no answer from peer(s) {', '.join(map(str, silent))}" if silent
                      else "peers answered but never agreed on a start time"))
            self.failed = msg
            out.append(HandshakeTimeout(silent, msg))
            return out
        for r in self.remotes.values():
            if r.left is not None or r.refused:
                continue
            want = len(r.samples) < c.rounds or (self.is_leader and self.start_ns is not None
                                                 and not r.has_start and now < self.start_ns)
            due = r.last_hello_ns is None or now - r.last_hello_ns >= c.hello_interval_ns
            if want and due:
                out.append(self._hello(r.peer, now))
        out.extend(self._progress(now))
        if self.established:
            for r in self.remotes.values():
                if r.left is None and not r.stale and r.last_rx_ns is not None \
                        and now - r.last_rx_ns > c.stale_timeout_ns:
                    r.stale = True
                    out.append(PeerStale(r.peer, now - r.last_rx_ns))
        return out

    def _progress(self, now: int) -> list[Action]:
        if self.established or self.failed is not None:
            return []
        c = self.cfg
        if not all(r.agreed for r in self.remotes.values()):
            return []
        if self.is_leader:
            if not all(len(r.samples) >= c.rounds for r in self.remotes.values()):
                return []
            running = [r for r in self.remotes.values() if r.running_start_ns]
            if running:
                # the session already runs without us (we restarted): adopt its start, so
                # that our step n is everyone's step n
                r0 = running[0]
                self.start_ns = round(r0.running_start_ns - self.offset_ns(r0.peer))
                out: list[Action] = []
            else:
                rtt_max = max(r.best.rtt_ns for r in self.remotes.values() if r.best is not None)
                self.start_ns = now + max(c.start_lead_ns, 2 * rtt_max + 100_000_000)
                out = [self._hello(r, now) for r in c.remotes]
        else:
            lead = self.remotes[c.leader]
            if self.leader_start_ns is None or len(lead.samples) < c.rounds:
                return []
            self.start_ns = round(self.leader_start_ns - self.offset_ns(c.leader))
            out = []
        self.established = True
        out.append(Established(self.start_ns, {p: self.offset_ns(p) for p in c.remotes},
                               {p: self.rtt_ns(p) or 0 for p in c.remotes}))
        return out

    def bye(self, now: int, reason: ByeReason = ByeReason.NORMAL) -> list[Action]:
        """End the session: BYE to every member still here."""
        self.closed = True
        return [self._bye(r.peer, now, reason) for r in self.remotes.values()
                if r.left is None and not r.refused]

    def summary(self) -> dict[str, Any]:
        return {
            "leader": self.cfg.leader,
            "established": self.established,
            "start_ns": self.start_ns,
            "offset_ns": {str(p): round(self.offset_ns(p), 1) for p in self.cfg.remotes},
            "rtt_ms": {str(p): (None if self.rtt_ns(p) is None else round((self.rtt_ns(p) or 0) / 1e6, 3))
                       for p in self.cfg.remotes},
            "round_trips": {str(p): len(r.samples) for p, r in self.remotes.items()},
            "stale": sorted(p for p, r in self.remotes.items() if r.stale),
            "left": {str(p): r.left for p, r in self.remotes.items() if r.left is not None},
            "rejoin_hellos": {str(p): r.rejoins for p, r in self.remotes.items() if r.rejoins},
            "failed": self.failed,
        }
