"""`wavepeer run`: N live peers + the emulator in one process, real UDP on 127.0.0.1."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from live_helpers import ROOT, wavepeer


def test_run_one_second_json() -> None:
    res = wavepeer("run", "--duration", "1s", "--json", "--netem", "delay 50ms")
    assert res.returncode == 0, res.stderr
    m = json.loads(res.stdout)
    for key in ("coherency_rms_m", "apparent_mass_kg", "link_energy_min_j", "final_positions_m", "unstable"):
        assert key in m
    assert m["live"] is True and m["duration_s"] == 1.0 and m["delay_ms"] == 50.0
    assert len(m["peer_stats"]) == 2
    for p in m["peer_stats"]:
        assert p["steps"] == 1000
        assert p["timing"]["sched"] in ("SCHED_FIFO", "SCHED_OTHER")
        assert p["packets"]["sent"] == 128 and p["packets"]["received"] >= 120
        assert 50 <= p["packets"]["age_steps"]["p50"] <= 53
    assert m["emulator"]["kind"] == "relay"
    # the peers are coupled: the copies move together
    assert m["final_positions_m"]["O2"][0] > 0.05
    assert m["coherency_max_m"] < 0.05


def test_total_loss_decouples_the_peers() -> None:
    res = wavepeer("run", "--duration", "1s", "--json", "--netem", "loss 100%")
    assert res.returncode == 0, res.stderr
    m = json.loads(res.stdout)
    pos = m["final_positions_m"]
    assert pos["O1"][0] > 0.01  # peer 1 pushes its own copy...
    assert pos["O2"] == [0.0]  # ...site 2's cube does not move
    assert pos["D2"] == [0.02]
    for p in m["peer_stats"]:
        assert p["packets"]["received"] == 0
        assert p["packets"]["sent"] == 128


def test_three_peers_impaired_transport_and_record(tmp_path: Path) -> None:
    res = wavepeer("run", "--peers", "3", "--duration", "0.5s", "--emulator", "impaired",
                   "--netem", "delay 20ms", "--record", str(tmp_path / "rec"), "--json")
    assert res.returncode == 0, res.stderr
    m = json.loads(res.stdout)
    assert m["peers"] == 3 and len(m["peer_stats"]) == 3
    assert all(p["packets"]["received"] > 0 for p in m["peer_stats"])
    # the recording is complete (every site), so `wavepeer analyze` reads it as one run
    ana = wavepeer("analyze", str(tmp_path / "rec" / "recording.csv"), "--json")
    assert ana.returncode == 0, ana.stderr
    assert json.loads(ana.stdout)["coherency_rms_m"] == m["coherency_rms_m"]


def test_bare_run_prints_a_readable_summary() -> None:
    res = wavepeer("run", "--duration", "0.5s")  # the bare command, shortened
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "live cooperative / proposed / 2 peers / netem 'delay 200ms'" in out
    assert "coherency_rms_m" in out and "timing: period error" in out


def test_asyncio_example_runs() -> None:
    import subprocess

    res = subprocess.run([sys.executable, str(ROOT / "examples" / "asyncio_peer.py"), "--duration", "1"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert sum(ln.startswith("t=") for ln in lines) >= 2
    assert any(ln.startswith("peer 1: 1000 steps") for ln in lines)
    assert any(ln.startswith("peer 2: 1000 steps") for ln in lines)
