"""Recordings: a per-step CSV (units in the column names) plus a JSON sidecar.

CSV: `step`, `t_s`, then every state column (N+1 rows) and every per-step column (N
rows; its cell on the final, N+1-th row is empty). Floats are written with 17
significant digits, so a load gives back the very numbers that were saved.
JSON sidecar: schema, versions, seed, delay, every parameter, the columns and metrics.
"""

from __future__ import annotations

import csv
import json
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wavepeer.core.params import (
    ContactParams,
    ControlParams,
    DeviceParams,
    PhysicalParams,
    WaveLinkParams,
)
from wavepeer.errors import RecordingError
from wavepeer.sim.runner import Traces

SCHEMA = "wavepeer.recording/1"


def _version() -> str:
    from wavepeer import __version__

    return __version__


def _fmt(v: float) -> str:
    return repr(float(v))


def save_recording(result: Any, directory: str | Path, name: str = "recording") -> Path:
    """Write `name.csv` and `name.json` for a `SimResult`; returns the sidecar's path."""
    from wavepeer.experiments.results import json_safe, params_dict

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    tr: Traces = result.traces
    state_cols = [c for c in tr.state if c != "t_s"]
    step_cols = list(tr.per_step)
    n_rows = tr.t.shape[0]
    csv_path = d / f"{name}.csv"
    state = [tr.state[c] for c in state_cols]
    per = [tr.per_step[c] for c in step_cols]
    t = tr.t
    with csv_path.open("w", newline="") as fh:
        fh.write(",".join(["step", "t_s", *state_cols, *step_cols]) + "\n")
        for n in range(n_rows):
            cells = [str(n), _fmt(t[n])]
            cells += [_fmt(a[n]) for a in state]
            if n < n_rows - 1:
                cells += [_fmt(a[n]) for a in per]
            else:
                cells += [""] * len(per)
            fh.write(",".join(cells) + "\n")
    meta = {
        "schema": SCHEMA,
        "wavepeer_version": _version(),
        "python_version": platform.python_version(),
        "numpy_version": np.__version__,
        "csv": csv_path.name,
        "seed": result.seed,
        "netem": result.netem,
        "delay_ns": result.delay_ns,
        "duration_s": result.duration_s,
        "dt_s": tr.dt,
        "steps": n_rows - 1,
        "state_columns": ["t_s", *state_cols],
        "per_step_columns": step_cols,
        "links": list(result.link_names),
        **params_dict(result.control, result.phys),
        "metrics": json_safe(result.metrics),
    }
    json_path = d / f"{name}.json"
    json_path.write_text(json.dumps(meta, indent=2) + "\n")
    return json_path


@dataclass
class Recording:
    """A loaded recording: traces as numpy arrays, the parameters and the metadata."""

    traces: Traces
    control: ControlParams
    phys: PhysicalParams
    metrics: dict[str, Any]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def delay_ns(self) -> int:
        return int(self.metadata["delay_ns"])


def _link(d: dict[str, Any]) -> WaveLinkParams:
    return WaveLinkParams(**d)


def phys_from_dict(d: dict[str, Any]) -> PhysicalParams:
    """Rebuild PhysicalParams from `dataclasses.asdict` output (nested dataclasses and tuples)."""
    d = dict(d)
    d["device"] = DeviceParams(**d["device"])
    d["devices"] = tuple((int(p), DeviceParams(**dev)) for p, dev in d.get("devices", ()))
    d["object_link"] = _link(d["object_link"])
    d["proxy_link"] = _link(d["proxy_link"])
    d["contact"] = ContactParams(**d["contact"])
    if d.get("user_contact") is not None:
        d["user_contact"] = ContactParams(**d["user_contact"])
    if d.get("walls") is not None:
        lo, hi = d["walls"]
        d["walls"] = (float(lo), float(hi))
    return PhysicalParams(**d)


def _pair(path: Path) -> tuple[Path, Path]:
    if path.is_dir():
        found = sorted(path.glob("*.json"))
        if len(found) != 1:
            raise RecordingError(f"{path}: expected exactly one recording (.json) in the directory, found {len(found)}")
        path = found[0]
    if path.suffix == ".json":
        return path, path
    if path.suffix == ".csv":
        return path.with_suffix(".json"), path
    raise RecordingError(f"{path}: not a recording (expected a .csv or .json file)")


def load_recording(path: str | Path) -> Recording:
    """Load a recording from either file of the pair (or a directory holding one pair).

    Raises RecordingError on a missing or malformed file or an unknown schema.
    """
    json_path, _ = _pair(Path(path))
    try:
        meta = json.loads(json_path.read_text())
    except FileNotFoundError as err:
        raise RecordingError(f"{json_path}: missing sidecar") from err
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise RecordingError(f"{json_path}: malformed JSON sidecar ({err})") from err
    if not isinstance(meta, dict):
        raise RecordingError(f"{json_path}: the sidecar is not a JSON object")
    if meta.get("schema") != SCHEMA:
        raise RecordingError(f"{json_path}: unknown schema {meta.get('schema')!r} (expected {SCHEMA})")
    try:
        csv_path = json_path.parent / str(meta["csv"])
        state_cols = [str(c) for c in meta["state_columns"]]
        step_cols = [str(c) for c in meta["per_step_columns"]]
        steps = int(meta["steps"])
        dt = float(meta["dt_s"])
        control = ControlParams(**meta["control"])
        phys = phys_from_dict(meta["physical"])
        metrics = dict(meta["metrics"])
    except (KeyError, TypeError, ValueError) as err:
        raise RecordingError(f"{json_path}: malformed sidecar ({type(err).__name__}: {err})") from err
    try:
        with csv_path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError as err:
        raise RecordingError(f"{csv_path}: missing CSV of the recording") from err
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise RecordingError(f"{csv_path}: unreadable CSV ({err})") from err
    header = ["step", *state_cols, *step_cols]
    if not rows or rows[0] != header:
        raise RecordingError(f"{csv_path}: the header does not match the sidecar's columns")
    body = rows[1:]
    if len(body) != steps + 1:
        raise RecordingError(f"{csv_path}: {len(body)} data rows, the sidecar says {steps + 1}")
    ns, nc = len(state_cols), len(step_cols)
    if any(len(r) != 1 + ns + nc for r in body):
        raise RecordingError(f"{csv_path}: rows have the wrong number of cells")
    if any(c != "" for c in body[-1][1 + ns:]):
        raise RecordingError(f"{csv_path}: per-step cells on the final row must be empty")
    try:
        state = np.array([[float(c) for c in r[1:1 + ns]] for r in body], dtype=np.float64)
        per = np.array([[float(c) for c in r[1 + ns:]] for r in body[:-1]], dtype=np.float64)
    except ValueError as err:
        raise RecordingError(f"{csv_path}: a cell is not a number ({err})") from err
    traces = Traces(dt)
    for k, c in enumerate(state_cols):
        traces.state[c] = state[:, k].copy()
    for k, c in enumerate(step_cols):
        traces.per_step[c] = per[:, k].copy()
    return Recording(traces, control, phys, metrics, meta)
