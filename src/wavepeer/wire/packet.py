"""Wire format v1: versioned binary datagrams between wavepeer peers (see docs/PROTOCOL.md).

Pure sans-IO code: bytes in, packet objects out, and back. Nothing here reads a clock or
touches a socket; timestamps are arguments. Decoding is total: any input either becomes a
fully validated packet or raises `DecodeError` with a `DecodeReason`, so the transport can
count drops by reason instead of crashing on hostile or corrupted datagrams.

Packets are NamedTuples rather than frozen dataclasses: decode sits on the receive hot path
and building a 10-field frozen slotted dataclass costs ~1.1 us against ~0.13 us for a
NamedTuple built with `tuple.__new__` (measured on the project VM, CPython 3.11).
"""

from __future__ import annotations

import enum
import functools
import hashlib
import hmac
import json
import math
import operator
import struct
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Final, NamedTuple

from wavepeer.core.samples import ChannelSample, WaveSample
from wavepeer.errors import ConfigError, DecodeError, EncodeError

__all__ = [
    "CRC_SIZE",
    "HEADER_SIZE",
    "MAC_SIZE",
    "MAGIC",
    "MAX_CHANNELS",
    "MAX_DOF",
    "PARAMS_HASH_SIZE",
    "SUPPORTED_VERSIONS",
    "VERSION",
    "ByePacket",
    "ByeReason",
    "DecodeReason",
    "DeviceLink",
    "Flag",
    "HelloAckPacket",
    "HelloPacket",
    "Packet",
    "PacketKind",
    "Reconstruction",
    "Scenario",
    "Scheme",
    "WavePacket",
    "decode",
    "encode",
    "params_digest",
]

MAGIC: Final = b"WP"
VERSION: Final = 1
SUPPORTED_VERSIONS: Final[tuple[int, ...]] = (1,)
HEADER_SIZE: Final = 48
MAC_SIZE: Final = 16
CRC_SIZE: Final = 4
MAX_DOF: Final = 3
MAX_CHANNELS: Final = 16
PARAMS_HASH_SIZE: Final = 32
MAX_VERSION_IN_MASK: Final = 15  # versions are bits 1..15 of the u16 mask; bit 0 is reserved


class PacketKind(enum.IntEnum):
    """Byte 3 of every datagram."""

    WAVE = 1
    HELLO = 2
    HELLO_ACK = 3
    BYE = 4
    STATE = 5  # resynchronisation snapshot for a rejoining peer


class Flag(enum.IntFlag):
    """Bits of the u16 flags field; every other bit is reserved and must be zero."""

    MAC = 0x0001  # a 16-byte keyed BLAKE2b tag precedes the CRC
    ECHO = 0x0002  # echo_seq and hold_ns are meaningful (zero otherwise)


_F_MAC: Final = int(Flag.MAC)
_F_ECHO: Final = int(Flag.ECHO)
_KNOWN_FLAGS: Final = _F_MAC | _F_ECHO
_K_WAVE: Final = int(PacketKind.WAVE)
_K_HELLO: Final = int(PacketKind.HELLO)
_K_HELLO_ACK: Final = int(PacketKind.HELLO_ACK)
_K_BYE: Final = int(PacketKind.BYE)
_K_STATE: Final = int(PacketKind.STATE)
MAX_STATE_BODIES: Final = 64


class Scheme(enum.IntEnum):
    """Coupling scheme (physics contract, "Schemes")."""

    REFERENCE = 1
    PROPOSED = 2


class DeviceLink(enum.IntEnum):
    """Device side of a device-to-proxy wave link."""

    OBSERVER = 1
    BILATERAL = 2
    VELOCITY = 3


class Reconstruction(enum.IntEnum):
    """How a receiver turns held incoming waves into per-step values."""

    HOLD = 1
    PASSIVE = 2


class Scenario(enum.IntEnum):
    """What the session renders (paper Sec. 5, experiments I and II)."""

    COOPERATIVE = 1
    CONTACT = 2


class ByeReason(enum.IntEnum):
    """Why a peer ends or refuses a session."""

    NORMAL = 1  # the session is over
    UNSUPPORTED_VERSION = 2  # no protocol version in common
    CONFIG_MISMATCH = 3  # HELLO parameters (codes, rates, params hash) disagree
    TIMEOUT = 4  # the other side went silent
    ERROR = 5  # a local fault ended the session
    REFUSED = 6  # the sender is not an expected peer of this session


class DecodeReason(enum.StrEnum):
    """Why a datagram was rejected; the value is a stable label for drop counters."""

    TOO_SHORT = "too_short"  # shorter than the smallest valid datagram
    BAD_MAGIC = "bad_magic"  # does not start with b"WP"
    UNSUPPORTED_VERSION = "unsupported_version"  # version byte not spoken by this build
    LENGTH_MISMATCH = "length_mismatch"  # header length field != datagram length
    BAD_CHECKSUM = "bad_checksum"  # CRC32 does not match (corrupted in transit)
    RESERVED_NONZERO = "reserved_nonzero"  # reserved flag bits, or echo fields without ECHO
    UNEXPECTED_MAC = "unexpected_mac"  # MAC present but no key configured
    MISSING_MAC = "missing_mac"  # key configured but the datagram carries no MAC
    BAD_MAC = "bad_mac"  # MAC does not verify under the key
    UNKNOWN_KIND = "unknown_kind"  # kind byte not a PacketKind
    BAD_PEER_ID = "bad_peer_id"  # sender == receiver
    PAYLOAD_SIZE = "payload_size"  # payload length wrong for the kind / dof / channel count
    BAD_DOF = "bad_dof"  # dof outside 1..3
    TOO_MANY_CHANNELS = "too_many_channels"  # more than MAX_CHANNELS channels
    DUPLICATE_CHANNEL = "duplicate_channel"  # a channel id appears twice
    NON_FINITE = "non_finite"  # a float is NaN or infinite
    NEGATIVE_ENERGY = "negative_energy"  # a cumulative wave energy E < 0
    BAD_CODE = "bad_code"  # unknown scheme/device-link/reconstruction/scenario/bye code
    BAD_VERSIONS = "bad_versions"  # HELLO version mask empty, bit 0 set, or lacks own version
    BAD_FIELD = "bad_field"  # n_peers < 2, zero rate, packet rate above control rate


# --------------------------------------------------------------------------- packet types


class WavePacket(NamedTuple):
    """One WaveSample from `sender` to `receiver`, with the link's timing fields.

    `echo_seq` is the last sequence number received from `receiver` (None before the
    first one) and `hold_ns` how long the sender held it before this send; with its own
    send time of `echo_seq`, the receiver gets RTT = now - sent - hold_ns on its own clock.
    """

    session: int
    sender: int
    receiver: int
    seq: int
    timestamp_ns: int  # sender's own monotonic clock at send time
    step: int  # sender's control step index
    dof: int
    channels: tuple[ChannelSample, ...]
    echo_seq: int | None = None
    hold_ns: int = 0

    @property
    def sample(self) -> WaveSample:
        """The core payload (channels hold tuples of floats)."""
        return WaveSample(self.sender, self.receiver, self.seq, self.step, self.channels)

    @classmethod
    def from_sample(
        cls,
        sample: WaveSample,
        *,
        session: int,
        timestamp_ns: int,
        echo_seq: int | None = None,
        hold_ns: int = 0,
        dof: int | None = None,
    ) -> WavePacket:
        """Wrap a core WaveSample; per-axis values become Python floats.

        `dof` defaults to the length of the first channel's `u` (it is required when the
        sample has no channel).
        """
        chans = sample.channels
        if dof is None:
            if not chans:
                raise EncodeError("dof is required for a sample without channels")
            dof = len(chans[0].u)
        try:
            conv = tuple(
                ChannelSample(
                    c.channel,
                    tuple(float(x) for x in c.u),
                    tuple(float(x) for x in c.U),
                    tuple(float(x) for x in c.E),
                )
                for c in chans
            )
        except (TypeError, ValueError) as exc:
            raise EncodeError(f"per-axis values must be real scalars: {exc}") from None
        return cls(
            session,
            sample.sender,
            sample.receiver,
            sample.seq,
            timestamp_ns,
            sample.step,
            dof,
            conv,
            echo_seq,
            hold_ns,
        )


class HelloPacket(NamedTuple):
    """Session offer: what the sender speaks and will run, and when it proposes to start.

    The receiver compares every field with its own configuration and answers HELLO_ACK
    (agreement) or BYE (CONFIG_MISMATCH / UNSUPPORTED_VERSION / REFUSED).
    """

    session: int
    sender: int
    receiver: int
    seq: int
    timestamp_ns: int  # NTP t1: the sender's clock when this HELLO is sent
    scheme: Scheme
    device_link: DeviceLink
    reconstruction: Reconstruction
    scenario: Scenario
    dof: int
    n_peers: int
    control_rate_hz: int
    packet_rate_hz: int
    params_hash: bytes  # 32 bytes, see params_digest()
    start_time_ns: int = 0  # proposed common start, sender's clock; 0 = none proposed
    versions: tuple[int, ...] = SUPPORTED_VERSIONS  # ascending
    echo_seq: int | None = None
    hold_ns: int = 0


class HelloAckPacket(NamedTuple):
    """Session acceptance, carrying the responder's own configuration and NTP timestamps.

    With t1 = hello_timestamp_ns, t2 = hello_received_ns, t3 = timestamp_ns and t4 the
    initiator's receive time, offset = ((t2 - t1) + (t3 - t4)) / 2 and
    RTT = (t4 - t1) - (t3 - t2) (see wavepeer.wire.timing.ntp_estimate).
    """

    session: int
    sender: int
    receiver: int
    seq: int
    timestamp_ns: int  # NTP t3: the responder's clock when this ACK is sent
    scheme: Scheme
    device_link: DeviceLink
    reconstruction: Reconstruction
    scenario: Scenario
    dof: int
    n_peers: int
    control_rate_hz: int
    packet_rate_hz: int
    params_hash: bytes
    hello_timestamp_ns: int  # NTP t1, echoed from the HELLO header
    hello_received_ns: int  # NTP t2, responder's clock when the HELLO arrived
    start_time_ns: int = 0  # start time agreed, responder's clock; 0 = none
    versions: tuple[int, ...] = SUPPORTED_VERSIONS
    echo_seq: int | None = None
    hold_ns: int = 0


class ByePacket(NamedTuple):
    """End or refusal of a session."""

    session: int
    sender: int
    receiver: int
    seq: int
    timestamp_ns: int
    reason: ByeReason
    echo_seq: int | None = None
    hold_ns: int = 0


class BodyState(NamedTuple):
    """One body of a STATE snapshot: `role` 0 is the object copy, j >= 1 user j's device."""

    role: int
    x: tuple[float, ...]
    v: tuple[float, ...]


class StatePacket(NamedTuple):
    """What a running peer sends a restarted one so that it rejoins without a force step.

    The sender re-based its links to the receiver at its control step `step` and took the
    body states then; the receiver adopts them and re-bases its own links, and both ignore
    the other's waves from before `step` (see docs/RELIABILITY.md). `bodies` are in
    strictly ascending role order (one encoding per packet).
    """

    session: int
    sender: int
    receiver: int
    seq: int
    timestamp_ns: int
    step: int
    dof: int
    bodies: tuple[BodyState, ...]
    echo_seq: int | None = None
    hold_ns: int = 0


Packet = WavePacket | HelloPacket | HelloAckPacket | ByePacket | StatePacket

# --------------------------------------------------------------------------- layouts

# magic, version, kind, flags, length, session, sender, receiver, hold_ns, seq, ts, echo_seq
_HEADER: Final = struct.Struct("<2sBBHHQHHIQQQ")
assert _HEADER.size == HEADER_SIZE
_CRC: Final = struct.Struct("<I")
_WAVE_FIXED: Final = struct.Struct("<QBB")  # step, dof, n_channels
_WAVE_CH_OFFSET: Final = HEADER_SIZE + _WAVE_FIXED.size
# versions mask, n_peers, dof, scheme, device_link, reconstruction, scenario,
# control_rate_hz, packet_rate_hz, params_hash, start_time_ns
_HELLO: Final = struct.Struct("<HHBBBBBII32sQ")
_HELLO_ACK: Final = struct.Struct("<HHBBBBBII32sQQQ")  # + hello_timestamp_ns, hello_received_ns
_BYE: Final = struct.Struct("<B")
_STATE_FIXED: Final = struct.Struct("<QBB")  # step, dof, n_bodies


class _Layout(NamedTuple):
    """Precomputed access to the flat channel tuple (id, u*dof, U*dof, E*dof) * n."""

    struct: struct.Struct  # the channels alone
    full: struct.Struct  # header + fixed wave part + channels, for encode
    parts: Callable[[Sequence[Any]], tuple[Any, ...]]  # -> (id, u, U, E) * n, sliced in C
    energies: Callable[[Sequence[Any]], tuple[Any, ...]]  # -> every E value
    stride: int


def _layout(dof: int, n: int) -> _Layout:
    stride = 1 + 3 * dof
    s = struct.Struct("<" + ("B" + "d" * (3 * dof)) * n)
    full = struct.Struct(_HEADER.format + _WAVE_FIXED.format[1:] + s.format[1:])
    items: list[int | slice] = []
    e_idx: list[int] = []
    for b in range(0, n * stride, stride):
        e0 = b + 1 + 2 * dof
        items += [b, slice(b + 1, b + 1 + dof), slice(b + 1 + dof, e0), slice(e0, b + stride)]
        e_idx += range(e0, b + stride)
    if n == 0:
        return _Layout(s, full, lambda v: (), lambda v: (), stride)
    # itemgetter returns a bare item, not a 1-tuple, when given one index: use a slice then
    get_e = (
        operator.itemgetter(*e_idx)
        if len(e_idx) > 1
        else operator.itemgetter(slice(e_idx[0], e_idx[0] + 1))
    )
    return _Layout(s, full, operator.itemgetter(*items), get_e, stride)


# every (dof, n_channels) a packet may have
_LAYOUTS: Final[dict[tuple[int, int], _Layout]] = {
    (d, n): _layout(d, n) for d in range(1, MAX_DOF + 1) for n in range(MAX_CHANNELS + 1)
}
_HELLO_FULL: Final = struct.Struct(_HEADER.format + _HELLO.format[1:])
_HELLO_ACK_FULL: Final = struct.Struct(_HEADER.format + _HELLO_ACK.format[1:])
_BYE_FULL: Final = struct.Struct(_HEADER.format + _BYE.format[1:])

_SCHEMES: Final = {int(m): m for m in Scheme}
_LINKS: Final = {int(m): m for m in DeviceLink}
_RECONS: Final = {int(m): m for m in Reconstruction}
_SCENARIOS: Final = {int(m): m for m in Scenario}
_BYES: Final = {int(m): m for m in ByeReason}

_U16: Final = 0xFFFF
_U32: Final = 0xFFFF_FFFF
_U64: Final = 0xFFFF_FFFF_FFFF_FFFF

_tuple_new = tuple.__new__
_isfinite = math.isfinite
_make_channel = functools.partial(_tuple_new, ChannelSample)

# --------------------------------------------------------------------------- MAC


def _check_key(key: bytes) -> None:
    if not isinstance(key, bytes | bytearray) or not 1 <= len(key) <= 64:
        raise ConfigError("MAC key must be 1 to 64 bytes (BLAKE2b key size)")


@functools.lru_cache(maxsize=16)
def _keyed(key: bytes) -> Any:
    """A pre-keyed BLAKE2b object: copying it skips the key block (~25% cheaper per MAC)."""
    _check_key(key)
    return hashlib.blake2b(key=key, digest_size=MAC_SIZE)


def _mac(key: bytes, body: bytes) -> bytes:
    h = _keyed(bytes(key)).copy()
    h.update(body)
    digest: bytes = h.digest()
    return digest


# --------------------------------------------------------------------------- encode


def _flags_echo(echo_seq: int | None, hold_ns: int, key: bytes | None) -> tuple[int, int]:
    flags = 0 if key is None else _F_MAC
    if echo_seq is None:
        if hold_ns != 0:
            raise EncodeError("hold_ns must be 0 when echo_seq is None")
        return flags, 0
    return flags | _F_ECHO, echo_seq


def _check_int(name: str, value: object, lo: int, hi: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise EncodeError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")


def _check_common(p: Packet) -> None:
    """Explicit range checks, run only when struct packing failed, to name the field."""
    _check_int("session", p.session, 0, _U64)
    _check_int("sender", p.sender, 0, _U16)
    _check_int("receiver", p.receiver, 0, _U16)
    _check_int("seq", p.seq, 0, _U64)
    _check_int("timestamp_ns", p.timestamp_ns, 0, _U64)
    if p.echo_seq is not None:
        _check_int("echo_seq", p.echo_seq, 0, _U64)
    _check_int("hold_ns", p.hold_ns, 0, _U32)


def _finish(body: bytes, key: bytes | None) -> bytes:
    if key is not None:
        body += _mac(key, body)
    return body + _CRC.pack(zlib.crc32(body))


def _encode_wave(p: WavePacket, key: bytes | None) -> bytes:
    dof = p.dof
    if not isinstance(dof, int) or not 1 <= dof <= MAX_DOF:
        raise EncodeError(f"dof must be 1..{MAX_DOF}, got {dof!r}")
    chans = p.channels
    n = len(chans)
    if n > MAX_CHANNELS:
        raise EncodeError(f"at most {MAX_CHANNELS} channels per packet, got {n}")
    lay = _LAYOUTS[dof, n]
    flat: list[Any] = []
    try:
        for ch, u, uu, e in chans:
            if len(u) != dof or len(uu) != dof or len(e) != dof:
                raise EncodeError(
                    f"channel {ch!r}: u, U and E must each have dof={dof} entries, "
                    f"got {len(u)}, {len(uu)}, {len(e)}"
                )
            flat += (ch, *u, *uu, *e)
        finite = _isfinite(sum(flat)) or all(map(_isfinite, flat))
        e_min = min(lay.energies(flat), default=0.0)
        unique = len(set(flat[:: lay.stride])) == n
    except (TypeError, ValueError, OverflowError) as exc:
        raise EncodeError(f"channels must be ChannelSample of real scalars: {exc}") from None
    if not finite:
        raise EncodeError("per-axis values must be finite (no NaN or infinity)")
    if not e_min >= 0.0:
        raise EncodeError(f"cumulative wave energy E must be >= 0, got {e_min!r}")
    if not unique:
        raise EncodeError("duplicate channel id in packet")
    if p.sender == p.receiver:
        raise EncodeError("sender and receiver must differ")
    flags, echo = _flags_echo(p.echo_seq, p.hold_ns, key)
    s = lay.full
    length = s.size + CRC_SIZE + (0 if key is None else MAC_SIZE)
    try:
        body = s.pack(
            MAGIC, VERSION, _K_WAVE, flags, length, p.session, p.sender,
            p.receiver, p.hold_ns, p.seq, p.timestamp_ns, echo, p.step, dof, n, *flat,
        )  # fmt: skip
    except (struct.error, OverflowError, TypeError, ValueError) as exc:
        _check_common(p)
        _check_int("step", p.step, 0, _U64)
        for c in chans:
            _check_int("channel id", c.channel, 0, 0xFF)
        raise EncodeError(f"cannot encode wave packet: {exc}") from None
    return _finish(body, key)


def _versions_mask(versions: Iterable[int]) -> int:
    vs = tuple(versions)
    if not vs:
        raise EncodeError("versions must list at least one protocol version")
    mask = 0
    prev = 0
    for v in vs:
        if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= MAX_VERSION_IN_MASK:
            raise EncodeError(f"versions must be integers 1..{MAX_VERSION_IN_MASK}, got {v!r}")
        if v <= prev:
            raise EncodeError(f"versions must be strictly ascending, got {vs!r}")
        prev = v
        mask |= 1 << v
    if not mask & (1 << VERSION):
        raise EncodeError(f"versions {vs!r} must include the version this build frames ({VERSION})")
    return mask


def _check_code(name: str, value: object, table: Mapping[int, object]) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value not in table:
        raise EncodeError(f"{name} must be one of {sorted(table)}, got {value!r}")
    return value


def _encode_hello(p: HelloPacket | HelloAckPacket, key: bytes | None) -> bytes:
    mask = _versions_mask(p.versions)
    scheme = _check_code("scheme", p.scheme, _SCHEMES)
    link = _check_code("device_link", p.device_link, _LINKS)
    recon = _check_code("reconstruction", p.reconstruction, _RECONS)
    scen = _check_code("scenario", p.scenario, _SCENARIOS)
    _check_int("dof", p.dof, 1, MAX_DOF)
    _check_int("n_peers", p.n_peers, 2, _U16)
    _check_int("control_rate_hz", p.control_rate_hz, 1, _U32)
    _check_int("packet_rate_hz", p.packet_rate_hz, 1, p.control_rate_hz)
    _check_int("start_time_ns", p.start_time_ns, 0, _U64)
    h = p.params_hash
    if not isinstance(h, bytes) or len(h) != PARAMS_HASH_SIZE:
        raise EncodeError(f"params_hash must be {PARAMS_HASH_SIZE} bytes")
    if p.sender == p.receiver:
        raise EncodeError("sender and receiver must differ")
    flags, echo = _flags_echo(p.echo_seq, p.hold_ns, key)
    fields: list[Any] = [mask, p.n_peers, p.dof, scheme, link, recon, scen]
    fields += [p.control_rate_hz, p.packet_rate_hz, h, p.start_time_ns]
    if isinstance(p, HelloAckPacket):
        _check_int("hello_timestamp_ns", p.hello_timestamp_ns, 0, _U64)
        _check_int("hello_received_ns", p.hello_received_ns, 0, _U64)
        s, kind = _HELLO_ACK_FULL, PacketKind.HELLO_ACK
        fields += [p.hello_timestamp_ns, p.hello_received_ns]
    else:
        s, kind = _HELLO_FULL, PacketKind.HELLO
    length = s.size + CRC_SIZE + (0 if key is None else MAC_SIZE)
    try:
        body = s.pack(
            MAGIC, VERSION, kind, flags, length, p.session, p.sender, p.receiver,
            p.hold_ns, p.seq, p.timestamp_ns, echo, *fields,
        )  # fmt: skip
    except (struct.error, OverflowError, TypeError, ValueError) as exc:
        _check_common(p)
        raise EncodeError(f"cannot encode {kind.name} packet: {exc}") from None
    return _finish(body, key)


def _encode_bye(p: ByePacket, key: bytes | None) -> bytes:
    reason = _check_code("reason", p.reason, _BYES)
    if p.sender == p.receiver:
        raise EncodeError("sender and receiver must differ")
    flags, echo = _flags_echo(p.echo_seq, p.hold_ns, key)
    length = _BYE_FULL.size + CRC_SIZE + (0 if key is None else MAC_SIZE)
    try:
        body = _BYE_FULL.pack(
            MAGIC, VERSION, _K_BYE, flags, length, p.session, p.sender, p.receiver,
            p.hold_ns, p.seq, p.timestamp_ns, echo, reason,
        )  # fmt: skip
    except (struct.error, OverflowError, TypeError, ValueError) as exc:
        _check_common(p)
        raise EncodeError(f"cannot encode BYE packet: {exc}") from None
    return _finish(body, key)


def _state_body(dof: int) -> struct.Struct:
    return struct.Struct("<H" + "d" * (2 * dof))


def _encode_state(p: StatePacket, key: bytes | None) -> bytes:
    dof = p.dof
    if not isinstance(dof, int) or isinstance(dof, bool) or not 1 <= dof <= MAX_DOF:
        raise EncodeError(f"dof must be 1..{MAX_DOF}, got {dof!r}")
    if len(p.bodies) > MAX_STATE_BODIES:
        raise EncodeError(f"at most {MAX_STATE_BODIES} bodies per STATE, got {len(p.bodies)}")
    if p.sender == p.receiver:
        raise EncodeError("sender and receiver must differ")
    _check_int("step", p.step, 0, _U64)
    bs = _state_body(dof)
    parts: list[bytes] = []
    prev = -1
    for b in p.bodies:
        _check_int("role", b.role, 0, _U16)
        if b.role <= prev:
            raise EncodeError(f"STATE roles must be strictly ascending, got {b.role} after {prev}")
        prev = b.role
        if len(b.x) != dof or len(b.v) != dof:
            raise EncodeError(f"role {b.role}: x and v must each have dof={dof} entries")
        try:
            vals = [float(c) for c in (*b.x, *b.v)]
        except (TypeError, ValueError) as exc:
            raise EncodeError(f"body values must be real scalars: {exc}") from None
        if not all(map(_isfinite, vals)):
            raise EncodeError("body values must be finite (no NaN or infinity)")
        parts.append(bs.pack(b.role, *vals))
    flags, echo = _flags_echo(p.echo_seq, p.hold_ns, key)
    payload = _STATE_FIXED.size + bs.size * len(p.bodies)
    length = HEADER_SIZE + payload + CRC_SIZE + (0 if key is None else MAC_SIZE)
    try:
        head = _HEADER.pack(MAGIC, VERSION, _K_STATE, flags, length, p.session, p.sender,
                            p.receiver, p.hold_ns, p.seq, p.timestamp_ns, echo)
    except (struct.error, OverflowError, TypeError, ValueError) as exc:
        _check_common(p)
        raise EncodeError(f"cannot encode STATE packet: {exc}") from None
    body = head + _STATE_FIXED.pack(p.step, dof, len(p.bodies)) + b"".join(parts)
    return _finish(body, key)


def encode(packet: Packet, key: bytes | None = None) -> bytes:
    """Serialise a packet; with `key`, append a keyed BLAKE2b-128 MAC before the CRC.

    Raises EncodeError for anything the format cannot carry (non-finite or non-real values,
    negative energy, ids or counters out of range, per-axis lengths != dof, ...), and
    ConfigError for a key that is not 1..64 bytes.
    """
    if key is not None:
        _check_key(key)
    if isinstance(packet, WavePacket):
        return _encode_wave(packet, key)
    if isinstance(packet, HelloPacket | HelloAckPacket):
        return _encode_hello(packet, key)
    if isinstance(packet, ByePacket):
        return _encode_bye(packet, key)
    if isinstance(packet, StatePacket):
        return _encode_state(packet, key)
    raise EncodeError(f"not a wavepeer packet: {type(packet).__name__}")


# --------------------------------------------------------------------------- decode


def _decode_wave(data: bytes, end: int, common: tuple[Any, ...]) -> WavePacket:
    if end - HEADER_SIZE < _WAVE_FIXED.size:
        raise DecodeError(DecodeReason.PAYLOAD_SIZE, "wave payload shorter than its fixed part")
    step, dof, n = _WAVE_FIXED.unpack_from(data, HEADER_SIZE)
    if not 1 <= dof <= MAX_DOF:
        raise DecodeError(DecodeReason.BAD_DOF, f"dof {dof} not in 1..{MAX_DOF}")
    if n > MAX_CHANNELS:
        raise DecodeError(DecodeReason.TOO_MANY_CHANNELS, f"{n} > {MAX_CHANNELS}")
    lay = _LAYOUTS[dof, n]
    s = lay.struct
    if end - _WAVE_CH_OFFSET != s.size:
        raise DecodeError(
            DecodeReason.PAYLOAD_SIZE,
            f"{n} channels of dof {dof} need {s.size} bytes, got {end - _WAVE_CH_OFFSET}",
        )
    vals = s.unpack_from(data, _WAVE_CH_OFFSET)
    if not _isfinite(sum(vals)) and not all(map(_isfinite, vals)):
        raise DecodeError(DecodeReason.NON_FINITE, "NaN or infinity in a wave value")
    if n:
        parts = lay.parts(vals)
        ids = parts[::4]
        if len(set(ids)) != n:
            raise DecodeError(DecodeReason.DUPLICATE_CHANNEL, f"channel ids {ids}")
        if min(lay.energies(vals)) < 0.0:
            raise DecodeError(DecodeReason.NEGATIVE_ENERGY, "a cumulative energy E < 0")
        it = iter(parts)
        chans = tuple(map(_make_channel, zip(it, it, it, it, strict=True)))
    else:
        chans = ()
    session, sender, receiver, seq, ts, echo, hold = common
    pkt: WavePacket = _tuple_new(
        WavePacket, (session, sender, receiver, seq, ts, step, dof, chans, echo, hold)
    )
    return pkt


def _code(table: Mapping[int, Any], value: int, name: str) -> Any:
    m = table.get(value)
    if m is None:
        raise DecodeError(DecodeReason.BAD_CODE, f"{name} code {value}")
    return m


def _decode_hello(
    data: bytes, end: int, common: tuple[Any, ...], version: int, ack: bool
) -> HelloPacket | HelloAckPacket:
    s = _HELLO_ACK if ack else _HELLO
    if end - HEADER_SIZE != s.size:
        raise DecodeError(
            DecodeReason.PAYLOAD_SIZE,
            f"{'HELLO_ACK' if ack else 'HELLO'} payload is {s.size} bytes, got {end - HEADER_SIZE}",
        )
    f = s.unpack_from(data, HEADER_SIZE)
    mask, n_peers, dof, scheme, link, recon, scen, f_ctrl, f_pkt, phash, start = f[:11]
    if mask & 1 or not mask & (1 << version):
        raise DecodeError(
            DecodeReason.BAD_VERSIONS, f"mask {mask:#06x} must include {version}, not bit 0"
        )
    if not 1 <= dof <= MAX_DOF:
        raise DecodeError(DecodeReason.BAD_DOF, f"dof {dof} not in 1..{MAX_DOF}")
    scheme_m = _code(_SCHEMES, scheme, "scheme")
    link_m = _code(_LINKS, link, "device_link")
    recon_m = _code(_RECONS, recon, "reconstruction")
    scen_m = _code(_SCENARIOS, scen, "scenario")
    if n_peers < 2:
        raise DecodeError(DecodeReason.BAD_FIELD, f"n_peers {n_peers} < 2")
    if not 1 <= f_pkt <= f_ctrl:
        raise DecodeError(
            DecodeReason.BAD_FIELD, f"need 1 <= packet_rate_hz ({f_pkt}) <= control ({f_ctrl})"
        )
    versions = tuple(v for v in range(1, MAX_VERSION_IN_MASK + 1) if mask >> v & 1)
    session, sender, receiver, seq, ts, echo, hold = common
    head = (session, sender, receiver, seq, ts, scheme_m, link_m, recon_m, scen_m, dof, n_peers)
    if ack:
        return HelloAckPacket(
            *head, f_ctrl, f_pkt, phash, f[11], f[12], start, versions, echo, hold
        )
    return HelloPacket(*head, f_ctrl, f_pkt, phash, start, versions, echo, hold)


def _decode_bye(data: bytes, end: int, common: tuple[Any, ...]) -> ByePacket:
    if end - HEADER_SIZE != _BYE.size:
        raise DecodeError(
            DecodeReason.PAYLOAD_SIZE, f"BYE payload is 1 byte, got {end - HEADER_SIZE}"
        )
    reason = _code(_BYES, data[HEADER_SIZE], "bye reason")
    session, sender, receiver, seq, ts, echo, hold = common
    return ByePacket(session, sender, receiver, seq, ts, reason, echo, hold)


def _decode_state(data: bytes, end: int, common: tuple[Any, ...]) -> StatePacket:
    if end - HEADER_SIZE < _STATE_FIXED.size:
        raise DecodeError(DecodeReason.PAYLOAD_SIZE, "STATE payload shorter than its fixed part")
    step, dof, n = _STATE_FIXED.unpack_from(data, HEADER_SIZE)
    if not 1 <= dof <= MAX_DOF:
        raise DecodeError(DecodeReason.BAD_DOF, f"dof {dof} not in 1..{MAX_DOF}")
    if n > MAX_STATE_BODIES:
        raise DecodeError(DecodeReason.BAD_FIELD, f"{n} bodies > {MAX_STATE_BODIES}")
    bs = _state_body(dof)
    off = HEADER_SIZE + _STATE_FIXED.size
    if end - off != bs.size * n:
        raise DecodeError(DecodeReason.PAYLOAD_SIZE,
                          f"{n} bodies of dof {dof} need {bs.size * n} bytes, got {end - off}")
    bodies: list[BodyState] = []
    prev = -1
    for k in range(n):
        role, *vals = bs.unpack_from(data, off + k * bs.size)
        if not all(map(_isfinite, vals)):
            raise DecodeError(DecodeReason.NON_FINITE, "NaN or infinity in a body state")
        if role <= prev:
            raise DecodeError(DecodeReason.BAD_FIELD, f"STATE role {role} after {prev}")
        prev = role
        bodies.append(BodyState(role, tuple(vals[:dof]), tuple(vals[dof:])))
    session, sender, receiver, seq, ts, echo, hold = common
    return StatePacket(session, sender, receiver, seq, ts, step, dof, tuple(bodies), echo, hold)


_MIN_SIZE: Final = HEADER_SIZE + CRC_SIZE
_MIN_SIZE_MAC: Final = _MIN_SIZE + MAC_SIZE
_SUPPORTED_SET: Final = frozenset(SUPPORTED_VERSIONS)


def decode(data: bytes | bytearray | memoryview, key: bytes | None = None) -> Packet:
    """Parse and validate one datagram. Total: returns a packet or raises DecodeError.

    Checks run in this order, so each reason means what it says: size, magic, version,
    length field, CRC32 (corruption), flags, MAC (presence and validity: with `key`, only
    authenticated datagrams pass; without, a MAC'd datagram is rejected), then the payload.
    A bad `key` (not 1..64 bytes) is the caller's fault and raises ConfigError.
    """
    if key is not None:
        _check_key(key)
    if not isinstance(data, bytes):
        data = bytes(data)
    n = len(data)
    if n < _MIN_SIZE:
        raise DecodeError(DecodeReason.TOO_SHORT, f"{n} bytes < {_MIN_SIZE}")
    if data[:2] != MAGIC:
        raise DecodeError(DecodeReason.BAD_MAGIC, f"{data[:2]!r}")
    version = data[2]
    if version not in _SUPPORTED_SET:
        raise DecodeError(
            DecodeReason.UNSUPPORTED_VERSION,
            f"version {version}; this build speaks {list(SUPPORTED_VERSIONS)}",
        )
    (_, _, kind, flags, length, session, sender, receiver, hold, seq, ts, echo) = (
        _HEADER.unpack_from(data)
    )
    if length != n:
        raise DecodeError(DecodeReason.LENGTH_MISMATCH, f"length field {length}, datagram {n}")
    end = n - CRC_SIZE
    if zlib.crc32(data[:end]) != _CRC.unpack_from(data, end)[0]:
        raise DecodeError(DecodeReason.BAD_CHECKSUM)
    if flags & ~_KNOWN_FLAGS:
        raise DecodeError(DecodeReason.RESERVED_NONZERO, f"flags {flags:#06x}")
    if flags & _F_MAC:
        if key is None:
            raise DecodeError(DecodeReason.UNEXPECTED_MAC, "datagram has a MAC, no key set")
        if n < _MIN_SIZE_MAC:
            raise DecodeError(DecodeReason.TOO_SHORT, f"{n} bytes < {_MIN_SIZE_MAC} with MAC")
        end -= MAC_SIZE
        if not hmac.compare_digest(_mac(key, data[:end]), data[end : end + MAC_SIZE]):
            raise DecodeError(DecodeReason.BAD_MAC)
    elif key is not None:
        raise DecodeError(DecodeReason.MISSING_MAC, "key set, datagram has no MAC")
    if flags & _F_ECHO:
        echo_seq: int | None = echo
    elif echo or hold:
        raise DecodeError(DecodeReason.RESERVED_NONZERO, "echo fields set without ECHO flag")
    else:
        echo_seq = None
    if sender == receiver:
        raise DecodeError(DecodeReason.BAD_PEER_ID, f"sender == receiver == {sender}")
    common = (session, sender, receiver, seq, ts, echo_seq, hold)
    if kind == _K_WAVE:
        return _decode_wave(data, end, common)
    if kind == _K_HELLO:
        return _decode_hello(data, end, common, version, ack=False)
    if kind == _K_HELLO_ACK:
        return _decode_hello(data, end, common, version, ack=True)
    if kind == _K_BYE:
        return _decode_bye(data, end, common)
    if kind == _K_STATE:
        return _decode_state(data, end, common)
    raise DecodeError(DecodeReason.UNKNOWN_KIND, f"kind {kind}")


# --------------------------------------------------------------------------- params hash


def params_digest(params: Mapping[str, Any]) -> bytes:
    """32-byte BLAKE2b of a canonical JSON form of `params`, for HELLO's params_hash.

    Two peers agree on the physics iff their digests match; keys are sorted and floats use
    their shortest repr, so equal values always hash equally. Non-finite floats and values
    JSON cannot represent raise ConfigError.
    """
    try:
        text = json.dumps(params, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"parameters cannot be hashed canonically: {exc}") from None
    return hashlib.blake2b(text.encode(), digest_size=PARAMS_HASH_SIZE).digest()
