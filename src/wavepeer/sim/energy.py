"""Energy balance per site, computed from a run's traces.

The passivity observer (E per link) cannot see energy that an unfelt `observer` device
end, or a sampled zero-order hold, injects at a site. This balance can: it sets what the
human put in (and what came in through felt wave ports) against kinetic energy, contact
springs and dissipation. For the whole system, `created_j` > 0 means the bodies hold or
dissipated more energy than the humans supplied: the control created it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wavepeer.sim.runner import AXES, RunOutput


def energy_balance(out: RunOutput) -> dict[str, Any]:
    """Per site and system-wide energy terms (J) at the end of the run, plus extrema."""
    tr = out.traces
    dt = tr.dt
    d = out.control.dof
    sites: dict[str, Any] = {}
    total_in = 0.0
    total_held = np.zeros(out.steps + 1)
    total_human = np.zeros(out.steps + 1)
    for spec in out.specs:
        dev = spec.bodies[spec.device].name
        # human work: F_h(n) . v(n+1) dt (semi-implicit Euler moves x by dt * v(n+1))
        work = np.zeros(out.steps)
        for a in range(d):
            work += tr.per_step[f"{dev}.human_{AXES[a]}_N"] * tr.state[f"{dev}.v{AXES[a]}_m_s"][1:] * dt
        human = np.concatenate([[0.0], np.cumsum(work)])
        ke = np.zeros(out.steps + 1)
        damp = np.zeros(out.steps)
        for body in spec.bodies:
            for a in range(d):
                v = tr.state[f"{body.name}.v{AXES[a]}_m_s"]
                ke += 0.5 * body.mass * v * v
                damp += body.damping * v[1:] * v[1:] * dt
        pe = np.zeros(out.steps + 1)
        cdiss = np.zeros(out.steps)
        for c in spec.contacts:
            f = tr.per_step[f"{c.name}.force_N"]
            depth = tr.per_step[f"{c.name}.depth_m"]
            active = f > 0.0
            pe[1:] += np.where(active, 0.5 * c.K * depth * depth, 0.0)
            if c.B > 0:
                rate = (f - c.K * depth) / c.B
                cdiss += np.where(active, c.B * rate * rate * dt, 0.0)
        felt_in = np.zeros(out.steps)
        unbacked = np.zeros(out.steps)
        for e in spec.endpoints:
            net_out = tr.per_step[f"{e.name}.energy_J"]
            if e.kind == "pd":
                felt_in -= net_out
            else:
                unbacked += net_out
        dissipated = np.concatenate([[0.0], np.cumsum(damp + cdiss)])
        wave_in = np.concatenate([[0.0], felt_in])
        residual = human + wave_in - ke - pe - dissipated
        sites[str(spec.peer)] = {
            "human_work_j": float(human[-1]),
            "wave_in_felt_j": float(wave_in[-1]),
            "kinetic_j": float(ke[-1]),
            "contact_potential_j": float(pe[-1]),
            "dissipated_j": float(dissipated[-1]),
            "residual_j": float(residual[-1]),
            "residual_min_j": float(residual.min()),
            "unbacked_wave_out_j": float(unbacked[-1]) if out.steps else 0.0,
        }
        total_in += float(human[-1])
        total_held += ke + pe + dissipated
        total_human += human
    created = total_held - total_human
    return {
        "sites": sites,
        "human_work_j": total_in,
        "created_j": float(created[-1]),
        "created_max_j": float(created.max()),
    }
