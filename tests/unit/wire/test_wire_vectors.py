"""Golden test vectors: the same hex as docs/PROTOCOL.md, both directions."""

from __future__ import annotations

import hashlib
import re
import struct
import zlib
from pathlib import Path

import pytest
from wire_raw import KEY

from wavepeer.core.samples import ChannelSample as C
from wavepeer.wire import (
    ByePacket,
    ByeReason,
    DeviceLink,
    HelloAckPacket,
    HelloPacket,
    Packet,
    Reconstruction,
    Scenario,
    Scheme,
    WavePacket,
    decode,
    encode,
)

SESSION = 0x0123456789ABCDEF
PARAMS_HASH = hashlib.blake2b(b"wavepeer test vector", digest_size=32).digest()

WAVE_1DOF = WavePacket(SESSION, 0, 1, 7, 1_000_000_000, 56, 1, (C(0, (0.5,), (0.25,), (0.125,)),))
WAVE_3DOF_MAC = WavePacket(
    SESSION, 1, 2, 1000, 2_000_000_000, 7813, 3,
    (
        C(0, (0.5, -0.5, 1.0), (0.25, -0.25, 2.0), (0.125, 0.125, 4.0)),
        C(1, (-1.5, 0.0, 0.75), (3.0, -3.0, 0.5), (1.0, 0.0, 0.5)),
        C(2, (2.0, -2.0, 0.0), (-0.125, 0.0, 8.0), (2.0, 2.0, 0.0)),
    ),
    echo_seq=998, hold_ns=1_250_000,
)  # fmt: skip
HELLO = HelloPacket(
    SESSION, 0, 1, 0, 3_000_000_000, Scheme.PROPOSED, DeviceLink.OBSERVER,
    Reconstruction.PASSIVE, Scenario.COOPERATIVE, 1, 2, 1000, 128, PARAMS_HASH,
    start_time_ns=3_500_000_000,
)  # fmt: skip
HELLO_ACK = HelloAckPacket(
    SESSION, 1, 0, 0, 7_000_123_456, Scheme.PROPOSED, DeviceLink.OBSERVER,
    Reconstruction.PASSIVE, Scenario.COOPERATIVE, 1, 2, 1000, 128, PARAMS_HASH,
    3_000_000_000, 7_000_100_000, start_time_ns=7_500_100_000, echo_seq=0, hold_ns=23_456,
)  # fmt: skip
BYE = ByePacket(
    SESSION, 0, 1, 12345, 9_000_000_000, ByeReason.NORMAL, echo_seq=12001, hold_ns=500_000
)

VECTORS: dict[str, tuple[Packet, bytes | None, str]] = {
    "wave-1dof-1ch": (
        WAVE_1DOF,
        None,
        "5750010100005700efcdab896745230100000100000000000700000000000000"
        "00ca9a3b00000000000000000000000038000000000000000101000000000000"
        "00e03f000000000000d03f000000000000c03f6c0eb9fe",
    ),
    "wave-3dof-3ch-mac": (
        WAVE_3DOF_MAC,
        KEY,
        "5750010103002901efcdab896745230101000200d0121300e803000000000000"
        "0094357700000000e603000000000000851e0000000000000303000000000000"
        "00e03f000000000000e0bf000000000000f03f000000000000d03f0000000000"
        "00d0bf0000000000000040000000000000c03f000000000000c03f0000000000"
        "00104001000000000000f8bf0000000000000000000000000000e83f00000000"
        "0000084000000000000008c0000000000000e03f000000000000f03f00000000"
        "00000000000000000000e03f02000000000000004000000000000000c0000000"
        "0000000000000000000000c0bf00000000000000000000000000002040000000"
        "000000004000000000000000400000000000000000997286678b0b9bb0894721"
        "891a17827b1ab4d21b",
    ),
    "hello": (
        HELLO,
        None,
        "5750010200006d00efcdab896745230100000100000000000000000000000000"
        "005ed0b2000000000000000000000000020002000102010201e8030000800000"
        "0032a4c625fa66d28b07d3ab5f0a06949685cc864f5ee8cab391ea7f69e62361"
        "0400c39dd00000000052401dac",
    ),
    "hello-ack": (
        HELLO_ACK,
        None,
        "5750010302007d00efcdab896745230101000000a05b00000000000000000000"
        "40683da1010000000000000000000000020002000102010201e8030000800000"
        "0032a4c625fa66d28b07d3ab5f0a06949685cc864f5ee8cab391ea7f69e62361"
        "04a0710abf01000000005ed0b200000000a00c3da101000000f477f23c",
    ),
    "bye": (
        BYE,
        None,
        "5750010402003500efcdab89674523010000010020a107003930000000000000"
        "001a711802000000e12e000000000000011fbeda3f",
    ),
}


@pytest.mark.parametrize("name", sorted(VECTORS))
def test_encode_matches_vector(name: str) -> None:
    packet, key, hexstr = VECTORS[name]
    assert encode(packet, key).hex() == hexstr


@pytest.mark.parametrize("name", sorted(VECTORS))
def test_decode_vector_gives_fields(name: str) -> None:
    packet, key, hexstr = VECTORS[name]
    decoded = decode(bytes.fromhex(hexstr), key)
    assert type(decoded) is type(packet)
    assert decoded == packet
    assert decoded._asdict() == packet._asdict()


def test_wave_1dof_vector_layout_by_hand() -> None:
    """Rebuild the first vector from the byte table alone (independent of the encoder)."""
    head = struct.pack("<2sBBHHQHHIQQQ", b"WP", 1, 1, 0, 87, SESSION, 0, 1, 0, 7, 1_000_000_000, 0)
    body = head + struct.pack("<QBB", 56, 1, 1) + struct.pack("<Bddd", 0, 0.5, 0.25, 0.125)
    datagram = body + struct.pack("<I", zlib.crc32(body))
    assert datagram.hex() == VECTORS["wave-1dof-1ch"][2]


def test_mac_vector_tag_is_blake2b_over_header_and_payload() -> None:
    raw = bytes.fromhex(VECTORS["wave-3dof-3ch-mac"][2])
    tag = hashlib.blake2b(raw[:-20], key=KEY, digest_size=16).digest()
    assert raw[-20:-4] == tag
    assert struct.unpack("<I", raw[-4:])[0] == zlib.crc32(raw[:-4])


def test_decoded_values_are_python_floats() -> None:
    pkt = decode(bytes.fromhex(VECTORS["wave-3dof-3ch-mac"][2]), KEY)
    assert isinstance(pkt, WavePacket)
    for ch in pkt.sample.channels:
        assert all(type(v) is float for v in (*ch.u, *ch.U, *ch.E))
        assert type(ch.u) is tuple


def test_vectors_in_protocol_doc_match() -> None:
    """docs/PROTOCOL.md must show exactly these vectors."""
    doc = Path(__file__).resolve().parents[3] / "docs" / "PROTOCOL.md"
    text = re.sub(r"\s+", "", doc.read_text())
    for name, (_, _, hexstr) in VECTORS.items():
        assert hexstr in text, name
    assert KEY.hex() in text
