"""The virtual-time fault matrix: Experiment I through lossy, bursty, cut, late, duplicated
and corrupted links, with the metrics a user of a haptic device cares about.

Every fault acts in a window of the run, the packets *sent* in steps [N/6, N/2) (1 s to
3 s of the default 6 s), so each run has a clean stretch before, the fault, and time to
recover after. Each faulted run is compared with a clean run of the same configuration
(same base delay, same reconstruction). Links are `SimLink` wrappers, so any link can be
faulted: `OutageLink` drops everything sent in a window, `WindowLink` sends the window's
packets through another link (a seeded `NetemLink`).

Recovery rule (stated once, used everywhere): with r(t) the RMS of the coherency error
over the trailing `RECOVERY_WINDOW_S` (250 ms) and r_clean(t) the same for the clean run,
the run has recovered at the first time t >= fault end from which r(t) <= 2 r_clean(t) +
1 mm holds until the end of the run. `recovery_s` is that time minus the fault end (0 if
the band is never left), or None ("not recovered") if the band does not hold at the end.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from wavepeer.core.metrics import pairwise_gap
from wavepeer.core.params import ControlParams, PhysicalParams, Reconstruction
from wavepeer.core.samples import WaveSample
from wavepeer.errors import ConfigError
from wavepeer.netem.model import NetemModel, derive_seed
from wavepeer.netem.spec import GilbertElliott, NetemSpec, RandomLoss
from wavepeer.sim.links import ConstantDelayLink, SimLink
from wavepeer.sim.netem_links import NetemLink
from wavepeer.sim.runner import RunOutput, run_single

__all__ = [
    "DEFAULT_DURATION_S",
    "FAULTS",
    "RECOVERY_FACTOR",
    "RECOVERY_SLACK_M",
    "RECOVERY_WINDOW_S",
    "Fault",
    "FaultResult",
    "OutageLink",
    "Phase",
    "WindowLink",
    "fault_names",
    "fault_window",
    "recovery_time",
    "render_table",
    "run_fault",
    "run_matrix",
]

MS: Final = 1_000_000
DEFAULT_DURATION_S: Final = 6.0
RECOVERY_WINDOW_S: Final = 0.25
RECOVERY_FACTOR: Final = 2.0
RECOVERY_SLACK_M: Final = 1e-3
_MIN_STEPS: Final = 60  # a window of N/6 steps needs a few packets in it


# --------------------------------------------------------------------------- link wrappers


class OutageLink:
    """Drops every packet sent in steps [start_step, end_step); elsewhere `inner` decides."""

    def __init__(self, inner: SimLink, start_step: int, end_step: int) -> None:
        if not 0 <= start_step <= end_step:
            raise ConfigError(f"outage window must satisfy 0 <= start <= end, got {start_step}, {end_step}")
        self.inner = inner
        self.start_step = start_step
        self.end_step = end_step
        self.dropped = 0

    def schedule(self, sample: WaveSample, n: int) -> Iterable[tuple[int, WaveSample]]:
        if self.start_step <= n < self.end_step:
            self.dropped += 1
            return ()
        return self.inner.schedule(sample, n)


class WindowLink:
    """Packets sent in steps [start_step, end_step) go through `faulty`, the others through `normal`."""

    def __init__(self, normal: SimLink, faulty: SimLink, start_step: int, end_step: int) -> None:
        if not 0 <= start_step <= end_step:
            raise ConfigError(f"fault window must satisfy 0 <= start <= end, got {start_step}, {end_step}")
        self.normal = normal
        self.faulty = faulty
        self.start_step = start_step
        self.end_step = end_step

    def schedule(self, sample: WaveSample, n: int) -> Iterable[tuple[int, WaveSample]]:
        if self.start_step <= n < self.end_step:
            return self.faulty.schedule(sample, n)
        return self.normal.schedule(sample, n)


# --------------------------------------------------------------------------- the matrix


@dataclass(frozen=True, slots=True)
class Fault:
    """One row of the matrix: what both directions suffer during the fault window.

    `netem` None and `outage` False is the clean baseline; `outage` drops everything;
    otherwise the window's packets go through a seeded netem model of `netem`.
    """

    name: str
    description: str
    base_delay_ns: int = 200 * MS
    netem: NetemSpec | None = None
    outage: bool = False

    def links(
        self, control: ControlParams, start_step: int, end_step: int, seed: int = 0
    ) -> dict[tuple[int, int], SimLink]:
        """One link per ordered peer pair, faulted in [start_step, end_step)."""
        links: dict[tuple[int, int], SimLink] = {}
        for i in range(1, control.n_peers + 1):
            for j in range(1, control.n_peers + 1):
                if i == j:
                    continue
                clean = ConstantDelayLink(self.base_delay_ns, control.dt_ns)
                if self.outage:
                    links[(i, j)] = OutageLink(clean, start_step, end_step)
                elif self.netem is not None:
                    model = NetemModel(self.netem, derive_seed(seed, "fault", self.name, i, j))
                    links[(i, j)] = WindowLink(clean, NetemLink(model, control.dt_ns), start_step, end_step)
                else:
                    links[(i, j)] = clean
        return links


def _spec(delay_ms: int, **kw: Any) -> NetemSpec:
    return NetemSpec(delay_ns=delay_ms * MS, **kw)


FAULTS: Final[dict[str, Fault]] = {
    f.name: f
    for f in (
        Fault("clean", "no fault (baseline), 200 ms"),
        Fault("loss20", "20% random loss", netem=_spec(200, loss=RandomLoss(0.20))),
        Fault("loss50", "50% random loss", netem=_spec(200, loss=RandomLoss(0.50))),
        # 10%, not 5%: at 5% a 2 s window holds ~1 burst per direction and often none at all
        Fault("burst", "Gilbert-Elliott 10% loss, mean burst 20 packets",
              netem=_spec(200, loss=GilbertElliott.from_rate_and_burst(0.10, 20.0))),
        Fault("outage", "both directions cut (2 s at the default duration)", outage=True),
        Fault("jitter", "500 ms base, +-50 ms uniform jitter (reorders)", base_delay_ns=500 * MS,
              netem=_spec(500, jitter_ns=50 * MS, ordering="jitter")),
        Fault("dup10", "10% duplication", netem=_spec(200, duplicate=0.10)),
        Fault("corrupt5", "5% corruption (one bit flipped; the decoder drops the copy)",
              netem=_spec(200, corrupt=0.05)),
    )
}  # fmt: skip


def fault_names() -> tuple[str, ...]:
    """Names of the matrix rows, in table order."""
    return tuple(FAULTS)


def fault_window(steps: int) -> tuple[int, int]:
    """[start, end) steps of the fault in a run of `steps` steps: [N/6, N/2)."""
    return round(steps / 6), round(steps / 2)


# --------------------------------------------------------------------------- metrics


@dataclass(frozen=True, slots=True)
class Phase:
    """Coherency error over one phase of a run (m): RMS and max |e|."""

    rms_m: float
    max_m: float

    @classmethod
    def of(cls, e: NDArray[np.float64]) -> Phase:
        if e.size == 0:
            return cls(float("nan"), float("nan"))
        with np.errstate(all="ignore"):
            return cls(float(np.sqrt(np.mean(e * e))), float(np.max(np.abs(e))))


def _trailing_rms(e: NDArray[np.float64], w: int) -> NDArray[np.float64]:
    c = np.concatenate([[0.0], np.cumsum(e * e)])
    i = np.arange(e.size)
    lo = np.maximum(0, i - w + 1)
    out: NDArray[np.float64] = np.sqrt(np.maximum(c[i + 1] - c[lo], 0.0) / (i + 1 - lo))
    return out


def recovery_time(
    e: NDArray[np.float64],
    e_clean: NDArray[np.float64],
    end_sample: int,
    dt: float,
    window_s: float = RECOVERY_WINDOW_S,
    factor: float = RECOVERY_FACTOR,
    slack_m: float = RECOVERY_SLACK_M,
) -> float | None:
    """Seconds after `end_sample` from which the trailing-RMS error stays within
    factor * clean + slack until the end; None if it is outside the band at the end."""
    w = max(1, round(window_s / dt))
    if not (np.all(np.isfinite(e)) and end_sample < e.size):
        return None
    r = _trailing_rms(e, w)[end_sample:]
    rc = _trailing_rms(e_clean, w)[end_sample:]
    bad = np.flatnonzero(r > factor * rc + slack_m)
    if bad.size == 0:
        return 0.0
    if bad[-1] == r.size - 1:
        return None
    return float((bad[-1] + 1) * dt)


@dataclass
class FaultResult:
    """The metrics of one faulted run (and of its clean reference)."""

    fault: str
    description: str
    reconstruction: str
    duration_s: float
    base_delay_ms: float
    window_s: tuple[float, float]
    force_limit_n: float
    max_force_n: dict[int, float]
    clamp_steps: dict[int, int]
    link_energy_min_j: float
    coherency: dict[str, Phase]
    clean_coherency: dict[str, Phase]
    recovery_s: float | None
    finite: bool
    packets: dict[str, int] = field(default_factory=dict)

    @property
    def passive(self) -> bool:
        """Every link's energy stayed >= 0 (a tolerance of 1 nJ for rounding)."""
        return self.link_energy_min_j >= -1e-9

    @property
    def force_bounded(self) -> bool:
        """No device was rendered more than the clamp (plus rounding)."""
        return all(f <= self.force_limit_n * (1 + 1e-9) for f in self.max_force_n.values())

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (non-finite floats become None)."""

        def num(x: float) -> float | None:
            return x if math.isfinite(x) else None

        def ph(p: Mapping[str, Phase]) -> dict[str, dict[str, float | None]]:
            return {k: {"rms_m": num(v.rms_m), "max_m": num(v.max_m)} for k, v in p.items()}

        return {
            "fault": self.fault,
            "description": self.description,
            "reconstruction": self.reconstruction,
            "duration_s": self.duration_s,
            "base_delay_ms": self.base_delay_ms,
            "window_s": list(self.window_s),
            "force_limit_n": self.force_limit_n,
            "max_force_n": {str(k): num(v) for k, v in self.max_force_n.items()},
            "force_bounded": self.force_bounded,
            "clamp_steps": {str(k): v for k, v in self.clamp_steps.items()},
            "link_energy_min_j": num(self.link_energy_min_j),
            "passive": self.passive,
            "coherency": ph(self.coherency),
            "clean_coherency": ph(self.clean_coherency),
            "recovery_s": self.recovery_s,
            "recovered": self.recovery_s is not None,
            "finite": self.finite,
            "packets": dict(self.packets),
        }


def _gap(out: RunOutput, dof: int, n_peers: int) -> NDArray[np.float64]:
    copies = [out.traces.body_x(f"O{i}", dof) for i in range(1, n_peers + 1)]
    with np.errstate(all="ignore"):
        return np.abs(pairwise_gap(copies))


def _phases(e: NDArray[np.float64], start: int, end: int) -> dict[str, Phase]:
    return {"before": Phase.of(e[:start]), "during": Phase.of(e[start:end]), "after": Phase.of(e[end:])}


def _max_force(out: RunOutput, peer: int, dof: int) -> float:
    cols = [out.traces.per_step[f"D{peer}.rendered_{'xyz'[a]}_N"] for a in range(dof)]
    sq = np.zeros_like(cols[0])
    for c in cols:
        sq = sq + c * c
    with np.errstate(all="ignore"):
        m = float(np.sqrt(np.max(sq))) if sq.size else 0.0
    return m if math.isfinite(m) else float("inf")


def _link_energy_min(out: RunOutput) -> float:
    names = sorted({e.link for s in out.specs for e in s.endpoints})
    lowest = float("inf")
    for link in names:
        col = out.traces.per_step[f"{link}.energy_J"]
        lowest = min(lowest, float(np.min(col)) if np.all(np.isfinite(col)) else float("-inf"))
    return lowest


def _finite(out: RunOutput) -> bool:
    if out.non_finite:
        return False
    cols = list(out.traces.state.values()) + list(out.traces.per_step.values())
    return all(bool(np.all(np.isfinite(c))) for c in cols)


def _window_counts(links: Mapping[tuple[int, int], SimLink]) -> dict[str, int]:
    """What the faulted links did to the packets sent in the fault window."""
    out = {"window_sent": 0, "window_lost": 0, "window_duplicated": 0, "window_corrupted": 0,
           "corrupt_rejected": 0, "reordered": 0}  # fmt: skip
    for link in links.values():
        if isinstance(link, OutageLink):
            out["window_sent"] += link.dropped
            out["window_lost"] += link.dropped
        elif isinstance(link, WindowLink) and isinstance(link.faulty, NetemLink):
            st = link.faulty.model.stats
            out["window_sent"] += st.sent
            out["window_lost"] += st.dropped
            out["window_duplicated"] += st.duplicated
            out["window_corrupted"] += st.corrupted
            out["reordered"] += st.reordered
            out["corrupt_rejected"] += link.faulty.corrupt_rejected
    return out


def _control(reconstruction: str, control: ControlParams | None) -> ControlParams:
    from dataclasses import replace

    base = ControlParams() if control is None else control
    if reconstruction not in ("hold", "passive"):
        raise ConfigError(f"reconstruction must be hold or passive, got {reconstruction!r}")
    recon: Reconstruction = "passive" if reconstruction == "passive" else "hold"
    return replace(base, scenario="cooperative", reconstruction=recon)


def _check_duration(duration_s: float, control: ControlParams) -> int:
    if not (isinstance(duration_s, int | float) and math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"duration must be a finite number of seconds > 0, got {duration_s!r}")
    steps = round(duration_s * control.control_rate_hz)
    if steps < _MIN_STEPS:
        raise ConfigError(
            f"duration {duration_s:g} s is too short for a fault window: need >= {_MIN_STEPS} steps"
        )
    return steps


def _reference(f: Fault) -> Fault:
    """The clean run a fault is compared with: the same base delay, no fault."""
    return Fault("reference", "clean reference", base_delay_ns=f.base_delay_ns)


def run_fault(
    fault: Fault | str,
    reconstruction: str = "passive",
    duration_s: float = DEFAULT_DURATION_S,
    seed: int = 0,
    control: ControlParams | None = None,
    phys: PhysicalParams | None = None,
    clean: RunOutput | None = None,
) -> FaultResult:
    """Experiment I (proposed scheme unless `control` says otherwise) through one fault,
    with its clean reference (`clean`, or run here)."""
    f = FAULTS[fault] if isinstance(fault, str) and fault in FAULTS else fault
    if not isinstance(f, Fault):
        raise ConfigError(f"unknown fault {fault!r}; known: {', '.join(FAULTS)}")
    ctl = _control(reconstruction, control)
    ph = PhysicalParams() if phys is None else phys
    steps = _check_duration(duration_s, ctl)
    start, end = fault_window(steps)
    links = f.links(ctl, start, end, seed)
    out = run_single(ctl, ph, duration_s, links)
    if clean is None:
        clean = run_single(ctl, ph, duration_s, _reference(f).links(ctl, 0, 0))
    e = _gap(out, ctl.dof, ctl.n_peers)
    ec = _gap(clean, ctl.dof, ctl.n_peers)
    dt = ctl.dt
    packets = dict(out.packets)
    packets["stale_ignored"] = int(out.stale_ignored)
    packets.update(_window_counts(links))
    return FaultResult(
        fault=f.name,
        description=f.description,
        reconstruction=ctl.reconstruction,
        duration_s=float(duration_s),
        base_delay_ms=f.base_delay_ns / MS,
        window_s=(start * dt, end * dt),
        force_limit_n=ph.force_limit,
        max_force_n={p: _max_force(out, p, ctl.dof) for p in range(1, ctl.n_peers + 1)},
        clamp_steps={int(p): int(v) for p, v in out.clamp_steps.items()},
        link_energy_min_j=_link_energy_min(out),
        coherency=_phases(e, start, end),
        clean_coherency=_phases(ec, start, end),
        recovery_s=recovery_time(e, ec, end, dt),
        finite=_finite(out),
        packets=packets,
    )


def run_matrix(
    names: Sequence[str] | None = None,
    reconstructions: Sequence[str] = ("passive", "hold"),
    duration_s: float = DEFAULT_DURATION_S,
    seed: int = 0,
    control: ControlParams | None = None,
    phys: PhysicalParams | None = None,
) -> list[FaultResult]:
    """Every named fault (default: all) under every reconstruction, clean runs shared."""
    chosen = list(FAULTS) if names is None else list(names)
    unknown = [n for n in chosen if n not in FAULTS]
    if unknown:
        raise ConfigError(f"unknown fault {unknown[0]!r}; known: {', '.join(FAULTS)}")
    results: list[FaultResult] = []
    for recon in reconstructions:
        ctl = _control(recon, control)
        ph = PhysicalParams() if phys is None else phys
        _check_duration(duration_s, ctl)
        cleans: dict[int, RunOutput] = {}
        for name in chosen:
            f = FAULTS[name]
            ref = cleans.get(f.base_delay_ns)
            if ref is None:
                ref = run_single(ctl, ph, duration_s, _reference(f).links(ctl, 0, 0))
                cleans[f.base_delay_ns] = ref
            results.append(run_fault(f, recon, duration_s, seed, control, phys, clean=ref))
    return results


# --------------------------------------------------------------------------- table


def _mm(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x * 1e3:.1f}"


def render_table(results: Sequence[FaultResult]) -> str:
    """A markdown table of the matrix (coherency in mm: RMS / max per phase).

    "lost" counts copies dropped by the fault or rejected by the decoder (corruption);
    reordered copies the receiver ignores as stale are counted in `packets` only."""
    head = ("| fault | recon | lost / sent in window | max force D1 / D2 (N) | clamp steps | min link E (J) "
            "| coherency before | during | after (RMS / max, mm) | clean after | recovery | finite |")
    rows = [head, "|" + "---|" * 12]
    for r in results:
        forces = " / ".join(f"{r.max_force_n[p]:.2f}" for p in sorted(r.max_force_n))
        clamps = " / ".join(str(r.clamp_steps[p]) for p in sorted(r.clamp_steps))
        c = r.coherency
        cc = r.clean_coherency["after"]
        rec = "not recovered" if r.recovery_s is None else f"{r.recovery_s:.2f} s"
        sent = r.packets.get("window_sent", 0)
        dropped = r.packets.get("window_lost", 0) + r.packets.get("corrupt_rejected", 0)
        lost = f"{dropped} / {sent}" if sent else "-"
        rows.append(
            f"| {r.fault} | {r.reconstruction} "
            f"| {lost} | {forces} | {clamps} | {r.link_energy_min_j:.3g} "
            f"| {_mm(c['before'].rms_m)} / {_mm(c['before'].max_m)} "
            f"| {_mm(c['during'].rms_m)} / {_mm(c['during'].max_m)} "
            f"| {_mm(c['after'].rms_m)} / {_mm(c['after'].max_m)} "
            f"| {_mm(cc.rms_m)} / {_mm(cc.max_m)} | {rec} | {'yes' if r.finite else 'NO'} |"
        )
    return "\n".join(rows)
