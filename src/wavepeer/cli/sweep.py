"""`wavepeer sweep`: both schemes over many delays (and parameters), with figures and claims.md."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import Any

import click

from wavepeer.cli.options import ChoiceList, DelayList, Duration, ParamSpec, merge_params
from wavepeer.core.params import DEVICE_LINKS, RECONSTRUCTIONS, SCENARIOS, SCHEMES
from wavepeer.errors import ConfigError


def _run_name(key: tuple[str, str, str, str, int]) -> str:
    scenario, scheme, rec, label, delay = key
    tag = "".join(ch if ch.isalnum() or ch in "=.-" else "_" for ch in label.replace(", ", "_"))
    return f"{scenario}-{scheme}-{rec}-{delay / 1e6:g}ms" + (f"-{tag}" if tag else "")


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """One row per run; the union of columns (empty where a scenario has no such metric)."""
    cols: dict[str, None] = {}
    for r in rows:
        cols.update(dict.fromkeys(r))
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(cols), restval="")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})


@click.command(name="sweep")
@click.option("--delays", type=DelayList(), default="0,50,100,200,500ms", show_default=True,
              help="delay list (0,50,100ms: a trailing unit applies to bare values) or range 0:500:1ms (inclusive)")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True, help="output directory")
@click.option("--schemes", type=ChoiceList(SCHEMES), default=None,
              help="comma-separated schemes [default: proposed,reference; contact: proposed]")
@click.option("--scenario", type=click.Choice(SCENARIOS), default="cooperative", show_default=True,
              help="cooperative also runs Experiment II at the same delays for claim 3")
@click.option("--param", "params", type=ParamSpec(many=True), multiple=True,
              help="sweep a physical parameter too: NAME=V1,V2,... or NAME=START:STOP:STEP (cartesian product)")
@click.option("--reconstruction", "reconstructions", type=ChoiceList(RECONSTRUCTIONS), default="hold",
              show_default=True, help="hold, passive or hold,passive")
@click.option("--duration", type=Duration("s", positive=True), default="2s", show_default=True)
@click.option("--peers", type=click.IntRange(2, None), default=2, show_default=True)
@click.option("--device-link", type=click.Choice(DEVICE_LINKS), default="observer", show_default=True)
@click.option("--packet-rate", type=click.IntRange(1, None), default=128, show_default=True)
@click.option("--control-rate", type=click.IntRange(1, None), default=1000, show_default=True)
@click.option("--no-recordings", is_flag=True, help="do not write per-run recordings")
@click.option("--no-plots", is_flag=True, help="do not write PNG figures")
@click.option("--json", "as_json", is_flag=True, help="print one JSON summary object on stdout")
@click.option("--quiet", "-q", is_flag=True, help="no progress bar")
def command(delays: list[int], out: Path, schemes: tuple[str, ...] | None, scenario: str,
            params: tuple[tuple[str, tuple[float, ...]], ...], reconstructions: tuple[str, ...], duration: int,
            peers: int, device_link: str, packet_rate: int, control_rate: int, no_recordings: bool,
            no_plots: bool, as_json: bool, quiet: bool) -> None:
    """Sweep both schemes over delays; write results.csv/json, recordings, figures and claims.md."""
    from wavepeer.experiments.sweep import SweepConfig, sweep

    if schemes is None:
        schemes = SCHEMES if scenario == "cooperative" else ("proposed",)
    if scenario == "contact" and "reference" in schemes:
        raise click.BadParameter("the reference scheme cannot render user-to-user contact", param_hint="--schemes")
    try:
        cfg = SweepConfig(delays_ns=tuple(delays), schemes=schemes, scenario=scenario,
                          params=merge_params(params), reconstructions=reconstructions,
                          duration_s=duration / 1e9, peers=peers, device_link=device_link,
                          packet_rate=packet_rate, control_rate=control_rate)
        for scen, scheme, rec, _, point in cfg.jobs():
            cfg.control(scen, scheme, rec)
            cfg.phys(point)
    except ConfigError as err:
        raise click.UsageError(str(err)) from err
    out.mkdir(parents=True, exist_ok=True)
    rec_dir = out / "recordings"

    def on_result(key: tuple[str, str, str, str, int], res: Any) -> None:
        if not no_recordings:
            res.save(rec_dir, _run_name(key))

    show = not quiet and sys.stderr.isatty()
    total = cfg.total_runs()
    try:
        if show:
            with click.progressbar(length=total, label=f"{total} runs", file=sys.stderr) as bar:
                result = sweep(cfg, on_result=on_result, progress=bar.update)
        else:
            result = sweep(cfg, on_result=on_result)
    except ConfigError as err:
        raise click.UsageError(str(err)) from err
    write_csv(result.rows, out / "results.csv")
    summary = result.to_json_dict()
    (out / "results.json").write_text(json.dumps(summary, indent=1) + "\n")
    (out / "claims.md").write_text(result.claims_markdown())
    figures: list[Path] = []
    if not no_plots:
        try:
            from wavepeer.plots import write_sweep_figures

            figures = write_sweep_figures(result, out)
        except ImportError:
            click.echo("matplotlib is not installed (pip install wavepeer[plot]): no figures", err=True)
    if as_json:
        click.echo(json.dumps({k: summary[k] for k in ("config", "unstable_delays_ms", "passive_vs_hold")}
                              | {"claims": {g: {c["key"]: c["verdict"] for c in cs}
                                            for g, cs in summary["claims"].items()},
                                 "runs": len(result.rows), "out": str(out)}))
        return
    _report(result, out, figures)


def _report(result: Any, out: Path, figures: list[Path]) -> None:
    for group, rows in result.groups().items():
        click.echo(f"[{group}]")
        coop = [r for r in rows if r["scenario"] == "cooperative"]
        if coop and len(coop) <= 40:
            click.echo(f"  {'scheme':10s} {'delay ms':>8s} {'coh RMS mm':>10s} {'coh max mm':>10s} "
                       f"{'app. mass kg':>12s} {'rendered kg':>11s}  unstable")
            for r in coop:
                click.echo(f"  {r['scheme']:10s} {r['delay_ms']:8g} {_mm(r['coherency_rms_m']):>10s} "
                           f"{_mm(r['coherency_max_m']):>10s} {_g(r['apparent_mass_kg']):>12s} "
                           f"{_g(r['rendered_cube_mass_kg']):>11s}  {'yes' if r['unstable'] else ''}")
        for c in result.claims()[group]:
            click.echo(f"  claim {c.key}: {c.verdict} ({c.summary})")
        for key, ds in result.unstable()[group].items():
            click.echo(f"  unstable {key}: {len(ds)}" + (": " + ", ".join(f"{d:g}" for d in ds) + " ms" if ds else ""))
    for c in result.comparison():
        click.echo(f"passive vs hold, {c['scheme']}{c['label']}: {c['n']} stable delays, apparent mass rel. diff "
                   f"median {c['mass_median']:.2%} max {c['mass_max']:.2%}; coherency RMS median "
                   f"{c['coh_median']:.2%} max {c['coh_max']:.2%}")
    click.echo(f"wrote {out / 'results.csv'}, {out / 'results.json'}, {out / 'claims.md'}"
               + (f" and {len(figures)} figures" if figures else ""))


def _mm(v: Any) -> str:
    return "n/a" if v is None else f"{float(v) * 1000:.3g}"


def _g(v: Any) -> str:
    return "n/a" if v is None else f"{float(v):.4g}"
