"""Encoding rejects what the format cannot carry, naming the problem."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from wavepeer.core.samples import ChannelSample as C
from wavepeer.core.samples import WaveSample
from wavepeer.errors import ConfigError, EncodeError
from wavepeer.wire import (
    ByePacket,
    DeviceLink,
    HelloAckPacket,
    HelloPacket,
    Reconstruction,
    Scenario,
    Scheme,
    WavePacket,
    decode,
    encode,
)

CH = C(0, (0.1, 0.2), (0.3, 0.4), (0.5, 0.6))
WAVE = WavePacket(1, 0, 1, 0, 0, 0, 2, (CH,))
HELLO = HelloPacket(
    1, 0, 1, 0, 0, Scheme.REFERENCE, DeviceLink.BILATERAL, Reconstruction.HOLD,
    Scenario.CONTACT, 3, 4, 1000, 1000, bytes(32),
)  # fmt: skip
BYE = ByePacket(1, 0, 1, 0, 0, 1)


@pytest.mark.parametrize(
    ("packet", "match"),
    [
        (WAVE._replace(channels=(CH._replace(u=(float("nan"), 0.0)),)), "finite"),
        (WAVE._replace(channels=(CH._replace(U=(float("inf"), 0.0)),)), "finite"),
        (WAVE._replace(channels=(CH._replace(E=(0.1, -0.1)),)), "energy"),
        (WAVE._replace(channels=(CH._replace(u=(0.1,)),)), "dof=2"),
        (WAVE._replace(channels=(CH._replace(E=(0.1, 0.2, 0.3)),)), "dof=2"),
        (WAVE._replace(channels=(CH, CH)), "duplicate"),
        (WAVE._replace(channels=(CH._replace(channel=256),)), "channel id"),
        (WAVE._replace(channels=(CH._replace(channel=-1),)), "channel id"),
        (WAVE._replace(channels=tuple(CH._replace(channel=i) for i in range(17))), "at most 16"),
        (WAVE._replace(channels=(CH._replace(u=("a", 0.0)),)), "real"),
        (WAVE._replace(channels=(CH._replace(u=(10**400, 0.0)),)), "real scalars"),
        (WAVE._replace(dof=4), "dof"),
        (WAVE._replace(dof=0), "dof"),
        (WAVE._replace(sender=1), "differ"),
        (WAVE._replace(sender=70_000), "sender"),
        (WAVE._replace(receiver=-1), "receiver"),
        (WAVE._replace(session=2**64), "session"),
        (WAVE._replace(seq=-1), "seq"),
        (WAVE._replace(step=2**64), "step"),
        (WAVE._replace(timestamp_ns=1.5), "timestamp_ns"),
        (WAVE._replace(echo_seq=2**64), "echo_seq"),
        (WAVE._replace(echo_seq=3, hold_ns=2**32), "hold_ns"),
        (WAVE._replace(hold_ns=5), "echo_seq is None"),
        (HELLO._replace(scheme=7), "scheme"),
        (HELLO._replace(device_link=0), "device_link"),
        (HELLO._replace(reconstruction=True), "reconstruction"),
        (HELLO._replace(scenario=3), "scenario"),
        (HELLO._replace(dof=0), "dof"),
        (HELLO._replace(n_peers=1), "n_peers"),
        (HELLO._replace(control_rate_hz=0), "control_rate_hz"),
        (HELLO._replace(packet_rate_hz=1001), "packet_rate_hz"),
        (HELLO._replace(params_hash=bytes(31)), "params_hash"),
        (HELLO._replace(start_time_ns=-5), "start_time_ns"),
        (HELLO._replace(versions=()), "at least one"),
        (HELLO._replace(versions=(2,)), "must include"),
        (HELLO._replace(versions=(1, 1)), "ascending"),
        (HELLO._replace(versions=(1, 16)), "1..15"),
        (HELLO._replace(sender=1), "differ"),
        (HELLO._replace(seq=2**64), "seq"),
        (HelloAckPacket(*HELLO[:14], -1, 0), "hello_timestamp_ns"),
        (HelloAckPacket(*HELLO[:14], 0, 2**64), "hello_received_ns"),
        (BYE._replace(reason=0), "reason"),
        (BYE._replace(receiver=0), "differ"),
        (BYE._replace(session=-1), "session"),
    ],
)
def test_encode_rejects(packet: Any, match: str) -> None:
    with pytest.raises(EncodeError, match=match):
        encode(packet)


def test_encode_rejects_foreign_objects() -> None:
    with pytest.raises(EncodeError, match="not a wavepeer packet"):
        encode((1, 2, 3))  # type: ignore[arg-type]


@pytest.mark.parametrize("key", [b"", bytes(65)])
def test_bad_key_is_a_config_error(key: bytes) -> None:
    with pytest.raises(ConfigError):
        encode(WAVE, key)
    with pytest.raises(ConfigError):
        decode(encode(WAVE), key)


def test_from_sample_converts_numpy_scalars_to_floats() -> None:
    sample = WaveSample(
        0, 1, 5, 40, (C(2, (np.float64(0.5),), (np.float32(0.25),), (np.float64(1.0),)),)
    )
    pkt = WavePacket.from_sample(sample, session=9, timestamp_ns=123)
    assert pkt.dof == 1
    ch = pkt.channels[0]
    assert all(type(v) is float for v in (*ch.u, *ch.U, *ch.E))
    back = decode(encode(pkt))
    assert isinstance(back, WavePacket)
    assert back.sample == sample


def test_from_sample_rejects_batched_arrays() -> None:
    batch = np.zeros(4)
    sample = WaveSample(0, 1, 0, 0, (C(0, (batch,), (batch,), (batch,)),))
    with pytest.raises(EncodeError, match="real scalars"):
        WavePacket.from_sample(sample, session=1, timestamp_ns=0)


def test_from_sample_without_channels_needs_dof() -> None:
    sample = WaveSample(0, 1, 0, 0, ())
    with pytest.raises(EncodeError, match="dof"):
        WavePacket.from_sample(sample, session=1, timestamp_ns=0)
    pkt = WavePacket.from_sample(sample, session=1, timestamp_ns=0, dof=3)
    assert decode(encode(pkt)) == pkt


def test_large_finite_values_whose_sum_overflows_are_accepted() -> None:
    big = C(0, (1.7e308, 1.7e308), (1.7e308, 1.7e308), (1.7e308, 1.7e308))
    pkt = WAVE._replace(channels=(big,))
    assert decode(encode(pkt)) == pkt
