"""Experiment I (cooperative manipulation): metrics of one run, per physics.md.

Coherency and the apparent mass use the N+1 state samples (the state before each step
and the final state); the fit of x_O1(t) is the unweighted quadratic least squares.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wavepeer.core.metrics import apparent_mass, coherency
from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.experiments.results import WORKSPACE_M, stability
from wavepeer.sim.runner import Traces


def device_mass_total(control: ControlParams, phys: PhysicalParams) -> float:
    """Sum of the devices' masses: N*m_HD with the default (uniform) devices."""
    return sum(phys.device_of(i).mass for i in range(1, control.n_peers + 1))


def link_energy(traces: Traces, link_names: Sequence[str]) -> tuple[float, dict[str, float]]:
    """(min over links and time, final value per link) of the passivity observer E(t)."""
    lowest = float("inf")
    final: dict[str, float] = {}
    for link in link_names:
        e = traces.per_step[f"{link}.energy_J"]
        lowest = min(lowest, float(np.min(e)) if np.all(np.isfinite(e)) else float("-inf"))
        final[link] = float(e[-1])
    return lowest, final


def final_positions(traces: Traces, dof: int) -> dict[str, list[float]]:
    """Final position of every body (all axes)."""
    bodies = sorted({k.split(".")[0] for k in traces.state if k.endswith(".x_m")})
    return {b: [float(v) for v in traces.body_x(b, dof)[-1]] for b in bodies}


def workspace_exit_s(traces: Traces, dof: int, device: str = "D1") -> float | None:
    """First time the device is more than WORKSPACE_M from where it started, or None."""
    x = traces.body_x(device, dof)
    dist = np.linalg.norm(x - x[0], axis=1)
    out = np.flatnonzero(~(dist <= WORKSPACE_M))
    return float(traces.t[out[0]]) if out.size else None


def cooperative_metrics(
    traces: Traces,
    control: ControlParams,
    phys: PhysicalParams,
    link_names: Sequence[str],
    clamp_steps: Mapping[int, int],
    non_finite: bool,
) -> dict[str, Any]:
    """The Experiment I metrics of one run (JSON-ready except for non-finite floats)."""
    n = control.n_peers
    dof = control.dof
    t = traces.t
    copies = [traces.body_x(f"O{i}", dof) for i in range(1, n + 1)]
    with np.errstate(all="ignore"):
        coh = coherency(copies)
        finite = bool(np.all(np.isfinite(copies[0][:, 0])))
        m_app = apparent_mass(t, copies[0][:, 0], phys.human_force) if finite else float("nan")
    m_dev = device_mass_total(control, phys)
    e_min, e_final = link_energy(traces, link_names)
    x_o1 = copies[0][:, 0]
    unstable, reason = stability(non_finite, coh.max_m, e_min)
    return {
        "coherency_rms_m": coh.rms_m,
        "coherency_max_m": coh.max_m,
        "apparent_mass_kg": m_app,
        "rendered_cube_mass_kg": m_app - m_dev,
        "ideal_apparent_mass_kg": phys.m_O + m_dev,
        "ideal_cube_mass_kg": phys.m_O,
        "link_energy_min_j": e_min,
        "link_energy_final_j": e_final,
        "final_positions_m": final_positions(traces, dof),
        "clamp_steps": {str(p): int(v) for p, v in clamp_steps.items()},
        "cube_travel_m": float(x_o1[-1] - x_o1[0]),
        "workspace_exit_s": workspace_exit_s(traces, dof),
        "unstable": unstable,
        "unstable_reason": reason,
    }
