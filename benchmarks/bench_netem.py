"""Cost of `NetemModel.decide()` per call, for a few typical specs.

Medians of repeats, measured side by side in one run, plus the scalar-draw cost of
`random.Random` vs numpy's `Generator` that motivated using the former.

    .venv/bin/python benchmarks/bench_netem.py --calls 200000 --repeats 7
"""

from __future__ import annotations

import argparse
import random
import statistics
import time
from collections.abc import Callable

import numpy as np

from wavepeer.netem import NetemModel, parse_netem

SPECS = {
    "perfect": "",
    "delay": "delay 50ms",
    "delay+jitter": "delay 50ms 5ms",
    "jitter 25% pareto + loss": "delay 50ms 5ms 25% distribution pareto loss 1%",
    "paretonormal corr + GE": "delay 100ms 10ms 25% distribution paretonormal loss gemodel 1% 30%",
    "everything": (
        "delay 200ms 10ms 25% distribution normal loss gemodel 1% 30% duplicate 1% corrupt 1% "
        "rate 10Mbit limit 100"
    ),
}


def per_call_ns(fn: Callable[[int], None], calls: int, repeats: int) -> float:
    """Median over `repeats` of the wall time per call of `fn(calls)`, in ns."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        fn(calls)
        samples.append((time.perf_counter_ns() - t0) / calls)
    return statistics.median(samples)


def decide_loop(text: str) -> Callable[[int], None]:
    NetemModel(parse_netem(text), seed=1)  # warm the one-off correlation calibration cache

    def run(calls: int) -> None:
        model = NetemModel(parse_netem(text), seed=1)
        decide = model.decide
        for i in range(calls):
            decide(i * 1_000_000, 120)

    return run


def empty_loop(calls: int) -> None:
    for i in range(calls):
        _ = i * 1_000_000


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--calls", type=int, default=200_000, help="decide() calls per repeat")
    ap.add_argument("--repeats", type=int, default=7, help="repeats (the median is reported)")
    args = ap.parse_args()

    loop = per_call_ns(empty_loop, args.calls, args.repeats)
    print(f"loop overhead: {loop:.0f} ns/call (subtracted below)")
    base = None
    for name, text in SPECS.items():
        ns = per_call_ns(decide_loop(text), args.calls, args.repeats) - loop
        base = base or ns
        print(
            f"{name:28s} {ns / 1000:6.2f} us/call  ({ns / base:4.1f}x perfect)   [{text or '(empty)'}]"
        )

    rnd = random.Random(1).random
    gen = np.random.default_rng(1).random
    t_py = per_call_ns(lambda n: [rnd() for _ in range(n)] and None, args.calls, args.repeats)
    t_np = per_call_ns(lambda n: [gen() for _ in range(n)] and None, args.calls, args.repeats)
    print(f"scalar uniform draw: random.Random {t_py:.0f} ns, numpy Generator {t_np:.0f} ns "
          f"(ratio {t_np / t_py:.1f}x, list-building included in both)")  # fmt: skip


if __name__ == "__main__":
    main()
