"""Every DecodeReason is reachable, by a datagram crafted from the documented layout."""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Callable

import pytest
from wire_raw import KEY, hello_payload, raw_datagram, wave_payload

from wavepeer.errors import DecodeError
from wavepeer.wire import SUPPORTED_VERSIONS, DecodeReason, decode

WAVE, HELLO, HELLO_ACK, BYE = 1, 2, 3, 4
ONE_CH = wave_payload([(0, [0.5, 0.25, 0.125])], dof=1)


def _with_mac(kind: int, payload: bytes, key: bytes, *, flags: int = 1) -> bytes:
    """A datagram whose MAC is computed over header + payload with `key`."""
    unsigned = raw_datagram(kind, payload, flags=flags, mac=bytes(16))
    body = unsigned[: 48 + len(payload)]
    tag = hashlib.blake2b(body, key=key, digest_size=16).digest()
    return raw_datagram(kind, payload, flags=flags, mac=tag)


def _flip_crc(datagram: bytes) -> bytes:
    (crc,) = struct.unpack("<I", datagram[-4:])
    return datagram[:-4] + struct.pack("<I", crc ^ 1)


CASES: dict[DecodeReason, tuple[Callable[[], bytes], bytes | None]] = {
    DecodeReason.TOO_SHORT: (lambda: raw_datagram(WAVE, ONE_CH)[:51], None),
    DecodeReason.BAD_MAGIC: (lambda: raw_datagram(WAVE, ONE_CH, magic=b"WQ"), None),
    DecodeReason.UNSUPPORTED_VERSION: (lambda: raw_datagram(WAVE, ONE_CH, version=2), None),
    DecodeReason.LENGTH_MISMATCH: (lambda: raw_datagram(WAVE, ONE_CH, length=300), None),
    DecodeReason.BAD_CHECKSUM: (lambda: _flip_crc(raw_datagram(WAVE, ONE_CH)), None),
    DecodeReason.RESERVED_NONZERO: (lambda: raw_datagram(WAVE, ONE_CH, flags=0x0100), None),
    DecodeReason.UNEXPECTED_MAC: (lambda: _with_mac(WAVE, ONE_CH, KEY), None),
    DecodeReason.MISSING_MAC: (lambda: raw_datagram(WAVE, ONE_CH), KEY),
    DecodeReason.BAD_MAC: (lambda: _with_mac(WAVE, ONE_CH, b"another key"), KEY),
    DecodeReason.UNKNOWN_KIND: (lambda: raw_datagram(9, ONE_CH), None),
    DecodeReason.BAD_PEER_ID: (lambda: raw_datagram(WAVE, ONE_CH, sender=3, receiver=3), None),
    DecodeReason.PAYLOAD_SIZE: (lambda: raw_datagram(WAVE, ONE_CH + b"\0"), None),
    DecodeReason.BAD_DOF: (lambda: raw_datagram(WAVE, wave_payload([], dof=4)), None),
    DecodeReason.TOO_MANY_CHANNELS: (
        lambda: raw_datagram(WAVE, wave_payload([(i, [0.0] * 3) for i in range(17)], dof=1)),
        None,
    ),
    DecodeReason.DUPLICATE_CHANNEL: (
        lambda: raw_datagram(WAVE, wave_payload([(1, [0.0] * 3), (1, [0.0] * 3)], dof=1)),
        None,
    ),
    DecodeReason.NON_FINITE: (
        lambda: raw_datagram(WAVE, wave_payload([(0, [float("nan"), 0.0, 0.0])], dof=1)),
        None,
    ),
    DecodeReason.NEGATIVE_ENERGY: (
        lambda: raw_datagram(WAVE, wave_payload([(0, [0.0, 0.0, -1e-9])], dof=1)),
        None,
    ),
    DecodeReason.BAD_CODE: (lambda: raw_datagram(HELLO, hello_payload(scheme=3)), None),
    DecodeReason.BAD_VERSIONS: (lambda: raw_datagram(HELLO, hello_payload(versions=0b100)), None),
    DecodeReason.BAD_FIELD: (lambda: raw_datagram(HELLO, hello_payload(n_peers=1)), None),
}


def test_every_reason_has_a_case() -> None:
    assert set(CASES) == set(DecodeReason)


@pytest.mark.parametrize("reason", list(DecodeReason), ids=lambda r: r.value)
def test_reason_is_reachable(reason: DecodeReason) -> None:
    make, key = CASES[reason]
    with pytest.raises(DecodeError) as info:
        decode(make(), key)
    assert info.value.reason is reason
    assert str(info.value).startswith(reason.value)


def test_the_control_datagram_is_valid() -> None:
    """The base of the crafted cases decodes, so each case fails for its own reason only."""
    assert decode(raw_datagram(WAVE, ONE_CH)).channels[0].E == (0.125,)
    assert decode(_with_mac(WAVE, ONE_CH, KEY), KEY).seq == 0
    assert decode(raw_datagram(HELLO, hello_payload())).n_peers == 2
    assert decode(raw_datagram(BYE, b"\x01")).reason == 1


def test_unsupported_version_lists_the_spoken_versions() -> None:
    with pytest.raises(DecodeError) as info:
        decode(raw_datagram(WAVE, ONE_CH, version=7))
    assert str(list(SUPPORTED_VERSIONS)) in str(info.value)


@pytest.mark.parametrize(
    ("datagram", "reason"),
    [
        # echo fields are meaningful only with the ECHO flag
        (raw_datagram(WAVE, ONE_CH, echo_seq=5), DecodeReason.RESERVED_NONZERO),
        (raw_datagram(WAVE, ONE_CH, hold_ns=5), DecodeReason.RESERVED_NONZERO),
        # n_channels claims more records than the payload holds
        (raw_datagram(WAVE, wave_payload([(0, [0.0] * 3)], dof=1, n=2)), DecodeReason.PAYLOAD_SIZE),
        (raw_datagram(WAVE, b"\0" * 9), DecodeReason.PAYLOAD_SIZE),
        (raw_datagram(WAVE, wave_payload([], dof=0)), DecodeReason.BAD_DOF),
        (
            raw_datagram(WAVE, wave_payload([(0, [float("inf")] * 6)], dof=2)),
            DecodeReason.NON_FINITE,
        ),
        (raw_datagram(HELLO, hello_payload() + b"\0"), DecodeReason.PAYLOAD_SIZE),
        (raw_datagram(HELLO_ACK, hello_payload()), DecodeReason.PAYLOAD_SIZE),
        (raw_datagram(HELLO, hello_payload(versions=0b11)), DecodeReason.BAD_VERSIONS),
        (raw_datagram(HELLO, hello_payload(dof=0)), DecodeReason.BAD_DOF),
        (raw_datagram(HELLO, hello_payload(link=0)), DecodeReason.BAD_CODE),
        (raw_datagram(HELLO, hello_payload(recon=3)), DecodeReason.BAD_CODE),
        (raw_datagram(HELLO, hello_payload(scenario=9)), DecodeReason.BAD_CODE),
        (raw_datagram(HELLO, hello_payload(f_pkt=0)), DecodeReason.BAD_FIELD),
        (raw_datagram(HELLO, hello_payload(f_pkt=2000)), DecodeReason.BAD_FIELD),
        (raw_datagram(BYE, b"\x00"), DecodeReason.BAD_CODE),
        (raw_datagram(BYE, b"\x01\x00"), DecodeReason.PAYLOAD_SIZE),
        (raw_datagram(0, b""), DecodeReason.UNKNOWN_KIND),
    ],
    ids=lambda v: v.value if isinstance(v, DecodeReason) else "",
)
def test_more_rejections(datagram: bytes, reason: DecodeReason) -> None:
    with pytest.raises(DecodeError) as info:
        decode(datagram)
    assert info.value.reason is reason


def test_mac_flag_on_a_datagram_too_short_for_a_mac() -> None:
    with pytest.raises(DecodeError) as info:
        decode(raw_datagram(BYE, b"", flags=1), KEY)
    assert info.value.reason is DecodeReason.TOO_SHORT


def test_future_versions_in_hello_mask_are_accepted() -> None:
    pkt = decode(raw_datagram(HELLO, hello_payload(versions=0b1010_0010)))
    assert pkt.versions == (1, 5, 7)


def test_decode_accepts_bytearray_and_memoryview() -> None:
    raw = raw_datagram(WAVE, ONE_CH)
    assert decode(bytearray(raw)) == decode(memoryview(raw)) == decode(raw)
