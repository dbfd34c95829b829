"""The control loop on a fake clock: physics order identical to the simulator, skips recorded."""

from __future__ import annotations

import numpy as np

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.scenes import build_worlds, human_force
from wavepeer.core.world import PeerWorld
from wavepeer.runtime.clock import ManualClock
from wavepeer.runtime.control import ControlLoop, Inbound, LocalWorld, Outbound
from wavepeer.runtime.host import full_traces
from wavepeer.runtime.spsc import SpscQueue
from wavepeer.sim.runner import constant_links, run_single

MS = 1_000_000


def _setup(control: ControlParams, clock: ManualClock, n_steps: int) -> tuple[ControlLoop, list[LocalWorld]]:
    phys = PhysicalParams()
    specs = build_worlds(control, phys)
    worlds = [LocalWorld(PeerWorld(s), human_force(control, phys, s.peer), SpscQueue(64)) for s in specs]
    by_peer = {lw.peer: lw for lw in worlds}
    outbox: SpscQueue[Outbound] = SpscQueue(64)

    def loopback() -> None:  # zero network delay: arrives the moment it was produced
        for item in outbox.drain():
            by_peer[item.sample.receiver].inbox.push(
                Inbound(item.sample, item.produced_ns, item.produced_ns))

    loop = ControlLoop(worlds, n_steps=n_steps, period_ns=control.dt_ns, start_ns=5 * MS,
                       outbox=outbox, wake=loopback, fifo_priority=None, freeze_gc=False,
                       now=clock.now, sleep=clock.sleep)
    return loop, worlds


def test_live_loop_equals_the_simulator_at_zero_delay() -> None:
    control = ControlParams(reconstruction="passive")
    clock = ManualClock(0, read_ns=1_000)
    loop, worlds = _setup(control, clock, 600)
    loop.run()
    assert loop.steps == 600 and loop.stats.skipped == 0
    live = full_traces(worlds, [lw.world.spec for lw in worlds], control.dt)
    sim = run_single(control, PhysicalParams(), 0.6, constant_links(control, 0)).traces
    assert set(live.state) == set(sim.state) and set(live.per_step) == set(sim.per_step)
    for k, v in sim.state.items():
        np.testing.assert_array_equal(live.state[k], v, err_msg=k)
    for k, v in sim.per_step.items():
        np.testing.assert_array_equal(live.per_step[k], v, err_msg=k)
    # every sample was used exactly one step after it was sent (L = 1 at zero delay)
    assert worlds[0].age_summary() == {"min": 1, "p50": 1, "max": 1}


class StallingClock(ManualClock):
    """Stalls once, for `stall_ns`, at the `at`-th sleep (host preemption)."""

    def __init__(self, at: int, stall_ns: int) -> None:
        super().__init__(0, read_ns=1_000)
        self.at = at
        self.stall_ns = stall_ns

    def sleep(self, ns: int) -> None:
        super().sleep(ns)
        if len(self.sleeps) == self.at:
            self.t += self.stall_ns


def test_a_long_stall_skips_steps_but_keeps_rows_aligned() -> None:
    control = ControlParams(reconstruction="passive")
    clock = StallingClock(at=100, stall_ns=50 * MS)
    loop, worlds = _setup(control, clock, 400)
    loop.run()
    st = loop.stats
    # the stall began in the sleep 0.5 ms before a deadline: the wake is 49.5 ms late, 49
    # further slots are due, max_behind = 20 are caught up, the rest skipped
    assert st.skipped == 49 - 20
    assert st.overruns == 1
    assert loop.steps == 400 - st.skipped
    assert loop.last_step == 399
    # steps caught up after the stall run at once, but a sample counts as arrived when it
    # was produced: it waits for the first step scheduled after that (ages > 1 here only)
    ages = worlds[0].age_summary()
    assert ages["min"] == 1 and ages["max"] is not None and ages["max"] > 1
    for lw in worlds:  # one state row per session step (+ the final state): recordings align
        assert len(lw.state_rows) == 401
        assert len(lw.step_rows) == 400
        assert not lw.world.has_non_finite()


def test_stop_ends_after_the_current_tick() -> None:
    control = ControlParams()
    clock = ManualClock(0)
    loop, worlds = _setup(control, clock, 10_000)
    calls = {"n": 0}
    orig = loop._wake

    def wake_and_stop() -> None:
        orig()
        calls["n"] += 1
        if calls["n"] == 3:
            loop.stop()

    loop._wake = wake_and_stop
    loop.run()
    assert loop.stopped_early
    assert loop.steps < 100
    assert len(worlds[0].state_rows) == loop.steps + 1
