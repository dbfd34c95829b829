"""Delay error of the `wavepeer netem` relay, and its CPU use, at haptic packet rates.

Runs the relay as a separate process (`python -m wavepeer netem --json`), sends 100-byte
datagrams through it at each rate for `--seconds`, and reports from the relay's own JSON:
|sent - requested| p50/p99/p99.9/max (us) and the relay's CPU use (% of one core). It also
reports the end-to-end excess latency seen by the receiver here (arrival - send - delay),
which includes loopback and the receiver's own wake-up. Medians over `--repeats`.

    .venv/bin/python benchmarks/bench_relay.py --seconds 10 --repeats 3
    .venv/bin/python benchmarks/bench_relay.py --seconds 5 --spin-us 0 150 300 500 --rates 1000 --delays 200
"""

from __future__ import annotations

import argparse
import json
import re
import socket
import statistics
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np

_ADDR = re.compile(r"netem: (\S+):(\d+) ->")


def run_once(
    rate: float, delay_ms: float, seconds: float, spin_us: float, realtime: bool
) -> dict[str, Any]:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.5)
    target = rx.getsockname()
    duration = seconds + delay_ms / 1000 + 1.5
    cmd = [
        sys.executable, "-m", "wavepeer", "netem", "--json",
        "--listen", "127.0.0.1:0", "--to", f"127.0.0.1:{target[1]}",
        "--delay", f"{delay_ms}ms", "--duration", f"{duration}s", "--spin-us", str(spin_us),
    ]  # fmt: skip
    if not realtime:
        cmd.append("--no-realtime")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    listen: tuple[str, int] | None = None
    while listen is None:
        line = proc.stderr.readline()
        if not line:
            raise RuntimeError(f"relay exited early: {proc.communicate()}")
        m = _ADDR.search(line)
        if m:
            listen = (m.group(1), int(m.group(2)))
    while "ready" not in line:
        line = proc.stderr.readline()
    extra: list[int] = []
    stop = threading.Event()

    def receive() -> None:
        while not stop.is_set():
            try:
                d = rx.recv(2048)
            except OSError:
                continue
            extra.append(
                time.monotonic_ns() - int.from_bytes(d[:8], "little") - int(delay_ms * 1e6)
            )

    th = threading.Thread(target=receive, daemon=True)
    th.start()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    n = int(rate * seconds)
    period = 1e9 / rate
    pad = b"x" * 92
    t0 = time.monotonic_ns()
    for i in range(n):
        due = t0 + int(i * period)
        wait = due - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait / 1e9)
        tx.sendto(time.monotonic_ns().to_bytes(8, "little") + pad, listen)
    out, _ = proc.communicate(timeout=duration + 30)
    stop.set()
    th.join(2)
    rx.close()
    tx.close()
    stats = json.loads(out)
    e = stats["delay_error_us"]
    ex = np.array(extra, dtype=np.float64) / 1e3 if extra else np.zeros(1)
    return {
        "p50": e["p50"], "p99": e["p99"], "p999": e["p999"], "max": e["max"],
        "cpu": stats["cpu_percent"], "fifo": stats["thread"].get("sched_fifo", False),
        "lost": n - len(extra),
        "e2e_p50": float(np.percentile(ex, 50)), "e2e_p99": float(np.percentile(ex, 99)),
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seconds", type=float, default=10.0, help="traffic per run")
    ap.add_argument("--repeats", type=int, default=3, help="runs per configuration (medians)")
    ap.add_argument(
        "--rates", type=float, nargs="+", default=[128.0, 1000.0], help="packets per second"
    )
    ap.add_argument("--delays", type=float, nargs="+", default=[0.0, 200.0], help="delays in ms")
    ap.add_argument(
        "--spin-us", type=float, nargs="+", default=[200.0], help="spin margins to compare"
    )
    ap.add_argument("--no-realtime", action="store_true", help="also run without SCHED_FIFO")
    ap.add_argument("--json", action="store_true", help="print rows as JSON")
    a = ap.parse_args()
    rows = []
    header = (
        f"{'rate':>6} {'delay':>6} {'spin':>5} {'fifo':>5} | {'p50':>7} {'p99':>7} {'p99.9':>8} {'max':>8} us"
        f" | {'cpu%':>5} | e2e-extra p50 {'p99':>7} us | lost"
    )
    print(header)
    for realtime in [True, False] if a.no_realtime else [True]:
        for spin in a.spin_us:
            for rate in a.rates:
                for delay in a.delays:
                    runs = [
                        run_once(rate, delay, a.seconds, spin, realtime) for _ in range(a.repeats)
                    ]
                    med = {
                        k: statistics.median(float(r[k]) for r in runs)
                        for k in runs[0]
                        if k != "fifo"
                    }
                    row = {
                        "rate": rate,
                        "delay_ms": delay,
                        "spin_us": spin,
                        "fifo": runs[0]["fifo"],
                        **med,
                    }
                    rows.append(row)
                    print(
                        f"{rate:6.0f} {delay:6.0f} {spin:5.0f} {row['fifo']!s:>5} | {med['p50']:7.1f} {med['p99']:7.1f}"
                        f" {med['p999']:8.1f} {med['max']:8.1f}    | {med['cpu']:5.1f} |"
                        f" {med['e2e_p50']:13.1f} {med['e2e_p99']:7.1f}    | {med['lost']:.0f}",
                        flush=True,
                    )
    if a.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
