"""Cost of the core step: the generic `PeerWorld.step` against the compiled kernel.

(a) one world step in a hot loop (us, median of repeats), 2 peers, 1 and 3 DOF, proposed
    scheme; (b) simulated seconds per wall second of one 2-peer `run_single` (recording
    included); (c) one 1 ms tick of the real-time runtime: stepping all N worlds of an
    N-peer 3-DOF session (us per tick). Generic and compiled are measured side by side,
    interleaved repeat by repeat, so the ratio holds even on a noisy host.

    .venv/bin/python benchmarks/bench_core.py [--repeats 7] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.samples import WaveSample
from wavepeer.core.scenes import build_worlds, human_force
from wavepeer.core.world import PeerWorld
from wavepeer.sim.runner import constant_links, run_single

KERNELS = ("generic", "compiled")


def _interleaved(fns: dict[str, Callable[[], float]], repeats: int) -> dict[str, float]:
    """Median of `repeats` measurements of each fn, alternating between them."""
    samples: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            samples[k].append(fn())
    return {k: statistics.median(v) for k, v in samples.items()}


def _world_steps(control: ControlParams, kernel: str, steps: int) -> Callable[[], float]:
    """Microseconds per world step of peer 1's world, hot loop (packets not delivered)."""
    spec = build_worlds(control)[0]
    human = human_force(control, PhysicalParams(), 1)

    def run() -> float:
        w = PeerWorld(spec, kernel=kernel)
        step = w.step
        t0 = time.perf_counter()
        for n in range(steps):
            step(n, human)
        return (time.perf_counter() - t0) / steps * 1e6

    return run


def _run_single(control: ControlParams, kernel: str, duration: float) -> Callable[[], float]:
    """Simulated seconds per wall second of one lockstep run, 10 ms delay, recording on."""
    links_delay = 10_000_000

    def run() -> float:
        t0 = time.perf_counter()
        run_single(control, PhysicalParams(), duration, constant_links(control, links_delay), kernel=kernel)
        return duration / (time.perf_counter() - t0)

    return run


def _tick(control: ControlParams, kernel: str, ticks: int) -> Callable[[], float]:
    """Microseconds per tick stepping all N worlds, packets exchanged at zero delay."""
    specs = build_worlds(control)
    forces = [human_force(control, PhysicalParams(), s.peer) for s in specs]

    def run() -> float:
        worlds = [PeerWorld(s, kernel=kernel) for s in specs]
        by_peer = {w.peer: w for w in worlds}
        pending: list[WaveSample] = []
        t0 = time.perf_counter()
        for n in range(ticks):
            for sample in pending:
                by_peer[sample.receiver].deliver(sample)
            pending = []
            for w, f in zip(worlds, forces, strict=True):
                pending.extend(w.step(n, f))
        return (time.perf_counter() - t0) / ticks * 1e6

    return run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="repeats per measurement (median)")
    ap.add_argument("--steps", type=int, default=20_000, help="world steps per hot-loop repeat")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run_single")
    ap.add_argument("--ticks", type=int, default=2_000, help="ticks per N-peer repeat")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.steps < 1 or args.ticks < 1 or not args.duration > 0:
        ap.error("--repeats, --steps, --ticks and --duration must be positive")

    results: dict[str, dict[str, float]] = {}
    for dof in (1, 3):
        control = ControlParams(dof=dof)
        results[f"world_step_us.dof{dof}"] = _interleaved(
            {k: _world_steps(control, k, args.steps) for k in KERNELS}, args.repeats)
    for dof in (1, 3):
        control = ControlParams(dof=dof)
        results[f"run_single_x_realtime.dof{dof}"] = _interleaved(
            {k: _run_single(control, k, args.duration) for k in KERNELS}, args.repeats)
    for n in (4, 8):
        control = ControlParams(dof=3, n_peers=n)
        results[f"tick_us.{n}peers_dof3"] = _interleaved(
            {k: _tick(control, k, args.ticks) for k in KERNELS}, args.repeats)

    for name, r in results.items():
        # speedup > 1: the compiled kernel is faster (less time, or more simulated time)
        faster = name.startswith("run_single")
        r["speedup"] = r["compiled"] / r["generic"] if faster else r["generic"] / r["compiled"]
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(f"{'measure':34s} {'generic':>10s} {'compiled':>10s} {'speedup':>8s}")
    for name, r in results.items():
        print(f"{name:34s} {r['generic']:10.2f} {r['compiled']:10.2f} {r['speedup']:7.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
