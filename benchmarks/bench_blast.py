"""Live session under a hostile blast vs a clean one, side by side in one run.

Each repeat runs two `wavepeer serve` processes on 127.0.0.1 (keyed, Experiment I) twice:
once clean, once while a third process (`wavepeer blast`) sends the hostile mix at
`--rate` datagrams/s to peer 1 for the whole session (the order alternates between
repeats). Reported per condition (medians over repeats): peer 1's control-loop period
error p50/p99/p99.9/max and overruns, the coherency RMS of the session (`wavepeer analyze`
of both recordings), the genuine packets used, the gate's rejections by reason, VmRSS.

    .venv/bin/python benchmarks/bench_blast.py [--repeat 3] [--rate 20000] [--duration 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

PY = sys.executable


def free_ports(n: int) -> list[int]:
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [int(s.getsockname()[1]) for s in socks]
    finally:
        for s in socks:
            s.close()


def wavepeer(*args: str) -> list[str]:
    return [PY, "-m", "wavepeer", *args]


def one_session(tmp: Path, key: Path, duration: float, blast_rate: float | None,
                spoof: bool, seed: int, recon: str) -> dict[str, Any]:
    p1, p2 = free_ports(2)
    common = ["--duration", f"{duration}s", "--key-file", str(key), "--reconstruction", recon,
              "--json"]
    procs = []
    with (tmp / "p1.out").open("w") as o1, (tmp / "p2.out").open("w") as o2, \
            (tmp / "p1.err").open("w") as e1, (tmp / "p2.err").open("w") as e2:
        procs.append(subprocess.Popen(wavepeer(
            "serve", "--peer", "1", "--listen", f"127.0.0.1:{p1}", "--remote", f"2=127.0.0.1:{p2}",
            "--record", "p1.csv", *common), stdout=o1, stderr=e1, cwd=tmp))
        procs.append(subprocess.Popen(wavepeer(
            "serve", "--peer", "2", "--listen", f"127.0.0.1:{p2}", "--remote", f"1=127.0.0.1:{p1}",
            "--record", "p2.csv", *common), stdout=o2, stderr=e2, cwd=tmp))
        bp = None
        if blast_rate is not None:
            args = ["blast", "--target", f"127.0.0.1:{p1}", "--rate", str(blast_rate),
                    "--duration", str(duration + 1.0), "--seed", str(seed), "--json"]
            if spoof:
                args += ["--spoof", f"127.0.0.1:{p2}", "--capture", "0.4"]
            bp = subprocess.Popen(wavepeer(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  cwd=tmp, text=True)
        codes = [p.wait(duration + 60) for p in procs]
        blast_report = None
        if bp is not None:
            out, err = bp.communicate(timeout=duration + 30)
            blast_report = json.loads(out) if bp.returncode == 0 else {"error": err[-500:]}
    if codes != [0, 0]:
        raise SystemExit(f"a peer failed: {codes}: {(tmp / 'p1.err').read_text()[-800:]}")
    s1 = json.loads((tmp / "p1.out").read_text().strip().splitlines()[-1])
    res = subprocess.run(wavepeer("analyze", "p1.csv", "p2.csv", "--json"), capture_output=True,
                         text=True, cwd=tmp, timeout=60)
    metrics = json.loads(res.stdout)
    return {"peer1": s1, "metrics": metrics, "blast": blast_report}


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    def med(f: Any) -> float:
        return round(statistics.median(f(r) for r in runs), 3)

    t = lambda r: r["peer1"]["timing"]  # noqa: E731
    rej: dict[str, int] = {}
    for r in runs:
        for k, v in r["peer1"]["packets"]["rejected"].items():
            rej[k] = rej.get(k, 0) + int(v)
    return {
        "repeats": len(runs),
        "period_error_us": {q: med(lambda r, q=q: t(r)["period_error_us"][q])
                            for q in ("p50", "p99", "p999", "max")},
        "overruns_2ms": med(lambda r: t(r).get("overruns_2ms", 0)),
        "skipped": med(lambda r: t(r).get("skipped", 0)),
        "control_cpu_percent": med(lambda r: t(r).get("cpu_percent", 0)),
        "outside_control_cpu_percent": med(lambda r: r["peer1"]["cpu_percent"]["outside_control"]),
        "coherency_rms_mm": med(lambda r: r["metrics"]["coherency_rms_m"] * 1e3),
        "coherency_max_mm": med(lambda r: r["metrics"]["coherency_max_m"] * 1e3),
        "genuine_received": med(lambda r: r["peer1"]["packets"]["received"]),
        "genuine_delivered": med(lambda r: r["peer1"]["packets"].get("delivered", 0)),
        "rss_max_kb": med(lambda r: r["peer1"].get("rss_kb", {}).get("max", 0)),
        "rejected_total_per_run": round(sum(rej.values()) / len(runs)),
        "rejected_by_reason_per_run": {k: round(v / len(runs)) for k, v in sorted(rej.items()) if v},
        "blast_sent_per_run": med(lambda r: (r["blast"] or {}).get("sent", 0)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rate", type=float, default=20000.0, help="blast datagrams/s")
    ap.add_argument("--duration", type=float, default=5.0, help="session seconds")
    ap.add_argument("--reconstruction", choices=["hold", "passive"], default="hold",
                    help="hold: coherency varies less between clean live runs (see RELIABILITY.md)")
    ap.add_argument("--no-spoof", action="store_true", help="do not spoof the member's address (root)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    spoof = not a.no_spoof and os.geteuid() == 0
    clean: list[dict[str, Any]] = []
    blasted: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        key = tmp / "k.key"
        subprocess.run(wavepeer("keygen", "--out", str(key)), check=True, capture_output=True)
        for i in range(a.repeat):
            order = [None, a.rate] if i % 2 == 0 else [a.rate, None]
            for rate in order:
                t0 = time.monotonic()
                r = one_session(tmp, key, a.duration, rate, spoof, seed=i, recon=a.reconstruction)
                (blasted if rate else clean).append(r)
                if not a.json:
                    kind = "blast" if rate else "clean"
                    pe = r["peer1"]["timing"]["period_error_us"]
                    print(f"repeat {i} {kind:5s}: p99 {pe['p99']:.0f} us, p99.9 {pe['p999']:.0f} us, "
                          f"coherency {r['metrics']['coherency_rms_m'] * 1e3:.2f} mm, "
                          f"link energy min {r['metrics']['link_energy_min_j'] * 1e3:.2f} mJ "
                          f"({time.monotonic() - t0:.1f} s)", file=sys.stderr)
    out = {"rate_hz": a.rate, "duration_s": a.duration, "spoof": spoof,
           "reconstruction": a.reconstruction,
           "clean": summarise(clean), "blast": summarise(blasted)}
    if a.json:
        print(json.dumps(out))
        return
    c, b = out["clean"], out["blast"]
    print(f"{a.repeat} repeats, {a.duration:g} s sessions ({a.reconstruction}), blast {a.rate:g}/s "
          f"(spoof: {spoof}); medians")
    print(f"{'':28s} {'clean':>12s} {'blast':>12s}")
    for label, key_ in (("period error p50 (us)", "p50"), ("period error p99 (us)", "p99"),
                        ("period error p99.9 (us)", "p999"), ("period error max (us)", "max")):
        print(f"{label:28s} {c['period_error_us'][key_]:12.1f} {b['period_error_us'][key_]:12.1f}")
    for label, key_ in (("overruns > 2 ms", "overruns_2ms"), ("skipped ticks", "skipped"),
                        ("control CPU %", "control_cpu_percent"),
                        ("CPU % outside control", "outside_control_cpu_percent"),
                        ("coherency RMS (mm)", "coherency_rms_mm"),
                        ("coherency max (mm)", "coherency_max_mm"),
                        ("genuine packets received", "genuine_received"),
                        ("genuine packets delivered", "genuine_delivered"),
                        ("VmRSS max (kB)", "rss_max_kb"),
                        ("rejected per run", "rejected_total_per_run"),
                        ("blast datagrams per run", "blast_sent_per_run")):
        print(f"{label:28s} {c[key_]:12g} {b[key_]:12g}")
    print("rejected by reason (blast, per run): " + json.dumps(b["rejected_by_reason_per_run"]))


if __name__ == "__main__":
    main()
