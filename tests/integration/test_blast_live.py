"""A live keyed session between two `wavepeer serve` processes while a third process
(`wavepeer blast`) sends the hostile mix at ~5000 datagrams/s to peer 1 for the whole
session: nothing crashes, every hostile class is refused under its reason, the genuine
link's packets are all used, the physics stays sane and close to a clean run."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest
from live_helpers import Proc, free_ports, wavepeer

from wavepeer.security.gate import REASONS

DURATION = "4s"
RATE = "5000"
# Coherency tolerance against the clean run of the same test. Clean live runs of this
# session (hold, direct loopback, 4 s) vary between 3.2 and 7.2 mm RMS from run to run
# (packet ages 1-13 steps, docs/RELIABILITY.md "Live blast"), so a blast that changes
# nothing may still land at twice the clean figure; 3x + 5 mm stays clear of that spread,
# while a hostile packet that gets in (an unauthenticated wave with a member's id) drives
# it above 20 mm and the link energy negative (measured without the gate: 24.6 mm, -288 J).
COHERENCY_FACTOR = 3.0
COHERENCY_SLACK_M = 0.005
ENERGY_FLOOR_J = -0.05
SPOOF = os.geteuid() == 0  # forging the member's source address needs a raw socket


def _session(tmp: Path, key: Path, blast: bool) -> tuple[Any, ...]:
    p1, p2 = free_ports(2)
    common = ["--duration", DURATION, "--key-file", str(key), "--reconstruction", "hold", "--json"]
    a = Proc(tmp, "p1", "serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}",
             "--remote", f"2=127.0.0.1:{p2}", "--record", "p1.csv", *common)
    b = Proc(tmp, "p2", "serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}",
             "--remote", f"1=127.0.0.1:{p1}", "--record", "p2.csv", *common)
    bl = None
    if blast:
        args = ["blast", "--target", f"127.0.0.1:{p1}", "--rate", RATE, "--duration", "7",
                "--seed", "1", "--json"]
        if SPOOF:
            args += ["--spoof", f"127.0.0.1:{p2}", "--capture", "0.6"]
        bl = Proc(tmp, "blast", *args)
    try:
        assert a.finish(40) == 0, a.stderr[-3000:]
        assert b.finish(40) == 0, b.stderr[-3000:]
        report = None
        if bl is not None:
            assert bl.finish(30) == 0, bl.stderr[-3000:]
            report = bl.json()
    finally:
        for p in (a, b, bl):
            if p is not None:
                p.kill()
    res = wavepeer("analyze", "p1.csv", "p2.csv", "--json", cwd=tmp)
    assert res.returncode == 0, res.stderr
    fmax = max(_max_rendered(tmp / f"p{i}.csv", i) for i in (1, 2))
    return a.json(), b.json(), json.loads(res.stdout), report, fmax


def _max_rendered(path: Path, peer: int) -> float:
    import numpy as np

    lines = path.read_text().splitlines()
    col = lines[0].split(",").index(f"D{peer}.rendered_x_N")
    vals = [float(v) for v in (ln.split(",")[col] for ln in lines[1:]) if v]  # last row: state only
    return float(np.abs(np.asarray(vals)).max())


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    tmp = tmp_path_factory.mktemp("blast")
    key = tmp / "s.key"
    r = wavepeer("keygen", "--out", str(key), cwd=tmp)
    assert r.returncode == 0, r.stderr
    clean_dir = tmp / "clean"
    blast_dir = tmp / "blast"
    clean_dir.mkdir()
    blast_dir.mkdir()
    return {"clean": _session(clean_dir, key, False), "blast": _session(blast_dir, key, True)}


def test_the_session_finishes_and_nothing_crashes(runs: dict[str, Any]) -> None:
    for s1, s2, *_ in runs.values():
        assert s1["ended_by"] == "duration" and s2["ended_by"] == "duration"
        assert s1["steps"] == s2["steps"] == 4000
        assert not s1["final"]["non_finite"] and not s2["final"]["non_finite"]


def test_every_hostile_class_is_refused_under_its_reason(runs: dict[str, Any]) -> None:
    s1, _, _, report, _ = runs["blast"]
    assert report is not None and report["sent"] > 15_000
    rej = s1["packets"]["rejected"]
    # datagrams from the port pool (the global bucket takes a share first)
    for reason in ("bad_magic", "too_short", "length_mismatch", "unsupported_version",
                   "bad_checksum", "oversize", "wrong_session", "wrong_receiver",
                   "unknown_sender", "source_mismatch", "global_rate"):
        assert rej.get(reason, 0) > 0, (reason, rej)
    if SPOOF:  # from the member's own address: past the pinning, to the MAC and the window
        assert report["captured"] > 0
        for reason in ("bad_mac", "missing_mac"):
            assert rej.get(reason, 0) > 0, (reason, rej)
        assert rej.get("replay_duplicate", 0) + rej.get("replay_too_old", 0) > 0, rej
    # exact accounting: every datagram the socket delivered was admitted or counted by reason
    gate_rejected = sum(v for k, v in rej.items() if k in REASONS)
    assert s1["packets"]["gate"]["accepted"] + gate_rejected == s1["packets"]["transport"]["received"]
    assert gate_rejected > 10_000


def test_the_genuine_link_packets_are_all_used(runs: dict[str, Any]) -> None:
    for s1, s2, *_ in runs.values():
        for me, other in ((s1, s2), (s2, s1)):
            pk = me["packets"]
            # everything the other peer sent arrived, except what was in flight at the end
            assert pk["received"] >= other["packets"]["sent"] - 3, (pk, other["packets"]["sent"])
            assert pk["delivered"] == pk["received"]  # none dropped on the way to the control thread
            assert pk["inbox_dropped"] == 0


def test_physics_stays_bounded_and_close_to_the_clean_run(runs: dict[str, Any]) -> None:
    clean = runs["clean"][2]
    blast = runs["blast"][2]
    limit = COHERENCY_FACTOR * clean["coherency_rms_m"] + COHERENCY_SLACK_M
    assert blast["coherency_rms_m"] <= limit, (blast["coherency_rms_m"], clean["coherency_rms_m"])
    # `hold` carries no passivity guarantee: live timing alone dips the link energy by a few
    # mJ (measured: 0 to -6.5 mJ); one admitted forged wave drove it to -288 J
    assert blast["link_energy_min_j"] >= ENERGY_FLOOR_J
    assert runs["blast"][4] <= 9.0 + 1e-9  # the force on either hand never beyond the 9 N clamp


def test_memory_stays_bounded(runs: dict[str, Any]) -> None:
    c1 = runs["clean"][0]["rss_kb"]
    b1 = runs["blast"][0]["rss_kb"]
    # the gate's tables are bounded; the blasted peer grows no more than 16 MB over the clean one
    assert b1["max"] - c1["max"] < 16_384, (b1, c1)
    assert b1["max"] - b1["start"] < 32_768, b1

