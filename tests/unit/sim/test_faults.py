"""The virtual-time fault matrix: wrappers, the recovery rule, and what each fault does."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pytest

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.samples import ChannelSample, WaveSample
from wavepeer.errors import ConfigError
from wavepeer.sim.faults import (
    DEFAULT_DURATION_S,
    FAULTS,
    Fault,
    FaultResult,
    OutageLink,
    WindowLink,
    fault_window,
    recovery_time,
    render_table,
    run_fault,
    run_matrix,
)
from wavepeer.sim.links import ConstantDelayLink
from wavepeer.sim.runner import constant_links, run_single

MS = 1_000_000


def _sample(seq: int) -> WaveSample:
    return WaveSample(1, 2, seq, seq, (ChannelSample(0, (0.1,), (0.1,), (0.1,)),))


class _Tag:
    def __init__(self, tag: int) -> None:
        self.tag = tag

    def schedule(self, sample: WaveSample, n: int) -> Iterable[tuple[int, WaveSample]]:
        return ((n + self.tag, sample),)


def test_outage_and_window_links_route_by_send_step() -> None:
    out = OutageLink(ConstantDelayLink(10 * MS, MS), 5, 8)
    assert [list(out.schedule(_sample(n), n)) for n in (4, 5, 7, 8)] == [
        [(14, _sample(4))], [], [], [(18, _sample(8))]]  # fmt: skip
    assert out.dropped == 2
    win = WindowLink(_Tag(1), _Tag(100), 5, 8)
    assert [next(iter(win.schedule(_sample(n), n)))[0] - n for n in (4, 5, 7, 8)] == [1, 100, 100, 1]
    with pytest.raises(ConfigError):
        OutageLink(_Tag(0), 5, 4)


def test_recovery_rule() -> None:
    dt = 0.001
    clean = np.full(3000, 0.002)
    # error 5 cm until sample 1500, then back to the clean level: recovers once the 250 ms
    # trailing RMS has forgotten the excursion
    e = clean.copy()
    e[:1500] = 0.05
    r = recovery_time(e, clean, 1000, dt)
    assert r is not None and 0.5 < r < 0.5 + 0.25 + 2 * dt
    assert recovery_time(clean, clean, 1000, dt) == 0.0
    drifting = clean + np.linspace(0, 0.2, 3000)
    assert recovery_time(drifting, clean, 1000, dt) is None
    relapse = clean.copy()
    relapse[2990:] = 1.0
    assert recovery_time(relapse, clean, 1000, dt) is None
    assert recovery_time(np.full(3000, np.nan), clean, 1000, dt) is None


@pytest.fixture(scope="module")
def matrix() -> dict[tuple[str, str], FaultResult]:
    results = run_matrix(duration_s=DEFAULT_DURATION_S)
    return {(r.fault, r.reconstruction): r for r in results}


def test_every_scenario_runs_under_both_reconstructions(matrix: dict[tuple[str, str], FaultResult]) -> None:
    assert set(matrix) == {(f, r) for f in FAULTS for r in ("passive", "hold")}
    for (name, recon), r in matrix.items():
        assert r.finite, (name, recon)  # NaN-free whatever the network did
        assert r.force_bounded, (name, recon, r.max_force_n)  # never above the 9 N clamp
        assert r.window_s == (1.0, 3.0)
        if name != "clean":
            assert r.packets["window_sent"] > 0
    table = render_table(list(matrix.values()))
    assert table.count("\n") == len(matrix) + 1 and "not recovered" in table


def test_passive_keeps_every_link_passive_in_every_scenario(
    matrix: dict[tuple[str, str], FaultResult],
) -> None:
    for name in FAULTS:
        assert matrix[name, "passive"].passive, name


def test_the_faults_do_what_they_say(matrix: dict[tuple[str, str], FaultResult]) -> None:
    assert matrix["outage", "hold"].packets["window_lost"] == matrix["outage", "hold"].packets["window_sent"]
    p20 = matrix["loss20", "hold"].packets
    p50 = matrix["loss50", "hold"].packets
    assert 0.1 < p20["window_lost"] / p20["window_sent"] < 0.3
    assert 0.4 < p50["window_lost"] / p50["window_sent"] < 0.6
    assert matrix["dup10", "hold"].packets["window_duplicated"] > 0
    assert matrix["dup10", "hold"].packets["stale_ignored"] > 0  # duplicates are ignored
    assert matrix["corrupt5", "hold"].packets["corrupt_rejected"] > 0  # the decoder drops them
    assert matrix["jitter", "hold"].packets["reordered"] > 0
    assert matrix["jitter", "hold"].base_delay_ms == 500.0
    # duplication changes nothing at all: the newest-seq rule makes copies harmless
    dup, clean = matrix["dup10", "passive"], matrix["clean", "passive"]
    assert dup.coherency == clean.coherency and dup.max_force_n == clean.max_force_n
    # a clean run is its own reference
    assert matrix["clean", "hold"].recovery_s == 0.0


def test_fifty_percent_loss_keeps_force_bounded_and_state_finite(
    matrix: dict[tuple[str, str], FaultResult],
) -> None:
    for recon in ("passive", "hold"):
        r = matrix["loss50", recon]
        assert r.finite and all(f <= 9.0 + 1e-9 for f in r.max_force_n.values())


def test_outage_recovers_with_hold_at_100ms() -> None:
    # At 100 ms the hold run returns to the clean run's coherency ~2.3 s after a 2 s cut.
    f = Fault("outage100", "2 s outage, 100 ms base", base_delay_ns=100 * MS, outage=True)
    r = run_fault(f, "hold")
    assert r.recovery_s is not None and r.recovery_s < 3.0
    assert r.coherency["during"].rms_m > 2 * r.clean_coherency["during"].rms_m  # it did hurt


def test_outage_under_passive_leaves_a_bounded_offset_not_a_drift() -> None:
    """A strictly passive channel cannot catch up a wave-integral deficit in steady motion:
    releasing the missing integral faster costs more energy than the sender put in
    (docs/PHYSICS.md). What it must guarantee: the offset stays bounded (no drift), the link
    stays passive, the force bounded and the state finite."""
    r = run_fault("outage", "passive")
    assert r.passive and r.force_bounded and r.finite
    control = ControlParams(reconstruction="passive")
    links = constant_links(control, 200 * MS)

    class Cut:
        def __init__(self, inner: ConstantDelayLink) -> None:
            self.inner = inner

        def schedule(self, sample: WaveSample, n: int) -> Iterable[tuple[int, WaveSample]]:
            return () if 1000 <= n < 3000 else self.inner.schedule(sample, n)

    links = {k: Cut(v) for k, v in links.items()}  # type: ignore[arg-type, misc]
    out = run_single(control, PhysicalParams(), 8.0, links)
    gap = np.abs(out.traces.state["O1.x_m"] - out.traces.state["O2.x_m"])
    settled = gap[4000:6000].max()  # from 1 s after the cut ends
    assert gap[6000:].max() < 1.5 * settled + 0.005  # no drift: the offset does not grow


def test_one_lost_packet_does_not_desynchronise_passive() -> None:
    control = ControlParams(reconstruction="passive")

    class DropSeq100:
        def __init__(self) -> None:
            self.inner = ConstantDelayLink(200 * MS, control.dt_ns)

        def schedule(self, sample: WaveSample, n: int) -> Iterable[tuple[int, WaveSample]]:
            return () if sample.seq == 100 else self.inner.schedule(sample, n)

    links = constant_links(control, 200 * MS)
    links[(1, 2)] = DropSeq100()
    out = run_single(control, PhysicalParams(), 6.0, links)
    gap = np.abs(out.traces.state["O1.x_m"] - out.traces.state["O2.x_m"])
    assert gap[-1] < 0.05


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError):
        run_fault("nope")
    with pytest.raises(ConfigError):
        run_matrix(["loss20", "nope"])
    with pytest.raises(ConfigError):
        run_fault("loss20", duration_s=0.01)
    with pytest.raises(ConfigError):
        run_fault("loss20", reconstruction="magic")
    assert fault_window(6000) == (1000, 3000)
