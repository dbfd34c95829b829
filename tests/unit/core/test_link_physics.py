"""Physics invariants of the wave links: passivity, the b*T law, zero-delay fidelity."""

from __future__ import annotations

import numpy as np
import pytest

from wavepeer.core.metrics import apparent_mass, apparent_mass_batch, coherency
from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.sim.runner import constant_links, run_batch, run_single

MS = 1_000_000
P = PhysicalParams()


def link_energy_min(traces: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: v.min(axis=0) for k, v in traces.items() if k.endswith(".energy_J") and "~" not in k}


@pytest.mark.parametrize("scheme", ["reference", "proposed"])
def test_pd_links_passive_with_packets_every_step(scheme: str) -> None:
    delays = [0, 1, 2, 5, 7, 8, 10, 23, 50, 100, 200, 500]
    c = ControlParams(scheme=scheme, packet_rate_hz=1000)  # type: ignore[arg-type]
    out = run_batch(c, P, 2.0, [d * MS for d in delays])
    mins = link_energy_min(out.traces.per_step)
    assert mins  # object link (and proxy links for the proposed scheme)
    for link, m in mins.items():
        assert np.all(m >= -1e-12), (link, dict(zip(delays, m, strict=True)))


@pytest.mark.parametrize("scheme", ["reference", "proposed"])
def test_passive_reconstruction_is_passive_at_128hz(scheme: str) -> None:
    delays = [*range(0, 501, 3), 7, 8, 15, 16, 23, 24, 31, 39, 47, 54, 55, 62, 70, 78, 86, 94, 117, 125]
    c = ControlParams(scheme=scheme, reconstruction="passive")  # type: ignore[arg-type]
    out = run_batch(c, P, 2.0, [d * MS for d in delays])
    for link, m in link_energy_min(out.traces.per_step).items():
        assert np.all(m >= -1e-12), (link, float(m.min()), delays[int(np.argmin(m))])
    assert not out.non_finite.any()


def test_hold_at_128hz_is_not_always_passive() -> None:
    """The paper's zero-order hold at 128 Hz creates energy at some delays (documented)."""
    c = ControlParams(scheme="reference")
    out = run_batch(c, P, 2.0, [d * MS for d in range(0, 130)])
    assert min(float(m.min()) for m in link_energy_min(out.traces.per_step).values()) < -1e-3


def test_velocity_device_link_is_not_passive_at_128hz_zero_delay() -> None:
    c = ControlParams(device_link="velocity")
    out = run_single(c, P, 2.0, constant_links(c, 0))
    mins = link_energy_min(out.traces.per_step)
    assert mins["P1>2.energy_J"] < -100.0  # about -951 J: far below zero (physics.md)


def test_added_mass_follows_b_times_T_with_packets_every_step() -> None:
    """A wave link with one-way delay T adds about b*T of apparent mass (reference scheme)."""
    delays = [10, 20, 50, 100, 150, 200]
    c = ControlParams(scheme="reference", packet_rate_hz=1000)
    out = run_batch(c, P, 2.0, [d * MS for d in delays])
    M = apparent_mass_batch(out.traces.t, out.traces.state["O1.x_m"], P.human_force)
    ideal = P.m_O + 2 * P.device.mass
    for T_ms, m in zip(delays, M, strict=True):
        added = m - ideal
        bT = P.object_link.b * T_ms / 1000
        assert abs(added - bT) <= 0.05 * bT, (T_ms, added, bT)


def _zero_delay(delay_ns: int) -> tuple[float, float]:
    c = ControlParams(scheme="reference", packet_rate_hz=1000)
    out = run_single(c, P, 2.0, constant_links(c, delay_ns))
    co = coherency([out.traces.body_x("O1", 1), out.traces.body_x("O2", 1)])
    return co.rms_m, apparent_mass(out.traces.t, out.traces.state["O1.x_m"], P.human_force)


def test_zero_delay_coherent_and_faithful_and_one_extra_step_is_detected() -> None:
    rms1, mass1 = _zero_delay(0)  # L = 1 step
    rms2, mass2 = _zero_delay(1_500_000)  # L = 2 steps
    ideal = P.m_O + 2 * P.device.mass
    bound_rms = 1.488e-3  # between the L = 1 (1.473 mm) and L = 2 (1.502 mm) values
    assert rms1 <= bound_rms < rms2
    assert abs(mass1 - ideal) <= 0.15 * ideal < abs(mass2 - ideal)
