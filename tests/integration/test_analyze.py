"""`wavepeer analyze`: refuses what it cannot align, reads simulated recordings too."""

from __future__ import annotations

import json
from pathlib import Path

from live_helpers import wavepeer


def test_analyze_a_simulated_recording_matches_experiment(tmp_path: Path) -> None:
    exp = wavepeer("experiment", "cooperative", "--duration", "0.5s", "--json", "--out", str(tmp_path))
    assert exp.returncode == 0, exp.stderr
    res = wavepeer("analyze", str(tmp_path / "recording.csv"), "--json", "--compare-sim")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    want = json.loads(exp.stdout)
    # the recording is re-read from CSV (17 digits): the same metrics as the run itself
    assert out["live"]["coherency_rms_m"] == want["coherency_rms_m"]
    assert out["compare"]["apparent_mass_kg"]["sim"] == want["apparent_mass_kg"]


def test_analyze_refuses_a_malformed_recording(tmp_path: Path) -> None:
    p1 = tmp_path / "p1.csv"
    p1.write_text("step,t_s\n0,0.0\n")
    (tmp_path / "p1.json").write_text("{}")
    res = wavepeer("analyze", str(p1))
    assert res.returncode == 2
    assert "unknown schema" in res.stderr
    assert "Traceback" not in res.stderr
