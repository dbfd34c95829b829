"""The liveness watchdog: stale after the silence, fades without a step, recovers."""

from __future__ import annotations

import itertools
import math

import pytest

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.scenes import build_worlds
from wavepeer.core.world import PeerWorld
from wavepeer.errors import ConfigError
from wavepeer.runtime.watchdog import (
    FadeShape,
    GainFollower,
    Ramp,
    Watchdog,
    WatchdogConfig,
)

MS = 1_000_000


def _gains(wd: Watchdog, peer: int, t0: int, t1: int, step: int = MS) -> list[float]:
    return [wd.gain(peer, t) for t in range(t0, t1, step)]


def test_defaults_are_half_a_second_and_300_ms_raised_cosine() -> None:
    cfg = WatchdogConfig()
    assert cfg.stale_after_ns == 500 * MS
    assert cfg.fade_ns == 300 * MS
    assert cfg.shape is FadeShape.COSINE


@pytest.mark.parametrize("kw", [{"stale_after_ns": 0}, {"fade_ns": -1}, {"fade_ns": 1.5},
                                {"shape": "square"}])
def test_bad_config_is_refused(kw: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        WatchdogConfig(**kw)  # type: ignore[arg-type]


def test_from_seconds_checks_and_converts() -> None:
    cfg = WatchdogConfig.from_seconds(0.25, 0.1, "linear")
    assert (cfg.stale_after_ns, cfg.fade_ns, cfg.shape) == (250 * MS, 100 * MS, FadeShape.LINEAR)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ConfigError):
            WatchdogConfig.from_seconds(bad)
    with pytest.raises(ConfigError):
        WatchdogConfig.from_seconds(shape="step")


def test_a_peer_that_keeps_talking_is_never_stale() -> None:
    wd = Watchdog([2, 3], 0)
    for t in range(0, 3000 * MS, 8 * MS):
        wd.heard(2, t)
        wd.heard(3, t)
        assert wd.poll(t) == []
    assert wd.gain(2, 3000 * MS) == 1.0
    assert wd.summary(3000 * MS)["peers"]["2"]["times_stale"] == 0


def test_silence_makes_stale_after_the_threshold_not_before() -> None:
    wd = Watchdog([2], 0)
    wd.heard(2, 100 * MS)
    assert wd.poll(600 * MS) == []  # exactly 500 ms silent: not yet
    ev = wd.poll(601 * MS)
    assert [e.kind for e in ev] == ["stale"]
    assert ev[0].peer == 2 and ev[0].silent_ns == 501 * MS and ev[0].gain == 1.0
    assert wd.is_stale(2)
    assert wd.poll(700 * MS) == []  # reported once


@pytest.mark.parametrize("shape", ["linear", "cosine"])
def test_fade_out_reaches_zero_over_the_fade_without_a_step(shape: str) -> None:
    wd = Watchdog([2], 0, WatchdogConfig(500 * MS, 300 * MS, FadeShape(shape)))
    wd.poll(501 * MS)
    g = _gains(wd, 2, 0, 1200 * MS, MS // 4)
    assert g[0] == 1.0 and g[-1] == 0.0
    assert all(a >= b for a, b in itertools.pairwise(g))  # monotone
    # largest change per 0.25 ms: linear 1/1200, cosine pi/2 times that
    bound = (math.pi / 2 if shape == "cosine" else 1.0) * 0.25 / 300 * 1.0001
    assert max(abs(a - b) for a, b in itertools.pairwise(g)) <= bound
    assert wd.gain(2, 801 * MS) == 0.0 and wd.gain(2, 650 * MS) not in (0.0, 1.0)


def test_raised_cosine_has_zero_slope_at_both_ends() -> None:
    r = Ramp(0, 1.0, 0.0, 300 * MS, True)
    start = (r.at(0) - r.at(MS)) / 1.0
    middle = r.at(149 * MS) - r.at(150 * MS)
    end = r.at(299 * MS) - r.at(300 * MS)
    assert start < middle / 100 and end < middle / 100
    lin = Ramp(0, 1.0, 0.0, 300 * MS, False)
    assert lin.at(150 * MS) == pytest.approx(0.5)


def test_packets_returning_ramp_back_to_one_and_time_stale_is_reported() -> None:
    wd = Watchdog([2], 0)
    ev = wd.poll(600 * MS)
    assert ev[0].kind == "stale"
    wd.heard(2, 2000 * MS)
    ev = wd.poll(2000 * MS)
    assert [e.kind for e in ev] == ["recovered"]
    assert ev[0].stale_ns == 1400 * MS and ev[0].gain == 0.0
    assert wd.gain(2, 2000 * MS) == 0.0
    assert 0.0 < wd.gain(2, 2150 * MS) < 1.0
    assert wd.gain(2, 2300 * MS) == 1.0
    s = wd.summary(2400 * MS)
    assert s["peers"]["2"]["stale_ms"] == 1400.0 and s["peers"]["2"]["times_stale"] == 1
    assert [e["kind"] for e in s["events"]] == ["stale", "recovered"]


def test_turning_around_mid_fade_starts_from_the_current_gain() -> None:
    wd = Watchdog([2], 0, WatchdogConfig(500 * MS, 300 * MS, FadeShape.LINEAR))
    wd.poll(501 * MS)  # fading out
    mid = wd.gain(2, 651 * MS)
    assert mid == pytest.approx(0.5)
    wd.heard(2, 651 * MS)
    ev = wd.poll(651 * MS)
    assert ev[0].kind == "recovered" and ev[0].gain == pytest.approx(0.5)
    g = _gains(wd, 2, 640 * MS, 1000 * MS, MS)
    assert max(abs(a - b) for a, b in itertools.pairwise(g)) <= 1 / 300 * 1.0001
    assert wd.gain(2, 951 * MS) == 1.0


def test_peers_are_independent_and_unknown_ids_ignored() -> None:
    wd = Watchdog([2, 3], 0)
    wd.heard(99, 10 * MS)  # not a member: ignored
    for t in range(0, 1000 * MS, 10 * MS):
        wd.heard(3, t)
        wd.poll(t)
    assert wd.is_stale(2) and not wd.is_stale(3)
    assert wd.gain(3, 1000 * MS) == 1.0 and wd.gain(2, 1000 * MS) == 0.0


def test_heard_never_moves_backwards() -> None:
    wd = Watchdog([2], 0)
    wd.heard(2, 400 * MS)
    wd.heard(2, 100 * MS)  # late report from an older packet
    assert wd.poll(850 * MS) == []


def test_reset_after_a_rejoin_ramps_in_from_the_current_gain() -> None:
    wd = Watchdog([2], 0)
    wd.poll(600 * MS)
    wd.reset(2, 1000 * MS)
    assert not wd.is_stale(2) and wd.gain(2, 1000 * MS) == 0.0
    assert wd.gain(2, 1300 * MS) == 1.0


def test_event_list_is_bounded() -> None:
    wd = Watchdog([2], 0, WatchdogConfig(1, 1))
    t = 0
    for _ in range(3000):
        t += 10
        wd.poll(t)  # stale
        wd.heard(2, t)
        wd.poll(t)  # recovered
    assert len(wd.events) <= 1024


def test_gain_follower_drives_a_world_smoothly_and_only_when_changed() -> None:
    control = ControlParams()
    spec = build_worlds(control, PhysicalParams())[0]
    world = PeerWorld(spec)
    wd = Watchdog([2], 0)
    calls: list[tuple[int, float]] = []

    def set_gain(peer: int, g: float) -> None:
        calls.append((peer, g))
        world.set_link_gain(peer, g)

    follower = GainFollower(wd, set_gain)
    seen = []
    for n in range(2000):
        t = n * MS
        if n < 300 or n > 1500:
            wd.heard(2, t)
        if n % 10 == 0:
            wd.poll(t)
        follower.apply(t)
        seen.append(world.link_gain(2))
    assert calls and all(p == 2 for p, _ in calls)
    assert len(calls) == follower.changes < 2000  # idle ticks touch nothing
    assert min(seen) == 0.0 and seen[0] == 1.0 and seen[-1] == 1.0
    assert max(abs(a - b) for a, b in itertools.pairwise(seen)) < 0.01


def test_gain_follower_reports_its_largest_change_per_application() -> None:
    wd = Watchdog([2], 0)
    got: list[float] = []
    f = GainFollower(wd, lambda p, g: got.append(g))
    for n in range(1500):
        if n % 5 == 0:
            wd.poll(n * MS)
        f.apply(n * MS)
    assert f.min_gain == 0.0 and got[-1] == 0.0
    assert 0 < f.max_change <= math.pi / 2 / 300 * 1.001  # raised cosine over 300 ticks
