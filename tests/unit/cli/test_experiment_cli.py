"""CLI: option parsing, `experiment` and `sweep` through click's CliRunner, import lightness."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from wavepeer.cli import main
from wavepeer.cli.options import parse_delay_list, parse_param
from wavepeer.errors import ConfigError

MS = 1_000_000


def test_delay_lists_and_ranges() -> None:
    assert parse_delay_list("0,50,100ms") == [0, 50 * MS, 100 * MS]
    assert parse_delay_list("0,0.05s,100") == [0, 50 * MS, 100 * MS]  # bare: trailing unit (none: ms)
    assert parse_delay_list("0.1,0.2s") == [100 * MS, 200 * MS]
    r = parse_delay_list("0:500:1ms")
    assert len(r) == 501 and r[0] == 0 and r[-1] == 500 * MS
    assert parse_delay_list("0:20:10ms,5") == [0, 5 * MS, 10 * MS, 20 * MS]
    for bad in ("", "0,,5", "1:2", "5:1:1ms", "0:10:0ms", "abc", "5parsecs", "-5ms"):
        with pytest.raises(ConfigError):
            parse_delay_list(bad)


def test_param_parsing() -> None:
    assert parse_param("b=10,25,50", many=True) == ("b", (10.0, 25.0, 50.0))
    assert parse_param("K_T=1000:3000:1000", many=True) == ("K_T", (1000.0, 2000.0, 3000.0))
    for bad, many in (("b", True), ("zz=1", True), ("b=x", True), ("b=1,2", False), ("b=-1", True),
                      ("b=inf", True)):
        with pytest.raises(ConfigError):
            parse_param(bad, many)


@pytest.mark.parametrize("args, option", [
    (["experiment", "cooperative", "--delay", "fast"], "--delay"),
    (["experiment", "cooperative", "--duration", "0s"], "--duration"),
    (["experiment", "cooperative", "--param", "zz=1"], "--param"),
    (["experiment", "cooperative", "--scheme", "magic"], "--scheme"),
    (["experiment", "contact", "--scheme", "reference"], "--scheme"),
    (["experiment", "cooperative", "--peers", "1"], "--peers"),
    (["sweep", "--out", "x", "--delays", "5:1:1ms"], "--delays"),
    (["sweep", "--out", "x", "--schemes", "proposed,foo"], "--schemes"),
    (["sweep", "--out", "x", "--param", "b=1,x"], "--param"),
    (["sweep", "--out", "x", "--scenario", "contact", "--schemes", "reference"], "--schemes"),
])
def test_bad_values_are_one_line_errors(args: list[str], option: str) -> None:
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("Error")]
    assert len(errors) == 1 and option in errors[0]
    assert "Traceback" not in res.output


def test_delay_and_netem_are_exclusive() -> None:
    res = CliRunner().invoke(main, ["experiment", "cooperative", "--delay", "10ms", "--netem", "delay 10ms"])
    assert res.exit_code == 2 and "mutually exclusive" in res.output


def test_experiment_json() -> None:
    res = CliRunner().invoke(main, ["experiment", "cooperative", "--delay", "50ms", "--duration", "0.3s", "--json"])
    assert res.exit_code == 0, res.output
    m = json.loads(res.output)
    assert m["scheme"] == "proposed" and m["delay_s"] == pytest.approx(0.05) and m["duration_s"] == 0.3
    assert "coherency_rms_m" in m


def test_experiment_table_and_out(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    res = CliRunner().invoke(main, ["experiment", "contact", "--delay", "20", "--duration", "0.2",
                                    "--param", "K_VC=3000", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "continuous_contact" in res.output
    assert (tmp_path / "recording.csv").exists() and (tmp_path / "figure.png").exists()
    from wavepeer import load_recording

    rec = load_recording(tmp_path / "recording.json")
    assert rec.phys.contact.K == 3000.0 and rec.delay_ns == 20 * MS


def test_sweep_cli(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    out = tmp_path / "sw"
    res = CliRunner().invoke(main, ["sweep", "--delays", "0,50,200ms", "--duration", "0.3s", "--out", str(out),
                                    "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert summary["runs"] == 9 and set(summary["claims"]["reconstruction=hold"]) == {"coherency", "mass",
                                                                                       "contact"}
    for name in ("results.csv", "results.json", "claims.md", "fig7_coherency.png", "fig9_rendered_mass.png",
                 "fig11_contact.png", "stability_map.png"):
        assert (out / name).exists(), name
    data = json.loads((out / "results.json").read_text())
    assert len(data["rows"]) == 9
    assert len((out / "results.csv").read_text().splitlines()) == 10
    assert len(list((out / "recordings").glob("*.json"))) == 9
    assert "Claim (coherency)" in (out / "claims.md").read_text()


def test_sweep_stability_listing(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["sweep", "--delays", "7:9:1ms", "--duration", "2s", "--out", str(tmp_path),
                                    "--no-recordings", "--no-plots", "--reconstruction", "hold,passive"])
    assert res.exit_code == 0, res.output
    assert "unstable proposed: 2: 7, 8 ms" in res.output  # known divergent delays with held packets
    assert "[reconstruction=passive]" in res.output
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["unstable_delays_ms"]["reconstruction=passive"]["proposed"] == []
    assert not list(tmp_path.glob("*.png")) and not (tmp_path / "recordings").exists()


def test_import_wavepeer_is_light() -> None:
    code = ("import sys, wavepeer; assert 'matplotlib' not in sys.modules; "
            "assert 'wavepeer.experiments.run' not in sys.modules; wavepeer.simulate; "
            "assert 'matplotlib' not in sys.modules; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "ok", out.stderr
