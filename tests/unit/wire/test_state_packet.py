"""STATE (kind 5): the resynchronisation snapshot for a rejoining peer (docs/PROTOCOL.md)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest
from wire_raw import KEY, raw_datagram

from wavepeer.errors import DecodeError, EncodeError
from wavepeer.wire import MAX_STATE_BODIES, BodyState, DecodeReason, StatePacket, decode, encode

SESSION = 0x0123456789ABCDEF
STATE = StatePacket(SESSION, 1, 2, 42, 4_000_000_000, 1859, 1,
                    (BodyState(0, (0.125,), (-0.5,)), BodyState(1, (-0.25,), (0.0,))))
STATE_HEX = (
    "5750010500006200efcdab896745230101000200000000002a00000000000000"
    "00286bee00000000000000000000000043070000000000000102000000000000"
    "0000c03f000000000000e0bf0100000000000000d0bf00000000000000002ccd"
    "8c5b"
)


def _payload(step: int, dof: int, bodies: list[tuple[int, list[float]]]) -> bytes:
    """From the documented layout: step u64, dof u8, n u8, then (role u16, x, v f64s)."""
    out = struct.pack("<QBB", step, dof, len(bodies))
    for role, vals in bodies:
        out += struct.pack("<H" + "d" * len(vals), role, *vals)
    return out


def test_vector_both_ways() -> None:
    assert encode(STATE).hex() == STATE_HEX
    assert decode(bytes.fromhex(STATE_HEX)) == STATE


def test_vector_layout_by_hand() -> None:
    payload = _payload(1859, 1, [(0, [0.125, -0.5]), (1, [-0.25, 0.0])])
    raw = raw_datagram(5, payload, session=SESSION, sender=1, receiver=2, seq=42,
                       timestamp_ns=4_000_000_000)
    assert raw.hex() == STATE_HEX


@pytest.mark.parametrize("dof", [1, 2, 3])
def test_round_trip_with_mac_and_echo(dof: int) -> None:
    bodies = tuple(BodyState(r, tuple(0.1 * r + a for a in range(dof)), tuple(-0.5 * a for a in range(dof)))
                   for r in (0, 1, 2, 7))
    p = StatePacket(SESSION, 2, 1, 9, 5, 123_456, dof, bodies, echo_seq=3, hold_ns=77)
    data = encode(p, KEY)
    assert decode(data, KEY) == p
    assert encode(decode(data, KEY), KEY) == data


@pytest.mark.parametrize(("payload", "reason"), [
    (_payload(1, 4, []), DecodeReason.BAD_DOF),
    (_payload(1, 1, [(0, [0.0, 0.0])]) + b"\0", DecodeReason.PAYLOAD_SIZE),
    (b"\0" * 5, DecodeReason.PAYLOAD_SIZE),
    (_payload(1, 1, [(0, [float("nan"), 0.0])]), DecodeReason.NON_FINITE),
    (_payload(1, 1, [(1, [0.0, 0.0]), (1, [0.0, 0.0])]), DecodeReason.BAD_FIELD),
    (_payload(1, 1, [(2, [0.0, 0.0]), (1, [0.0, 0.0])]), DecodeReason.BAD_FIELD),
    (struct.pack("<QBB", 1, 1, MAX_STATE_BODIES + 1) + b"\0" * 18 * (MAX_STATE_BODIES + 1),
     DecodeReason.BAD_FIELD),
])
def test_bad_state_payloads_are_named(payload: bytes, reason: DecodeReason) -> None:
    with pytest.raises(DecodeError) as err:
        decode(raw_datagram(5, payload))
    assert err.value.reason == reason


@pytest.mark.parametrize("bad", [
    STATE._replace(dof=0),
    STATE._replace(sender=2),
    STATE._replace(step=-1),
    STATE._replace(bodies=(BodyState(1, (0.0,), (0.0,)), BodyState(0, (0.0,), (0.0,)))),
    STATE._replace(bodies=(BodyState(0, (0.0, 1.0), (0.0,)),)),
    STATE._replace(bodies=(BodyState(0, (float("inf"),), (0.0,)),)),
    STATE._replace(bodies=tuple(BodyState(r, (0.0,), (0.0,)) for r in range(MAX_STATE_BODIES + 1))),
])
def test_encode_refuses_what_the_format_cannot_carry(bad: StatePacket) -> None:
    with pytest.raises(EncodeError):
        encode(bad)


def test_vector_is_in_the_protocol_doc() -> None:
    doc = Path(__file__).resolve().parents[3] / "docs" / "PROTOCOL.md"
    assert STATE_HEX in re.sub(r"\s+", "", doc.read_text())
