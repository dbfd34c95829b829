"""Real-time figures of the live runtime (docs/RUNTIME.md quotes them).

1. 2 peers in separate `wavepeer serve` processes through a `wavepeer netem` relay at 1 kHz:
   period error (wake - absolute deadline), overruns > 2 ms per minute, CPU of the loop, sched.
2. `wavepeer run` with N = 2, 3, 4, 8 peers in one process (3 DOF): step cost and period error.
3. The highest control rate two peers (one `wavepeer run`) sustain with p99 <= 10 % of the period.
4. Latency from one control thread's outgoing sample to the remote control thread's use of it,
   through the whole stack at 0 ms emulated delay, beside a raw UDP ping-pong in the same run.

Medians of --repeats runs of --duration seconds each. The host is noisy (other jobs, host
preemption): p99.9 and max vary several-fold between repeats; read them as orders of size.

    python benchmarks/bench_runtime.py                   # all parts, 10 s runs, 3 repeats
    python benchmarks/bench_runtime.py --duration 3 --repeats 1 --parts 1,4
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any


def free_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [int(s.getsockname()[1]) for s in socks]
    for s in socks:
        s.close()
    return ports


def _wp(*args: str, out: Path, err: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "wavepeer", *args], stdout=out.open("w"),
                            stderr=err.open("w"))


def serve_pair(duration: float, rate: int = 1000, delay: str | None = "0ms",
               extra: tuple[str, ...] = (), relay_extra: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """Two serve processes (through a relay when `delay` is given); their --json stats."""
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        p1, p2, r1, r2 = free_ports(4)
        relay = None
        to1, to2 = p2, p1
        if delay is not None:
            relay = _wp("netem", "--delay", delay, *relay_extra, "--route", f"127.0.0.1:{r1}=127.0.0.1:{p2}",
                        "--route", f"127.0.0.1:{r2}=127.0.0.1:{p1}", out=tmp / "r.out", err=tmp / "r.err")
            deadline = time.monotonic() + 20
            while "netem: ready" not in (tmp / "r.err").read_text():
                if time.monotonic() > deadline or relay.poll() is not None:
                    raise RuntimeError("relay did not start: " + (tmp / "r.err").read_text())
                time.sleep(0.02)
            to1, to2 = r1, r2
        common = ["--duration", f"{duration}s", "--rate", str(rate), "--json", "--reconstruction",
                  "hold", "--handshake-timeout", "20", *extra]
        a = _wp("serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}", "--remote", f"2=127.0.0.1:{to1}",
                *common, out=tmp / "a.out", err=tmp / "a.err")
        b = _wp("serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}", "--remote", f"1=127.0.0.1:{to2}",
                *common, out=tmp / "b.out", err=tmp / "b.err")
        try:
            for p in (a, b):
                p.wait(duration + 60)
        finally:
            for p in (a, b):
                if p.poll() is None:
                    p.kill()
            if relay is not None:
                relay.send_signal(signal.SIGINT)
                relay.wait(10)
        out = []
        for name in ("a", "b"):
            text = (tmp / f"{name}.out").read_text().strip()
            if not text:
                raise RuntimeError((tmp / f"{name}.err").read_text())
            out.append(json.loads(text.splitlines()[-1]))
        return out


def embedded(peers: int, dof: int, duration: float, netem: str = "delay 0ms", rate: int = 1000) -> dict[str, Any]:
    from wavepeer.runtime.config import RunConfig
    from wavepeer.runtime.embedded import EmbeddedRun
    from wavepeer.transport.loop import run

    emb = EmbeddedRun(RunConfig(peers=peers, dof=dof, duration_s=duration, netem=netem,
                                reconstruction="hold", rate=rate))
    return run(emb.run())  # type: ignore[no-any-return]


def raw_ping_pong(seconds: float, hz: float = 1000.0) -> dict[str, float]:
    """One-way latency (rtt/2) of raw blocking UDP sockets, echo in a child process."""
    port = free_ports(1)[0]
    echo = subprocess.Popen([sys.executable, "-c", (
        "import socket\ns=socket.socket(socket.AF_INET,socket.SOCK_DGRAM)\n"
        f"s.bind(('127.0.0.1',{port}))\n"
        "while True:\n d,a=s.recvfrom(2048)\n if d==b'q': break\n s.sendto(d,a)\n")])
    time.sleep(0.3)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(0.5)
    one_way: list[float] = []
    period = 1.0 / hz
    t_end = time.monotonic() + seconds
    payload = b"x" * 120
    while time.monotonic() < t_end:
        t0 = time.monotonic_ns()
        s.sendto(payload, ("127.0.0.1", port))
        try:
            s.recvfrom(2048)
        except TimeoutError:
            continue
        one_way.append((time.monotonic_ns() - t0) / 2e3)
        time.sleep(max(0.0, period - (time.monotonic_ns() - t0) / 1e9))
    s.sendto(b"q", ("127.0.0.1", port))
    echo.wait(5)
    s.close()
    one_way.sort()
    return {"p50_us": round(one_way[len(one_way) // 2], 1),
            "p99_us": round(one_way[int(len(one_way) * 0.99)], 1), "samples": len(one_way)}


def med(values: list[float]) -> float:
    return round(statistics.median(values), 2)


def summarize(timings: list[dict[str, Any]], duration: float) -> dict[str, Any]:
    pe = [t["period_error_us"] for t in timings]
    return {
        "p50_us": med([p["p50"] for p in pe]), "p99_us": med([p["p99"] for p in pe]),
        "p999_us": med([p["p999"] for p in pe]), "max_us": med([p["max"] for p in pe]),
        "overruns_per_min": med([t["overruns_2ms"] * 60.0 / duration for t in timings]),
        "skipped": med([t["skipped"] for t in timings]),
        "cpu_percent": med([t["cpu_percent"] for t in timings]),
        "step_cost_p50_us": med([t["step_cost_us"]["p50"] for t in timings]),
        "step_cost_p99_us": med([t["step_cost_us"]["p99"] for t in timings]),
        "sched": sorted({t["sched"] for t in timings}),
        "runs": len(timings),
    }


def part1(a: argparse.Namespace) -> dict[str, Any]:
    timings = []
    for _ in range(a.repeats):
        for s in serve_pair(a.duration, delay="200ms"):
            timings.append(s["timing"])
    return summarize(timings, a.duration)


def part2(a: argparse.Namespace) -> dict[str, Any]:
    from wavepeer.errors import ConfigError

    out: dict[str, Any] = {}
    for n in (2, 3, 4, 8):
        try:
            runs = [embedded(n, 3, a.duration)["peers"][0]["timing"] for _ in range(a.repeats)]
        except (ConfigError, ValueError) as err:
            out[str(n)] = {"refused": str(err).splitlines()[0][:200]}
            continue
        out[str(n)] = summarize(runs, a.duration)
    return out


def part3(a: argparse.Namespace) -> dict[str, Any]:
    """2 peers in `wavepeer run` (one control thread, in-process relay at 0 ms), rising rates."""
    out: dict[str, Any] = {}
    best = None
    dur = min(a.duration, 5.0)
    for rate in (1000, 2000, 3000, 4000):
        timings = []
        ages = []
        for _ in range(a.repeats):
            s = embedded(2, 1, dur, rate=rate)
            timings.append(s["peers"][0]["timing"])
            ages.append(s["peers"][0]["packets"]["age_steps"]["p50"])
        summ = summarize(timings, dur)
        summ["age_steps_p50"] = med(ages)
        ok = summ["p99_us"] <= 0.1 * 1e6 / rate
        summ["p99_within_10pct"] = ok
        out[str(rate)] = summ
        if ok and (best is None or rate > best):
            best = rate
    out["highest_rate_hz"] = best
    return out


def part4(a: argparse.Namespace) -> dict[str, Any]:
    transit: list[dict[str, Any]] = []
    arrival: list[dict[str, Any]] = []
    ages = []
    result: dict[str, Any] = {}

    def ping() -> None:
        result["raw"] = raw_ping_pong(min(a.duration, 5.0))

    for _ in range(a.repeats):
        for s in serve_pair(a.duration, delay="0ms"):
            transit.append(s["packets"]["transit_ms"])
            arrival.append(s["packets"]["arrival_ms"])
            ages.append(s["packets"]["age_steps"]["p50"])
    t = threading.Thread(target=ping)
    t.start()
    t.join()
    return {
        "stack_sample_to_use_p50_us": med([x["p50"] * 1e3 for x in transit]),
        "stack_sample_to_use_p99_us": med([x["p99"] * 1e3 for x in transit]),
        "stack_sample_to_arrival_p50_us": med([x["p50"] * 1e3 for x in arrival]),
        "stack_sample_to_arrival_p99_us": med([x["p99"] * 1e3 for x in arrival]),
        "age_steps_p50": med(ages),
        "raw_udp_one_way": result["raw"],
        "note": "through the relay process at 0 ms; arrival = remote control thread produced the "
                "sample -> decoded on this event loop; use = this control thread delivered it "
                "(includes the wait for the next tick: L >= 1 step by physics.md)",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--parts", default="1,2,3,4", help="which parts to run, e.g. 1,4")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args()
    parts = {"1": ("two_processes_via_relay_1khz", part1), "2": ("embedded_n_peers_3dof", part2),
             "3": ("highest_rate_embedded_2_peers", part3), "4": ("latency_at_0ms", part4)}
    out: dict[str, Any] = {"duration_s": a.duration, "repeats": a.repeats}
    for p in a.parts.split(","):
        name, fn = parts[p.strip()]
        t0 = time.monotonic()
        out[name] = fn(a)
        if not a.json:
            print(f"== {name} ({time.monotonic() - t0:.0f} s)")
            print(json.dumps(out[name], indent=2))
    if a.json:
        print(json.dumps(out))


if __name__ == "__main__":
    from wavepeer.runtime.logs import configure_logging

    configure_logging()  # warnings only
    main()
