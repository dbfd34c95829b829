"""Recordings: save/load round trip and every malformed-file error."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import wavepeer
from wavepeer.errors import RecordingError
from wavepeer.experiments.records import SCHEMA


@pytest.fixture(scope="module")
def result() -> wavepeer.experiments.results.SimResult:  # type: ignore[name-defined]
    return wavepeer.simulate(delay="20ms", duration=0.2, params={"b": 40.0})


def test_round_trip(tmp_path: Path, result) -> None:  # type: ignore[no-untyped-def]
    side = result.save(tmp_path)
    for path in (side, tmp_path / "recording.csv", tmp_path):
        rec = wavepeer.load_recording(path)
        assert rec.control == result.control
        assert rec.phys == result.phys
        assert rec.delay_ns == 20_000_000
        assert rec.metrics["coherency_rms_m"] == result.metrics["coherency_rms_m"]
        assert set(rec.traces.state) == set(result.traces.state)
        assert set(rec.traces.per_step) == set(result.traces.per_step)
        for k, v in result.traces.state.items():
            np.testing.assert_array_equal(rec.traces.state[k], v)
        for k, v in result.traces.per_step.items():
            assert rec.traces.per_step[k].shape == (200,)
            np.testing.assert_array_equal(rec.traces.per_step[k], v)
    meta = json.loads(side.read_text())
    assert meta["schema"] == SCHEMA
    assert meta["numpy_version"] == np.__version__
    assert meta["physical"]["object_link"]["b"] == 40.0


def test_csv_layout(tmp_path: Path, result) -> None:  # type: ignore[no-untyped-def]
    result.save(tmp_path, "run")
    lines = (tmp_path / "run.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:2] == ["step", "t_s"]
    assert "O1.x_m" in header and "D1-O1.force_N" in header and "O1-2.energy_J" in header
    assert len(lines) == 1 + 201
    last = lines[-1].split(",")
    first_step_col = header.index("D1-O1.force_N")
    assert last[0] == "200" and all(c == "" for c in last[first_step_col:])


def _saved(tmp_path: Path, result) -> tuple[Path, Path]:  # type: ignore[no-untyped-def]
    side = result.save(tmp_path)
    return side, tmp_path / "recording.csv"


def test_missing_files(tmp_path: Path, result) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(RecordingError, match="missing"):
        wavepeer.load_recording(tmp_path / "nothing.json")
    side, csvp = _saved(tmp_path, result)
    csvp.unlink()
    with pytest.raises(RecordingError, match="missing CSV"):
        wavepeer.load_recording(side)
    with pytest.raises(RecordingError, match="not a recording"):
        wavepeer.load_recording(tmp_path / "x.txt")


@pytest.mark.parametrize("edit, match", [
    (lambda m: m.update(schema="wavepeer.recording/99"), "unknown schema"),
    (lambda m: m.pop("control"), "malformed sidecar"),
    (lambda m: m["control"].update(scheme="bogus"), "malformed sidecar"),
    (lambda m: m.update(steps=5), "data rows"),
    (lambda m: m["state_columns"].reverse(), "header"),
])
def test_bad_sidecar(tmp_path: Path, result, edit, match) -> None:  # type: ignore[no-untyped-def]
    side, _ = _saved(tmp_path, result)
    meta = json.loads(side.read_text())
    edit(meta)
    side.write_text(json.dumps(meta))
    with pytest.raises(RecordingError, match=match):
        wavepeer.load_recording(side)


def test_not_json(tmp_path: Path, result) -> None:  # type: ignore[no-untyped-def]
    side, _ = _saved(tmp_path, result)
    side.write_text("{not json")
    with pytest.raises(RecordingError, match="malformed JSON"):
        wavepeer.load_recording(side)
    side.write_text("[1, 2]")
    with pytest.raises(RecordingError, match="not a JSON object"):
        wavepeer.load_recording(side)


def test_bad_csv_cells(tmp_path: Path, result) -> None:  # type: ignore[no-untyped-def]
    side, csvp = _saved(tmp_path, result)
    lines = csvp.read_text().splitlines()
    good = list(lines)
    lines[5] = lines[5].replace(lines[5].split(",")[3], "abc", 1)
    csvp.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match="not a number"):
        wavepeer.load_recording(side)
    lines = list(good)
    lines[5] = ",".join(lines[5].split(",")[:-2])
    csvp.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match="wrong number"):
        wavepeer.load_recording(side)
    lines = list(good)
    lines[-1] = lines[-1] + "1.0"
    csvp.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match="final row"):
        wavepeer.load_recording(side)
