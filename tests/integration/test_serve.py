"""Two `wavepeer serve` processes, real UDP on 127.0.0.1, with and without a `wavepeer netem` relay."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest
from live_helpers import Proc, free_ports, wavepeer

# Tolerance of live vs virtual time (docs/RUNTIME.md, "Live vs simulated"). The live run
# differs from the simulator only in timing: a few percent of the packets are used 1-3
# steps later than the median latency L (event-loop and relay wake-ups, measured in each
# peer's `age_steps`). `hold`: one step of latency moves these metrics by about 1.5-2.5 %
# (simulator at 200 vs 201 ms: coherency 0.00788 vs 0.00769 m, apparent mass 12.69 vs
# 12.88 kg), so bounds of several such steps: coherency 15 %, mass and travel 5 %.
# `passive` also reacts to the arrival jitter itself (a late packet leaves a step without a
# wave): the simulator with +-0.3 ms of jitter moves coherency by 12 %, apparent mass by 6 %
# and travel by 4 %; about twice that: 25 %, 12 %, 10 %.
TOL = {
    "hold": {"coherency_rms_m": 0.15, "apparent_mass_kg": 0.05, "cube_travel_m": 0.05},
    "passive": {"coherency_rms_m": 0.25, "apparent_mass_kg": 0.12, "cube_travel_m": 0.10},
}


@pytest.mark.parametrize("reconstruction", ["hold", "passive"])
def test_two_peers_through_a_200ms_relay_agree_with_the_simulator(tmp_path: Path, reconstruction: str) -> None:
    p1, p2, r1, r2 = free_ports(4)
    relay = Proc(tmp_path, "relay", "netem", "--delay", "200ms", "--duration", "20s",
                 "--route", f"127.0.0.1:{r1}=127.0.0.1:{p2}", "--route", f"127.0.0.1:{r2}=127.0.0.1:{p1}")
    try:
        relay.wait_for("netem: ready")
        common = ["--duration", "3s", "--reconstruction", reconstruction, "--json"]
        a = Proc(tmp_path, "p1", "serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}",
                 "--remote", f"2=127.0.0.1:{r1}", "--record", "p1.csv", *common)
        b = Proc(tmp_path, "p2", "serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}",
                 "--remote", f"1=127.0.0.1:{r2}", "--record", "p2.csv", *common)
        assert a.finish(40) == 0, a.stderr
        assert b.finish(40) == 0, b.stderr
    finally:
        relay.p.send_signal(signal.SIGINT)
        relay.finish(10)
    for proc, peer in ((a, 1), (b, 2)):
        s = proc.json()
        assert s["peer"] == peer and s["steps"] == 3000 and s["ended_by"] == "duration"
        t = s["timing"]
        assert set(t["period_error_us"]) >= {"p50", "p99", "p999", "max"}
        assert t["sched"] in ("SCHED_FIFO", "SCHED_OTHER")
        assert s["packets"]["sent"] == 384
        assert s["packets"]["received"] > 300  # the last 200 ms are still in flight at the end
        assert s["session"]["established"]
        # the offset between two processes on one machine is 0; the estimate is within rtt/2
        rtt_ms = s["session"]["rtt_ms"][str(3 - peer)]
        assert 399.0 < rtt_ms < 420.0
        assert abs(s["session"]["offset_ns"][str(3 - peer)]) < rtt_ms * 1e6 / 2
        assert 200 <= s["packets"]["age_steps"]["p50"] <= 203
        assert s["final"]["positions_m"][f"O{peer}"][0] > 0.5
    res = wavepeer("analyze", "p1.csv", "p2.csv", "--compare-sim", "--json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    cmp = json.loads(res.stdout)["compare"]
    for key, tol in TOL[reconstruction].items():
        live, sim = cmp[key]["live"], cmp[key]["sim"]
        assert abs(live - sim) <= tol * abs(sim), (key, live, sim)
    assert cmp["unstable"] == {"live": False, "sim": False}
    alone = wavepeer("analyze", "p1.csv", cwd=tmp_path)
    assert alone.returncode == 2 and "peer(s) 2 are missing" in alone.stderr


def test_mismatched_hello_is_refused_naming_the_field(tmp_path: Path) -> None:
    p1, p2 = free_ports(2)
    a = Proc(tmp_path, "p1", "serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}",
             "--remote", f"127.0.0.1:{p2}", "--duration", "2s", "--handshake-timeout", "8")
    b = Proc(tmp_path, "p2", "serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}",
             "--remote", f"127.0.0.1:{p1}", "--duration", "2s", "--scheme", "reference",
             "--handshake-timeout", "8")
    ra, rb = a.finish(20), b.finish(20)
    assert ra != 0 and rb != 0
    assert "peer 2 runs scheme=reference, we run proposed" in a.stderr
    assert "peer 1 runs scheme=proposed, we run reference" in b.stderr
    assert "Traceback" not in a.stderr + b.stderr


def test_sigint_ends_cleanly_with_stats_and_the_other_peer_follows(tmp_path: Path) -> None:
    p1, p2 = free_ports(2)
    args = ["--json", "--log-level", "info"]
    a = Proc(tmp_path, "p1", "serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}",
             "--remote", f"127.0.0.1:{p2}", *args)
    b = Proc(tmp_path, "p2", "serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}",
             "--remote", f"127.0.0.1:{p1}", *args)
    try:
        a.wait_for("session established")
        time.sleep(0.6)
        a.p.send_signal(signal.SIGINT)
        assert a.finish(15) == 0, a.stderr
        assert b.finish(15) == 0, b.stderr  # peer 1's BYE ends peer 2's session
    finally:
        a.kill()
        b.kill()
    sa, sb = a.json(), b.json()
    assert sa["ended_by"] == "interrupted" and sa["steps"] > 100
    assert sb["ended_by"] == "all peers left"
    assert sb["session"]["left"] == {"1": "normal"}
    assert "Traceback" not in a.stderr + b.stderr


@pytest.mark.parametrize("bad", [["--rate", "abc"], ["--remote", "2=127.0.0.1:70000"], ["--dof", "7"]])
def test_bad_options_are_one_line_exit_2(bad: list[str]) -> None:
    res = wavepeer("serve", "--peer", "1", "--remote", "127.0.0.1:9", *bad) if "--remote" not in bad \
        else wavepeer("serve", "--peer", "1", *bad)
    assert res.returncode == 2
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("Error")]
    assert len(errors) == 1 and bad[0] in errors[0]
