"""Hypothesis strategies for valid wire packets (shared by the wire property tests)."""

from __future__ import annotations

from hypothesis import strategies as st

from wavepeer.core.samples import ChannelSample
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
)

U16 = st.integers(0, 2**16 - 1)
U32 = st.integers(0, 2**32 - 1)
U64 = st.integers(0, 2**64 - 1)
REAL = st.floats(allow_nan=False, allow_infinity=False)
ENERGY = st.floats(min_value=0.0, allow_nan=False, allow_infinity=False)


@st.composite
def peers(draw: st.DrawFn) -> tuple[int, int]:
    sender = draw(U16)
    receiver = draw(U16.filter(lambda r: r != sender))
    return sender, receiver


@st.composite
def echoes(draw: st.DrawFn) -> tuple[int | None, int]:
    if draw(st.booleans()):
        return draw(U64), draw(U32)
    return None, 0


@st.composite
def wave_packets(draw: st.DrawFn) -> WavePacket:
    dof = draw(st.integers(1, 3))
    ids = draw(st.lists(st.integers(0, 255), max_size=16, unique=True))
    axis = st.tuples(*[REAL] * dof)
    channels = tuple(
        ChannelSample(cid, draw(axis), draw(axis), draw(st.tuples(*[ENERGY] * dof))) for cid in ids
    )
    sender, receiver = draw(peers())
    echo, hold = draw(echoes())
    return WavePacket(
        draw(U64), sender, receiver, draw(U64), draw(U64), draw(U64), dof, channels, echo, hold
    )


@st.composite
def hello_packets(draw: st.DrawFn, ack: bool = False) -> HelloPacket | HelloAckPacket:
    extra = draw(st.lists(st.integers(2, 15), unique=True))
    versions = tuple(sorted({1, *extra}))
    f_ctrl = draw(st.integers(1, 2**32 - 1))
    f_pkt = draw(st.integers(1, f_ctrl))
    sender, receiver = draw(peers())
    echo, hold = draw(echoes())
    head = (
        draw(U64),
        sender,
        receiver,
        draw(U64),
        draw(U64),
        draw(st.sampled_from(Scheme)),
        draw(st.sampled_from(DeviceLink)),
        draw(st.sampled_from(Reconstruction)),
        draw(st.sampled_from(Scenario)),
        draw(st.integers(1, 3)),
        draw(st.integers(2, 2**16 - 1)),
        f_ctrl,
        f_pkt,
        draw(st.binary(min_size=32, max_size=32)),
    )
    if ack:
        return HelloAckPacket(*head, draw(U64), draw(U64), draw(U64), versions, echo, hold)
    return HelloPacket(*head, draw(U64), versions, echo, hold)


@st.composite
def bye_packets(draw: st.DrawFn) -> ByePacket:
    sender, receiver = draw(peers())
    echo, hold = draw(echoes())
    return ByePacket(
        draw(U64), sender, receiver, draw(U64), draw(U64), draw(st.sampled_from(ByeReason)),
        echo, hold,
    )  # fmt: skip


def packets() -> st.SearchStrategy[Packet]:
    return st.one_of(wave_packets(), hello_packets(), hello_packets(ack=True), bye_packets())


KEYS = st.one_of(st.none(), st.binary(min_size=1, max_size=64))
