"""Sweeps: both schemes over many delays (and any parameter grid) on the batched simulator.

One `run_batch` per (reconstruction, parameter point, scheme, scenario) and chunk of
delays: all delays of a chunk step together, bit-identical to single runs. Every run
becomes a `SimResult` handed to `on_result` (recordings are written as they come, so a
1 ms stability map never holds 500 runs of traces in memory) and a flat row of scalars.
"""

from __future__ import annotations

import itertools
import statistics
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wavepeer.core.params import SCHEMES, ControlParams, PhysicalParams
from wavepeer.errors import ConfigError
from wavepeer.experiments import claims as claims_mod
from wavepeer.experiments.results import SimResult, json_safe, slice_traces
from wavepeer.experiments.run import build_result
from wavepeer.sim.runner import run_batch

DEFAULT_DELAYS_NS: tuple[int, ...] = tuple(d * 1_000_000 for d in (0, 50, 100, 200, 500))
RunKey = tuple[str, str, str, str, int]  # scenario, scheme, reconstruction, parameter label, delay ns


@dataclass(frozen=True)
class SweepConfig:
    """What to sweep. `params`: ((name, values), ...), swept as a cartesian product."""

    delays_ns: tuple[int, ...] = DEFAULT_DELAYS_NS
    schemes: tuple[str, ...] = SCHEMES
    scenario: str = "cooperative"
    params: tuple[tuple[str, tuple[float, ...]], ...] = ()
    reconstructions: tuple[str, ...] = ("hold",)
    duration_s: float = 2.0
    peers: int = 2
    dof: int = 1
    device_link: str = "observer"
    packet_rate: int = 128
    control_rate: int = 1000
    with_contact: bool = True  # also run Experiment II at the same delays (claim 3)
    chunk: int = 128  # delays per batch: bounds memory, keeps the progress bar moving

    def __post_init__(self) -> None:
        if not self.delays_ns:
            raise ConfigError("a sweep needs at least one delay")
        if any(d < 0 for d in self.delays_ns):
            raise ConfigError("delays must be >= 0")
        if not self.schemes:
            raise ConfigError("a sweep needs at least one scheme")
        if not self.reconstructions:
            raise ConfigError("a sweep needs at least one reconstruction")
        if self.chunk < 1:
            raise ConfigError("chunk must be >= 1")

    def points(self) -> list[tuple[str, dict[str, float]]]:
        """(label, {name: value}) of every parameter point; ("", {}) without --param."""
        if not self.params:
            return [("", {})]
        names = [n for n, _ in self.params]
        out = []
        for values in itertools.product(*(v for _, v in self.params)):
            point = dict(zip(names, values, strict=True))
            out.append((", ".join(f"{n}={v:g}" for n, v in point.items()), point))
        return out

    def jobs(self) -> list[tuple[str, str, str, str, dict[str, float]]]:
        """(scenario, scheme, reconstruction, label, point) of every batch family."""
        out = []
        for rec in self.reconstructions:
            for label, point in self.points():
                if self.scenario == "cooperative":
                    out += [("cooperative", s, rec, label, point) for s in self.schemes]
                    if self.with_contact:
                        out.append(("contact", "proposed", rec, label, point))
                else:
                    out += [("contact", s, rec, label, point) for s in self.schemes]
        return out

    def total_runs(self) -> int:
        return len(self.jobs()) * len(self.delays_ns)

    def control(self, scenario: str, scheme: str, reconstruction: str) -> ControlParams:
        return ControlParams(scheme=scheme, scenario=scenario, n_peers=self.peers, dof=self.dof,  # type: ignore[arg-type]
                             device_link=self.device_link, reconstruction=reconstruction,  # type: ignore[arg-type]
                             control_rate_hz=self.control_rate, packet_rate_hz=self.packet_rate)

    def phys(self, point: Mapping[str, float]) -> PhysicalParams:
        p = PhysicalParams()
        for name, value in point.items():
            p = p.with_value(name, value)
        return p

    def as_dict(self) -> dict[str, Any]:
        return {"delays_ms": [d / 1e6 for d in self.delays_ns], "schemes": list(self.schemes),
                "scenario": self.scenario, "params": {n: list(v) for n, v in self.params},
                "reconstructions": list(self.reconstructions), "duration_s": self.duration_s,
                "peers": self.peers, "dof": self.dof, "device_link": self.device_link,
                "packet_rate_hz": self.packet_rate, "control_rate_hz": self.control_rate,
                "with_contact": self.with_contact}


def flatten(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """Scalar columns: dicts become `key.sub`, lists `key.i` (or `key` for one element)."""
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        if isinstance(v, Mapping):
            for sk, sv in flatten(v).items():
                out[f"{k}.{sk}"] = sv
        elif isinstance(v, list | tuple):
            if len(v) == 1:
                out[k] = v[0]
            else:
                for i, sv in enumerate(v):
                    out[f"{k}.{'xyz'[i] if i < 3 else i}"] = sv
        else:
            out[k] = v
    return out


def group_label(reconstruction: str, label: str) -> str:
    return f"reconstruction={reconstruction}" + (f", {label}" if label else "")


@dataclass
class SweepResult:
    """Rows (one per run, scalars only) and the runs kept in memory for figures."""

    config: SweepConfig
    rows: list[dict[str, Any]] = field(default_factory=list)
    kept: dict[RunKey, SimResult] = field(default_factory=dict)

    def groups(self) -> dict[str, list[dict[str, Any]]]:
        out: dict[str, list[dict[str, Any]]] = {}
        for r in self.rows:
            out.setdefault(str(r["group"]), []).append(r)
        return out

    def claims(self) -> dict[str, list[claims_mod.Claim]]:
        return {g: claims_mod.judge(rows) for g, rows in self.groups().items()}

    def unstable(self) -> dict[str, dict[str, list[float]]]:
        return {g: claims_mod.unstable_delays(rows) for g, rows in self.groups().items()}

    def comparison(self) -> list[dict[str, Any]]:
        return compare_reconstructions(self.rows)

    def claims_markdown(self) -> str:
        return claims_mod.render_markdown(self.groups(), self.comparison())

    def to_json_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = json_safe({
            "schema": "wavepeer.sweep/1",
            "config": self.config.as_dict(),
            "unstable_delays_ms": self.unstable(),
            "claims": {g: [c.as_dict() for c in cs] for g, cs in self.claims().items()},
            "passive_vs_hold": self.comparison(),
            "rows": self.rows,
        })
        return out


def compare_reconstructions(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """passive against hold at the delays stable under both: relative differences."""
    out: list[dict[str, Any]] = []
    coop = [r for r in rows if r["scenario"] == "cooperative"]
    labels = sorted({str(r.get("param_label", "")) for r in coop})
    for scheme in SCHEMES:
        for label in labels:
            mine = [r for r in coop if r["scheme"] == scheme and str(r.get("param_label", "")) == label]
            hold = {r["delay_ns"]: r for r in mine if r["reconstruction"] == "hold"}
            passive = {r["delay_ns"]: r for r in mine if r["reconstruction"] == "passive"}
            common = sorted(d for d in hold if d in passive
                            and not hold[d]["unstable"] and not passive[d]["unstable"])
            if not common:
                continue
            dm = [abs(passive[d]["apparent_mass_kg"] / hold[d]["apparent_mass_kg"] - 1.0) for d in common]
            dc = [abs(passive[d]["coherency_rms_m"] / hold[d]["coherency_rms_m"] - 1.0) for d in common]
            out.append({"scheme": scheme, "label": f" ({label})" if label else "", "n": len(common),
                        "mass_median": statistics.median(dm), "mass_max": max(dm),
                        "coh_median": statistics.median(dc), "coh_max": max(dc)})
    return out


def figure_delays(delays_ns: Sequence[int]) -> list[int]:
    """Delays shown in the Fig. 7/8/11 style figures: 50 and 200 ms (the paper's) or the nearest."""
    nonzero = sorted({d for d in delays_ns if d > 0}) or sorted(set(delays_ns))
    if len(nonzero) <= 2:
        return nonzero
    picks = []
    for target in (50_000_000, 200_000_000):
        best = min((d for d in nonzero if d not in picks), key=lambda d: abs(d - target))
        picks.append(best)
    return sorted(picks)


def _chunks(seq: Sequence[int], n: int) -> Iterator[list[int]]:
    for i in range(0, len(seq), n):
        yield list(seq[i:i + n])


def sweep(
    config: SweepConfig | None = None,
    *,
    on_result: Callable[[RunKey, SimResult], None] | None = None,
    keep: Callable[[RunKey], bool] | None = None,
    progress: Callable[[int], None] | None = None,
    **kwargs: Any,
) -> SweepResult:
    """Run a sweep; `keep(key)` says which runs stay in `SweepResult.kept` (default: figure runs).

    Keyword arguments build a SweepConfig when none is given: `sweep(delays_ns=(0, 50_000_000))`.
    """
    cfg = config if config is not None else SweepConfig(**kwargs)
    fig = set(figure_delays(cfg.delays_ns))
    first_rec = cfg.reconstructions[0]
    first_label = cfg.points()[0][0]

    def default_keep(key: RunKey) -> bool:
        return key[2] == first_rec and key[3] == first_label and key[4] in fig

    keep_fn = keep if keep is not None else default_keep
    result = SweepResult(cfg)
    for scenario, scheme, rec, label, point in cfg.jobs():
        control = cfg.control(scenario, scheme, rec)
        phys = cfg.phys(point)
        for chunk in _chunks(cfg.delays_ns, cfg.chunk):
            with np.errstate(all="ignore"):
                out = run_batch(control, phys, cfg.duration_s, chunk)
            names = tuple(sorted({e.link for s in out.specs for e in s.endpoints}))
            for k, delay in enumerate(chunk):
                key: RunKey = (scenario, scheme, rec, label, delay)
                kept = keep_fn(key)
                with np.errstate(all="ignore"):
                    res = build_result(control, phys, cfg.duration_s, delay,
                                       slice_traces(out.traces, k, copy=kept), names,
                                       {p: int(v[k]) for p, v in out.clamp_steps.items()},
                                       bool(out.non_finite[k]))
                row: dict[str, Any] = {"group": group_label(rec, label), "param_label": label,
                                       "delay_ns": delay}
                row.update({f"param.{n}": v for n, v in point.items()})
                row.update(flatten(res.metrics))
                result.rows.append(row)
                if on_result is not None:
                    on_result(key, res)
                if kept:
                    result.kept[key] = res
            if progress is not None:
                progress(len(chunk))
    return result
