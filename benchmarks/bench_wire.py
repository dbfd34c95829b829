"""Cost of wire encode / decode per packet (3 channels x 3 DOF), plain and with the MAC.

Each figure is the median over `--repeat` runs of `--number` calls (timeit), all measured side
by side in one process so the MAC/plain ratio is not skewed by machine drift.

    .venv/bin/python benchmarks/bench_wire.py [--repeat 15] [--number 20000] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import timeit
from collections.abc import Callable

from wavepeer.core.samples import ChannelSample
from wavepeer.wire import WavePacket, decode, encode

KEY = bytes(range(32))


def sample_packet(dof: int = 3, n_channels: int = 3) -> WavePacket:
    """A realistic wave packet: small non-round floats in every axis of every channel."""
    chans = tuple(
        ChannelSample(
            c,
            tuple(0.0123 * (c + 1) * (a + 1) for a in range(dof)),
            tuple(-0.000456 * (c + 2) * (a + 1) for a in range(dof)),
            tuple(1.5e-4 * (c + 1) + a * 1e-6 for a in range(dof)),
        )
        for c in range(n_channels)
    )
    return WavePacket(
        0xC0FFEE, 0, 1, 123_456, 987_654_321_000, 987_654, dof, chans, 123_455, 7_812_500
    )


def per_call_us(fn: Callable[[], object], repeat: int, number: int) -> float:
    """Median over `repeat` runs of the mean cost of one call, in microseconds."""
    runs = timeit.Timer(fn).repeat(repeat=repeat, number=number)
    return statistics.median(runs) / number * 1e6


def measure(repeat: int, number: int) -> dict[str, object]:
    pkt = sample_packet()
    plain = encode(pkt)
    mac = encode(pkt, KEY)
    assert decode(plain) == pkt and decode(mac, KEY) == pkt
    cases: dict[str, Callable[[], object]] = {
        "encode_plain": lambda: encode(pkt),
        "encode_mac": lambda: encode(pkt, KEY),
        "decode_plain": lambda: decode(plain),
        "decode_mac": lambda: decode(mac, KEY),
    }
    # interleave the cases over the repeats so that slow phases of a noisy host hit all alike
    samples: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(repeat):
        for name, fn in cases.items():
            samples[name].append(per_call_us(fn, 1, number))
    med = {k: statistics.median(v) for k, v in samples.items()}
    return {
        "python": sys.version.split()[0],
        "dof": pkt.dof,
        "channels": len(pkt.channels),
        "bytes_plain": len(plain),
        "bytes_mac": len(mac),
        "repeat": repeat,
        "number": number,
        "us": med,
        "ratio_mac_over_plain": {
            "encode": med["encode_mac"] / med["encode_plain"],
            "decode": med["decode_mac"] / med["decode_plain"],
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15, help="timing runs per case (median)")
    ap.add_argument("--number", type=int, default=20_000, help="calls per timing run")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.number < 1:
        ap.error("--repeat and --number must be >= 1")
    res = measure(args.repeat, args.number)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    us = res["us"]
    ratio = res["ratio_mac_over_plain"]
    assert isinstance(us, dict) and isinstance(ratio, dict)
    print(
        f"wire v1, {res['channels']} channels x {res['dof']} DOF, "
        f"{res['bytes_plain']} B plain / {res['bytes_mac']} B with MAC, "
        f"median of {res['repeat']} x {res['number']} calls, Python {res['python']}"
    )
    print(f"{'op':<8} {'plain (us)':>11} {'MAC (us)':>10} {'MAC/plain':>10}")
    for op in ("encode", "decode"):
        print(f"{op:<8} {us[op + '_plain']:>11.2f} {us[op + '_mac']:>10.2f} {ratio[op]:>10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
