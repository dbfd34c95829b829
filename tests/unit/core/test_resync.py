"""Resynchronising a restarted peer's links (`PeerWorld.resync_links`, `shared_state`, `adopt`)."""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
import pytest

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.samples import WaveSample
from wavepeer.core.scenes import build_worlds, human_force
from wavepeer.core.world import PeerWorld
from wavepeer.errors import ConfigError


def _control(reconstruction: str = "hold", dof: int = 1, link: str = "observer") -> ControlParams:
    return ControlParams(scheme="proposed", scenario="cooperative", dof=dof, n_peers=2,
                         device_link=link, reconstruction=reconstruction,  # type: ignore[arg-type]
                         packet_rate_hz=1000)


def _pair(control: ControlParams, kernel: str) -> list[PeerWorld]:
    return [PeerWorld(s, kernel=kernel) for s in build_worlds(control, PhysicalParams())]


def _drive(worlds: list[PeerWorld], control: ControlParams, start: int, stop: int, delay: int,
           pipes: dict[int, deque[tuple[int, WaveSample]]], resync_at: int | None = None) -> list[list[Any]]:
    """Step both worlds from `start` to `stop` with a fixed delay in steps; resync at a step."""
    phys = PhysicalParams()
    rows: list[list[Any]] = []
    for n in range(start, stop):
        if n == resync_at:
            for w in worlds:
                w.resync_links(3 - w.peer, n)
        for w in worlds:
            pipe = pipes[w.peer]
            while pipe and pipe[0][0] <= n:
                w.deliver(pipe.popleft()[1])
        for w in worlds:
            for s in w.step(n, human_force(control, phys, w.peer)):
                pipes[s.receiver].append((n + delay, s))
            rows.append(w.state_values() + w.step_values())
    return rows


@pytest.mark.parametrize("reconstruction", ["hold", "passive"])
@pytest.mark.parametrize("link", ["observer", "velocity"])
@pytest.mark.parametrize("dof", [1, 3])
def test_compiled_and_generic_agree_bit_for_bit_across_a_resync(reconstruction: str, link: str,
                                                               dof: int) -> None:
    control = _control(reconstruction, dof, link)
    traces = []
    for kernel in ("generic", "compiled"):
        worlds = _pair(control, kernel)
        pipes: dict[int, deque[tuple[int, WaveSample]]] = {1: deque(), 2: deque()}
        traces.append(_drive(worlds, control, 0, 900, 20, pipes, resync_at=400))
        assert worlds[0].resync_floor(2) == 400
    gen, comp = traces
    assert len(gen) == len(comp)
    for a, b in zip(gen, comp, strict=True):
        assert np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True)


@pytest.mark.parametrize("kernel", ["generic", "compiled"])
def test_relaxed_links_give_no_coupling_force_at_the_resync_step(kernel: str) -> None:
    control = _control("passive", 3)
    worlds = _pair(control, kernel)
    pipes: dict[int, deque[tuple[int, WaveSample]]] = {1: deque(), 2: deque()}
    _drive(worlds, control, 0, 600, 30, pipes)
    w = worlds[1]
    assert any(abs(f) > 1e-3 for ep in w.endpoints for f in ep.F)  # coupled before
    for vi in w.V:  # at rest, so the damping part is zero too
        for a in range(w.dof):
            vi[a] = 0.0
    w.resync_links(1, 600)
    w.step(600, [0.0] * w.dof)
    assert all(f == 0.0 for ep in w.endpoints for f in ep.F)
    assert all(r == 0.0 for r in w.rendered)
    # the old baseline's packets in flight are ignored; the new ones are taken
    old = [s for _, s in pipes[2] if s.step < 600]
    assert old and not any(w.deliver(s) for s in old)


@pytest.mark.parametrize("reconstruction", ["hold", "passive"])
def test_a_moving_body_feels_at_most_its_own_damping(reconstruction: str) -> None:
    control = _control(reconstruction, 1)
    worlds = _pair(control, "generic")
    pipes: dict[int, deque[tuple[int, WaveSample]]] = {1: deque(), 2: deque()}
    _drive(worlds, control, 0, 500, 10, pipes)
    w = worlds[0]
    v_before = [w.V[i][0] for i in range(len(w.V))]
    assert max(abs(v) for v in v_before) > 0.1
    w.resync_links(2, 500)
    w.step(500, [0.0])
    for ep in w.endpoints:
        bound = 0.0 if reconstruction == "hold" else ep.B * abs(v_before[ep.body]) / ep.den
        assert abs(ep.F[0]) <= bound * (1 + 1e-12) + 1e-9, (ep.spec.name, ep.F[0])


def test_passive_link_renders_again_after_a_resync() -> None:
    """Without a resync a fresh remote's small cumulative energy is below our spent budget."""
    control = _control("passive", 1)
    worlds = _pair(control, "generic")
    pipes: dict[int, deque[tuple[int, WaveSample]]] = {1: deque(), 2: deque()}
    _drive(worlds, control, 0, 800, 10, pipes)
    for w in worlds:
        w.resync_links(3 - w.peer, 800)
        for ep in w.endpoints:
            assert all(v == 0.0 for v in (*ep.E_rel, *ep.U_rel, *ep.E_in, *ep.E_out, *ep.p))
            assert ep.x0 == tuple(w.X[ep.body])
    _drive(worlds, control, 800, 1200, 10, pipes)
    assert any(abs(f) > 1e-3 for w in worlds for ep in w.endpoints for f in ep.F)
    assert not any(w.has_non_finite() for w in worlds)


def test_adopt_moves_the_object_copy_and_proxies_never_the_device() -> None:
    control = _control("hold", 2)
    worlds = _pair(control, "compiled")
    pipes: dict[int, deque[tuple[int, WaveSample]]] = {1: deque(), 2: deque()}
    _drive(worlds, control, 0, 700, 10, pipes)
    fresh = PeerWorld(build_worlds(control, PhysicalParams())[1])
    state = worlds[0].shared_state()
    assert set(state) == {"object", "user1", "user2"}
    dev_before = list(fresh.X[fresh.spec.device])
    moved = fresh.adopt(state)
    assert sorted(moved) == ["O2", "RDP12"]
    assert fresh.X[fresh.spec.body_index("O2")] == list(state["object"][0])
    assert fresh.X[fresh.spec.body_index("RDP12")] == list(state["user1"][0])
    assert fresh.V[fresh.spec.body_index("O2")] == list(state["object"][1])
    assert fresh.X[fresh.spec.device] == dev_before
    assert fresh.adopt(state, device=True) == ["D2", "O2", "RDP12"]
    assert fresh.X[fresh.spec.device] == list(state["user2"][0])
    with pytest.raises(ConfigError):
        fresh.adopt({"object": ((float("nan"), 0.0), (0.0, 0.0))})
    with pytest.raises(ConfigError):
        fresh.adopt({"object": ((0.0,), (0.0,))})


def test_resync_toward_an_unknown_peer_is_refused() -> None:
    w = _pair(_control(), "generic")[0]
    with pytest.raises(ConfigError):
        w.resync_links(7, 0)
