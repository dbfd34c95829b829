"""`wavepeer serve`: one live peer on a UDP socket, in a session with remote peers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from wavepeer.cli.run import FLAGS, build_config, fmt_timing, live_options, live_values, run_async
from wavepeer.errors import ConfigError, SessionError, TransportError

FLAGS.update({"peer": "--peer", "listen": "--listen", "session": "--session",
              "handshake_timeout_s": "--handshake-timeout"})


def parse_remotes(texts: tuple[str, ...], peer: int | None, peers: int | None) -> dict[int, str] | None:
    """ "2=127.0.0.1:9002" (repeatable) or a bare "host:port" (the other peer of a pair)."""
    if not texts:
        return None
    out: dict[int, str] = {}
    for text in texts:
        head, eq, addr = text.partition("=")
        if eq:
            try:
                rid = int(head)
            except ValueError:
                raise click.BadParameter(f"{text!r}: expected PEER=HOST:PORT", param_hint="--remote") from None
        else:
            if len(texts) > 1 or (peers or 2) != 2:
                raise click.BadParameter(f"{text!r}: name the peer (PEER=HOST:PORT) when there are "
                                         "more than two peers", param_hint="--remote")
            addr = text
            rid = 2 if (peer or 1) == 1 else 1
        if rid in out:
            raise click.BadParameter(f"peer {rid} given twice", param_hint="--remote")
        out[rid] = addr
    return out


@click.command(name="serve")
@click.option("--peer", type=int, default=None, help="this peer's id (1..peers) [default: 1]")
@click.option("--listen", default=None, metavar="HOST:PORT",
              help="bind address [default: 127.0.0.1:(9000+peer)]")
@click.option("--remote", "remotes", multiple=True, metavar="PEER=HOST:PORT",
              help="a remote peer's address (repeat); bare HOST:PORT = the other peer of a pair")
@click.option("--session", type=int, default=None, help="session id, the same at every peer [default: 1]")
@click.option("--stale-timeout", type=float, default=None, help="seconds of silence before a peer is stale [1]")
@click.option("--handshake-timeout", type=float, default=None, help="seconds to wait for the session [10]")
@click.option("--record", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="write the live recording here (p1.csv + p1.json)")
@live_options
def command(peer: int | None, listen: str | None, remotes: tuple[str, ...], session: int | None,
            stale_timeout: float | None, handshake_timeout: float | None, record: Path | None,
            config_path: Path | None, as_json: bool, **kw: Any) -> None:
    """Run one live peer: handshake, common start, 1 kHz control, BYE at the end.

    `wavepeer serve --peer 1 --remote 127.0.0.1:9002` and `wavepeer serve --peer 2 --remote
    127.0.0.1:9001` run Experiment I between two processes (until Ctrl-C or --duration).
    """
    from wavepeer.runtime.config import PeerConfig

    values = live_values(kw)
    values.update(peer=peer, listen=listen, session=session, stale_timeout_s=stale_timeout,
                  handshake_timeout_s=handshake_timeout,
                  remotes=parse_remotes(remotes, peer, values.get("peers")))
    cfg = build_config(PeerConfig, config_path, values)
    from wavepeer.runtime.logs import configure_logging

    configure_logging(cfg.log_format, cfg.log_level)
    from wavepeer.runtime.peer import Peer

    p = Peer(cfg, record=record is not None)
    try:
        stats = run_async(p.run(), lambda: p.close("interrupted"))
    except SessionError as err:
        raise click.ClickException(f"peer {cfg.peer}: session failed: {err}") from None
    except (TransportError, ConfigError) as err:
        raise click.ClickException(str(err)) from None
    written = None
    if record is not None:
        written = save_live_recording(p, cfg, stats, record)
    if as_json:
        from wavepeer.experiments.results import json_safe

        click.echo(json.dumps(json_safe(stats)))
    else:
        click.echo(f"peer {stats['peer']}: {stats['steps']} steps, ended by {stats['ended_by']}")
        click.echo("  timing: " + fmt_timing(stats["timing"]))
        pk = stats["packets"]
        click.echo(f"  packets: sent {pk['sent']}, received {pk['received']}, rejected "
                   f"{json.dumps(pk['rejected'])}, used after {pk.get('age_steps', {}).get('p50')} steps (p50)")
        s = stats["session"]
        click.echo(f"  session: offset {json.dumps(s['offset_ns'])} ns, rtt {json.dumps(s['rtt_ms'])} ms, "
                   f"events {s['events']}")
        fin = stats.get("final", {})
        click.echo(f"  final positions: {json.dumps(fin.get('positions_m'))}")
    if written is not None:
        click.echo(f"wrote {written}", err=True)


def save_live_recording(p: Any, cfg: Any, stats: dict[str, Any], path: Path) -> Path:
    """This peer's traces (simulator column names; `step` = session step) + a sidecar."""
    from wavepeer.experiments.records import save_recording
    from wavepeer.experiments.results import SimResult, json_safe

    live = p.live
    tr = live.traces_local()
    steps = max(0, tr.t.shape[0] - 1)
    control = cfg.control()
    transit = stats["packets"].get("transit_ms", {})
    # The simulator's delay that reproduces the live latency: L = median age in steps,
    # written as exactly L*dt so that ceil(delay/dt) = L.
    age = (stats["packets"].get("age_steps") or {}).get("p50")
    delay_ns = int(age) * control.dt_ns if age else 0
    metrics = {"live": True, "peer": cfg.peer, "steps": steps,
               "measured_delay_ms": transit.get("p50"),
               "age_steps": stats["packets"].get("age_steps"),
               "session_start_ns": stats["session"].get("start_ns"),
               "timing": stats["timing"], "final": stats.get("final"),
               "clamp_steps": {str(cfg.peer): stats.get("final", {}).get("clamp_steps", 0)}}
    res = SimResult(control, cfg.physical(), steps / control.control_rate_hz, delay_ns, tr,
                    json_safe(metrics), (), cfg.seed, None)
    name = path.stem if path.suffix in (".csv", ".json") else path.name
    return save_recording(res, path.parent if str(path.parent) else Path("."), name)
