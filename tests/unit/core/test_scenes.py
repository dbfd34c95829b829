"""Scene layout, N peers, DOF, determinism, stability bound and layering of the core."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import wavepeer.core.scenes as scenes
from wavepeer.core.metrics import coherency
from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.errors import ConfigError, StabilityError
from wavepeer.sim.runner import constant_links, run_single

P = PhysicalParams()


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_three_dof_push_along_each_axis_matches_one_dof(axis: int) -> None:
    c1 = ControlParams()
    ref = run_single(c1, P, 1.0, constant_links(c1, 50_000_000)).traces
    c3 = ControlParams(dof=3)
    out = run_single(c3, replace(P, push_axis=axis), 1.0, constant_links(c3, 50_000_000)).traces
    for body in ("O1", "O2", "D1", "D2", "RDP21", "RDP12"):
        r = ref.state[f"{body}.x_m"] - ref.state[f"{body}.x_m"][0]
        x = out.state[f"{body}.{'xyz'[axis]}_m"] - out.state[f"{body}.{'xyz'[axis]}_m"][0]
        np.testing.assert_allclose(x, r, rtol=0, atol=1e-12)
        for other in set(range(3)) - {axis}:
            assert np.all(out.state[f"{body}.{'xyz'[other]}_m"] == 0.0)


@pytest.mark.parametrize("n", [3, 4])
def test_n_peers_bounded_and_coherent_at_zero_delay(n: int) -> None:
    c = ControlParams(n_peers=n)
    out = run_single(c, P, 2.0, constant_links(c, 0))
    assert not out.non_finite
    co = coherency([out.traces.body_x(f"O{i}", 1) for i in range(1, n + 1)])
    assert co.max_m < 0.01
    # each copy carries m_O / N and the cube was pushed forward
    assert out.specs[0].bodies[1].mass == pytest.approx(P.m_O / n)
    assert out.traces.state["O1.x_m"][-1] > 1.0


def test_runs_are_deterministic() -> None:
    c = ControlParams(dof=2, n_peers=3, reconstruction="passive")
    a = run_single(c, P, 0.5, constant_links(c, 30_000_000)).traces
    b = run_single(c, P, 0.5, constant_links(c, 30_000_000)).traces
    for k in a.state:
        assert np.array_equal(a.state[k], b.state[k])
    for k in a.per_step:
        assert np.array_equal(a.per_step[k], b.per_step[k])


@pytest.mark.parametrize(("packet_rate", "n_ok", "n_refused"), [(128, 11, 12), (1000, 2, 3)])
def test_stability_bound_is_refused_and_real(packet_rate: int, n_ok: int, n_refused: int,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    scenes.build_worlds(ControlParams(n_peers=n_ok, packet_rate_hz=packet_rate))
    with pytest.raises(StabilityError, match=f"n_peers={n_refused}"):
        scenes.build_worlds(ControlParams(n_peers=n_refused, packet_rate_hz=packet_rate))
    # the refusal is measured, not guessed: with the check lifted, the refused size diverges
    monkeypatch.setattr(scenes, "MAX_COPY_MARGIN", {1: 1e9})
    duration = 1.5 if packet_rate == 128 else 0.5
    c = ControlParams(n_peers=n_refused, packet_rate_hz=packet_rate)
    out = run_single(c, P, duration, constant_links(c, 0))
    assert out.non_finite or np.max(np.abs(out.traces.state["O1.x_m"])) > 1e6
    c_ok = ControlParams(n_peers=n_ok, packet_rate_hz=packet_rate)
    ok = run_single(c_ok, P, duration, constant_links(c_ok, 0))
    assert not ok.non_finite and np.max(np.abs(ok.traces.state["O1.x_m"])) < 100


def test_proposed_scene_layout() -> None:
    w1, w2 = scenes.build_worlds(ControlParams())
    assert [b.name for b in w1.bodies] == ["D1", "O1", "RDP21"]
    assert [b.name for b in w2.bodies] == ["D2", "O2", "RDP12"]
    assert w1.bodies[0].x0 == (-0.02,) and w1.bodies[2].x0 == (0.02,)
    assert {e.link for e in w1.endpoints} == {"O1-2", "P1>2", "P2>1"}
    assert [c.name for c in w1.contacts] == ["D1-O1", "RDP21-O1", "D1-RDP21"]


def test_reference_scene_and_bad_configs() -> None:
    w1, _ = scenes.build_worlds(ControlParams(scheme="reference"))
    assert [b.name for b in w1.bodies] == ["D1", "O1"]
    with pytest.raises(ConfigError, match="reference scheme cannot render"):
        ControlParams(scheme="reference", scenario="contact")
    with pytest.raises(ConfigError, match="dof"):
        ControlParams(dof=4)
    with pytest.raises(ConfigError, match="packet_rate_hz"):
        ControlParams(packet_rate_hz=2000)
    with pytest.raises(ConfigError, match="m_O"):
        PhysicalParams(m_O=float("nan"))
    with pytest.raises(ConfigError, match="push_axis"):
        scenes.build_worlds(ControlParams(dof=1), replace(P, push_axis=2))


def test_topologies() -> None:
    c = ControlParams(n_peers=4, topology="ring")
    assert scenes.object_edges(c) == [(1, 2), (1, 4), (2, 3), (3, 4)]
    assert scenes.object_edges(ControlParams(n_peers=4, topology="star")) == [(1, 2), (1, 3), (1, 4)]
    assert len(scenes.object_edges(ControlParams(n_peers=4))) == 6
    assert set(scenes.object_link_scale(ControlParams(n_peers=4)).values()) == {3.0}


def test_force_clamp_binds_in_contact() -> None:
    c = ControlParams(scenario="contact")
    out = run_single(c, P, 2.0, constant_links(c, 200_000_000))
    rendered = out.traces.per_step["D1.rendered_x_N"]
    assert np.max(np.abs(rendered)) <= P.force_limit + 1e-12
    assert out.clamp_steps[1] + out.clamp_steps[2] > 0


def test_core_imports_no_io() -> None:
    code = ("import sys, wavepeer.core.world, wavepeer.core.scenes, wavepeer.core.metrics, "
            "wavepeer.core.waves; bad = [m for m in ('asyncio', 'threading', 'socket', 'matplotlib') "
            "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
