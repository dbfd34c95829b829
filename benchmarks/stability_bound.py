"""Measure the stability bound of object copies under the explicit integrator.

For each packet rate, bisect the object mass m_O of a two-peer reference run at zero delay
between diverging and running, and print the copy margin dt*c/m at the bound (see
`wavepeer.core.scenes.MAX_COPY_MARGIN`, which is set from these figures).

    .venv/bin/python benchmarks/stability_bound.py --rates 1000,500,250,128
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np

import wavepeer.core.scenes as scenes
from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.sim.runner import constant_links, run_single


def diverges(packet_rate: int, m_O: float, duration: float) -> bool:
    c = ControlParams(scheme="reference", packet_rate_hz=packet_rate)
    out = run_single(c, replace(PhysicalParams(), m_O=m_O), duration, constant_links(c, 0))
    return out.non_finite or float(np.nanmax(np.abs(out.traces.state["O1.x_m"]))) > 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rates", default="1000,500,250,128")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--iterations", type=int, default=12)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    scenes.MAX_COPY_MARGIN = {1: 1e9}  # measure beyond the refusal
    rows = []
    for rate in (int(r) for r in args.rates.split(",")):
        lo, hi = 0.01, 0.5  # lo diverges, hi runs
        for _ in range(args.iterations):
            mid = 0.5 * (lo + hi)
            if diverges(rate, mid, args.duration):
                lo = mid
            else:
                hi = mid
        c = ControlParams(scheme="reference", packet_rate_hz=rate)
        margin = scenes.copy_margin(c, replace(PhysicalParams(), m_O=hi))
        rows.append({"packet_rate_hz": rate, "interval_steps": c.packet_interval_steps,
                     "m_O_bound_kg": hi, "margin_at_bound": margin})
        if not args.json:
            print(f"{rate:5d} Hz  interval {c.packet_interval_steps} steps  m_O bound {hi:.4f} kg  "
                  f"margin {margin:.3f}", flush=True)
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
