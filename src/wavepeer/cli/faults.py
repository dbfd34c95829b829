"""`wavepeer faults`: the virtual-time fault matrix on Experiment I (docs/RELIABILITY.md)."""

from __future__ import annotations

import json

import click

from wavepeer.cli.options import ChoiceList, Duration
from wavepeer.core.params import RECONSTRUCTIONS
from wavepeer.errors import ConfigError
from wavepeer.sim.faults import FAULTS


@click.command("faults")
@click.option("--json", "as_json", is_flag=True, help="print a JSON list, one object per run")
@click.option("--duration", type=Duration("s", positive=True), default="6s", show_default=True,
              help="simulated time per run; the fault acts on packets sent in [D/6, D/2)")
@click.option("--only", "only", type=ChoiceList(tuple(FAULTS)), default=None,
              help=f"comma-separated faults to run: {', '.join(FAULTS)} [default: all]")
@click.option("--reconstruction", "recons", type=ChoiceList(RECONSTRUCTIONS), default="passive,hold",
              show_default=True, help="reconstructions to compare")
@click.option("--seed", type=click.IntRange(0, None), default=0, show_default=True,
              help="seed of the netem fault models")
def command(as_json: bool, duration: int, only: tuple[str, ...] | None, recons: tuple[str, ...],
            seed: int) -> None:
    """Run Experiment I (proposed scheme, 200 ms) through loss, bursts, an outage, jitter,
    duplication and corruption; print force, energy, coherency and recovery per fault."""
    from wavepeer.sim.faults import render_table, run_matrix

    try:
        results = run_matrix(only, recons, duration / 1e9, seed)
    except ConfigError as err:
        raise click.BadParameter(str(err), param_hint="--duration") from None
    if as_json:
        click.echo(json.dumps([r.as_dict() for r in results], indent=2))
        return
    click.echo(render_table(results))
    click.echo(
        "\ncoherency in mm (RMS / max) before, during and after the fault window; recovery: "
        "trailing 250 ms RMS back within 2x clean + 1 mm until the end"
    )
