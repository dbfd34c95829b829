"""The admission gate: every datagram passes here, on the event-loop thread, before anything
it carries can reach the control thread.

A pure object (time comes in as `now_ns`, no socket, no clock): `admit(data, addr, now_ns)`
returns `Admitted(packet)` or `Rejected(reason)`. Checks run cheapest first, so that a flood
costs little per datagram: size cap, per-source token bucket, global token bucket (for
sources that are not a pinned member), then a peek at the fixed header bytes (magic,
version, length, CRC32, session, receiver, sender, source pinning, replay window) before
the MAC and the full decode; then DOF/channel sanity; only then is the replay window moved
and the source address learned. Every rejection is counted by reason and logged at most
once per reason per `log_interval_ns` (with how many were suppressed).

Memory is bounded whatever arrives: the per-source table holds at most `max_sources`
buckets (least recently used evicted first), replay windows exist only for members, and
log state only per reason.
"""

from __future__ import annotations

import enum
import struct
import zlib
from collections import OrderedDict
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Final, NamedTuple

from wavepeer.errors import ConfigError, DecodeError
from wavepeer.logs import get_logger
from wavepeer.security.keys import check_key
from wavepeer.security.replay import DEFAULT_WINDOW, ReplayWindow, Verdict
from wavepeer.wire import (
    CRC_SIZE,
    HEADER_SIZE,
    MAC_SIZE,
    MAGIC,
    MAX_CHANNELS,
    MAX_DOF,
    SUPPORTED_VERSIONS,
    DecodeReason,
    Packet,
    StatePacket,
    WavePacket,
    decode,
)

__all__ = [
    "REASONS",
    "Address",
    "Admitted",
    "Gate",
    "GateLimits",
    "RejectReason",
    "Rejected",
    "max_datagram_size",
]

Address = tuple[str, int]
"""A datagram source (host, port), the shape `wavepeer.transport.base.Address` has."""

_log = get_logger("wavepeer.security.gate")

_WAVE_FIXED: Final = 10  # step u64, dof u8, n_channels u8
_HELLO_ACK_PAYLOAD: Final = 73
_PEEK: Final = struct.Struct("<2sBBHHQHH4xQ")  # magic .. receiver, skip hold_ns, seq
_CRC: Final = struct.Struct("<I")
_SUPPORTED: Final = frozenset(SUPPORTED_VERSIONS)


class RejectReason(enum.StrEnum):
    """Why the gate refused a datagram before decoding finished (stable counter labels).

    Failures of the decoder itself are counted under their `wavepeer.wire.DecodeReason` label.
    """

    OVERSIZE = "oversize"  # larger than the largest valid datagram of this session
    SOURCE_RATE = "source_rate"  # this source address exceeded its token bucket
    GLOBAL_RATE = "global_rate"  # sources that are not pinned members exceeded the shared bucket
    WRONG_SESSION = "wrong_session"  # session id is not this session's
    WRONG_RECEIVER = "wrong_receiver"  # addressed to another peer id
    UNKNOWN_SENDER = "unknown_sender"  # sender id is not a member of the session
    SOURCE_MISMATCH = "source_mismatch"  # a member's id from an address other than its pinned one
    REPLAY_DUPLICATE = "replay_duplicate"  # seq already accepted on this link (replay or duplicate)
    REPLAY_TOO_OLD = "replay_too_old"  # seq below the replay window
    WRONG_DOF = "wrong_dof"  # a wave packet whose dof is not the session's
    UNEXPECTED_CHANNEL = "unexpected_channel"  # a channel id this session never uses


REASONS: Final[tuple[str, ...]] = tuple(r.value for r in RejectReason) + tuple(
    r.value for r in DecodeReason
)
_AUTH_REASONS: Final = frozenset(
    {
        RejectReason.WRONG_SESSION,
        RejectReason.UNKNOWN_SENDER,
        RejectReason.SOURCE_MISMATCH,
        RejectReason.REPLAY_DUPLICATE,
        RejectReason.REPLAY_TOO_OLD,
        DecodeReason.BAD_MAC,
        DecodeReason.MISSING_MAC,
        DecodeReason.UNEXPECTED_MAC,
    }
)


class Admitted(NamedTuple):
    """A datagram that passed every check: hand `packet` on."""

    packet: Packet


class Rejected(NamedTuple):
    """A datagram refused; `reason` is a `RejectReason` or `DecodeReason` label."""

    reason: str


def max_datagram_size(dof: int | None = None, channels: int | None = None, mac: bool = True,
                      state_bodies: int | None = None) -> int:
    """The largest valid datagram: a WAVE of `channels` channels of `dof` axes (defaults: the
    protocol's 16 x 3), a HELLO_ACK or a STATE of `state_bodies` bodies (default: none),
    whichever is larger, with or without the MAC."""
    d = MAX_DOF if dof is None else dof
    n = MAX_CHANNELS if channels is None else channels
    tail = CRC_SIZE + (MAC_SIZE if mac else 0)
    wave = HEADER_SIZE + _WAVE_FIXED + n * (1 + 24 * d) + tail
    state = HEADER_SIZE + _WAVE_FIXED + (state_bodies or 0) * (2 + 16 * d) + tail
    return max(wave, state, HEADER_SIZE + _HELLO_ACK_PAYLOAD + tail)


def _positive(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigError(f"{name} must be a number > 0, got {value!r}")
    if value != value or value == float("inf"):
        raise ConfigError(f"{name} must be finite, got {value!r}")


@dataclass(frozen=True, slots=True)
class GateLimits:
    """Rate limits and table sizes of a `Gate`.

    Each link sends 128 packets/s by default, so a source gets 1000/s sustained with bursts
    of 256 (room for duplication and HELLO retries); sources that are not a pinned member
    (strangers, and members before their address is learned) share 4000/s, so a flood from
    many ports is capped as a whole while a pinned member's traffic never waits on it.
    `max_datagram` None: computed from the session (dof, channels, key).
    """

    source_rate_hz: float = 1000.0
    source_burst: float = 256.0
    global_rate_hz: float = 4000.0
    global_burst: float = 512.0
    max_sources: int = 1024
    replay_window: int = DEFAULT_WINDOW
    roam: bool = False  # let a member's address move (after an authenticated, new packet)
    max_datagram: int | None = None
    log_interval_ns: int = 1_000_000_000

    def __post_init__(self) -> None:
        _positive("source_rate_hz", self.source_rate_hz)
        _positive("global_rate_hz", self.global_rate_hz)
        if not self.source_burst >= 1 or not self.global_burst >= 1:
            raise ConfigError("token bucket bursts must be >= 1 datagram")
        _positive("source_burst", self.source_burst)
        _positive("global_burst", self.global_burst)
        if not isinstance(self.max_sources, int) or self.max_sources < 1:
            raise ConfigError(f"max_sources must be an integer >= 1, got {self.max_sources!r}")
        if not isinstance(self.log_interval_ns, int) or self.log_interval_ns < 0:
            raise ConfigError(f"log_interval_ns must be an integer >= 0, got {self.log_interval_ns!r}")
        if self.max_datagram is not None and (
            not isinstance(self.max_datagram, int) or self.max_datagram < HEADER_SIZE + CRC_SIZE
        ):
            raise ConfigError(f"max_datagram must be an integer >= 52, got {self.max_datagram!r}")
        try:
            ReplayWindow(self.replay_window)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


class Gate:
    """Admission control of one session at one peer (see the module docstring).

    `session_id` None accepts any session id until `bind_session` (a responder waiting for
    a HELLO). `members` maps every other peer id to its known address, or None to learn it
    from its first admitted datagram (trust on first use: without a key, whoever speaks
    first with a member's id is pinned; with a key, only a holder of the key). `dof` and
    `channels` (the channel ids this session uses), when given, are enforced on WAVE packets.
    """

    def __init__(
        self,
        session_id: int | None,
        local_peer: int,
        members: Mapping[int, Address | None],
        key: bytes | None,
        limits: GateLimits | None = None,
        *,
        dof: int | None = None,
        channels: Collection[int] | None = None,
    ) -> None:
        lim = GateLimits() if limits is None else limits
        if key is not None:
            check_key(key)
        if dof is not None and (not isinstance(dof, int) or not 1 <= dof <= MAX_DOF):
            raise ConfigError(f"dof must be 1..{MAX_DOF}, got {dof!r}")
        chan_set = None if channels is None else frozenset(int(c) for c in channels)
        if chan_set is not None and not all(0 <= c <= 0xFF for c in chan_set):
            raise ConfigError("channel ids must be 0..255")
        peers = {int(p): a for p, a in members.items() if p != local_peer}
        if not peers:
            raise ConfigError("a gate needs at least one member other than the local peer")
        self.limits = lim
        self._session = session_id
        self._local = local_peer
        self._key = key
        self._dof = dof
        self._channels = chan_set
        self._roam = lim.roam
        n_chan = None if chan_set is None else max(1, min(len(chan_set), MAX_CHANNELS))
        self._max = (
            lim.max_datagram
            if lim.max_datagram is not None
            # a STATE names at most the object and every member's device (ours included)
            else max_datagram_size(dof, n_chan, mac=key is not None, state_bodies=len(peers) + 2)
        )
        self._min = HEADER_SIZE + CRC_SIZE + (MAC_SIZE if key is not None else 0)
        self._addr_of: dict[int, Address | None] = dict(peers)
        self._pinned: dict[Address, int] = {a: p for p, a in peers.items() if a is not None}
        self._windows = {p: ReplayWindow(lim.replay_window) for p in peers}
        self._src_rate = lim.source_rate_hz / 1e9
        self._src_burst = float(lim.source_burst)
        self._glob_rate = lim.global_rate_hz / 1e9
        self._glob_burst = float(lim.global_burst)
        self._glob_tokens = self._glob_burst
        self._glob_last: int | None = None  # last refill (ns); None before the first use
        self._sources: OrderedDict[Address, list[float]] = OrderedDict()
        self._max_sources = lim.max_sources
        self._evicted = 0
        self._accepted = 0
        self._counts = dict.fromkeys(REASONS, 0)
        self._rejected = {r: Rejected(r) for r in REASONS}
        self._last_log: dict[str, int] = {}
        self._suppressed: dict[str, int] = {}
        self._log_interval = lim.log_interval_ns

    # ---------------------------------------------------------------- state
    @property
    def session_id(self) -> int | None:
        """The session this gate admits (None: any, until bound)."""
        return self._session

    @property
    def max_datagram(self) -> int:
        """Datagrams larger than this are refused unread."""
        return self._max

    @property
    def tracked_sources(self) -> int:
        """Source addresses with a token bucket (at most `limits.max_sources`)."""
        return len(self._sources)

    @property
    def evicted_sources(self) -> int:
        """Token buckets dropped to keep the table bounded."""
        return self._evicted

    def address_of(self, peer: int) -> Address | None:
        """The address a member is pinned to (None: not learned yet)."""
        return self._addr_of.get(peer)

    def bind_session(self, session_id: int) -> None:
        """Admit only `session_id` from now on (once agreed in the handshake)."""
        if self._session is not None and self._session != session_id:
            raise ConfigError(
                f"gate already bound to session {self._session:#x}, not {session_id:#x}"
            )
        self._session = session_id

    def counters(self) -> dict[str, int]:
        """Admitted datagrams ("accepted") and rejections by reason (every reason, zeros too)."""
        out = {"accepted": self._accepted}
        out.update(self._counts)
        return out

    # ---------------------------------------------------------------- admission
    def _reject(self, reason: str, addr: Address, now_ns: int) -> Rejected:
        self._counts[reason] += 1
        last = self._last_log.get(reason)
        if last is None or now_ns - last >= self._log_interval or now_ns < last:
            self._last_log[reason] = now_ns
            suppressed = self._suppressed.pop(reason, 0)
            log = _log.warning if reason in _AUTH_REASONS else _log.info
            log("datagram rejected", reason=reason, source=addr, suppressed=suppressed)
        else:
            self._suppressed[reason] = self._suppressed.get(reason, 0) + 1
        return self._rejected[reason]

    def admit(self, data: bytes, addr: Address, now_ns: int) -> Admitted | Rejected:
        """Judge one datagram received from `addr` at `now_ns` (the caller's monotonic clock)."""
        n = len(data)
        if n > self._max:
            return self._reject(RejectReason.OVERSIZE, addr, now_ns)
        # per-source token bucket (LRU-bounded table)
        sources = self._sources
        b = sources.get(addr)
        if b is None:
            if len(sources) >= self._max_sources:
                sources.popitem(last=False)
                self._evicted += 1
            b = [self._src_burst, now_ns]
            sources[addr] = b
        else:
            sources.move_to_end(addr)
            last = b[1]
            if now_ns > last:
                t = b[0] + (now_ns - last) * self._src_rate
                b[0] = t if t < self._src_burst else self._src_burst
                b[1] = now_ns
        if b[0] < 1.0:
            return self._reject(RejectReason.SOURCE_RATE, addr, now_ns)
        b[0] -= 1.0
        # shared bucket for everything that is not a pinned member
        if addr not in self._pinned:
            last_g = self._glob_last
            if last_g is None:
                self._glob_last = now_ns
            elif now_ns > last_g:
                t = self._glob_tokens + (now_ns - last_g) * self._glob_rate
                self._glob_tokens = t if t < self._glob_burst else self._glob_burst
                self._glob_last = now_ns
            if self._glob_tokens < 1.0:
                return self._reject(RejectReason.GLOBAL_RATE, addr, now_ns)
            self._glob_tokens -= 1.0
        # header peek: fixed bytes, no allocation of a packet
        if n < self._min:
            return self._reject(DecodeReason.TOO_SHORT, addr, now_ns)
        magic, version, _kind, _flags, length, session, sender, receiver, seq = _PEEK.unpack_from(
            data
        )
        if magic != MAGIC:
            return self._reject(DecodeReason.BAD_MAGIC, addr, now_ns)
        if version not in _SUPPORTED:
            return self._reject(DecodeReason.UNSUPPORTED_VERSION, addr, now_ns)
        if length != n:
            return self._reject(DecodeReason.LENGTH_MISMATCH, addr, now_ns)
        end = n - CRC_SIZE
        if zlib.crc32(memoryview(data)[:end]) != _CRC.unpack_from(data, end)[0]:
            # before the identity checks, so that noise is counted as noise
            return self._reject(DecodeReason.BAD_CHECKSUM, addr, now_ns)
        if self._session is not None and session != self._session:
            return self._reject(RejectReason.WRONG_SESSION, addr, now_ns)
        if receiver != self._local:
            return self._reject(RejectReason.WRONG_RECEIVER, addr, now_ns)
        window = self._windows.get(sender)
        if window is None:
            return self._reject(RejectReason.UNKNOWN_SENDER, addr, now_ns)
        pinned = self._addr_of[sender]
        if pinned is not None and pinned != addr and not self._roam:
            return self._reject(RejectReason.SOURCE_MISMATCH, addr, now_ns)
        verdict = window.check(seq)
        if verdict is not Verdict.ACCEPTED:
            return self._reject(_REPLAY[verdict], addr, now_ns)
        # the expensive part: MAC and full validation
        try:
            packet = decode(data, self._key)
        except DecodeError as exc:
            return self._reject(str(exc.reason), addr, now_ns)
        if isinstance(packet, WavePacket):
            if self._dof is not None and packet.dof != self._dof:
                return self._reject(RejectReason.WRONG_DOF, addr, now_ns)
            chans = self._channels
            if chans is not None:
                for ch in packet.channels:
                    if ch.channel not in chans:
                        return self._reject(RejectReason.UNEXPECTED_CHANNEL, addr, now_ns)
        elif isinstance(packet, StatePacket) and self._dof is not None and packet.dof != self._dof:
            return self._reject(RejectReason.WRONG_DOF, addr, now_ns)
        window.check_and_update(seq)
        if pinned != addr:
            self._pin(sender, pinned, addr, now_ns)
        self._accepted += 1
        return Admitted(packet)

    def _pin(self, peer: int, old: Address | None, addr: Address, now_ns: int) -> None:
        if old is not None:
            self._pinned.pop(old, None)
        self._addr_of[peer] = addr
        self._pinned[addr] = peer
        _log.info(
            "member address learned" if old is None else "member address moved",
            peer=peer, source=addr, previous=old, now_ns=now_ns,
        )  # fmt: skip


_REPLAY: Final = {
    Verdict.DUPLICATE: RejectReason.REPLAY_DUPLICATE,
    Verdict.TOO_OLD: RejectReason.REPLAY_TOO_OLD,
}
