"""The atheris target stays runnable: its checks pass on seeded inputs without atheris."""

from __future__ import annotations

import importlib.util
import random
from pathlib import Path
from types import ModuleType

import pytest

TARGET = Path(__file__).resolve().parents[3] / "fuzz" / "fuzz_decode.py"


def _load() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fuzz_decode", TARGET)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fuzz_target_checks_pass_on_random_and_mutated_inputs() -> None:
    fuzz = _load()
    rng = random.Random(1234)
    for _ in range(3000):
        mode = rng.getrandbits(8)
        size = rng.randrange(1, 10) * 3 if mode & 1 else rng.randrange(0, 300)
        fuzz.check(bytes([mode]) + rng.randbytes(size))


def test_fuzz_target_detects_a_non_canonical_decoder(monkeypatch: pytest.MonkeyPatch) -> None:
    """The target's re-encode check really fires when a decoder accepts what it should not."""
    fuzz = _load()
    seed = fuzz.SEEDS[0]
    real_decode = fuzz.decode
    monkeypatch.setattr(fuzz, "decode", lambda data, key=None: real_decode(seed))
    with pytest.raises(AssertionError, match="re-encodes"):
        fuzz.check(b"\x00" + seed[:-1] + b"\x00")
