"""Wall time of a sweep: both schemes x 51 delays (0..500 ms by 10 ms), 2 s each, no recordings/plots.

Median of repeats. Side by side in the same run: the same sweep as a loop of single runs
(`simulate`), so the batched path's gain is a ratio measured under the same load.
Target: <= 2 s for the batched sweep.

    .venv/bin/python benchmarks/bench_sweep.py --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import time

import wavepeer
from wavepeer.experiments.sweep import SweepConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--step-ms", type=int, default=10)
    ap.add_argument("--max-ms", type=int, default=500)
    ap.add_argument("--chunk", type=int, default=128, help="delays per batch")
    ap.add_argument("--no-single", action="store_true", help="skip the loop of single runs")
    args = ap.parse_args()
    delays = tuple(d * 1_000_000 for d in range(0, args.max_ms + 1, args.step_ms))
    cfg = SweepConfig(delays_ns=delays, duration_s=args.duration, with_contact=False, chunk=args.chunk)
    batched, single = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        res = wavepeer.sweep(cfg)
        batched.append(time.perf_counter() - t0)
        assert len(res.rows) == 2 * len(delays)
        if not args.no_single:
            t0 = time.perf_counter()
            for scheme in ("proposed", "reference"):
                for d in delays:
                    wavepeer.simulate(scheme=scheme, delay=d, duration=args.duration)
            single.append(time.perf_counter() - t0)
    b = statistics.median(batched)
    print(f"sweep 2 schemes x {len(delays)} delays x {args.duration:g} s: batched median {b:.3f} s "
          f"(runs {', '.join(f'{x:.3f}' for x in batched)}), target <= 2 s: {'met' if b <= 2.0 else 'NOT met'}")
    if single:
        s = statistics.median(single)
        print(f"loop of single runs: median {s:.3f} s; batched / single = {b / s:.2f}")


if __name__ == "__main__":
    main()
