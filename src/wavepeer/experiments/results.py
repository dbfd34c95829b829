"""`SimResult`: one simulated run as a value object (metrics, traces, parameters).

Carries its own `.to_json()`, `.save()` and `.plot()` (after python-control's result
objects), with matplotlib imported only inside `.plot()` via `wavepeer.plots`.
Also the stability rule shared by both experiments, so that a sweep, a single run and
the claims report call the same run "unstable".
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.sim.runner import Traces

# Thresholds of "unstable" (docs/EXPERIMENTS.md shows the distribution they were read
# from: a 0..500 ms sweep at 1 ms, 2 s runs, `hold`). Stable runs keep the copies within
# 0.047 m and every link's energy above -1.5 J; runs flagged as unstable reach 0.06 m
# or -12 J (and mostly diverge to 1e6..1e68); both thresholds sit in that gap.
UNSTABLE_COHERENCY_M = 0.05
UNSTABLE_LINK_ENERGY_J = -4.0
# A 10 cm device workspace (about a Novint Falcon's): when the user's device would leave it.
WORKSPACE_M = 0.10


def stability(non_finite: bool, coherency_max_m: float | None, link_energy_min_j: float) -> tuple[bool, str | None]:
    """(unstable, reason) by the three rules, first match wins."""
    if non_finite:
        return True, "non-finite state"
    if coherency_max_m is not None and not coherency_max_m <= UNSTABLE_COHERENCY_M:
        return True, f"copies flew apart (coherency max {coherency_max_m:.3g} m > {UNSTABLE_COHERENCY_M} m)"
    if not link_energy_min_j >= UNSTABLE_LINK_ENERGY_J:
        return True, f"link energy {link_energy_min_j:.3g} J < {UNSTABLE_LINK_ENERGY_J} J (active link)"
    return False, None


def slice_traces(traces: Traces, k: int, copy: bool = False) -> Traces:
    """Run k of a batch's traces (columns with a trailing run axis) as a single run.

    Views by default (cheap); `copy=True` for a run kept after the batch is dropped.
    """
    out = Traces(traces.dt)
    for src, dst in ((traces.state, out.state), (traces.per_step, out.per_step)):
        for name, arr in src.items():
            col = arr[:, k] if arr.ndim == 2 else arr
            dst[name] = col.copy() if copy else col
    return out


def json_safe(value: Any) -> Any:
    """Non-finite floats become None (strict JSON has no NaN/inf); numpy scalars become Python."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def params_dict(control: ControlParams, phys: PhysicalParams) -> dict[str, Any]:
    """Every parameter of a run, as plain JSON data."""
    return {"control": json_safe(asdict(control)), "physical": json_safe(asdict(phys))}


@dataclass
class SimResult:
    """One run: its parameters, full traces and metrics (see docs/EXPERIMENTS.md for the keys)."""

    control: ControlParams
    phys: PhysicalParams
    duration_s: float
    delay_ns: int
    traces: Traces
    metrics: dict[str, Any]
    link_names: tuple[str, ...]
    seed: int = 0
    netem: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def unstable(self) -> bool:
        return bool(self.metrics.get("unstable", False))

    def to_json(self, indent: int | None = None) -> str:
        """The metrics as one JSON object (non-finite numbers as null)."""
        return json.dumps(json_safe(self.metrics), indent=indent, sort_keys=False)

    def save(self, directory: str | Path, name: str = "recording") -> Path:
        """Write `name.csv` + `name.json` into `directory`; returns the JSON sidecar's path."""
        from wavepeer.experiments.records import save_recording

        return save_recording(self, directory, name)

    def plot(self, path: str | Path | None = None) -> Any:
        """A figure of this run (matplotlib, Agg); saved as PNG when `path` is given."""
        from wavepeer import plots

        return plots.plot_result(self, path)
