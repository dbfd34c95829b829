"""The hostile-datagram generator: seeded, every class shaped as documented, and each one
refused by the admission gate under the reason the table promises."""

from __future__ import annotations

import pytest

from wavepeer.core.samples import ChannelSample
from wavepeer.errors import ConfigError
from wavepeer.security.blast import (
    SPOOFABLE,
    Blaster,
    BlastTarget,
    HostileKind,
    expected_reason,
)
from wavepeer.security.gate import Admitted, Gate, Rejected
from wavepeer.wire import WavePacket, decode, encode

KEY = bytes(range(32))
MEMBER = ("127.0.0.1", 9002)
TARGET = BlastTarget(session=1, receiver=1, members=(2,), dof=1, channels=(0, 1, 2))


def _genuine(seq: int) -> bytes:
    ch = tuple(ChannelSample(c, (0.1,), (0.2,), (0.3,)) for c in (0, 1, 2))
    return encode(WavePacket(1, 2, 1, seq, 1000 + seq, seq * 8, 1, ch), KEY)


def _gate_with_history(n: int = 200) -> tuple[Gate, list[bytes], int]:
    gate = Gate(1, 1, {2: MEMBER}, KEY, dof=1, channels=(0, 1, 2))
    caps = [_genuine(s) for s in range(1, n + 1)]
    t = 0
    for d in caps:
        t += 8_000_000
        assert isinstance(gate.admit(d, MEMBER, t), Admitted)
    return gate, caps, t


def test_same_seed_same_datagrams_other_seed_differs() -> None:
    a = [h.data for h in Blaster(TARGET, seed=3).batch(200)]
    b = [h.data for h in Blaster(TARGET, seed=3).batch(200)]
    c = [h.data for h in Blaster(TARGET, seed=4).batch(200)]
    assert a == b and a != c


def test_kinds_available_depend_on_key_and_captures() -> None:
    plain = set(Blaster(TARGET).kinds_available)
    assert HostileKind.NAN_KEYED not in plain and HostileKind.REPLAY not in plain
    full = set(Blaster(TARGET, key=KEY, captured=[_genuine(1)]).kinds_available)
    assert full == set(HostileKind)
    with pytest.raises(ConfigError):
        Blaster(TARGET, kinds=["replay"])
    with pytest.raises(ConfigError):
        Blaster(TARGET, kinds=["nonsense"])


@pytest.mark.parametrize("bad", [
    {"receiver": 2, "members": (2,)}, {"members": ()}, {"dof": 4}, {"channels": (1, 1)},
    {"channels": (300,)}, {"session": -1},
])
def test_bad_targets_are_refused(bad: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        BlastTarget(**bad)  # type: ignore[arg-type]


def test_every_kind_is_refused_with_its_documented_reason() -> None:
    gate, caps, t = _gate_with_history()
    bl = Blaster(TARGET, seed=1, key=KEY, captured=caps)
    port = 40000
    for kind in HostileKind:
        for _ in range(60):
            h = bl.make(kind)
            assert h.kind is kind and h.spoof == (kind in SPOOFABLE)
            t += 5_000_000  # slow enough for every token bucket
            port += 1
            r = gate.admit(h.data, ("127.0.0.1", port), t)
            assert isinstance(r, Rejected), kind
            assert r.reason in expected_reason(kind, spoofed=False), (kind, r.reason)
            if h.spoof:
                r2 = gate.admit(h.data, MEMBER, t + 1)
                assert isinstance(r2, Rejected), kind
                assert r2.reason in expected_reason(kind, spoofed=True), (kind, r2.reason)
    # the genuine stream still flows after all that
    assert isinstance(gate.admit(_genuine(len(caps) + 1), MEMBER, t + 10_000_000), Admitted)


def test_huge_values_are_finite_and_carry_a_wrong_mac_not_a_decode_error() -> None:
    bl = Blaster(TARGET, seed=2)
    h = bl.make("huge")
    from wavepeer.errors import DecodeError

    with pytest.raises(DecodeError) as exc:
        decode(h.data, KEY)
    assert str(exc.value.reason) == "bad_mac"


def test_nan_keyed_has_a_valid_mac_and_fails_only_on_the_value() -> None:
    bl = Blaster(TARGET, seed=2, key=KEY)
    from wavepeer.errors import DecodeError

    with pytest.raises(DecodeError) as exc:
        decode(bl.make("nan_keyed").data, KEY)
    assert str(exc.value.reason) == "non_finite"
    with pytest.raises(DecodeError) as exc:
        decode(bl.make("nan").data, None)  # forged MAC; without a key: unexpected
    assert str(exc.value.reason) == "unexpected_mac"


def test_mix_draws_every_kind_and_respects_weights() -> None:
    bl = Blaster(TARGET, seed=5, key=KEY, captured=[_genuine(1)])
    bl.batch(3000)
    assert all(c > 100 for c in bl.counts.values()), bl.counts
    only = Blaster(TARGET, seed=5, weights={k.value: 0.0 for k in HostileKind} | {"random": 1.0})
    assert {h.kind for h in only.batch(100)} == {HostileKind.RANDOM}


def test_sizes_stay_within_one_udp_datagram() -> None:
    bl = Blaster(TARGET, seed=9, key=KEY)
    assert max(len(h.data) for h in bl.batch(2000)) <= 1472
