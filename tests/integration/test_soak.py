"""10-minute soak (run with --run-slow): a keyed two-process session under a continuous
2000 datagrams/s hostile blast. Memory must stay flat, the loop on time, the link whole."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from live_helpers import Proc, free_ports, wavepeer

SOAK_S = 600


@pytest.mark.slow
def test_ten_minutes_under_blast_memory_and_timing_stay_stable(tmp_path: Path) -> None:
    key = tmp_path / "s.key"
    assert wavepeer("keygen", "--out", str(key), cwd=tmp_path).returncode == 0
    p1, p2 = free_ports(2)
    common = ["--duration", f"{SOAK_S}s", "--key-file", str(key), "--reconstruction", "hold",
              "--json"]
    a = Proc(tmp_path, "p1", "serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}",
             "--remote", f"2=127.0.0.1:{p2}", *common)
    b = Proc(tmp_path, "p2", "serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}",
             "--remote", f"1=127.0.0.1:{p1}", *common)
    args = ["blast", "--target", f"127.0.0.1:{p1}", "--rate", "2000", "--duration",
            str(SOAK_S + 3), "--json"]
    if os.geteuid() == 0:
        args += ["--spoof", f"127.0.0.1:{p2}", "--spoof-rate", "100"]
    bl = Proc(tmp_path, "blast", *args)
    try:
        assert a.finish(SOAK_S + 60) == 0, a.stderr[-3000:]
        assert b.finish(SOAK_S + 60) == 0, b.stderr[-3000:]
        assert bl.finish(60) == 0, bl.stderr[-3000:]
    finally:
        for p in (a, b, bl):
            p.kill()
    s1, s2 = a.json(), b.json()
    for s, other in ((s1, s2), (s2, s1)):
        t = s["timing"]
        # every slot ran or was skipped (host stalls beyond max_behind), none lost
        assert s["ended_by"] == "duration" and s["steps"] + t["skipped"] == SOAK_S * 1000
        assert not s["final"]["non_finite"]
        rss = s["rss_kb"]
        # no --record: nothing grows with time; 16 MB covers allocator noise and warm-up
        assert rss["end"] - rss["start"] < 16_384, rss
        assert rss["max"] - rss["end"] < 16_384, rss
        assert s["packets"]["received"] >= other["packets"]["sent"] - 3
        assert s["packets"]["inbox_dropped"] == 0
        # host preemption gives rare multi-ms stalls; over 10 minutes they stay rare
        assert t["skipped"] <= SOAK_S, t
        assert s["watchdog"]["peers"][str(3 - s["peer"])]["times_stale"] == 0
    assert sum(s1["packets"]["rejected"].values()) > SOAK_S * 1000
