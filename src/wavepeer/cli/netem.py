"""`wavepeer netem`: a UDP relay that emulates a network (replaces the paper's WANem box)."""

from __future__ import annotations

import asyncio
import contextlib
import gc
import json
import logging
import signal
import tomllib
from pathlib import Path
from typing import Any

import click

from wavepeer.errors import ConfigError, NetemOptionError, NetemSpecError, TransportError

# CLI option name -> (spec_from_options keyword, NetemSpec fields it sets)
_SHORT: dict[str, tuple[str, tuple[str, ...]]] = {
    "delay": ("delay", ("delay_ns",)),
    "jitter": ("jitter", ("jitter_ns",)),
    "distribution": ("distribution", ("distribution",)),
    "correlation": ("correlation", ("delay_correlation",)),
    "loss": ("loss", ("loss",)),
    "loss_correlation": ("loss_correlation", ("loss",)),
    "loss_burst": ("burst", ("loss",)),
    "duplicate": ("duplicate", ("duplicate",)),
    "corrupt": ("corrupt", ("corrupt",)),
    "rate": ("rate", ("rate_bps",)),
    "queue_limit": ("limit", ("queue_limit",)),
    "ordering": ("ordering", ("ordering",)),
}
_SPEC_KEYWORDS = {kw: opt for opt, (kw, _) in _SHORT.items()}


def _flag(opt: str) -> str:
    return "--" + opt.replace("_", "-")


def _option_error(e: NetemOptionError, prefix: str = "") -> click.UsageError:
    flag = _flag(_SPEC_KEYWORDS.get(e.option, e.option)) if e.option != "netem" else "--netem"
    return click.BadParameter(e.message, param_hint=f"{prefix}{flag}")


def build_spec(netem: str | None, short: dict[str, Any], *, where: str = "") -> Any:
    """A NetemSpec from --netem and/or the short options; a field set differently by both
    is a conflict (UsageError naming the options)."""
    from wavepeer.netem.spec import NetemSpec, parse_netem, spec_from_options

    given = {k: v for k, v in short.items() if v is not None}
    base = NetemSpec()
    if netem is not None:
        try:
            base = parse_netem(netem)
        except NetemSpecError as e:
            raise click.BadParameter(str(e), param_hint=f"{where}--netem") from None
    try:
        spec = spec_from_options(base=base, **{_SHORT[k][0]: v for k, v in given.items()})
    except NetemOptionError as e:
        raise _option_error(e, where) from None
    except NetemSpecError as e:
        raise click.UsageError(f"{where}{e}") from None
    if netem is not None:
        default = NetemSpec()
        for opt in given:
            for fld in _SHORT[opt][1]:
                set_by_netem = getattr(base, fld) != getattr(default, fld)
                if set_by_netem and getattr(spec, fld) != getattr(base, fld):
                    raise click.UsageError(
                        f"{where}--netem {netem!r} and {_flag(opt)} both set {fld}; give one"
                    )
    return spec


def _routes_from_config(
    path: Path, cli_spec: Any, cli_spec_given: bool
) -> tuple[list[Any], dict[str, Any]]:
    from wavepeer.netem.relay import RouteConfig
    from wavepeer.transport.base import parse_address

    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise click.BadParameter(f"{path}: {e}", param_hint="--config") from None
    extra = {k: doc[k] for k in ("seed",) if k in doc}
    default = cli_spec
    if not cli_spec_given and ("netem" in doc or "impair" in doc):
        default = build_spec(
            doc.get("netem"), _short_table(doc.get("impair", {}), str(path)), where=f"{path}: "
        )
    routes = []
    raw_routes = doc.get("route", [])
    if not isinstance(raw_routes, list):
        raise click.BadParameter(
            f"{path}: [[route]] must be an array of tables", param_hint="--config"
        )
    for i, r in enumerate(raw_routes):
        where = f"{path}: route {i + 1}: "
        if not isinstance(r, dict) or "listen" not in r or "to" not in r:
            raise click.BadParameter(f"{where}needs listen and to", param_hint="--config")
        unknown = set(r) - {"listen", "to", "netem", "impair", "name"}
        if unknown:
            raise click.BadParameter(
                f"{where}unknown keys {sorted(unknown)}", param_hint="--config"
            )
        try:
            listen = parse_address(str(r["listen"]), what="listen address")
            target = parse_address(str(r["to"]), what="target address")
        except TransportError as e:
            raise click.BadParameter(f"{where}{e}", param_hint="--config") from None
        spec = default
        if "netem" in r or "impair" in r:
            spec = build_spec(r.get("netem"), _short_table(r.get("impair", {}), where), where=where)
        routes.append(RouteConfig(listen, target, spec, str(r.get("name", ""))))
    return routes, extra


def _short_table(table: Any, where: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise click.BadParameter(f"{where}impair must be a table", param_hint="--config")
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = k.replace("-", "_")
        if key not in _SHORT:
            raise click.BadParameter(f"{where}unknown impairment {k!r}", param_hint="--config")
        out[key] = str(v)
    return out


def _configure_logs(verbose: int) -> None:
    import structlog

    level = logging.WARNING if verbose == 0 else logging.INFO if verbose == 1 else logging.DEBUG
    structlog.configure(wrapper_class=structlog.make_filtering_bound_logger(level))


def _human(stats: dict[str, Any]) -> str:
    e = stats["delay_error_us"]
    lines = [
        f"forwarded {stats['forwarded']}  dropped {stats['dropped']}  duplicated {stats['duplicated']}"
        f"  reordered {stats['reordered']}  corrupted {stats['corrupted']}  received {stats['received']}",
        f"delay error |sent-requested| us: p50 {e['p50']}  p99 {e['p99']}  p99.9 {e['p999']}  max {e['max']}"
        f"  ({e['samples']} samples)   cpu {stats['cpu_percent']}% of one core over {stats['duration_s']} s",
    ]
    for r in stats["routes"]:
        lines.append(
            f"  {r['name']} [{r['spec'] or 'no impairment'}]: received {r['received']} forwarded {r['forwarded']}"
            f" dropped {r['dropped']} (loss {r['dropped_loss']}, queue {r['dropped_queue']},"
            f" overflow {r['overflow']}, send errors {r['send_errors']})"
        )
    return "\n".join(lines)


async def _serve(relay: Any, duration_s: float | None, announce: Any) -> dict[str, Any]:
    loop = asyncio.get_running_loop()
    done = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):  # non-Unix loops
            loop.add_signal_handler(sig, done.set)
    await relay.start()
    announce(relay)
    try:
        if duration_s is None:
            await done.wait()
        else:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(done.wait(), duration_s)
    finally:
        await relay.stop()
    stats: dict[str, Any] = relay.stats()
    return stats


def _duration_cb(ctx: click.Context, param: click.Parameter, value: str | None) -> float | None:
    if value is None:
        return None
    from wavepeer.netem.units import parse_duration_ns

    try:
        ns = parse_duration_ns(value, default_unit="s", what="duration")
    except NetemSpecError as e:
        raise click.BadParameter(str(e)) from None
    return ns / 1e9


_EPILOG = """\b
Routes: each route is ONE direction, LISTEN=TARGET: datagrams arriving at LISTEN are
impaired and sent from the LISTEN socket to TARGET. Replies need their own route.
Without --listen/--to, --route or --config, the relay serves the default `wavepeer serve`
pair in both directions:
  127.0.0.1:9101 -> 127.0.0.1:9002   (peer 1 on 9001 sends to 9101)
  127.0.0.1:9102 -> 127.0.0.1:9001   (peer 2 on 9002 sends to 9102)
Per-route impairment: --route '127.0.0.1:9101=127.0.0.1:9002@delay 200ms loss 1%'
(tc netem grammar after the @). See docs/RELAY.md.
"""


@click.command("netem", epilog=_EPILOG)
@click.option("--listen", metavar="HOST:PORT", help="Listen address of a single route (with --to).")
@click.option("--to", "to", metavar="HOST:PORT", help="Target of the single --listen route.")
@click.option(
    "--route",
    "routes",
    multiple=True,
    metavar="LISTEN=TARGET[@SPEC]",
    help="A one-way route; repeat for several. SPEC (tc netem grammar) overrides the options.",
)
@click.option(
    "--config",
    "config",
    type=click.Path(dir_okay=False, path_type=Path),
    help="TOML file with [[route]] tables (listen, to, netem or [route.impair]).",
)
@click.option(
    "--netem",
    "netem",
    metavar="SPEC",
    help="Impairment in tc netem grammar, e.g. 'delay 200ms 10ms loss 1%'.",
)
@click.option("--delay", help="Mean one-way delay, e.g. 200ms (bare number: ms).")
@click.option("--jitter", help="Delay jitter, e.g. 10ms.")
@click.option("--distribution", help="Jitter distribution: uniform, normal, pareto, paretonormal.")
@click.option("--correlation", help="Correlation of successive delays, e.g. 25%.")
@click.option("--loss", help="Loss probability, e.g. 1%.")
@click.option("--loss-correlation", help="Correlation of successive losses, e.g. 25%.")
@click.option(
    "--loss-burst", help="Mean loss-burst length in packets (Gilbert-Elliott with --loss)."
)
@click.option("--duplicate", help="Duplication probability, e.g. 0.5%.")
@click.option("--corrupt", help="Probability of flipping one bit, e.g. 0.1%.")
@click.option("--rate", help="Bottleneck rate, e.g. 1Mbit.")
@click.option("--queue-limit", help="Emulated queue limit in packets (tail drop).")
@click.option("--ordering", help="jitter (may reorder, as tc) or fifo.")
@click.option(
    "--seed",
    type=int,
    default=0,
    show_default=True,
    help="Seed of the models (each route derives its own from it).",
)
@click.option(
    "--duration",
    callback=_duration_cb,
    metavar="TIME",
    help="Stop after TIME (e.g. 5s); default: until Ctrl-C/SIGTERM.",
)
@click.option(
    "--json", "as_json", is_flag=True, help="Print the final stats as ONE JSON object on stdout."
)
@click.option(
    "--spin-us",
    type=click.FloatRange(0, 5000),
    default=None,
    help="Spin this long before each due time (default 200).",
)
@click.option(
    "--capacity",
    type=click.IntRange(1, 10_000_000),
    default=65536,
    show_default=True,
    help="Max datagrams waiting for their due time (beyond: dropped, counted).",
)
@click.option("--no-realtime", is_flag=True, help="Do not ask for SCHED_FIFO / 1 ns timer slack.")
@click.option(
    "--uvloop/--no-uvloop",
    "use_uvloop",
    default=None,
    help="Event loop choice (default: uvloop if installed).",
)
@click.option("-v", "--verbose", count=True, help="Log more (-v info, -vv debug) on stderr.")
def command(
    listen: str | None,
    to: str | None,
    routes: tuple[str, ...],
    config: Path | None,
    netem: str | None,
    seed: int,
    duration: float | None,
    as_json: bool,
    spin_us: float | None,
    capacity: int,
    no_realtime: bool,
    use_uvloop: bool | None,
    verbose: int,
    **short: str | None,
) -> None:
    """Forward UDP through an emulated network (delay, jitter, loss, duplication, ...)."""
    _configure_logs(verbose)
    from wavepeer.netem.relay import DEFAULT_ROUTES, Relay, RouteConfig, route_from_text
    from wavepeer.netem.timing import DEFAULT_SPIN_NS
    from wavepeer.transport.base import format_address, parse_address
    from wavepeer.transport.loop import run

    cli_spec_given = netem is not None or any(v is not None for v in short.values())
    spec = build_spec(netem, short)
    cfgs: list[RouteConfig] = []
    if (listen is None) != (to is None):
        raise click.UsageError("--listen and --to go together")
    if listen is not None and to is not None:
        try:
            cfgs.append(
                RouteConfig(
                    parse_address(listen, what="--listen"), parse_address(to, what="--to"), spec
                )
            )
        except TransportError as e:
            raise click.BadParameter(str(e), param_hint="--listen/--to") from None
    for text in routes:
        try:
            cfgs.append(route_from_text(text, spec))
        except (ConfigError, TransportError) as e:
            raise click.BadParameter(str(e), param_hint="--route") from None
    if config is not None:
        more, extra = _routes_from_config(config, spec, cli_spec_given)
        cfgs.extend(more)
        if "seed" in extra and seed == 0:
            seed = int(extra["seed"])
    if not cfgs:
        cfgs = [RouteConfig(parse_address(a), parse_address(b), spec) for a, b in DEFAULT_ROUTES]
    try:
        relay = Relay(
            cfgs,
            seed=seed,
            spin_ns=DEFAULT_SPIN_NS if spin_us is None else int(spin_us * 1000),
            capacity=capacity,
            realtime=not no_realtime,
        )
    except ConfigError as e:
        raise click.UsageError(str(e)) from None

    def announce(r: Relay) -> None:
        for cfg, addr in zip(r.configs, r.listen_addresses, strict=True):
            click.echo(
                f"netem: {format_address(addr)} -> {format_address(cfg.target)}"
                f" [{cfg.spec or 'no impairment'}]",
                err=True,
            )
        click.echo("netem: ready (Ctrl-C to stop)", err=True)

    # Objects alive now (modules, the model tables) never become garbage: moving them out of
    # the collector's reach keeps full collections short while datagrams wait for their time.
    gc.freeze()
    try:
        stats = run(_serve(relay, duration, announce), use_uvloop=use_uvloop)
    except TransportError as e:
        raise click.ClickException(str(e)) from None
    except KeyboardInterrupt:  # a second Ctrl-C during shutdown
        stats = relay.stats()
    if as_json:
        click.echo(json.dumps(stats, sort_keys=True))
    else:
        click.echo(_human(stats))
