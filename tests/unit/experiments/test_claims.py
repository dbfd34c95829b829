"""Claims rules on synthetic rows: every verdict is reachable."""

from __future__ import annotations

from typing import Any

import pytest

from wavepeer.experiments import claims
from wavepeer.experiments.sweep import compare_reconstructions, figure_delays, flatten


def coop(scheme: str, delay: float, rms: float, mass: float, unstable: bool = False) -> dict[str, Any]:
    return {"scenario": "cooperative", "scheme": scheme, "delay_ms": delay, "coherency_rms_m": rms,
            "rendered_cube_mass_kg": mass, "ideal_cube_mass_kg": 0.25, "unstable": unstable,
            "cube_travel_m": 1.0, "workspace_exit_s": 0.3, "group": "g"}


def contact(delay: float, continuous: bool, rendered: bool) -> dict[str, Any]:
    return {"scenario": "contact", "scheme": "proposed", "delay_ms": delay, "continuous_contact": continuous,
            "contact_rendered": rendered, "unstable": False, "group": "g"}


@pytest.mark.parametrize("prop, verdict", [
    ([1.0, 1.0], claims.REPRODUCED), ([1.0, 3.0], claims.PARTLY), ([3.0, 3.0], claims.NOT)])
def test_coherency_rule(prop: list[float], verdict: str) -> None:
    rows = [coop("reference", 0, 0.5, 0.3), coop("proposed", 0, 9.0, 0.3)]  # delay 0 does not count
    rows += [coop("reference", d, 2.0, 1.0) for d in (50, 200)]
    rows += [coop("proposed", d, p, 1.0) for d, p in zip((50, 200), prop, strict=True)]
    c = claims.claim_coherency(rows)
    assert c.verdict == verdict
    assert [e["delay_ms"] for e in c.evidence] == [50, 200]


@pytest.mark.parametrize("prop, verdict", [
    ([0.3, 0.2], claims.REPRODUCED), ([0.3, 5.0], claims.PARTLY), ([4.0, 5.0], claims.NOT)])
def test_mass_rule(prop: list[float], verdict: str) -> None:
    rows = [coop("reference", d, 1.0, 2.0) for d in (50, 200)]
    rows += [coop("proposed", d, 1.0, m) for d, m in zip((50, 200), prop, strict=True)]
    assert claims.claim_mass(rows).verdict == verdict


def test_mass_rule_uses_distance_to_ideal() -> None:
    # a rendered mass BELOW the ideal by less than the reference's excess is still closer
    rows = [coop("reference", 50, 1.0, 0.5), coop("proposed", 50, 1.0, 0.1)]
    assert claims.claim_mass(rows).verdict == claims.REPRODUCED


@pytest.mark.parametrize("runs, verdict", [
    ([(True, True), (True, True)], claims.REPRODUCED),
    ([(True, True), (False, True)], claims.PARTLY),
    ([(False, True), (False, True)], claims.PARTLY),
    ([(False, False), (False, False)], claims.NOT),
])
def test_contact_rule(runs: list[tuple[bool, bool]], verdict: str) -> None:
    rows = [contact(d, c, r) for d, (c, r) in zip((50, 200), runs, strict=True)]
    assert claims.claim_contact(rows).verdict == verdict


def test_untested_without_data() -> None:
    assert claims.claim_coherency([coop("proposed", 50, 1, 1)]).verdict == claims.UNTESTED
    assert claims.claim_contact([]).verdict == claims.UNTESTED


def test_unstable_listing_and_markdown() -> None:
    rows = [coop("proposed", 8, 1e9, 1.0, True), coop("proposed", 9, 0.01, 1.0),
            coop("reference", 8, 1e9, 1.0, True), coop("reference", 9, 0.02, 1.0)]
    assert claims.unstable_delays(rows) == {"proposed": [8.0], "reference": [8.0]}
    md = claims.render_markdown({"g": rows})
    assert "proposed: 1 unstable: 8 ms" in md
    assert "**partly reproduced**" in md  # coherency: tie at 8 ms, proposed lower at 9 ms


def test_compare_reconstructions() -> None:
    def row(rec: str, d: int, m: float, c: float, un: bool = False) -> dict[str, Any]:
        return {"scenario": "cooperative", "scheme": "proposed", "reconstruction": rec, "delay_ns": d,
                "apparent_mass_kg": m, "coherency_rms_m": c, "unstable": un, "param_label": ""}
    rows = [row("hold", 1, 1.0, 1.0), row("passive", 1, 1.1, 1.0),
            row("hold", 2, 2.0, 1.0), row("passive", 2, 2.0, 0.8),
            row("hold", 3, 9.0, 9.0, True), row("passive", 3, 1.0, 1.0)]
    (c,) = compare_reconstructions(rows)
    assert c["n"] == 2
    assert c["mass_max"] == pytest.approx(0.1)
    assert c["coh_max"] == pytest.approx(0.2)


def test_helpers() -> None:
    assert flatten({"a": {"b": 1, "c": [1, 2]}, "d": [3]}) == {"a.b": 1, "a.c.x": 1, "a.c.y": 2, "d": 3}
    ms = 1_000_000
    assert figure_delays([0, 50 * ms, 100 * ms, 200 * ms, 500 * ms]) == [50 * ms, 200 * ms]
    assert figure_delays([0, 10 * ms]) == [10 * ms]
    assert figure_delays([0]) == [0]
