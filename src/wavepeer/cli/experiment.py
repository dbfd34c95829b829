"""`wavepeer experiment cooperative|contact`: one run of the paper's Experiment I or II."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from wavepeer.cli.options import Duration, ParamSpec, merge_params
from wavepeer.core.params import DEVICE_LINKS, RECONSTRUCTIONS, SCHEMES
from wavepeer.errors import ConfigError

_HINTS = {"scheme": "--scheme", "n_peers": "--peers", "dof": "--dof", "packet_rate": "--packet-rate",
          "control_rate": "--control-rate", "netem": "--netem", "reference scheme": "--scheme",
          "duration": "--duration", "beyond the measured stability": "--peers"}


def _hint(message: str) -> str | None:
    for key, hint in _HINTS.items():
        if key in message:
            return hint
    return None


def _common(f: Callable[..., Any]) -> Callable[..., Any]:
    opts = [
        click.option("--delay", type=Duration("ms"), default=None,
                     help="constant one-way delay, e.g. 200ms, 0.2s (bare number: ms) [default: 200ms]"),
        click.option("--netem", "netem", default=None, metavar="SPEC",
                     help="netem-style link spec instead of --delay (needs the simulator's netem links)"),
        click.option("--seed", type=int, default=0, show_default=True, help="seed of the netem links"),
        click.option("--duration", type=Duration("s", positive=True), default="2s", show_default=True,
                     help="simulated time, e.g. 2s, 500ms (bare number: s)"),
        click.option("--peers", type=click.IntRange(2, None), default=2, show_default=True),
        click.option("--dof", type=click.IntRange(1, 3), default=1, show_default=True),
        click.option("--device-link", type=click.Choice(DEVICE_LINKS), default="observer", show_default=True),
        click.option("--reconstruction", type=click.Choice(RECONSTRUCTIONS), default="hold", show_default=True),
        click.option("--packet-rate", type=click.IntRange(1, None), default=128, show_default=True,
                     help="packets per second per link"),
        click.option("--control-rate", type=click.IntRange(1, None), default=1000, show_default=True,
                     help="control steps per second"),
        click.option("--param", "params", type=ParamSpec(many=False), multiple=True,
                     help="physical parameter NAME=VALUE (b, K_T, B_T, K_VC, B_VC, m_HD, m_O, ...), repeatable"),
        click.option("--json", "as_json", is_flag=True, help="print one JSON object of metrics"),
        click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
                     help="write the recording (CSV + JSON) and a PNG figure here"),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def _run(scenario: str, scheme: str, delay: int | None, netem: str | None, seed: int, duration: int,
         peers: int, dof: int, device_link: str, reconstruction: str, packet_rate: int, control_rate: int,
         params: tuple[tuple[str, tuple[float, ...]], ...], as_json: bool, out: Path | None) -> None:
    from wavepeer.experiments.run import simulate

    if netem is not None and delay is not None:
        raise click.UsageError("--delay and --netem are mutually exclusive")
    point = {name: values[0] for name, values in merge_params(params)}
    try:
        result = simulate(scheme=scheme, scenario=scenario, delay=200_000_000 if delay is None else delay,
                          duration=duration / 1e9, peers=peers, dof=dof, device_link=device_link,
                          reconstruction=reconstruction, packet_rate=packet_rate, control_rate=control_rate,
                          params=point, netem=netem, seed=seed)
    except ConfigError as err:
        hint = _hint(str(err))
        if hint is not None:
            raise click.BadParameter(str(err), param_hint=hint) from err
        raise click.UsageError(str(err)) from err
    written: list[Path] = []
    if out is not None:
        written.append(result.save(out))
        written.append(out / "recording.csv")
        try:
            result.plot(out / "figure.png")
            written.append(out / "figure.png")
        except ImportError:
            click.echo("matplotlib is not installed (pip install wavepeer[plot]): no figure", err=True)
    if as_json:
        click.echo(result.to_json())
        return
    _table(result.metrics)
    for p in written:
        click.echo(f"wrote {p}")


def _table(m: dict[str, Any]) -> None:
    click.echo(f"{m['scenario']} / {m['scheme']} / delay {m['delay_ms']:g} ms / {m['duration_s']:g} s / "
               f"{m['reconstruction']} / device link {m['device_link']}")
    for k, v in m.items():
        if k in {"scenario", "scheme", "delay_ms", "delay_s", "duration_s", "reconstruction", "device_link"}:
            continue
        if isinstance(v, float):
            text = f"{v:.6g}"
        elif isinstance(v, dict):
            text = json.dumps({kk: (round(vv, 6) if isinstance(vv, float) else vv) for kk, vv in v.items()})
        else:
            text = str(v)
        click.echo(f"  {k:32s} {text}")


@click.group(name="experiment")
def command() -> None:
    """The paper's experiments, one run each (virtual time)."""


@command.command()
@click.option("--scheme", type=click.Choice(SCHEMES), default="proposed", show_default=True)
@_common
def cooperative(scheme: str, **kw: Any) -> None:
    """Experiment I: peer 1 pushes the shared cube (and peer 2) with 3 N."""
    _run("cooperative", scheme, **kw)


@command.command()
@click.option("--scheme", type=click.Choice(SCHEMES), default="proposed", show_default=True,
              help="only `proposed` can render user-to-user contact")
@_common
def contact(scheme: str, **kw: Any) -> None:
    """Experiment II: peer 1 pushes peer 2 directly (proposed scheme only)."""
    _run("contact", scheme, **kw)
