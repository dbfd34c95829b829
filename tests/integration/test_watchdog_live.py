"""The watchdog in a live session: peer 2 is frozen (SIGSTOP) for 1.5 s and resumed
(SIGCONT). Peer 1 reports it stale half a second into the silence, fades the links to it
out to gain 0 without a step, and fades them back to 1 once its packets return."""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path

import numpy as np
from live_helpers import Proc, free_ports

FADE_STEPS = 300  # the default 0.3 s fade at 1 kHz


def _csv(path: Path) -> dict[str, np.ndarray]:
    lines = path.read_text().splitlines()
    names = lines[0].split(",")
    rows = [[float(v) if v else np.nan for v in ln.split(",")] for ln in lines[1:-1]]  # last: state only
    data = np.asarray(rows)
    return {n: data[:, i] for i, n in enumerate(names)}


def test_a_frozen_peer_is_faded_out_and_back_in(tmp_path: Path) -> None:
    p1, p2 = free_ports(2)
    common = ["--reconstruction", "hold", "--json"]
    a = Proc(tmp_path, "p1", "serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}",
             "--remote", f"2=127.0.0.1:{p2}", "--duration", "5s", "--record", "p1.csv",
             "--log-level", "info", *common)
    b = Proc(tmp_path, "p2", "serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}",
             "--remote", f"1=127.0.0.1:{p1}", "--duration", "5s", "--log-level", "info", *common)
    try:
        a.wait_for("session established", 20)
        time.sleep(1.5)
        b.p.send_signal(signal.SIGSTOP)
        time.sleep(1.5)
        b.p.send_signal(signal.SIGCONT)
        assert a.finish(40) == 0, a.stderr[-3000:]
        assert b.finish(40) == 0, b.stderr[-3000:]
    finally:
        if b.p.poll() is None:
            b.p.send_signal(signal.SIGCONT)
        a.kill()
        b.kill()
    s = a.json()
    assert s["ended_by"] == "duration" and not s["final"]["non_finite"]
    wd = s["watchdog"]
    ev = wd["events"]
    assert [e["kind"] for e in ev] == ["stale", "recovered"], ev
    stale, back = ev
    assert stale["peer"] == 2 and 500 <= stale["silent_ms"] < 700
    assert 700 <= back["stale_ms"] <= 1500  # 1.5 s frozen minus the 0.5 s of detection
    assert wd["peers"]["2"]["gain"] == 1.0 and wd["peers"]["2"]["times_stale"] == 1
    # the gain went all the way down, never in a step: at most the raised cosine's slope per step
    g = s["gain"]
    assert g["min"] == 0.0
    assert 0 < g["max_change_per_step"] <= math.pi / 2 / FADE_STEPS * 1.01
    assert "peer stale, fading its links out" in a.stderr
    assert "peer recovered, fading its links back in" in a.stderr
    # and the force on the hand shows no step either: its largest per-step change around
    # the fade-out is no larger than during normal interaction before the silence
    tr = _csv(tmp_path / "p1.csv")
    f = tr["D1.rendered_x_N"]
    k = round(stale["t_s"] * 1000)
    before = np.abs(np.diff(f[200:k - 600])).max()
    around = np.abs(np.diff(f[k - 20:k + FADE_STEPS + 20])).max()
    assert around <= 2.0 * before + 0.05, (around, before)
    assert np.abs(f).max() <= 9.0 + 1e-9
