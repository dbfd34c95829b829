"""A seeded generator of hostile datagrams, to check that a live peer survives them.

Pure: no socket, no clock. `Blaster(target, seed=...)` yields `Hostile(kind, data, spoof)`
items, one class at a time in a seeded random mix; the sender (`wavepeer blast`, the
tests, `benchmarks/bench_blast.py`) decides where each goes. `spoof` marks the classes
that only test something past the gate's source pinning when they arrive from a member's
own address (an attacker who can forge source addresses, e.g. on the same host as root,
or on the path); sent from any other port they count as `source_mismatch`.

The classes, and the gate reason each should produce at a peer whose members are pinned
and that runs with a key (`expected_reason`):

| kind | what | reason (other port) | reason (spoofed member address) |
|---|---|---|---|
| random | random bytes, random length | bad_magic / too_short | - |
| truncated | a well-formed packet cut short | length_mismatch / too_short | - |
| wrong_version | version byte 2..255, valid CRC | unsupported_version | - |
| bad_crc | one bit flipped | bad_checksum | - |
| oversize | longer than any valid datagram | oversize | - |
| wrong_session | valid CRC, another session id | wrong_session | - |
| wrong_receiver | addressed to another peer id | wrong_receiver | - |
| unknown_sender | a sender id that is not a member | unknown_sender | - |
| spoofed_id | a member's id, forged MAC | source_mismatch | bad_mac |
| no_mac | a member's id, valid CRC, no MAC | source_mismatch | missing_mac |
| nan | NaN waves, valid CRC, forged MAC | source_mismatch | bad_mac |
| huge | 1e300 waves, valid CRC, forged MAC | source_mismatch | bad_mac |
| replay | captured genuine datagrams, unchanged | source_mismatch | replay_duplicate / replay_too_old |
| nan_keyed | NaN waves under the real key (insider) | source_mismatch | non_finite |

`nan_keyed` exists only when the generator is given the key (an attacker would not have
it); `replay` only when given captured datagrams. A keyed "huge" packet is not generated:
it is a valid packet (finite values), which the gate must admit and the force clamp bound.
"""

from __future__ import annotations

import enum
import hashlib
import random
import struct
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Final, NamedTuple

from wavepeer.core.samples import ChannelSample
from wavepeer.errors import ConfigError
from wavepeer.security.gate import max_datagram_size
from wavepeer.wire import (
    CRC_SIZE,
    HEADER_SIZE,
    MAC_SIZE,
    MAX_CHANNELS,
    MAX_DOF,
    WavePacket,
    encode,
)

__all__ = [
    "BlastTarget",
    "Blaster",
    "Hostile",
    "HostileKind",
    "expected_reason",
]

_U64: Final = (1 << 64) - 1
_WAVE_FIXED: Final = 10
_NAN: Final = struct.pack("<d", float("nan"))
_MAX_UDP: Final = 1472  # one Ethernet-sized datagram: larger would fragment, still "oversize"


class HostileKind(enum.StrEnum):
    """The classes of hostile datagrams (stable labels, also used in reports)."""

    RANDOM = "random"
    TRUNCATED = "truncated"
    WRONG_VERSION = "wrong_version"
    BAD_CRC = "bad_crc"
    OVERSIZE = "oversize"
    WRONG_SESSION = "wrong_session"
    WRONG_RECEIVER = "wrong_receiver"
    UNKNOWN_SENDER = "unknown_sender"
    SPOOFED_ID = "spoofed_id"
    NO_MAC = "no_mac"
    NAN = "nan"
    HUGE = "huge"
    REPLAY = "replay"
    NAN_KEYED = "nan_keyed"


SPOOFABLE: Final = frozenset(
    {
        HostileKind.SPOOFED_ID,
        HostileKind.NO_MAC,
        HostileKind.NAN,
        HostileKind.HUGE,
        HostileKind.REPLAY,
        HostileKind.NAN_KEYED,
    }
)

_EXPECTED_PLAIN: Final[dict[HostileKind, frozenset[str]]] = {
    HostileKind.RANDOM: frozenset({"bad_magic", "too_short"}),
    HostileKind.TRUNCATED: frozenset({"length_mismatch", "too_short"}),
    HostileKind.WRONG_VERSION: frozenset({"unsupported_version"}),
    HostileKind.BAD_CRC: frozenset({"bad_checksum"}),
    HostileKind.OVERSIZE: frozenset({"oversize"}),
    HostileKind.WRONG_SESSION: frozenset({"wrong_session"}),
    HostileKind.WRONG_RECEIVER: frozenset({"wrong_receiver"}),
    HostileKind.UNKNOWN_SENDER: frozenset({"unknown_sender"}),
}
_EXPECTED_SPOOFED: Final[dict[HostileKind, frozenset[str]]] = {
    HostileKind.SPOOFED_ID: frozenset({"bad_mac"}),
    HostileKind.NO_MAC: frozenset({"missing_mac"}),
    HostileKind.NAN: frozenset({"bad_mac"}),
    HostileKind.HUGE: frozenset({"bad_mac"}),
    HostileKind.REPLAY: frozenset({"replay_duplicate", "replay_too_old"}),
    HostileKind.NAN_KEYED: frozenset({"non_finite"}),
}


def expected_reason(kind: HostileKind | str, *, spoofed: bool) -> frozenset[str]:
    """The gate reasons `kind` may be counted under at a keyed peer with pinned members.

    `spoofed`: the datagram arrived from the member's pinned address. The rate buckets
    (`source_rate`, `global_rate`) may take any datagram first and are not listed.
    """
    k = HostileKind(kind)
    if k in SPOOFABLE:
        return _EXPECTED_SPOOFED[k] if spoofed else frozenset({"source_mismatch"})
    return _EXPECTED_PLAIN[k]


@dataclass(frozen=True, slots=True)
class BlastTarget:
    """What the attacker knows (or guesses) about the session it attacks.

    Session ids and peer ids are small integers in practice (default session 1), so an
    off-path attacker can guess them; the gate must not rely on their secrecy.
    """

    session: int = 1
    receiver: int = 1  # the attacked peer's id
    members: tuple[int, ...] = (2,)  # the other members' ids (whose identity is forged)
    dof: int = 1
    channels: tuple[int, ...] = (0, 1, 2)
    keyed: bool = True  # the session runs with a key (sizes the "oversize" class)

    def __post_init__(self) -> None:
        if not 0 <= self.session <= _U64:
            raise ConfigError(f"session must be 0..2**64-1, got {self.session}")
        ids = (self.receiver, *self.members)
        if not self.members or not all(1 <= p <= 0xFFFF for p in ids):
            raise ConfigError("receiver and members must be peer ids 1..65535 (at least one member)")
        if self.receiver in self.members:
            raise ConfigError(f"the attacked peer {self.receiver} cannot be one of the members")
        if not 1 <= self.dof <= MAX_DOF:
            raise ConfigError(f"dof must be 1..{MAX_DOF}, got {self.dof}")
        if not 1 <= len(self.channels) <= MAX_CHANNELS or len(set(self.channels)) != len(self.channels):
            raise ConfigError(f"channels must be 1..{MAX_CHANNELS} distinct ids, got {self.channels}")
        if not all(0 <= c <= 0xFF for c in self.channels):
            raise ConfigError("channel ids must be 0..255")


class Hostile(NamedTuple):
    """One hostile datagram; `spoof`: send it from a member's address if the sender can."""

    kind: HostileKind
    data: bytes
    spoof: bool


def _reseal(body: bytes, key: bytes | None) -> bytes:
    """Append a MAC (keyed BLAKE2b-128, as the wire format) if `key`, then the CRC32."""
    if key is not None:
        body += hashlib.blake2b(body, key=key, digest_size=MAC_SIZE).digest()
    return body + struct.pack("<I", zlib.crc32(body))


@dataclass
class Blaster:
    """Seeded source of hostile datagrams against `target` (see the module docstring).

    `kinds` restricts the mix (default: every kind available: `nan_keyed` needs `key`,
    `replay` needs `captured`). `weights` biases it (default uniform).
    """

    target: BlastTarget
    seed: int = 0
    key: bytes | None = None
    captured: Sequence[bytes] = ()
    kinds: Sequence[HostileKind | str] | None = None
    weights: dict[str, float] | None = None
    counts: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)
        avail = [k for k in HostileKind
                 if (k is not HostileKind.NAN_KEYED or self.key is not None)
                 and (k is not HostileKind.REPLAY or self.captured)]
        if self.kinds is None:
            chosen = avail
        else:
            try:
                chosen = [HostileKind(k) for k in self.kinds]
            except ValueError as err:
                raise ConfigError(f"unknown hostile kind: {err}") from None
            missing = [k.value for k in chosen if k not in avail]
            if missing:
                raise ConfigError(f"kinds {missing} need {'a key' if 'nan_keyed' in missing else 'captured packets'}")
        if not chosen:
            raise ConfigError("no hostile kind selected")
        self._kinds = chosen
        w = self.weights or {}
        self._weights = [float(w.get(k.value, 1.0)) for k in chosen]
        if any(not x >= 0 for x in self._weights) or sum(self._weights) <= 0:
            raise ConfigError("weights must be >= 0 with a positive sum")
        self._fake_key = self._rng.randbytes(32)  # the attacker's own key: a wrong MAC
        self._seq = self._rng.randrange(1 << 40, 1 << 62)
        t = self.target
        self._max = max_datagram_size(t.dof, len(t.channels), mac=t.keyed)
        self.counts = dict.fromkeys((k.value for k in chosen), 0)
        self._captured = list(self.captured)

    @property
    def kinds_available(self) -> tuple[HostileKind, ...]:
        return tuple(self._kinds)

    # --------------------------------------------------------------- building blocks
    def _packet(self, *, sender: int | None = None, receiver: int | None = None,
                session: int | None = None, value: float = 0.01) -> WavePacket:
        t = self.target
        rng = self._rng
        self._seq += rng.randrange(1, 4)
        d = t.dof
        chans = tuple(
            ChannelSample(c, (value,) * d, (value * 10,) * d, (abs(value) * 100,) * d)
            for c in t.channels
        )
        return WavePacket(
            t.session if session is None else session,
            rng.choice(t.members) if sender is None else sender,
            t.receiver if receiver is None else receiver,
            self._seq,
            rng.randrange(1 << 50),
            rng.randrange(1 << 30),
            d,
            chans,
        )

    def _with_nan(self, pkt: WavePacket, key: bytes | None) -> bytes:
        data = encode(pkt, key)
        tail = CRC_SIZE + (MAC_SIZE if key is not None else 0)
        body = bytearray(data[: len(data) - tail])
        off = HEADER_SIZE + _WAVE_FIXED + 1  # channel 0, u[0]
        body[off : off + 8] = _NAN
        return _reseal(bytes(body), key)

    # --------------------------------------------------------------- the classes
    def make(self, kind: HostileKind | str) -> Hostile:
        """One datagram of `kind`."""
        k = HostileKind(kind)
        rng = self._rng
        t = self.target
        fake = self._fake_key
        if k is HostileKind.RANDOM:
            data = rng.randbytes(rng.randrange(0, self._max + 1))
            if data[:2] == b"WP":
                data = b"XX" + data[2:]
        elif k is HostileKind.TRUNCATED:
            full = encode(self._packet(), fake)
            data = full[: rng.randrange(0, len(full))]
        elif k is HostileKind.WRONG_VERSION:
            body = bytearray(encode(self._packet(), fake)[:-CRC_SIZE])
            body[2] = rng.randrange(2, 256)
            data = _reseal(bytes(body), None)
        elif k is HostileKind.BAD_CRC:
            flipped = bytearray(encode(self._packet(), fake))
            pos = rng.randrange(8, len(flipped))  # past magic, version, kind, flags, length
            flipped[pos] ^= 1 << rng.randrange(8)
            data = bytes(flipped)
        elif k is HostileKind.OVERSIZE:
            data = rng.randbytes(rng.randrange(self._max + 1, max(self._max + 2, _MAX_UDP + 1)))
        elif k is HostileKind.WRONG_SESSION:
            other = t.session ^ rng.randrange(1, 1 << 16)
            data = encode(self._packet(session=other), fake)
        elif k is HostileKind.WRONG_RECEIVER:
            taken = {t.receiver, *t.members}
            r = rng.randrange(1, 0xFFFF)
            while r in taken:
                r = rng.randrange(1, 0xFFFF)
            data = encode(self._packet(receiver=r), fake)
        elif k is HostileKind.UNKNOWN_SENDER:
            taken = {t.receiver, *t.members}
            s = rng.randrange(1, 0xFFFF)
            while s in taken:
                s = rng.randrange(1, 0xFFFF)
            data = encode(self._packet(sender=s), fake)
        elif k is HostileKind.SPOOFED_ID:
            data = encode(self._packet(value=rng.uniform(-5, 5)), fake)
        elif k is HostileKind.NO_MAC:
            data = encode(self._packet(value=rng.uniform(-5, 5)), None)
        elif k is HostileKind.NAN:
            data = self._with_nan(self._packet(), fake)
        elif k is HostileKind.HUGE:
            data = encode(self._packet(value=1e300), fake)
        elif k is HostileKind.REPLAY:
            data = self._captured[rng.randrange(len(self._captured))]
        else:  # NAN_KEYED
            data = self._with_nan(self._packet(), self.key)
        self.counts[k.value] = self.counts.get(k.value, 0) + 1
        return Hostile(k, data, k in SPOOFABLE)

    def next(self) -> Hostile:
        """One datagram of a kind drawn from the seeded mix."""
        k = self._rng.choices(self._kinds, self._weights)[0]
        return self.make(k)

    def batch(self, n: int) -> list[Hostile]:
        return [self.next() for _ in range(n)]

    def __iter__(self) -> Iterator[Hostile]:
        while True:
            yield self.next()
