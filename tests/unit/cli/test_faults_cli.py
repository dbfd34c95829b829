"""`wavepeer faults` through click's CliRunner."""

from __future__ import annotations

import json

from click.testing import CliRunner

from wavepeer.cli import main


def test_faults_json_one_fault_short_run() -> None:
    r = CliRunner().invoke(main, ["faults", "--only", "loss20", "--json", "--duration", "1s"])
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert [(x["fault"], x["reconstruction"]) for x in rows] == [("loss20", "passive"), ("loss20", "hold")]
    for x in rows:
        assert x["duration_s"] == 1.0 and x["finite"] and x["force_bounded"]
        assert set(x["coherency"]) == {"before", "during", "after"}
        assert x["packets"]["window_sent"] > 0


def test_faults_table_and_bad_options() -> None:
    runner = CliRunner()
    r = runner.invoke(main, ["faults", "--only", "clean,outage", "--reconstruction", "hold",
                             "--duration", "2s"])
    assert r.exit_code == 0, r.output
    assert r.output.startswith("| fault |") and "| outage | hold |" in r.output
    for args, hint in ((["--only", "nope"], "--only"), (["--duration", "10ms"], "--duration"),
                       (["--duration", "abc"], "--duration"), (["--reconstruction", "x"], "--reconstruction")):
        r = runner.invoke(main, ["faults", *args])
        assert r.exit_code == 2 and hint in r.output and "Traceback" not in r.output, r.output
