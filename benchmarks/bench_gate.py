"""Cost of the admission gate per datagram: each rejection class and accepted packets,
with and without a key, beside a bare `wire.decode` of the same datagram.

Each figure is the median over `--repeat` runs of the mean cost per datagram over `--number`
datagrams (a fresh gate per run, so accepted packets always carry new sequence numbers), all
measured side by side in one process. 3 channels x 3 DOF wave packets (281 / 297 bytes).

    .venv/bin/python benchmarks/bench_gate.py [--repeat 7] [--number 20000] [--json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import statistics
import struct
import sys
import time
import zlib
from collections.abc import Callable

import structlog

from wavepeer.core.samples import ChannelSample
from wavepeer.security.gate import Admitted, Gate, GateLimits, Rejected
from wavepeer.wire import WavePacket, decode, encode

KEY = bytes(range(32))
SESSION = 0xC0FFEE
PEER = ("10.0.0.2", 9002)
OPEN = GateLimits(source_rate_hz=1e12, source_burst=1e12, global_rate_hz=1e12, global_burst=1e12)


def packet(seq: int, n_channels: int = 3, **kw: int) -> WavePacket:
    chans = tuple(
        ChannelSample(c, tuple(0.0123 * (c + a + 1) for a in range(3)),
                      tuple(-0.000456 * (c + a + 2) for a in range(3)),
                      tuple(1.5e-4 * (c + 1) + a * 1e-6 for a in range(3)))
        for c in range(n_channels)
    )  # fmt: skip
    fields = {"session": SESSION, "sender": 2, "receiver": 1, **kw}
    return WavePacket(fields["session"], fields["sender"], fields["receiver"], seq, 10**9 + seq,
                      8 * seq, 3, chans)  # fmt: skip


def _resign(data: bytearray, key: bytes | None) -> bytes:
    if key is not None:
        data[-20:-4] = hashlib.blake2b(bytes(data[:-20]), key=key, digest_size=16).digest()
    data[-4:] = struct.pack("<I", zlib.crc32(bytes(data[:-4])))
    return bytes(data)


def cases(key: bytes | None) -> dict[str, tuple[Callable[[], Gate], list[bytes], tuple[str, int], str]]:
    """name -> (gate factory, datagrams, source, expected outcome)."""
    n = ARGS.number
    members = {2: None, 3: ("10.0.0.3", 9003)}

    def mk(limits: GateLimits = OPEN) -> Callable[[], Gate]:
        def make() -> Gate:
            g = Gate(SESSION, 1, members, key, limits, dof=3, channels=(0, 1, 2))
            g.admit(encode(packet(0), key), PEER, 0)  # pin the peer, take seq 0
            return g
        return make

    fresh = [encode(packet(s), key) for s in range(1, n + 1)]
    one = encode(packet(1), key)
    nan = bytearray(one)
    struct.pack_into("<d", nan, 48 + 10 + 1, float("nan"))
    flipped = bytearray(one)
    flipped[100] ^= 4
    out = {
        "accepted": (mk(), fresh, PEER, "accepted"),
        "oversize": (mk(), [b"\0" * 2000], PEER, "oversize"),
        "source_rate": (mk(GateLimits(source_rate_hz=1.0, source_burst=1.0)), [one], PEER, "source_rate"),
        "global_rate": (mk(GateLimits(source_rate_hz=1e12, source_burst=1e12, global_rate_hz=1.0,
                                      global_burst=1.0)), [one], ("6.6.6.6", 1), "global_rate"),
        "bad_magic": (mk(), [b"XX" + one[2:]], PEER, "bad_magic"),
        "bad_checksum": (mk(), [bytes(flipped)], PEER, "bad_checksum"),
        "wrong_session": (mk(), [encode(packet(1, session=7), key)], PEER, "wrong_session"),
        "unknown_sender": (mk(), [encode(packet(1, sender=9), key)], PEER, "unknown_sender"),
        "source_mismatch": (mk(), [one], ("6.6.6.6", 1), "source_mismatch"),
        "replay_duplicate": (mk(), [encode(packet(0), key)], PEER, "replay_duplicate"),
        "non_finite": (mk(), [_resign(nan, key)], PEER, "non_finite"),
    }
    if key is None:
        # 2 channels: a full-size MAC'd datagram is already refused as oversize without a key
        out["unexpected_mac"] = (mk(), [encode(packet(1, 2), b"\1" * 32)], PEER, "unexpected_mac")
    else:
        out["bad_mac"] = (mk(), [encode(packet(1), b"\1" * 32)], PEER, "bad_mac")
        out["missing_mac"] = (mk(), [encode(packet(1))], PEER, "missing_mac")
    return out


def run_case(make: Callable[[], Gate], data: list[bytes], addr: tuple[str, int], want: str) -> float:
    """Median us per datagram."""
    n = ARGS.number
    seq = data if len(data) == n else data * n
    runs = []
    for _ in range(ARGS.repeat):
        g = make()
        admit = g.admit
        t0 = time.perf_counter()
        for d in seq:
            admit(d, addr, 1)
        runs.append((time.perf_counter() - t0) / n * 1e6)
        r = admit(seq[0], addr, 1) if want != "accepted" else Admitted(decode(seq[0], g._key))
        got = "accepted" if isinstance(r, Admitted) else r.reason if isinstance(r, Rejected) else "?"
        assert got == want, (want, got)
        if want != "accepted":
            assert g.counters()[want] >= n, (want, g.counters())
        else:
            assert g.counters()["accepted"] == n + 1
    return statistics.median(runs)


def decode_us(key: bytes | None) -> float:
    d = encode(packet(1), key)
    n = ARGS.number
    runs = []
    for _ in range(ARGS.repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            decode(d, key)
        runs.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(runs)


def main() -> int:
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(logging.CRITICAL))
    table: dict[str, dict[str, float | None]] = {}
    for label, key in (("no key", None), ("key", KEY)):
        table.setdefault("wire.decode (reference)", {})[label] = decode_us(key)
        for name, (make, data, addr, want) in cases(key).items():
            table.setdefault(name, {})[label] = run_case(make, data, addr, want)
    if ARGS.json:
        print(json.dumps({"repeat": ARGS.repeat, "number": ARGS.number, "us_per_datagram": table},
                         indent=2))
        return 0
    print(f"us per datagram (median of {ARGS.repeat} x {ARGS.number}), 3 ch x 3 DOF")
    print(f"{'case':<26}{'no key':>10}{'key':>10}")
    for name, row in table.items():
        cells = "".join(f"{row[k]:>10.2f}" if row.get(k) is not None else f"{'-':>10}"
                        for k in ("no key", "key"))
        print(f"{name:<26}{cells}")
    return 0


parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--repeat", type=int, default=7)
parser.add_argument("--number", type=int, default=20000)
parser.add_argument("--json", action="store_true")
ARGS = parser.parse_args()

if __name__ == "__main__":
    sys.exit(main())
