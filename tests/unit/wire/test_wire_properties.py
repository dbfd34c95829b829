"""Property tests: round trips, totality of decode, and corruption always detected."""

from __future__ import annotations

import struct
import zlib

from hypothesis import given, settings
from hypothesis import strategies as st
from wire_raw import raw_datagram
from wire_strategies import KEYS, packets, wave_packets

from wavepeer.errors import DecodeError
from wavepeer.wire import DecodeReason, Packet, WavePacket, decode, encode

PROPS = settings(max_examples=300, deadline=None)


@PROPS
@given(packets(), KEYS)
def test_round_trip(packet: Packet, key: bytes | None) -> None:
    raw = encode(packet, key)
    back = decode(raw, key)
    assert type(back) is type(packet)
    assert back == packet
    assert encode(back, key) == raw


@PROPS
@given(wave_packets())
def test_wave_sample_conversion_round_trip(packet: WavePacket) -> None:
    back = decode(encode(packet))
    assert isinstance(back, WavePacket)
    sample = back.sample
    assert (sample.sender, sample.receiver, sample.seq, sample.step) == (
        packet.sender, packet.receiver, packet.seq, packet.step,
    )  # fmt: skip
    again = WavePacket.from_sample(
        sample,
        session=packet.session,
        timestamp_ns=packet.timestamp_ns,
        echo_seq=packet.echo_seq,
        hold_ns=packet.hold_ns,
        dof=packet.dof,
    )
    assert again == packet


@PROPS
@given(st.binary(max_size=512), KEYS)
def test_arbitrary_bytes_only_raise_decode_error(data: bytes, key: bytes | None) -> None:
    try:
        decode(data, key)
    except DecodeError as exc:
        assert isinstance(exc.reason, DecodeReason)


@PROPS
@given(
    st.integers(0, 6),
    st.integers(0, 2**16 - 1),
    st.binary(max_size=400),
    st.integers(0, 3),
    st.integers(0, 3),
)
def test_valid_crc_random_payload_decodes_canonically_or_raises(
    kind: int, flags: int, payload: bytes, sender: int, receiver: int
) -> None:
    """Past the CRC, any payload either decodes to a packet that re-encodes to the very same
    bytes (the format has one encoding per packet) or raises DecodeError."""
    raw = raw_datagram(kind, payload, flags=flags & 0x3, sender=sender, receiver=receiver)
    try:
        pkt = decode(raw)
    except DecodeError as exc:
        assert isinstance(exc.reason, DecodeReason)
        return
    assert encode(pkt) == raw


@PROPS
@given(packets(), KEYS, st.data())
def test_any_single_bit_flip_is_detected(
    packet: Packet, key: bytes | None, data: st.DataObject
) -> None:
    raw = encode(packet, key)
    bit = data.draw(st.integers(0, 8 * len(raw) - 1))
    flipped = bytearray(raw)
    flipped[bit // 8] ^= 1 << (bit % 8)
    try:
        decode(bytes(flipped), key)
    except DecodeError:
        return
    raise AssertionError(f"bit {bit} flip not detected")


@PROPS
@given(packets(), KEYS, st.data())
def test_truncation_and_extension_are_detected(
    packet: Packet, key: bytes | None, data: st.DataObject
) -> None:
    raw = encode(packet, key)
    cut = data.draw(st.integers(0, len(raw) - 1))
    tail = data.draw(st.binary(min_size=1, max_size=16))
    for bad in (raw[:cut], raw + tail):
        try:
            decode(bad, key)
        except DecodeError:
            continue
        raise AssertionError(f"{len(bad)}-byte datagram from a {len(raw)}-byte one accepted")


@PROPS
@given(packets(), st.binary(min_size=1, max_size=64), st.integers(0, 15), st.integers(0, 255))
def test_forged_mac_is_rejected_even_with_a_fixed_crc(
    packet: Packet, key: bytes, index: int, xor: int
) -> None:
    """An attacker can recompute the CRC; without the key it cannot make a valid MAC."""
    raw = bytearray(encode(packet, key))
    raw[-20 + index] ^= xor or 1
    body = bytes(raw[:-4])
    forged = body + struct.pack("<I", zlib.crc32(body))
    try:
        decode(forged, key)
    except DecodeError as exc:
        assert exc.reason is DecodeReason.BAD_MAC
        return
    raise AssertionError("forged MAC accepted")


@PROPS
@given(packets(), st.binary(min_size=1, max_size=64), st.binary(min_size=1, max_size=64))
def test_wrong_key_is_rejected(packet: Packet, key: bytes, other: bytes) -> None:
    if key == other:
        return
    try:
        decode(encode(packet, key), other)
    except DecodeError as exc:
        assert exc.reason is DecodeReason.BAD_MAC
        return
    raise AssertionError("wrong key accepted")
