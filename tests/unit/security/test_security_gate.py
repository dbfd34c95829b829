"""The admission gate: every rejection reason reachable, counted, bounded, rate-limited."""

from __future__ import annotations

import hashlib
import struct
import zlib

import pytest

from wavepeer.core.samples import ChannelSample
from wavepeer.errors import ConfigError
from wavepeer.security.gate import (
    REASONS,
    Admitted,
    Gate,
    GateLimits,
    Rejected,
    RejectReason,
    max_datagram_size,
)
from wavepeer.wire import (
    ByePacket,
    ByeReason,
    DeviceLink,
    HelloPacket,
    Reconstruction,
    Scenario,
    Scheme,
    WavePacket,
    decode,
    encode,
)

KEY = bytes(range(32))
SESSION = 0x0123456789ABCDEF
A2 = ("10.0.0.2", 9002)
A3 = ("10.0.0.3", 9003)
SEC = 1_000_000_000


def wave(seq: int, sender: int = 2, receiver: int = 1, *, session: int = SESSION, dof: int = 1,
         channels: tuple[int, ...] = (0, 1, 2), value: float = 0.5) -> WavePacket:
    chans = tuple(ChannelSample(c, (value,) * dof, (value,) * dof, (abs(value),) * dof) for c in channels)
    return WavePacket(session, sender, receiver, seq, 1000 + seq, 8 * seq, dof, chans)


def dgram(seq: int, key: bytes | None = KEY, **kw: object) -> bytes:
    return encode(wave(seq, **kw), key)  # type: ignore[arg-type]


def gate(key: bytes | None = KEY, limits: GateLimits | None = None, **kw: object) -> Gate:
    members = kw.pop("members", {2: None, 3: A3})
    return Gate(SESSION, 1, members, key, limits, **kw)  # type: ignore[arg-type]


def reason(result: Admitted | Rejected) -> str:
    assert isinstance(result, Rejected), result
    return result.reason


def test_genuine_packets_are_admitted_and_the_sender_pinned() -> None:
    g = gate(dof=1, channels=(0, 1, 2))
    for seq in range(5):
        r = g.admit(dgram(seq), A2, seq * 8_000_000)
        assert isinstance(r, Admitted) and r.packet == wave(seq)
    assert g.address_of(2) == A2
    assert g.counters()["accepted"] == 5
    assert sum(v for k, v in g.counters().items() if k != "accepted") == 0
    assert set(g.counters()) == {"accepted", *REASONS}


def test_every_gate_reason_is_reachable_and_counted() -> None:
    g = gate(dof=1, channels=(0, 1, 2))
    assert isinstance(g.admit(dgram(0), A2, 0), Admitted)
    t = 1
    cases: list[tuple[bytes, tuple[str, int], str]] = [
        (b"x" * (g.max_datagram + 1), A2, RejectReason.OVERSIZE),
        (dgram(1, session=SESSION + 1), A2, RejectReason.WRONG_SESSION),
        (dgram(1, receiver=3), A2, RejectReason.WRONG_RECEIVER),
        (dgram(1, sender=7), A2, RejectReason.UNKNOWN_SENDER),
        (dgram(1), ("10.9.9.9", 9002), RejectReason.SOURCE_MISMATCH),  # 2 is pinned to A2
        (dgram(1, sender=3), A2, RejectReason.SOURCE_MISMATCH),  # 3 was configured at A3
        (dgram(0), A2, RejectReason.REPLAY_DUPLICATE),
        (dgram(1, dof=2, channels=(0,)), A2, RejectReason.WRONG_DOF),
        (dgram(1, channels=(0, 5)), A2, RejectReason.UNEXPECTED_CHANNEL),
    ]
    for data, addr, want in cases:
        assert reason(g.admit(data, addr, t)) == want
        t += 1
    assert isinstance(g.admit(dgram(500), A2, t), Admitted)
    assert reason(g.admit(dgram(1), A2, t + 1)) == RejectReason.REPLAY_TOO_OLD
    c = g.counters()
    for _, _, want in cases:
        assert c[want] >= 1
    assert c[RejectReason.REPLAY_TOO_OLD] == 1 and c["accepted"] == 2
    assert c[RejectReason.SOURCE_MISMATCH] == 2


def test_mac_is_required_with_a_key_and_refused_without() -> None:
    g = gate()
    assert reason(g.admit(dgram(0, key=None), A2, 0)) == "missing_mac"
    assert reason(g.admit(dgram(0, key=b"\x07" * 32), A2, 1)) == "bad_mac"
    tampered = bytearray(dgram(0))
    tampered[24] ^= 1  # seq byte, CRC recomputed: only the MAC can tell
    tampered[-4:] = struct.pack("<I", zlib.crc32(bytes(tampered[:-4])))
    assert reason(g.admit(bytes(tampered), A2, 2)) == "bad_mac"
    assert g.address_of(2) is None  # nothing unauthenticated was learned
    assert isinstance(g.admit(dgram(0), A2, 3), Admitted)
    open_gate = gate(key=None)
    assert reason(open_gate.admit(dgram(0), A2, 0)) == "unexpected_mac"
    assert isinstance(open_gate.admit(dgram(0, key=None), A2, 1), Admitted)


def test_header_and_decoder_reasons() -> None:
    g = gate()
    good = dgram(0)
    assert reason(g.admit(good[:40], A2, 0)) == "too_short"
    assert reason(g.admit(b"XX" + good[2:], A2, 1)) == "bad_magic"
    assert reason(g.admit(good[:2] + b"\x09" + good[3:], A2, 2)) == "unsupported_version"
    assert reason(g.admit(good[:-1], A2, 3)) == "length_mismatch"
    flipped = bytearray(good)
    flipped[9] ^= 0x10  # a session byte: noise must count as noise, not as a stranger
    assert reason(g.admit(bytes(flipped), A2, 4)) == "bad_checksum"
    # a NaN with a valid MAC and CRC (only a key holder could send it): the decoder refuses it
    nan = bytearray(good)
    struct.pack_into("<d", nan, 48 + 10 + 1, float("nan"))
    body = bytes(nan[:-20])
    nan[-20:-4] = hashlib.blake2b(body, key=KEY, digest_size=16).digest()
    nan[-4:] = struct.pack("<I", zlib.crc32(bytes(nan[:-4])))
    assert reason(g.admit(bytes(nan), A2, 5)) == "non_finite"
    assert g.counters()["accepted"] == 0
    assert isinstance(g.admit(good, A2, 6), Admitted)  # none of it burnt the genuine seq


def test_hello_and_bye_pass_without_dof_checks() -> None:
    g = gate(dof=3, channels=(0,))
    hello = HelloPacket(SESSION, 2, 1, 0, 5, Scheme.PROPOSED, DeviceLink.OBSERVER,
                        Reconstruction.PASSIVE, Scenario.COOPERATIVE, 1, 2, 1000, 128, b"\0" * 32)
    assert isinstance(g.admit(encode(hello, KEY), A2, 0), Admitted)  # BYE-worthy, not droppable
    bye = ByePacket(SESSION, 2, 1, 1, 6, ByeReason.NORMAL)
    assert isinstance(g.admit(encode(bye, KEY), A2, 1), Admitted)


def test_source_rate_limit_refills_with_time() -> None:
    lim = GateLimits(source_rate_hz=100.0, source_burst=5.0)
    g = gate(limits=lim)
    results = [g.admit(dgram(s), A2, 0) for s in range(8)]
    assert [isinstance(r, Admitted) for r in results] == [True] * 5 + [False] * 3
    assert all(reason(r) == "source_rate" for r in results[5:])
    assert reason(g.admit(dgram(8), A2, 5_000_000)) == "source_rate"  # 0.5 token after 5 ms
    assert isinstance(g.admit(dgram(8), A2, 10_000_000), Admitted)  # 1 token after 10 ms
    assert isinstance(g.admit(dgram(9, sender=3), A3, 10_000_000), Admitted)  # another source: own bucket
    later = [g.admit(dgram(s), A2, SEC) for s in range(10, 20)]  # refilled, capped at the burst
    assert sum(isinstance(r, Admitted) for r in later) == 5
    assert g.counters()["source_rate"] == 4 + 5


def test_global_limit_caps_strangers_but_not_pinned_members() -> None:
    lim = GateLimits(global_rate_hz=10.0, global_burst=3.0)
    g = gate(limits=lim)
    strangers = [g.admit(dgram(0, sender=9), ("6.6.6.6", p), 0) for p in range(10)]
    assert [reason(r) for r in strangers] == ["unknown_sender"] * 3 + ["global_rate"] * 7
    # member 3 is pinned at A3: its traffic does not wait on the exhausted shared bucket
    assert all(isinstance(g.admit(dgram(s, sender=3), A3, 0), Admitted) for s in range(5))
    # member 2 is not learned yet, so it shares the strangers' bucket until it refills
    assert reason(g.admit(dgram(0), A2, 0)) == "global_rate"
    assert isinstance(g.admit(dgram(0), A2, SEC // 10), Admitted)
    assert all(isinstance(g.admit(dgram(s), A2, SEC // 10), Admitted) for s in range(1, 6))


def test_memory_is_bounded_under_a_flood_of_source_ports() -> None:
    g = gate(limits=GateLimits(max_sources=256))
    junk = dgram(0, sender=9)
    for i in range(100_000):
        g.admit(junk, ("6.6.6.6", i % 65536 + (i // 65536)), i * 1000)
    assert g.tracked_sources == 256
    assert g.evicted_sources == 100_000 - 256
    assert sum(g.counters().values()) == 100_000
    assert isinstance(g.admit(dgram(0), A2, 10**9), Admitted)  # the session still works


def test_roaming_moves_the_pin_only_with_an_authenticated_newer_packet() -> None:
    g = gate(limits=GateLimits(roam=True))
    assert isinstance(g.admit(dgram(0), A2, 0), Admitted)
    moved = ("10.0.0.99", 4000)
    assert reason(g.admit(dgram(0), moved, 1)) == "replay_duplicate"  # a replay cannot move it
    assert reason(g.admit(dgram(1, key=b"\x05" * 32), moved, 2)) == "bad_mac"
    assert g.address_of(2) == A2
    assert isinstance(g.admit(dgram(1), moved, 3), Admitted)
    assert g.address_of(2) == moved
    fixed = gate()
    fixed.admit(dgram(0), A2, 0)
    assert reason(fixed.admit(dgram(1), moved, 1)) == "source_mismatch"


def test_session_binding() -> None:
    g = Gate(None, 1, {2: None}, KEY)
    assert isinstance(g.admit(dgram(0, session=77), A2, 0), Admitted)
    g.bind_session(SESSION)
    assert reason(g.admit(dgram(1, session=77), A2, 1)) == "wrong_session"
    with pytest.raises(ConfigError):
        g.bind_session(SESSION + 1)


def test_size_cap_is_the_largest_valid_datagram() -> None:
    assert max_datagram_size() == 1246  # 16 channels of 3 DOF with a MAC (docs/PROTOCOL.md)
    assert max_datagram_size(mac=False) == 1230
    assert max_datagram_size(1, 1, mac=True) == 141  # a HELLO_ACK is larger than that wave
    assert max_datagram_size(1, 3, mac=False) == 137
    assert max_datagram_size(3, 3, mac=True) == 297
    g = gate(dof=3, channels=(0, 1, 2))
    assert g.max_datagram == 297
    assert isinstance(g.admit(dgram(0, dof=3), A2, 0), Admitted)
    big = dgram(1, dof=3, channels=(0, 1, 2, 3))
    assert len(decode(big, KEY).channels) == 4 and reason(g.admit(big, A2, 1)) == "oversize"


def test_logs_are_rate_limited(monkeypatch: pytest.MonkeyPatch) -> None:
    import wavepeer.security.gate as gate_mod

    lines: list[dict[str, object]] = []

    class Sink:
        def warning(self, event: str, **kw: object) -> None:
            lines.append({"event": event, **kw})

        info = warning

    monkeypatch.setattr(gate_mod, "_log", Sink())
    g = gate()
    for i in range(1000):
        g.admit(dgram(0, sender=9), A2, i * 1_000_000)  # 1000 rejections over 1 s
    g.admit(dgram(0, sender=9), A2, SEC)
    rejected = [x for x in lines if x["event"] == "datagram rejected"]
    assert len(rejected) == 2 and rejected[1]["suppressed"] == 999
    assert g.counters()["unknown_sender"] == 1001


def test_bad_configuration() -> None:
    with pytest.raises(ConfigError):
        Gate(SESSION, 1, {1: None}, KEY)  # nobody but ourselves
    with pytest.raises(ConfigError):
        Gate(SESSION, 1, {2: None}, b"short")
    with pytest.raises(ConfigError):
        Gate(SESSION, 1, {2: None}, KEY, dof=4)
    for bad in ({"source_rate_hz": 0.0}, {"global_burst": 0.5}, {"max_sources": 0},
                {"replay_window": 0}, {"max_datagram": 10}, {"source_rate_hz": float("nan")}):
        with pytest.raises(ConfigError):
            GateLimits(**bad)  # type: ignore[arg-type]
