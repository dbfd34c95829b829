"""Helpers of the live integration tests: free ports, bounded subprocesses, log polling."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]


def free_ports(n: int) -> list[int]:
    """n distinct free UDP ports on 127.0.0.1 (bound at once, then released)."""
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


class Proc:
    """A `python -m wavepeer ...` process with stdout/stderr in files (never a full pipe)."""

    def __init__(self, tmp: Path, name: str, *args: str) -> None:
        self.out = tmp / f"{name}.out"
        self.err = tmp / f"{name}.err"
        self.name = name
        with self.out.open("w") as o, self.err.open("w") as e:
            self.p = subprocess.Popen([sys.executable, "-m", "wavepeer", *args], stdout=o, stderr=e,
                                      cwd=tmp)

    def wait_for(self, text: str, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.err.read_text():
                return
            if self.p.poll() is not None:
                pytest.fail(f"{self.name} exited ({self.p.returncode}) before {text!r}: "
                            f"{self.err.read_text()[-2000:]}")
            time.sleep(0.02)
        self.kill()
        pytest.fail(f"{self.name}: no {text!r} within {timeout} s")

    def finish(self, timeout: float = 30.0) -> int:
        try:
            return self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            pytest.fail(f"{self.name} did not end within {timeout} s: {self.err.read_text()[-2000:]}")

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait(5)

    @property
    def stdout(self) -> str:
        return self.out.read_text()

    @property
    def stderr(self) -> str:
        return self.err.read_text()

    def json(self) -> Any:
        return json.loads(self.stdout.strip().splitlines()[-1])


def wavepeer(*args: str, timeout: float = 60.0, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "wavepeer", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)
