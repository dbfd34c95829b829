"""The examples run as documented."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from wavepeer.runtime.config import PeerConfig, load_toml

ROOT = Path(__file__).resolve().parents[2]


def test_simulate_example_runs(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "simulate.py"), str(tmp_path)],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    assert "coherency RMS" in r.stdout and "continuous" in r.stdout
    assert (tmp_path / "reference_200ms.png").stat().st_size > 1000


@pytest.mark.parametrize("peer", [1, 2])
def test_example_configs_are_valid(peer: int) -> None:
    cfg = PeerConfig(**load_toml(ROOT / "examples" / f"peer{peer}.toml"))
    assert cfg.peer == peer and cfg.reconstruction == "passive"
    assert set(cfg.remotes) == {3 - peer}
