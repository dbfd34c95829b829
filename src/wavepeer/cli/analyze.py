"""`wavepeer analyze p1.csv p2.csv`: metrics of a live run from its peers' recordings.

Each live recording holds one site's bodies with `step` = the session step (step 0 is the
common start at every site), so the recordings align by row. The merged traces go through
the same metric code as `wavepeer experiment`; `--compare-sim` runs the simulator with the
same parameters and the measured (or given) delay and prints both side by side.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click
import numpy as np

from wavepeer.cli.options import Duration
from wavepeer.errors import ConfigError, RecordingError

COMPARE_KEYS = ("coherency_rms_m", "coherency_max_m", "apparent_mass_kg", "rendered_cube_mass_kg",
                "cube_travel_m", "link_energy_min_j", "device_travel_m",
                "site1_mean_force_in_contact_n", "site2_mean_force_in_contact_n",
                "site1_contact_fraction", "site2_contact_fraction", "continuous_contact", "unstable")


def merge_recordings(paths: list[Path]) -> tuple[Any, Any, Any, int, dict[int, int], list[dict[str, Any]]]:
    """(control, phys, traces, delay_ns, clamp_steps, per-peer metrics) of aligned recordings."""
    from dataclasses import asdict

    from wavepeer.core.scenes import build_worlds
    from wavepeer.experiments.records import load_recording
    from wavepeer.sim.runner import Traces, _link_energy_columns

    recs = [load_recording(p) for p in paths]
    first = recs[0]
    for p, r in zip(paths[1:], recs[1:], strict=True):
        if asdict(r.control) != asdict(first.control) or asdict(r.phys) != asdict(first.phys):
            raise RecordingError(f"{p}: its parameters differ from {paths[0]}'s: not the same session")
    control, phys = first.control, first.phys
    specs = build_worlds(control, phys)
    if len(recs) == 1 and not isinstance(first.metrics.get("peer"), int):
        # a complete recording (every site's bodies: `wavepeer run --record`, `experiment --out`)
        tr0 = first.traces
        if not all(f"O{s.peer}.x_m" in tr0.state or f"D{s.peer}.x_m" in tr0.state for s in specs):
            raise RecordingError(f"{paths[0]}: neither a live peer recording nor a complete one")
        clamp0 = {int(k): int(v) for k, v in (first.metrics.get("clamp_steps") or {}).items()}
        return control, phys, tr0, first.delay_ns, clamp0, [first.metrics]
    peers: dict[int, Any] = {}
    for p, r in zip(paths, recs, strict=True):
        peer = r.metrics.get("peer")
        if not isinstance(peer, int):
            raise RecordingError(f"{p}: not a live peer recording (no 'peer' in its metrics)")
        if peer in peers:
            raise RecordingError(f"{p}: a second recording of peer {peer}")
        peers[peer] = r
    missing = [s.peer for s in specs if s.peer not in peers]
    if missing:
        raise RecordingError(f"recordings of peer(s) {', '.join(map(str, missing))} are missing: "
                             f"give one recording per peer (1..{control.n_peers})")
    n_rows = min(r.traces.t.shape[0] for r in peers.values())  # common session steps
    tr = Traces(control.dt)
    tr.state["t_s"] = np.arange(n_rows, dtype=np.float64) * control.dt
    for r in peers.values():
        for k, v in r.traces.state.items():
            if k != "t_s":
                tr.state[k] = v[:n_rows]
        for k, v in r.traces.per_step.items():
            tr.per_step[k] = v[: n_rows - 1]
    _link_energy_columns(specs, tr)
    delays = [int(r.metadata.get("delay_ns", 0)) for r in peers.values()]
    clamp = {peer: int(r.metrics.get("clamp_steps", {}).get(str(peer), 0)) for peer, r in peers.items()}
    return control, phys, tr, max(delays), clamp, [r.metrics for r in peers.values()]


@click.command(name="analyze")
@click.argument("recordings", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--compare-sim", is_flag=True, help="also run the simulator with the same parameters")
@click.option("--delay", type=Duration("ms"), default=None,
              help="delay of the simulator run [default: the measured one in the recordings]")
@click.option("--json", "as_json", is_flag=True, help="print ONE JSON object")
def command(recordings: tuple[Path, ...], compare_sim: bool, delay: int | None, as_json: bool) -> None:
    """Metrics of a live run (one recording per peer), as `wavepeer experiment` prints them."""
    from wavepeer.experiments.results import json_safe
    from wavepeer.experiments.run import build_result, link_names_of

    try:
        control, phys, tr, measured_ns, clamp, peer_metrics = merge_recordings(list(recordings))
    except RecordingError as err:
        raise click.BadParameter(str(err), param_hint="RECORDINGS") from None
    steps = tr.t.shape[0] - 1
    if steps < 2:
        raise click.BadParameter("the recordings share fewer than 2 steps", param_hint="RECORDINGS")
    non_finite = not all(bool(np.all(np.isfinite(v))) for v in tr.state.values())
    live = build_result(control, phys, steps * control.dt, measured_ns, tr,
                        link_names_of(control, phys), clamp, non_finite)
    m = dict(live.metrics)
    m["live"] = True
    m["timing"] = {str(pm.get("peer")): pm.get("timing") for pm in peer_metrics}
    out: dict[str, Any] = m
    if compare_sim:
        from wavepeer.experiments.run import simulate

        sim_delay = measured_ns if delay is None else delay
        try:
            sim = simulate(scheme=control.scheme, scenario=control.scenario, delay=int(sim_delay),
                           duration=steps * control.dt, peers=control.n_peers, dof=control.dof,
                           device_link=control.device_link, reconstruction=control.reconstruction,
                           packet_rate=control.packet_rate_hz, control_rate=control.control_rate_hz,
                           params=phys, topology=control.topology)
        except ConfigError as err:
            raise click.UsageError(str(err)) from None
        out = {"live": m, "sim": sim.metrics,
               "compare": {k: {"live": m.get(k), "sim": sim.metrics.get(k)}
                           for k in COMPARE_KEYS if k in m}}
    if as_json:
        click.echo(json.dumps(json_safe(out)))
        return
    click.echo(f"live {m['scenario']} / {m['scheme']} / {control.n_peers} peers / measured delay "
               f"{measured_ns / 1e6:g} ms / {m['duration_s']:g} s / {m['reconstruction']}")
    if compare_sim:
        click.echo(f"  {'metric':32s} {'live':>14s} {'sim':>14s}")
        for k, v in out["compare"].items():
            click.echo(f"  {k:32s} {_cell(v['live']):>14s} {_cell(v['sim']):>14s}")
        return
    for k in COMPARE_KEYS:
        if k in m:
            click.echo(f"  {k:32s} {_cell(m[k])}")


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)
