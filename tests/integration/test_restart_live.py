"""A peer that crashes and restarts rejoins the running session.

Peer 2 is killed (SIGKILL, no BYE) mid-run. A new incarnation with a different packet rate
is refused with an error naming the field, while peer 1 keeps running; then a correct
incarnation rejoins: it asks peer 1 for its state (STATE), peer 1 re-bases its links to it
and sends its bodies, the incarnation adopts them, re-bases its own links and joins at the
session's current step; the watchdogs fade the links back in and waves flow both ways.

Tolerances: the copies start within v x (one-way delay + the few steps between the
snapshot and the incarnation's first tick), millimetres at the ~1 m/s of the scene then;
while the links fade in the copies run partly uncoupled and drift by up to ~2 cm (measured
1.8 cm under hold, 2.1 cm under passive), so 5 cm. Without the resync the incarnation's cube
starts at its initial position, tens of centimetres to metres from peer 1's."""

from __future__ import annotations

import csv
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
from live_helpers import Proc, free_ports, wavepeer

COPY_TOL_M = 0.05
WINDOW_STEPS = 600  # the resync stats' window: 0.3 s fade + 0.3 s


def _columns(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    head = rows[0]
    data = np.array([[float(x) if x else np.nan for x in r] for r in rows[1:]])
    return {name: data[:, i] for i, name in enumerate(head)}


def _check_copies_agree(rec1: Path, rec2: Path, first_step: int) -> dict[str, float]:
    """Largest offset over the window after the join: cube copies, and each device against
    the other site's proxy of it (the links render again in both directions)."""
    c1, c2 = _columns(rec1), _columns(rec2)
    out = {}
    for a, b in (("O1.x_m", "O2.x_m"), ("RDP21.x_m", "D2.x_m"), ("D1.x_m", "RDP12.x_m")):
        x1 = c1[a][first_step:first_step + WINDOW_STEPS]
        x2 = c2[b][:len(x1)]
        assert len(x1) == WINDOW_STEPS and np.all(np.isfinite(x1)) and np.all(np.isfinite(x2))
        out[f"{a}-{b}"] = float(np.abs(x1 - x2).max())
    assert all(v < COPY_TOL_M for v in out.values()), out
    return out


def _check_resync(s1: dict[str, Any], s2: dict[str, Any]) -> dict[str, Any]:
    r1, r2 = s1["resync"]["peers"]["2"], s2["resync"]["peers"]["1"]
    assert r1["step"] == r2["step"]  # the same agreed step at both ends
    assert r1["bodies"] == r2["bodies"] == 3
    assert 0 <= r2["moved_on_steps"] < 100
    assert s1["resync"]["requests"]["2"] >= 1
    assert any("resynchronised at step" in e for e in s1["session"]["events"])
    assert any("adopted the state of peer(s) [1]" in e for e in s2["session"]["events"])
    return r2


def _start_then_kill_peer2(tmp_path: Path, reconstruction: str, duration: str) -> tuple[
        Proc, Proc, list[str], list[str], Path, Path]:
    """A keyed two-peer session; peer 2 is SIGKILLed 1 s after it is established.

    Returns peer 1, the dead peer 2, peer 2's command and the shared options (to start a new
    incarnation with), and the two recordings' paths.
    """
    key = tmp_path / "s.key"
    assert wavepeer("keygen", "--out", str(key), cwd=tmp_path).returncode == 0
    p1, p2 = free_ports(2)
    common = ["--key-file", str(key), "--reconstruction", reconstruction, "--duration", duration,
              "--json", "--log-level", "info"]
    rec1, rec2 = tmp_path / "r1.csv", tmp_path / "r2.csv"
    two = ["serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}", "--remote", f"1=127.0.0.1:{p1}"]
    a = Proc(tmp_path, "p1", "serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}",
             "--remote", f"2=127.0.0.1:{p2}", *common, "--record", str(rec1))
    b = Proc(tmp_path, "p2a", *two, *common)
    try:
        a.wait_for("session established", 20)
        time.sleep(1.0)
        b.p.send_signal(signal.SIGKILL)
        b.p.wait(5)
        time.sleep(0.3)
    except BaseException:
        a.kill()
        b.kill()
        raise
    return a, b, two, common, rec1, rec2


def test_a_killed_peer_is_refused_on_mismatch_then_rejoins(tmp_path: Path) -> None:
    a, b, two, common, rec1, rec2 = _start_then_kill_peer2(tmp_path, "hold", "8s")
    procs = [a, b]
    try:
        bad = Proc(tmp_path, "p2bad", *two, *common, "--packet-rate", "64")
        procs.append(bad)
        assert bad.finish(20) == 1, bad.stderr[-2000:]
        assert "packet_rate" in bad.stderr, bad.stderr[-2000:]
        c = Proc(tmp_path, "p2c", *two, *common, "--record", str(rec2))
        procs.append(c)
        assert a.finish(40) == 0, a.stderr[-3000:]
        assert c.finish(40) == 0, c.stderr[-3000:]
    finally:
        for p in procs:
            p.kill()
    s1, s2 = a.json(), c.json()
    # peer 1 ran its whole session through the crash, the refusal and the rejoin
    assert s1["ended_by"] == "duration" and s1["steps"] == 8000 and not s1["final"]["non_finite"]
    events = s1["session"]["events"]
    assert any("rejoin refused" in e and "packet_rate" in e for e in events), events
    assert s1["session"]["rejoin_hellos"]["2"] >= 1
    kinds = [e["kind"] for e in s1["watchdog"]["events"]]
    assert kinds == ["stale", "recovered"], s1["watchdog"]
    assert s1["watchdog"]["peers"]["2"]["gain"] == 1.0
    assert s1["gain"]["max_change_per_step"] <= 0.00524  # raised cosine over 300 steps: no step
    # the new incarnation adopted the session's step and ran to the session's end
    joined = s2["session"]["joined_step"]
    assert joined is not None and 1500 < joined < 7000, joined
    assert s2["steps"] >= 8000 - joined - 25 and s2["ended_by"] == "duration"
    assert "joined a running session" in c.stderr
    assert not s2["final"]["non_finite"]
    # waves flow both ways again, and none of the new incarnation's was refused as a replay
    assert s2["packets"]["received"] >= 100
    assert s1["packets"]["received"] >= s2["packets"]["sent"]
    assert s1["packets"]["rejected"].get("replay_too_old", 0) == 0
    assert s1["packets"]["rejected"].get("replay_duplicate", 0) == 0
    # resynchronised: the copies agree and the rejoin renders no force step
    r2 = _check_resync(s1, s2)
    _check_copies_agree(rec1, rec2, r2["first_recorded_step"])
    for r in (s1["resync"]["peers"]["2"], r2):
        assert r["rendered_max_n"] < 8.0, r  # the clamp is 9 N


def test_a_restarted_peer_resyncs_under_passive(tmp_path: Path) -> None:
    """Under `passive` the running peer's spent energy budget used to mute the rejoined link."""
    a, b, two, common, rec1, rec2 = _start_then_kill_peer2(tmp_path, "passive", "5s")
    procs = [a, b]
    try:
        c = Proc(tmp_path, "p2c", *two, *common, "--record", str(rec2))
        procs.append(c)
        assert a.finish(40) == 0, a.stderr[-3000:]
        assert c.finish(40) == 0, c.stderr[-3000:]
    finally:
        for p in procs:
            p.kill()
    s1, s2 = a.json(), c.json()
    assert not s1["final"]["non_finite"] and not s2["final"]["non_finite"]
    r2 = _check_resync(s1, s2)
    # the proxies follow the other site's devices again: both directions of the link render
    _check_copies_agree(rec1, rec2, r2["first_recorded_step"])
    # at the incarnation (peer 1's clamp binds in ordinary passive interaction in this scene)
    assert r2["rendered_max_n"] < 8.0, r2
