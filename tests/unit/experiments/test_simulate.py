"""simulate(): metric keys and values on a few cases the physics pins down."""

from __future__ import annotations

import json
import math

import pytest

import wavepeer
from wavepeer.core.params import PhysicalParams
from wavepeer.errors import ConfigError
from wavepeer.experiments.results import UNSTABLE_LINK_ENERGY_J, stability
from wavepeer.experiments.run import delay_to_ns, duration_to_s

COOP_KEYS = {"coherency_rms_m", "coherency_max_m", "apparent_mass_kg", "rendered_cube_mass_kg",
             "ideal_apparent_mass_kg", "link_energy_min_j", "link_energy_final_j", "final_positions_m",
             "clamp_steps", "cube_travel_m", "workspace_exit_s", "unstable", "unstable_reason", "delay_s",
             "scheme"}


def test_cooperative_keys_and_json() -> None:
    r = wavepeer.simulate(delay="50ms", duration=0.5)
    assert set(r.metrics) >= COOP_KEYS
    back = json.loads(r.to_json())
    assert back["delay_s"] == pytest.approx(0.05)
    assert set(back["link_energy_final_j"]) == {"O1-2", "P1>2", "P2>1"}
    assert set(back["final_positions_m"]) == {"D1", "D2", "O1", "O2", "RDP12", "RDP21"}
    assert back["clamp_steps"] == {"1": 0, "2": 0}
    assert back["ideal_apparent_mass_kg"] == pytest.approx(0.45)
    assert back["rendered_cube_mass_kg"] == pytest.approx(back["apparent_mass_kg"] - 0.2)
    assert back["unstable"] is False and back["unstable_reason"] is None


def test_reference_zero_delay_mass_follows_b_t_law() -> None:
    # Packets every step and a one-step latency: the ideal 0.45 kg plus b*dt = 0.05 kg.
    r = wavepeer.simulate(scheme="reference", delay=0, packet_rate=1000)
    m = r.metrics["apparent_mass_kg"]
    assert m == pytest.approx(0.45, rel=0.15)
    assert m == pytest.approx(0.45 + 50 * 0.001, rel=0.02)


def test_mass_grows_with_delay_like_b_t() -> None:
    m = [wavepeer.simulate(scheme="reference", delay=d).metrics["rendered_cube_mass_kg"] for d in (0.1, 0.2)]
    # b*T: 50 Ns/m * 0.1 s = 5 kg more per 100 ms, within 20 %
    assert m[1] - m[0] == pytest.approx(5.0, rel=0.2)


def test_delay_forms_agree() -> None:
    assert delay_to_ns("200ms") == delay_to_ns(0.2) == delay_to_ns(200_000_000) == 200_000_000
    assert duration_to_s("500ms") == 0.5
    with pytest.raises(ConfigError):
        delay_to_ns(-1)
    with pytest.raises(ConfigError):
        delay_to_ns("fast")
    with pytest.raises(ConfigError):
        duration_to_s(0)


def test_params_by_name_and_object() -> None:
    r1 = wavepeer.simulate(scheme="reference", delay="100ms", duration=0.5, params={"b": 25.0})
    r2 = wavepeer.simulate(scheme="reference", delay="100ms", duration=0.5,
                           params=PhysicalParams().with_value("b", 25.0))
    assert r1.metrics == r2.metrics
    assert r1.phys.object_link.b == 25.0
    with pytest.raises(ConfigError):
        wavepeer.simulate(params={"nonsense": 1.0})


def test_contact_metrics() -> None:
    r = wavepeer.simulate(scenario="contact", delay="50ms", duration=1.0)
    m = r.metrics
    assert m["contact_window_start_s"] == pytest.approx(0.15)
    assert isinstance(m["continuous_contact"], bool)
    for site in (1, 2):
        assert m[f"site{site}_max_contact_force_n"] > 0
        assert 0 <= m[f"site{site}_mean_contact_force_n"] <= m[f"site{site}_max_contact_force_n"]
        assert m[f"site{site}_contact_episodes"] >= 1
    assert m["contact_rendered"] is True
    # continuous means every step in contact at both sites from the window start
    depth1 = r.traces.per_step["D1-RDP21.depth_m"][150:]
    depth2 = r.traces.per_step["RDP12-D2.depth_m"][150:]
    assert m["continuous_contact"] == bool((depth1 > 0).all() and (depth2 > 0).all())


def test_contact_refuses_reference() -> None:
    with pytest.raises(ConfigError, match="reference"):
        wavepeer.simulate(scheme="reference", scenario="contact")


def test_netem_without_links_module_is_a_config_error() -> None:
    try:
        import wavepeer.sim.netem_links
    except ImportError:
        with pytest.raises(ConfigError, match="netem links are not available yet"):
            wavepeer.simulate(netem="delay 100ms")
    else:
        r = wavepeer.simulate(netem="delay 100ms", duration=0.3, seed=1)
        assert r.netem == "delay 100ms"


def test_stability_rule() -> None:
    assert stability(True, 0.0, 0.0) == (True, "non-finite state")
    assert stability(False, 0.06, 0.0)[0]
    assert stability(False, float("nan"), 0.0)[0]
    assert stability(False, 0.01, UNSTABLE_LINK_ENERGY_J - 0.1)[0]
    assert stability(False, 0.01, -0.5) == (False, None)


def test_known_unstable_delay_is_flagged() -> None:
    # 8 ms with held 128 Hz packets diverges within 2 s (docs/EXPERIMENTS.md, stability map)
    m = wavepeer.simulate(delay="8ms").metrics
    assert m["unstable"] is True
    assert not math.isfinite(m["link_energy_min_j"]) or m["link_energy_min_j"] < UNSTABLE_LINK_ENERGY_J
    assert wavepeer.simulate(delay="8ms", reconstruction="passive").metrics["unstable"] is False
