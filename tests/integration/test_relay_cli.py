"""`wavepeer netem` as a real process (python -m wavepeer), and its option errors."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from wavepeer.cli.netem import _routes_from_config, build_spec, command
from wavepeer.netem.spec import NetemSpec, parse_netem


@pytest.fixture
def rx() -> Iterator[socket.socket]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.05)
    yield s
    s.close()


def _start(*args: str) -> tuple[subprocess.Popen[str], list[tuple[str, int]]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "wavepeer", "netem", "--json", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr is not None
    listens: list[tuple[str, int]] = []
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            _, err = proc.communicate(timeout=5)
            pytest.fail(f"relay exited early ({proc.returncode}): {err}")
        if line.startswith("netem: ready"):
            return proc, listens
        if line.startswith("netem: ") and " -> " in line:
            host, _, port = line.split()[1].rpartition(":")
            listens.append((host, int(port)))
    proc.kill()
    pytest.fail("relay never became ready")


def _send_and_count(dst: tuple[str, int], rx: socket.socket, n: int) -> int:
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i in range(n):
            tx.sendto(b"%d" % i, dst)
            time.sleep(0.001)
    finally:
        tx.close()
    got = 0
    end = time.monotonic() + 3
    while got < n and time.monotonic() < end:
        try:
            rx.recv(2048)
            got += 1
        except TimeoutError:
            continue
    return got


def _check_stats(stats: dict[str, Any], forwarded: int) -> None:
    for key in ("forwarded", "dropped", "duplicated", "reordered", "corrupted", "routes"):
        assert key in stats
    assert stats["forwarded"] == forwarded and stats["dropped"] == 0
    err = stats["delay_error_us"]
    assert {"p50", "p99", "max"} <= set(err) and err["samples"] == forwarded
    assert err["p50"] <= err["p99"] <= err["max"]
    assert stats["routes"][0]["forwarded"] == forwarded


def test_duration_run_prints_one_json_object(rx: socket.socket) -> None:
    target = f"127.0.0.1:{rx.getsockname()[1]}"
    proc, listens = _start(
        "--listen", "127.0.0.1:0", "--to", target, "--delay", "20ms", "--duration", "2s"
    )
    got = _send_and_count(listens[0], rx, 40)
    out, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert got == 40
    stats = json.loads(out)  # the whole of stdout is one JSON object
    _check_stats(stats, 40)
    assert stats["routes"][0]["spec"] == str(parse_netem("delay 20ms"))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_cleanly_with_stats(rx: socket.socket, sig: signal.Signals) -> None:
    target = f"127.0.0.1:{rx.getsockname()[1]}"
    proc, listens = _start("--route", f"127.0.0.1:0={target}@delay 5ms")
    got = _send_and_count(listens[0], rx, 25)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert got == 25
    _check_stats(json.loads(out), 25)


def test_bare_command_uses_the_documented_default_routes() -> None:
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "wavepeer",
            "netem",
            "--delay",
            "200ms",
            "--duration",
            "0.3s",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    if proc.returncode != 0 and "cannot listen" in proc.stderr:
        pytest.skip(f"default relay ports busy on this machine: {proc.stderr.strip()}")
    assert proc.returncode == 0, proc.stderr
    routes = json.loads(proc.stdout)["routes"]
    assert [(r["listen"], r["target"]) for r in routes] == [
        ("127.0.0.1:9101", "127.0.0.1:9002"),
        ("127.0.0.1:9102", "127.0.0.1:9001"),
    ]
    assert all(r["spec"] == str(parse_netem("delay 200ms")) for r in routes)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--delay", "soon"], "--delay"),
        (["--loss", "150%"], "--loss"),
        (["--ordering", "random"], "--ordering"),
        (["--loss-burst", "x", "--loss", "1%"], "--loss-burst"),
        (["--netem", "delay"], "--netem"),
        (["--netem", "delay 10ms", "--delay", "20ms"], "--delay"),
        (["--listen", "127.0.0.1:9101"], "--to"),
        (["--route", "127.0.0.1:9101"], "--route"),
        (["--route", "127.0.0.1:1=127.0.0.1:2@loss much"], "--route"),
        (["--duration", "forever"], "--duration"),
        (["--spin-us", "-1"], "--spin-us"),
        (["--config", "/nonexistent/routes.toml"], "--config"),
    ],
)
def test_bad_options_are_one_line_errors(args: list[str], needle: str) -> None:
    res = CliRunner().invoke(command, args)
    assert res.exit_code == 2, res.output
    assert needle in res.output
    assert "Traceback" not in res.output
    assert len([ln for ln in res.output.splitlines() if ln.startswith("Error")]) == 1


def test_netem_and_short_options_merge_when_they_do_not_conflict() -> None:
    spec = build_spec("delay 200ms", {"loss": "1%", "delay": None})
    assert spec == parse_netem("delay 200ms loss 1%")
    assert build_spec(None, {"delay": "200ms", "jitter": "10ms"}) == parse_netem("delay 200ms 10ms")
    assert build_spec(None, {}) == NetemSpec()


def test_config_file_routes(tmp_path: Path) -> None:
    cfg = tmp_path / "routes.toml"
    cfg.write_text(
        'netem = "delay 100ms"\n'
        "seed = 4\n"
        '[[route]]\nlisten = "127.0.0.1:9101"\nto = "127.0.0.1:9002"\n'
        '[[route]]\nlisten = "127.0.0.1:9102"\nto = "127.0.0.1:9001"\nname = "back"\n'
        '[route.impair]\ndelay = "50ms"\nloss = "2%"\n'
    )
    routes, extra = _routes_from_config(cfg, NetemSpec(), cli_spec_given=False)
    assert extra == {"seed": 4}
    assert routes[0].spec == parse_netem("delay 100ms")
    assert routes[1].spec == parse_netem("delay 50ms loss 2%") and routes[1].label == "back"
    bad = tmp_path / "bad.toml"
    bad.write_text('[[route]]\nlisten = "127.0.0.1:1"\nto = "127.0.0.1:2"\ncolour = "red"\n')
    res = CliRunner().invoke(command, ["--config", str(bad)])
    assert res.exit_code == 2 and "colour" in res.output
