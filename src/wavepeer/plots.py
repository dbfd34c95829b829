"""Figures of the experiments (the only module that imports matplotlib, lazily, Agg backend).

Figures follow the paper's: Fig. 7 coherency e(t), Fig. 8 cube positions at each peer,
Fig. 9 rendered cube mass against delay with the b*T law, Fig. 11 user-to-user contact;
plus a stability map. Everything takes results, never runs a simulation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from wavepeer.experiments.results import SimResult
    from wavepeer.experiments.sweep import RunKey, SweepResult

COLORS = {"proposed": "tab:blue", "reference": "tab:orange"}
DPI = 90


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(fig: Any, path: str | Path | None) -> Any:
    fig.tight_layout()
    if path is not None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=DPI)
        _plt().close(fig)
    return fig


def effective_delay_s(delay_ns: int, control_rate_hz: int, packet_rate_hz: int) -> float:
    """T_eff of the b*T law: the latency in whole steps, L*dt, plus half a packet interval.

    L = max(1, ceil(T_d/dt)) is when a packet is first used; a held sample is on average
    half a packet interval (1/(2 f_pkt), 3.9 ms at 128 Hz) old on top of that.
    """
    dt_ns = 1_000_000_000 // control_rate_hz
    steps = max(1, -(-delay_ns // dt_ns))
    return steps * dt_ns / 1e9 + 0.5 / packet_rate_hz


def plot_result(result: SimResult, path: str | Path | None = None) -> Any:
    """One run: positions, then coherency (Exp. I) or contact forces (Exp. II), then link energy."""
    plt = _plt()
    tr = result.traces
    t, ts = tr.t, tr.t[:-1]
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    bodies = sorted({k.split(".")[0] for k in tr.state if k.endswith(".x_m")})
    for b in bodies:
        axes[0].plot(t, tr.state[f"{b}.x_m"], label=b, lw=1)
    axes[0].set_ylabel("x (m)")
    axes[0].legend(fontsize=7, ncol=3)
    if result.control.scenario == "cooperative":
        e = tr.state["O1.x_m"] - tr.state["O2.x_m"]
        axes[1].plot(t, e * 1000, color="k", lw=1)
        axes[1].set_ylabel("e = x_O1 - x_O2 (mm)")
    else:
        for name in ("D1-RDP21", "RDP12-D2"):
            axes[1].plot(ts, tr.per_step[f"{name}.force_N"], label=name, lw=1)
        axes[1].set_ylabel("contact force (N)")
        axes[1].legend(fontsize=7)
    for link in result.link_names:
        axes[2].plot(ts, tr.per_step[f"{link}.energy_J"], label=link, lw=1)
    axes[2].set_ylabel("link energy E (J)")
    axes[2].set_xlabel("t (s)")
    axes[2].legend(fontsize=7)
    m = result.metrics
    axes[0].set_title(f"{m['scenario']} / {m['scheme']} / {m['delay_ms']:g} ms / {m['reconstruction']}"
                      + ("  UNSTABLE" if m.get("unstable") else ""), fontsize=9)
    return _finish(fig, path)


def _kept(kept: Mapping[RunKey, SimResult], scenario: str, scheme: str, delay: int) -> SimResult | None:
    for key, res in kept.items():
        if key[0] == scenario and key[1] == scheme and key[4] == delay:
            return res
    return None


def fig_coherency(kept: Mapping[RunKey, SimResult], delays: Sequence[int], path: str | Path | None = None) -> Any:
    """Fig. 7: e(t) of both schemes, one panel per delay."""
    plt = _plt()
    fig, axes = plt.subplots(len(delays), 1, figsize=(7, 2.4 * len(delays)), squeeze=False, sharex=True)
    for ax, d in zip(axes[:, 0], delays, strict=True):
        for scheme in ("reference", "proposed"):
            r = _kept(kept, "cooperative", scheme, d)
            if r is not None:
                e = r.traces.state["O1.x_m"] - r.traces.state["O2.x_m"]
                ax.plot(r.traces.t, e * 1000, color=COLORS[scheme], lw=1,
                        label=f"{scheme} (RMS {r.metrics['coherency_rms_m'] * 1000:.2f} mm)")
        ax.set_title(f"position coherency, T_d = {d / 1e6:g} ms", fontsize=9)
        ax.set_ylabel("x_O1 - x_O2 (mm)")
        ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t (s)")
    return _finish(fig, path)


def fig_positions(kept: Mapping[RunKey, SimResult], delays: Sequence[int], path: str | Path | None = None) -> Any:
    """Fig. 8: cube copy positions x_O1, x_O2 for each scheme and delay."""
    plt = _plt()
    fig, axes = plt.subplots(len(delays), 2, figsize=(9, 2.6 * len(delays)), squeeze=False, sharex=True)
    for row, d in enumerate(delays):
        for col, scheme in enumerate(("reference", "proposed")):
            ax = axes[row, col]
            r = _kept(kept, "cooperative", scheme, d)
            if r is not None:
                ax.plot(r.traces.t, r.traces.state["O1.x_m"], lw=1.2, label="cube at peer 1")
                ax.plot(r.traces.t, r.traces.state["O2.x_m"], lw=1, ls="--", label="cube at peer 2")
                ax.text(0.02, 0.9, f"rendered {r.metrics['rendered_cube_mass_kg']:.2f} kg",
                        transform=ax.transAxes, fontsize=7)
            ax.set_title(f"{scheme}, T_d = {d / 1e6:g} ms", fontsize=9)
            ax.set_ylabel("x (m)")
            ax.legend(fontsize=7, loc="lower right")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    return _finish(fig, path)


def _coop_rows(rows: Sequence[Mapping[str, Any]], scheme: str, group: str | None) -> list[Mapping[str, Any]]:
    out = [r for r in rows if r["scenario"] == "cooperative" and r["scheme"] == scheme
           and (group is None or r["group"] == group)]
    return sorted(out, key=lambda r: float(r["delay_ns"]))


def fig_mass(rows: Sequence[Mapping[str, Any]], b: float, m_O: float, packet_rate_hz: int,
             control_rate_hz: int, group: str | None = None, path: str | Path | None = None) -> Any:
    """Fig. 9: rendered cube mass against delay, both schemes, with m_O + b*T_eff and the ideal."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    delays: list[float] = []
    for scheme in ("reference", "proposed"):
        rs = _coop_rows(rows, scheme, group)
        st = [r for r in rs if not r["unstable"]]
        un = [r for r in rs if r["unstable"]]
        delays += [float(r["delay_ms"]) for r in rs]
        ax.plot([r["delay_ms"] for r in st], [r["rendered_cube_mass_kg"] for r in st], "o-" if len(st) < 60 else "-",
                color=COLORS[scheme], ms=4, lw=1, label=scheme)
        if un:
            ax.plot([r["delay_ms"] for r in un], [0.0] * len(un), "x", color=COLORS[scheme],
                    label=f"{scheme}: unstable ({len(un)})")
    if delays:
        grid = np.linspace(min(delays), max(delays), 200)
        theory = [m_O + b * effective_delay_s(int(d * 1e6), control_rate_hz, packet_rate_hz) for d in grid]
        ax.plot(grid, theory, "k--", lw=1, label="theoretical m_O + b*T_eff")
        ax.axhline(m_O, color="gray", lw=1, ls=":", label=f"ideal {m_O:g} kg")
    ax.set_xlabel("one-way delay T_d (ms)")
    ax.set_ylabel("rendered cube mass (kg)")
    ax.set_title("cube mass rendered to peer 1 (M - 2 m_HD)", fontsize=9)
    ax.legend(fontsize=7)
    return _finish(fig, path)


def fig_contact(kept: Mapping[RunKey, SimResult], delays: Sequence[int], path: str | Path | None = None) -> Any:
    """Fig. 11: positions and contact forces at both sites, one column per delay."""
    plt = _plt()
    fig, axes = plt.subplots(2, len(delays), figsize=(4.5 * len(delays), 5.5), squeeze=False, sharex=True)
    for col, d in enumerate(delays):
        r = _kept(kept, "contact", "proposed", d)
        if r is None:
            continue
        tr = r.traces
        for b in ("D1", "RDP21", "D2", "RDP12"):
            axes[0, col].plot(tr.t, tr.state[f"{b}.x_m"], lw=1, label=b)
        axes[0, col].set_title(f"Exp. II, T_d = {d / 1e6:g} ms ("
                               + ("continuous" if r.metrics["continuous_contact"] else "bouncing") + ")", fontsize=9)
        axes[0, col].set_ylabel("x (m)")
        axes[0, col].legend(fontsize=7, ncol=2)
        axes[1, col].plot(tr.t[:-1], tr.per_step["D1-RDP21.force_N"], lw=1, label="site 1: D1-RDP21")
        axes[1, col].plot(tr.t[:-1], tr.per_step["RDP12-D2.force_N"], lw=1, label="site 2: RDP12-D2")
        axes[1, col].set_ylabel("contact force (N)")
        axes[1, col].set_xlabel("t (s)")
        axes[1, col].legend(fontsize=7)
    return _finish(fig, path)


def fig_stability(rows: Sequence[Mapping[str, Any]], energy_threshold: float, coherency_threshold: float,
                  path: str | Path | None = None) -> Any:
    """Stability map: link energy min and coherency max against delay, unstable runs marked."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    groups = sorted({str(r["group"]) for r in rows if r["scenario"] == "cooperative"})
    for g in groups:
        for scheme in ("proposed", "reference"):
            rs = _coop_rows(rows, scheme, g)
            if not rs:
                continue
            d = np.array([float(r["delay_ms"]) for r in rs])
            emin = np.array([_f(r["link_energy_min_j"]) for r in rs])
            cmax = np.array([_f(r["coherency_max_m"]) for r in rs])
            un = np.array([bool(r["unstable"]) for r in rs])
            label = f"{scheme}, {g.removeprefix('reconstruction=')}"
            ls = "-" if "passive" not in g else ":"
            line = axes[0].plot(d, np.clip(-emin, 1e-6, 1e12), ls, lw=1, label=label,
                                color=COLORS[scheme] if "passive" not in g else None)[0]
            axes[1].plot(d, np.clip(cmax, 1e-5, 1e6), ls, lw=1, color=line.get_color(), label=label)
            axes[1].plot(d[un], np.clip(cmax[un], 1e-5, 1e6), "x", color=line.get_color(), ms=5)
            axes[0].plot(d[un], np.clip(-emin[un], 1e-6, 1e12), "x", color=line.get_color(), ms=5)
    axes[0].axhline(-energy_threshold, color="r", lw=0.8, ls="--", label=f"threshold {energy_threshold:g} J")
    axes[1].axhline(coherency_threshold, color="r", lw=0.8, ls="--", label=f"threshold {coherency_threshold:g} m")
    axes[0].set_yscale("log")
    axes[1].set_yscale("log")
    axes[0].set_ylabel("-min link energy (J), clipped at 1e-6")
    axes[1].set_ylabel("coherency max (m)")
    axes[1].set_xlabel("one-way delay T_d (ms)")
    axes[0].set_title("stability map (x: unstable)", fontsize=9)
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    return _finish(fig, path)


def _f(v: Any) -> float:
    return float("nan") if v is None else float(v)


def write_sweep_figures(result: SweepResult, directory: str | Path) -> list[Path]:
    """The sweep's PNGs into `directory`; returns their paths."""
    from wavepeer.experiments.results import UNSTABLE_COHERENCY_M, UNSTABLE_LINK_ENERGY_J
    from wavepeer.experiments.sweep import figure_delays

    d = Path(directory)
    cfg = result.config
    shown = figure_delays(cfg.delays_ns)
    out: list[Path] = []
    coop = any(k[0] == "cooperative" for k in result.kept)
    first_group = str(result.rows[0]["group"]) if result.rows else None
    if coop:
        for name, fn in (("fig7_coherency.png", fig_coherency), ("fig8_positions.png", fig_positions)):
            fn(result.kept, shown, d / name)
            out.append(d / name)
        phys = cfg.phys(cfg.points()[0][1])
        fig_mass(result.rows, phys.object_link.b, phys.m_O, cfg.packet_rate, cfg.control_rate,
                 first_group, d / "fig9_rendered_mass.png")
        out.append(d / "fig9_rendered_mass.png")
        fig_stability(result.rows, UNSTABLE_LINK_ENERGY_J, UNSTABLE_COHERENCY_M, d / "stability_map.png")
        out.append(d / "stability_map.png")
    if any(k[0] == "contact" for k in result.kept):
        fig_contact(result.kept, shown, d / "fig11_contact.png")
        out.append(d / "fig11_contact.png")
    return out
