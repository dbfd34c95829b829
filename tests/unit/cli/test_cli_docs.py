"""docs/CLI.md is the commands' current --help."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def test_cli_docs_are_current() -> None:
    spec = importlib.util.spec_from_file_location("gen_cli_docs", ROOT / "scripts" / "gen_cli_docs.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (ROOT / "docs" / "CLI.md").read_text() == mod.render(), (
        "docs/CLI.md is stale: run .venv/bin/python scripts/gen_cli_docs.py")
