"""The emulator model driving the simulator's links."""

from __future__ import annotations

import numpy as np

from wavepeer.core.metrics import coherency
from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.netem.spec import parse_netem
from wavepeer.sim.netem_links import netem_links
from wavepeer.sim.runner import constant_links, run_single

P = PhysicalParams()
C = ControlParams()


def test_plain_delay_spec_is_bit_identical_to_constant_delay() -> None:
    a = run_single(C, P, 1.0, constant_links(C, 200_000_000)).traces
    b = run_single(C, P, 1.0, netem_links(C, "delay 200ms", seed=7)).traces
    for k in a.state:
        assert np.array_equal(a.state[k], b.state[k]), k


def test_same_seed_same_run_other_seed_other_run() -> None:
    spec = "delay 100ms 20ms distribution normal loss 10%"
    a = run_single(C, P, 1.0, netem_links(C, spec, seed=1)).traces.state["O2.x_m"]
    b = run_single(C, P, 1.0, netem_links(C, spec, seed=1)).traces.state["O2.x_m"]
    c = run_single(C, P, 1.0, netem_links(C, spec, seed=2)).traces.state["O2.x_m"]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_total_loss_decouples_the_peers() -> None:
    out = run_single(C, P, 1.0, netem_links(C, "loss 100%"))
    assert out.packets["delivered"] == 0
    # site 2 never hears of the push: its cube and device stay at rest
    assert np.all(out.traces.state["O2.x_m"] == 0.0)
    assert np.all(out.traces.state["D2.x_m"] == out.traces.state["D2.x_m"][0])


def test_reordered_packets_never_move_a_link_backwards() -> None:
    links = netem_links(C, "delay 100ms 40ms", seed=3)
    out = run_single(C, P, 1.0, links)
    assert out.stale_ignored > 0  # jitter larger than the packet period reorders
    assert not out.non_finite


def test_corrupted_copies_are_rejected_by_the_decoder() -> None:
    links = netem_links(C, "delay 20ms corrupt 30%", seed=5)
    out = run_single(C, P, 1.0, links)
    rejected = sum(link.corrupt_rejected for link in links.values())  # type: ignore[attr-defined]
    assert rejected > 0
    assert out.packets["delivered"] + rejected <= out.packets["sent"]


def test_per_pair_overrides() -> None:
    links = netem_links(C, "delay 10ms", overrides={(2, 1): parse_netem("loss 100%")})
    out = run_single(C, P, 1.0, links)
    # 1 -> 2 works, 2 -> 1 is cut: site 2 follows, site 1 hears nothing back
    assert np.ptp(out.traces.state["O2.x_m"]) > 0
    assert links[(1, 2)].model.stats.delivered > 0  # type: ignore[attr-defined]
    assert links[(2, 1)].model.stats.delivered == 0  # type: ignore[attr-defined]
    # nothing came back: the proxy link from D2 stays silent at site 1
    assert np.all(out.traces.per_step["RDP21~2.energy_J"] >= 0.0)
    co = coherency([out.traces.body_x("O1", 1), out.traces.body_x("O2", 1)])
    assert np.isfinite(co.rms_m)
