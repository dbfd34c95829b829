"""Cost of a rejoin resync on the control thread, beside the cost of one world step.

`PeerWorld.resync_links` regenerates the compiled kernel (x0 is a literal in it), once per
rejoin; the control thread takes it as one late tick. Each repeat moves the bodies (so the
kernel source is new and the compile cache misses) and times one resync; the step cost is
the median over a block of steps in the same run.

    python benchmarks/bench_resync.py                 # 1 DOF x 2 peers and 3 DOF x 4 peers
    python benchmarks/bench_resync.py --repeats 21 --steps 20000
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.scenes import build_worlds, human_force
from wavepeer.core.world import PeerWorld


def measure(dof: int, n_peers: int, repeats: int, steps: int) -> dict[str, float | int]:
    control = ControlParams(dof=dof, n_peers=n_peers)
    phys = PhysicalParams()
    world = PeerWorld(build_worlds(control, phys)[0])
    human = human_force(control, phys, 1)
    resync_ms: list[float] = []
    step_us: list[float] = []
    n = 0
    for r in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(steps):
            world.step(n, human)
            n += 1
        step_us.append((time.perf_counter_ns() - t0) / steps / 1e3)
        world.X[0][0] += 1e-4 * (r + 1)  # a new x0: a new kernel source
        t0 = time.perf_counter_ns()
        world.resync_links(2, n)
        resync_ms.append((time.perf_counter_ns() - t0) / 1e6)
    rs = statistics.median(resync_ms)
    st = statistics.median(step_us)
    return {"dof": dof, "peers": n_peers, "resync_ms_median": round(rs, 3),
            "resync_ms_max": round(max(resync_ms), 3), "step_us_median": round(st, 3),
            "resync_in_steps": round(rs * 1e3 / st, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--steps", type=int, default=5000, help="steps timed between two resyncs")
    args = ap.parse_args()
    for dof, n in ((1, 2), (3, 4)):
        print(json.dumps(measure(dof, n, args.repeats, args.steps)))


if __name__ == "__main__":
    main()
