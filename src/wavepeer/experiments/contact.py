"""Experiment II (user-to-user contact): metrics of one run, per physics.md.

Site 1's contact is D1 against RDP21, site 2's RDP12 against D2. Contact is judged
from t = T_d + 0.1 s on (site 2 feels nothing before the first wave arrives); the mean
contact force is the mean over ALL steps of that window (so a bouncing contact scores
lower than a continuous one), and the mean over the steps in contact is given beside it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wavepeer.core.metrics import contact_intervals, continuous_contact
from wavepeer.core.params import ControlParams
from wavepeer.experiments.cooperative import final_positions, link_energy, workspace_exit_s
from wavepeer.experiments.results import stability
from wavepeer.sim.runner import Traces

SITE_CONTACTS: dict[int, str] = {1: "D1-RDP21", 2: "RDP12-D2"}
SETTLE_NS = 100_000_000  # the 0.1 s after the first wave arrives


def window_start_step(delay_ns: int, control: ControlParams) -> int:
    """First step n with t_n >= T_d + 0.1 s (integer nanoseconds, no float ceil surprises)."""
    return -(-(delay_ns + SETTLE_NS) // control.dt_ns)


def contact_metrics(
    traces: Traces,
    control: ControlParams,
    delay_ns: int,
    link_names: Sequence[str],
    clamp_steps: Mapping[int, int],
    non_finite: bool,
) -> dict[str, Any]:
    """The Experiment II metrics of one run."""
    start = window_start_step(delay_ns, control)
    depths = [traces.per_step[f"{c}.depth_m"] for c in SITE_CONTACTS.values()]
    n_steps = depths[0].shape[0]
    window = n_steps - start
    m: dict[str, Any] = {
        "contact_window_start_s": start * control.dt,
        "continuous_contact": bool(window > 0 and continuous_contact(depths, start)),
    }
    rendered_both = True
    for site, name in SITE_CONTACTS.items():
        f = traces.per_step[f"{name}.force_N"]
        d = traces.per_step[f"{name}.depth_m"]
        fw, dw = f[start:], d[start:]
        on = dw > 0.0
        fmax = float(np.max(f)) if f.size else 0.0
        rendered_both = rendered_both and fmax > 0.0
        m[f"site{site}_max_contact_force_n"] = fmax
        m[f"site{site}_mean_contact_force_n"] = float(np.mean(fw)) if fw.size else 0.0
        m[f"site{site}_mean_force_in_contact_n"] = float(np.mean(fw[on])) if np.any(on) else 0.0
        m[f"site{site}_contact_fraction"] = float(np.mean(on)) if on.size else 0.0
        m[f"site{site}_contact_episodes"] = contact_intervals(dw, control.dt)
        m[f"site{site}_max_depth_m"] = float(np.max(d)) if d.size else 0.0
    m["contact_rendered"] = rendered_both
    e_min, e_final = link_energy(traces, link_names)
    unstable, reason = stability(non_finite, None, e_min)
    dof = control.dof
    x1 = traces.body_x("D1", dof)[:, 0]
    m.update({
        "link_energy_min_j": e_min,
        "link_energy_final_j": e_final,
        "final_positions_m": final_positions(traces, dof),
        "clamp_steps": {str(p): int(v) for p, v in clamp_steps.items()},
        "device_travel_m": float(x1[-1] - x1[0]),
        "workspace_exit_s": workspace_exit_s(traces, dof),
        "unstable": unstable,
        "unstable_reason": reason,
    })
    return m
