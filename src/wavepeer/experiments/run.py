"""`simulate`: one experiment run from plain arguments, returning a `SimResult`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.errors import ConfigError
from wavepeer.experiments.contact import contact_metrics
from wavepeer.experiments.cooperative import cooperative_metrics
from wavepeer.experiments.results import SimResult
from wavepeer.sim.energy import energy_balance
from wavepeer.sim.links import SimLink
from wavepeer.sim.runner import Traces, constant_links, run_single


def delay_to_ns(delay: str | float | int) -> int:
    """A delay as "200ms" / "0.2s" (bare text: ms), float seconds, or int nanoseconds."""
    if isinstance(delay, bool):
        raise ConfigError(f"delay must be a duration, got {delay!r}")
    if isinstance(delay, str):
        from wavepeer.netem.units import parse_duration_ns

        return parse_duration_ns(delay, default_unit="ms", what="delay")
    if isinstance(delay, int):
        if delay < 0:
            raise ConfigError(f"delay must be >= 0, got {delay} ns")
        return delay
    if isinstance(delay, float):
        if not (math.isfinite(delay) and delay >= 0):
            raise ConfigError(f"delay must be a finite number of seconds >= 0, got {delay!r}")
        return round(delay * 1e9)
    raise ConfigError(f"delay must be a str, float (s) or int (ns), got {type(delay).__name__}")


def duration_to_s(duration: str | float | int) -> float:
    """A duration as float/int seconds or text ("2s", "200ms"; bare text: seconds)."""
    if isinstance(duration, bool):
        raise ConfigError(f"duration must be a number of seconds, got {duration!r}")
    if isinstance(duration, str):
        from wavepeer.netem.units import parse_duration_ns

        value = parse_duration_ns(duration, default_unit="s", what="duration") / 1e9
    else:
        value = float(duration)
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(f"duration must be > 0 s, got {duration!r}")
    return value


def physical_params(params: Mapping[str, float] | PhysicalParams | None) -> PhysicalParams:
    """Paper defaults, a full PhysicalParams, or the defaults with some values changed by name."""
    if params is None:
        return PhysicalParams()
    if isinstance(params, PhysicalParams):
        return params
    phys = PhysicalParams()
    for name, value in params.items():
        phys = phys.with_value(name, float(value))
    return phys


def link_names_of(control: ControlParams, phys: PhysicalParams) -> tuple[str, ...]:
    """Names of every wave link of the scene (the `{link}.energy_J` columns)."""
    from wavepeer.core.scenes import build_worlds

    return tuple(sorted({e.link for s in build_worlds(control, phys) for e in s.endpoints}))


def describe(control: ControlParams, phys: PhysicalParams, delay_ns: int, duration_s: float) -> dict[str, Any]:
    """The run's identity, at the head of its metrics."""
    return {
        "scenario": control.scenario,
        "scheme": control.scheme,
        "delay_s": delay_ns / 1e9,
        "delay_ms": delay_ns / 1e6,
        "duration_s": duration_s,
        "peers": control.n_peers,
        "dof": control.dof,
        "device_link": control.device_link,
        "reconstruction": control.reconstruction,
        "packet_rate_hz": control.packet_rate_hz,
        "control_rate_hz": control.control_rate_hz,
    }


def build_result(
    control: ControlParams,
    phys: PhysicalParams,
    duration_s: float,
    delay_ns: int,
    traces: Traces,
    link_names: tuple[str, ...],
    clamp_steps: Mapping[int, int],
    non_finite: bool,
    seed: int = 0,
    netem: str | None = None,
) -> SimResult:
    """Metrics of one run's traces, wrapped with its parameters (shared by simulate and sweeps)."""
    metrics = describe(control, phys, delay_ns, duration_s)
    if netem is not None:
        metrics["netem"] = netem
        metrics["seed"] = seed
    if control.scenario == "cooperative":
        metrics.update(cooperative_metrics(traces, control, phys, link_names, clamp_steps, non_finite))
    else:
        metrics.update(contact_metrics(traces, control, delay_ns, link_names, clamp_steps, non_finite))
    return SimResult(control, phys, duration_s, delay_ns, traces, metrics, link_names, seed, netem)


def _netem_links(control: ControlParams, spec: str, seed: int) -> tuple[dict[tuple[int, int], SimLink], int]:
    from wavepeer.netem.spec import parse_netem
    from wavepeer.sim.netem_links import netem_links

    parsed = parse_netem(spec)  # NetemSpecError (a ConfigError) names the bad token
    return netem_links(control, parsed, seed), parsed.delay_ns


def simulate(
    scheme: str = "proposed",
    scenario: str = "cooperative",
    delay: str | float | int = "200ms",
    duration: str | float = 2.0,
    peers: int = 2,
    dof: int = 1,
    device_link: str = "observer",
    reconstruction: str = "hold",
    packet_rate: int = 128,
    control_rate: int = 1000,
    params: Mapping[str, float] | PhysicalParams | None = None,
    links: Mapping[tuple[int, int], SimLink] | None = None,
    netem: str | None = None,
    seed: int = 0,
    topology: str = "mesh",
) -> SimResult:
    """Run Experiment I (`cooperative`) or II (`contact`) once in virtual time.

    `delay`: "200ms" / "0.2s", float seconds or int nanoseconds (constant, both
    directions). `links` (per directed pair) or a `netem` spec replace the constant delay.
    `params`: names accepted by `PhysicalParams.with_value` (`b`, `K_T`, `m_HD`, ...).
    """
    control = ControlParams(
        scheme=scheme,  # type: ignore[arg-type]
        scenario=scenario,  # type: ignore[arg-type]
        n_peers=peers,
        dof=dof,
        device_link=device_link,  # type: ignore[arg-type]
        reconstruction=reconstruction,  # type: ignore[arg-type]
        topology=topology,  # type: ignore[arg-type]
        control_rate_hz=control_rate,
        packet_rate_hz=packet_rate,
    )
    phys = physical_params(params)
    duration_s = duration_to_s(duration)
    delay_ns = delay_to_ns(delay)
    if netem is not None and links is not None:
        raise ConfigError("give either links or a netem spec, not both")
    if netem is not None:
        run_links, delay_ns = _netem_links(control, netem, seed)
    elif links is not None:
        run_links = dict(links)
    else:
        run_links = constant_links(control, delay_ns)
    out = run_single(control, phys, duration_s, run_links)
    names = tuple(sorted({e.link for s in out.specs for e in s.endpoints}))
    result = build_result(control, phys, duration_s, delay_ns, out.traces, names,
                          {p: int(v) for p, v in out.clamp_steps.items()}, bool(out.non_finite),
                          seed, netem)
    result.metrics["energy"] = energy_balance(out)
    result.metrics["packets"] = {**out.packets, "stale_ignored": out.stale_ignored}
    return result
