"""`wavepeer blast`: loopback only, bounded, one-line errors, really sends the mix."""

from __future__ import annotations

import json
import socket

import pytest
from click.testing import CliRunner

from wavepeer.cli import main


@pytest.mark.parametrize("target", ["10.1.2.3:9001", "192.168.0.1:9", "example.invalid:9001",
                                    "0.0.0.0:9001", "[::1]:9001"])
def test_non_loopback_targets_are_refused(target: str) -> None:
    r = CliRunner().invoke(main, ["blast", "--target", target, "--duration", "0.05"])
    assert r.exit_code == 2
    assert "--target" in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("args, flag", [
    (["--kinds", "random,bogus"], "--kinds"),
    (["--rate", "0"], "--rate"),
    (["--rate", "1e9"], "--rate"),
    (["--duration", "99999"], "--duration"),
    (["--spoof", "10.0.0.1:9002"], "--spoof"),
    (["--members", "a,b"], "--members"),
])
def test_bad_options_name_the_option(args: list[str], flag: str) -> None:
    r = CliRunner().invoke(main, ["blast", "--target", "127.0.0.1:9", "--duration", "0.05", *args])
    assert r.exit_code == 2, r.output
    assert flag in r.output and "Traceback" not in r.output


def test_sends_the_mix_at_about_the_rate_from_many_ports() -> None:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    rx.settimeout(0.5)
    port = rx.getsockname()[1]
    try:
        r = CliRunner().invoke(main, ["blast", "--target", f"127.0.0.1:{port}", "--rate", "2000",
                                      "--duration", "0.3", "--ports", "8", "--json"])
        assert r.exit_code == 0, r.output
        rep = json.loads(r.output)
        got, sources = 0, set()
        rx.settimeout(0.2)
        for _ in range(rep["sent"]):
            try:
                _, addr = rx.recvfrom(4096)
            except TimeoutError:
                break
            got += 1
            sources.add(addr)
    finally:
        rx.close()
    assert 100 <= rep["sent"] <= 600  # never more than rate x duration
    assert got >= rep["sent"] * 0.9
    assert len(sources) > 8  # the pool's ports are renewed
    assert set(rep["by_kind"]) >= {"random", "truncated", "wrong_version", "bad_crc", "oversize",
                                   "wrong_session", "unknown_sender", "spoofed_id", "nan", "huge"}
