"""`wavepeer run`: the embedded live run (N peers + the emulator, one process, real time).

With no arguments: the paper's Experiment I at 200 ms for 3 s, printed as a summary.
Shared by `wavepeer serve`: the live options, config building (TOML + CLI through one
pydantic model, a bad value is one line naming the field, exit code 2) and printing.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

from wavepeer.cli.options import Duration, ParamSpec, merge_params
from wavepeer.core.params import DEVICE_LINKS, SCHEMES
from wavepeer.errors import ConfigError, SessionError, TransportError

F = TypeVar("F", bound=Callable[..., Any])
M = TypeVar("M")

# pydantic field -> CLI flag, for error messages
FLAGS = {"duration_s": "--duration", "spin_us": "--spin-us", "stale_timeout_s": "--stale-timeout",
         "log_format": "--log-format", "log_level": "--log-level", "remotes": "--remote",
         "params": "--param", "realtime": "--no-realtime", "key_file": "--key-file",
         "watchdog_stale_s": "--watchdog-stale", "watchdog_fade_s": "--watchdog-fade"}


def live_options(f: F) -> F:
    """Options every live command takes (serve and run)."""
    opts = [
        click.option("--config", "config_path", type=click.Path(dir_okay=False, path_type=Path),
                     default=None, help="TOML file with the same keys as the options (CLI wins)"),
        click.option("--scenario", type=click.Choice(["cooperative", "contact"]), default=None,
                     help="Experiment I (cooperative) or II (contact) [default: cooperative]"),
        click.option("--scheme", type=click.Choice(SCHEMES), default=None,
                     help="[default: proposed]"),
        click.option("--duration", type=Duration("s", positive=True), default=None,
                     help="run time, e.g. 3s (bare number: s)"),
        click.option("--peers", type=int, default=None, help="peers in the session [default: 2]"),
        click.option("--dof", type=int, default=None, help="1..3 [default: 1]"),
        click.option("--rate", type=int, default=None, help="control steps per second [default: 1000]"),
        click.option("--packet-rate", type=int, default=None,
                     help="wave packets per second per link [default: 128]"),
        click.option("--reconstruction", type=click.Choice(["passive", "hold"]), default=None,
                     help="[default: passive for live runs]"),
        click.option("--device-link", type=click.Choice(DEVICE_LINKS), default=None,
                     help="[default: observer]"),
        click.option("--seed", type=int, default=None, help="seed of the emulator [default: 0]"),
        click.option("--param", "params", type=ParamSpec(many=False), multiple=True,
                     help="physical parameter NAME=VALUE (b, K_T, m_O, ...), repeatable"),
        click.option("--spin-us", type=float, default=None,
                     help="spin this long before each deadline [default: 500]"),
        click.option("--no-realtime", is_flag=True, default=False,
                     help="do not ask for SCHED_FIFO / 1 ns timer slack"),
        click.option("--key-file", type=click.Path(dir_okay=False), default=None,
                     help="pre-shared key (`wavepeer keygen`): every datagram carries a MAC, "
                          "datagrams without a valid one are dropped and counted"),
        click.option("--watchdog-stale", type=float, default=None,
                     help="seconds of silence before a peer's links fade out [default: 0.5]"),
        click.option("--watchdog-fade", type=float, default=None,
                     help="seconds of the fade out, and back in when packets return [default: 0.3]"),
        click.option("--json", "as_json", is_flag=True, help="print ONE JSON object at exit"),
        click.option("--log-format", type=click.Choice(["console", "json"]), default=None,
                     help="log format on stderr [default: console]"),
        click.option("--log-level", type=click.Choice(["debug", "info", "warning", "error"]),
                     default=None, help="[default: warning]"),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def live_values(kw: dict[str, Any]) -> dict[str, Any]:
    """Pop the shared options from click's kwargs into config-model keys (None = not given)."""
    duration = kw.pop("duration")
    params = merge_params(kw.pop("params"))
    values = {
        "scenario": kw.pop("scenario"), "scheme": kw.pop("scheme"),
        "duration_s": None if duration is None else duration / 1e9,
        "peers": kw.pop("peers"), "dof": kw.pop("dof"), "rate": kw.pop("rate"),
        "packet_rate": kw.pop("packet_rate"), "reconstruction": kw.pop("reconstruction"),
        "device_link": kw.pop("device_link"), "seed": kw.pop("seed"),
        "spin_us": kw.pop("spin_us"), "log_format": kw.pop("log_format"),
        "log_level": kw.pop("log_level"), "key_file": kw.pop("key_file"),
        "watchdog_stale_s": kw.pop("watchdog_stale"), "watchdog_fade_s": kw.pop("watchdog_fade"),
        "params": {name: v[0] for name, v in params} or None,
    }
    if kw.pop("no_realtime"):
        values["realtime"] = False
    return values


def build_config(model: type[M], config_path: Path | None, values: dict[str, Any]) -> M:
    """File values, then CLI values, validated once; errors are one line naming the field."""
    from pydantic import ValidationError

    from wavepeer.runtime.config import config_error_line, load_toml, merge

    file_values: dict[str, Any] = {}
    if config_path is not None:
        try:
            file_values = load_toml(config_path)
        except ConfigError as err:
            raise click.BadParameter(str(err), param_hint="--config") from None
    merged = merge(file_values, values)
    if "params" in file_values and values.get("params"):
        merged["params"] = {**file_values["params"], **values["params"]}
    try:
        return model(**merged)
    except ValidationError as err:
        errs = err.errors()
        loc = tuple(errs[0].get("loc") or ()) if errs else ()
        field = str(loc[0]) if loc else ""
        cli_given = values.get(field) is not None
        line = config_error_line(err, str(config_path) if config_path and not cli_given else "")
        flag = FLAGS.get(field, "--" + field.replace("_", "-"))
        if cli_given:
            raise click.BadParameter(line.split(": ", 1)[-1], param_hint=flag) from None
        raise click.UsageError(line) from None


def run_async(main: Any, on_signal: Callable[[], None]) -> Any:
    """Run `main` on the best loop; SIGINT/SIGTERM call `on_signal` (a clean stop)."""
    from wavepeer.transport.loop import run

    async def wrapped() -> Any:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, on_signal)
        return await main

    return run(wrapped())


def fmt_timing(t: dict[str, Any]) -> str:
    pe = t.get("period_error_us", {})
    return (f"period error p50 {pe.get('p50', 0):g} / p99 {pe.get('p99', 0):g} / "
            f"p99.9 {pe.get('p999', 0):g} / max {pe.get('max', 0):g} us, "
            f"overruns>2ms {t.get('overruns_2ms', 0)}, skipped {t.get('skipped', 0)}, "
            f"{t.get('sched', '?')}, CPU {t.get('cpu_percent', 0):g}%")


def print_metrics(m: dict[str, Any], title: str) -> None:
    click.echo(title)
    skip = {"scenario", "scheme", "delay_ms", "delay_s", "duration_s", "reconstruction",
            "device_link", "peer_stats", "emulator", "live", "final_positions_m", "netem", "seed"}
    for k, v in m.items():
        if k in skip:
            continue
        if isinstance(v, float):
            text = f"{v:.6g}"
        elif isinstance(v, dict):
            text = json.dumps({kk: (round(vv, 6) if isinstance(vv, float) else vv)
                               for kk, vv in v.items()})
        else:
            text = str(v)
        click.echo(f"  {k:32s} {text}")


@click.command(name="run")
@live_options
@click.option("--netem", default=None, metavar="SPEC",
              help="emulated network for wave packets, tc netem grammar [default: 'delay 200ms']")
@click.option("--emulator", type=click.Choice(["relay", "impaired"]), default=None,
              help="in-process relay (one thread) or per-sender impaired transports [default: relay]")
@click.option("--record", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="write the live recording (recording.csv + .json) into this directory")
def command(config_path: Path | None, as_json: bool, netem: str | None, emulator: str | None,
            record: Path | None, **kw: Any) -> None:
    """Run N live peers and the network emulator in this process, in real time.

    Each peer has its own world and its own UDP socket on 127.0.0.1; wave packets cross the
    emulator. Bare `wavepeer run`: Experiment I, proposed scheme, 200 ms, 3 s.
    """
    from wavepeer.runtime.config import RunConfig

    values = live_values(kw)
    values["netem"] = netem
    values["emulator"] = emulator
    cfg = build_config(RunConfig, config_path, values)
    from wavepeer.runtime.logs import configure_logging

    configure_logging(cfg.log_format, cfg.log_level)
    from wavepeer.runtime.embedded import EmbeddedRun

    emb = EmbeddedRun(cfg)
    try:
        stats = run_async(emb.run(), emb.stop)
    except SessionError as err:
        raise click.ClickException(f"session failed: {err}") from None
    except (TransportError, ConfigError) as err:
        raise click.ClickException(str(err)) from None
    result = live_result(emb, cfg)
    m: dict[str, Any] = dict(result.metrics)
    m["live"] = True
    m["ended_by"] = stats["ended_by"]
    m["peer_stats"] = [{k: p[k] for k in ("peer", "steps", "timing", "packets", "session")}
                       for p in stats["peers"]]
    m["emulator"] = stats.get("emulator")
    written = None
    if record is not None:
        written = result.save(record)
    if as_json:
        from wavepeer.experiments.results import json_safe

        click.echo(json.dumps(json_safe(m)))
        return
    print_metrics(m, f"live {m['scenario']} / {m['scheme']} / {cfg.peers} peers / netem "
                     f"'{cfg.netem}' / {m['duration_s']:g} s / {cfg.reconstruction}")
    for p in stats["peers"]:
        pk = p["packets"]
        click.echo(f"  peer {p['peer']}: sent {pk['sent']}, received {pk['received']}, "
                   f"rejected {sum(pk['rejected'].values())}, used after "
                   f"{pk.get('age_steps', {}).get('p50')} steps (p50)")
    if stats["peers"]:
        click.echo("  timing: " + fmt_timing(stats["peers"][0]["timing"]))
    if written is not None:
        click.echo(f"wrote {written}")


def live_result(emb: Any, cfg: Any) -> Any:
    """Metrics of the embedded run's traces, as `wavepeer experiment` computes them."""
    from wavepeer.experiments.run import build_result, link_names_of
    from wavepeer.netem.spec import parse_netem

    live = emb.live
    tr = live.traces()
    control = cfg.control()
    phys = cfg.physical()
    steps = max(0, tr.t.shape[0] - 1)
    duration = steps / control.control_rate_hz
    clamp = {lw.peer: int(lw.world.clamp_steps) for lw in live.worlds}
    non_finite = any(lw.world.has_non_finite() for lw in live.worlds)
    return build_result(control, phys, duration, parse_netem(cfg.netem).delay_ns, tr,
                        link_names_of(control, phys), clamp, non_finite, cfg.seed, cfg.netem)
