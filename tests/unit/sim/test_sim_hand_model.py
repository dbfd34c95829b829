"""The N-peer simulator at N = 2 against a step-by-step transcription of physics.md."""

from __future__ import annotations

import numpy as np
import pytest
from hand_model import run as hand_run

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.sim.runner import constant_links, run_single


@pytest.mark.parametrize("delay_ms", [0, 10])
@pytest.mark.parametrize(("scheme", "scenario"), [("proposed", "cooperative"), ("reference", "cooperative"),
                                                  ("proposed", "contact")])
def test_simulator_matches_hand_model(delay_ms: int, scheme: str, scenario: str) -> None:
    steps = 60  # at 10 ms the packets of steps 0, 8, 16, ... arrive from step 10 on: several arrivals
    control = ControlParams(scheme=scheme, scenario=scenario)  # type: ignore[arg-type]
    out = run_single(control, PhysicalParams(), steps / 1000, constant_links(control, delay_ms * 1_000_000))
    hand = hand_run(scheme, scenario, delay_ms, steps)
    for k, spec in enumerate(out.specs):
        names = [b.name for b in spec.bodies]
        cols = [f"{n}.x_m" for n in names] + [f"{n}.vx_m_s" for n in names]
        sim = np.stack([out.traces.state[c] for c in cols], axis=1)
        ref = np.asarray(hand[k])
        assert sim.shape == ref.shape
        np.testing.assert_allclose(sim, ref, rtol=0, atol=1e-13)
    # the remote site must actually have moved (packets arrived and were used)
    assert np.ptp(out.traces.state["O2.x_m" if scenario == "cooperative" else "D2.x_m"]) > 0
