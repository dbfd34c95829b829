"""sweep(): batched runs equal single runs; rows, kept runs and figures."""

from __future__ import annotations

from pathlib import Path

import pytest

import wavepeer
from wavepeer.experiments.sweep import SweepConfig

MS = 1_000_000


def test_sweep_rows_match_simulate() -> None:
    cfg = SweepConfig(delays_ns=(0, 30 * MS, 60 * MS), duration_s=0.3, chunk=2)
    res = wavepeer.sweep(cfg)
    assert len(res.rows) == 9  # 2 schemes + contact, 3 delays
    row = next(r for r in res.rows if r["scheme"] == "reference" and r["delay_ns"] == 30 * MS
               and r["scenario"] == "cooperative")
    single = wavepeer.simulate(scheme="reference", delay=30 * MS, duration=0.3).metrics
    assert row["coherency_rms_m"] == single["coherency_rms_m"]
    assert row["apparent_mass_kg"] == single["apparent_mass_kg"]
    assert row["link_energy_final_j.O1-2"] == single["link_energy_final_j"]["O1-2"]
    c = next(r for r in res.rows if r["scenario"] == "contact" and r["delay_ns"] == 60 * MS)
    assert c["continuous_contact"] == wavepeer.simulate(scenario="contact", delay=60 * MS,
                                                        duration=0.3).metrics["continuous_contact"]
    assert {k[4] for k in res.kept} == {30 * MS, 60 * MS}


def test_param_grid_and_reconstructions() -> None:
    cfg = SweepConfig(delays_ns=(20 * MS,), duration_s=0.2, params=(("b", (10.0, 50.0)),),
                      reconstructions=("hold", "passive"), with_contact=False)
    res = wavepeer.sweep(cfg)
    assert len(res.rows) == 2 * 2 * 2
    assert set(res.groups()) == {"reconstruction=hold, b=10", "reconstruction=hold, b=50",
                                 "reconstruction=passive, b=10", "reconstruction=passive, b=50"}
    heavy = [r["apparent_mass_kg"] for r in res.rows if r["scheme"] == "reference" and r["reconstruction"] == "hold"]
    assert heavy[0] != heavy[1]
    assert res.to_json_dict()["schema"] == "wavepeer.sweep/1"


def test_sweep_figures(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from wavepeer.plots import write_sweep_figures

    res = wavepeer.sweep(delays_ns=(0, 50 * MS, 200 * MS), duration_s=0.3)
    paths = write_sweep_figures(res, tmp_path)
    assert {p.name for p in paths} == {"fig7_coherency.png", "fig8_positions.png", "fig9_rendered_mass.png",
                                       "stability_map.png", "fig11_contact.png"}
    for p in paths:
        assert p.read_bytes()[:4] == b"\x89PNG" and p.stat().st_size < 200_000
    r = next(iter(res.kept.values()))
    r.plot(tmp_path / "one.png")
    assert (tmp_path / "one.png").stat().st_size > 0
