"""A peer that crashes and restarts rejoins the running session.

Peer 2 is killed (SIGKILL, no BYE) mid-run. A new incarnation with a different packet rate
is refused with an error naming the field, while peer 1 keeps running; then a correct
incarnation rejoins: it adopts the session's current step, peer 1's watchdog (which had
faded the links out) fades them back in, and waves flow both ways again."""

from __future__ import annotations

import signal
import time
from pathlib import Path

from live_helpers import Proc, free_ports, wavepeer


def test_a_killed_peer_is_refused_on_mismatch_then_rejoins(tmp_path: Path) -> None:
    key = tmp_path / "s.key"
    assert wavepeer("keygen", "--out", str(key), cwd=tmp_path).returncode == 0
    p1, p2 = free_ports(2)
    common = ["--key-file", str(key), "--reconstruction", "hold", "--duration", "8s", "--json",
              "--log-level", "info"]
    two = ["serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}", "--remote", f"1=127.0.0.1:{p1}"]
    a = Proc(tmp_path, "p1", "serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}",
             "--remote", f"2=127.0.0.1:{p2}", *common)
    b = Proc(tmp_path, "p2a", *two, *common)
    procs = [a, b]
    try:
        a.wait_for("session established", 20)
        time.sleep(1.0)
        b.p.send_signal(signal.SIGKILL)
        b.p.wait(5)
        time.sleep(0.3)
        bad = Proc(tmp_path, "p2bad", *two, *common, "--packet-rate", "64")
        procs.append(bad)
        assert bad.finish(20) == 1, bad.stderr[-2000:]
        assert "packet_rate" in bad.stderr, bad.stderr[-2000:]
        c = Proc(tmp_path, "p2c", *two, *common)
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
