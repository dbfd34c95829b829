"""wavepeer.wire is pure: importing it pulls in no IO, threads, event loop or plotting."""

from __future__ import annotations

import subprocess
import sys


def test_wire_import_is_pure() -> None:
    code = (
        "import sys, wavepeer.wire; "
        "bad = {'asyncio', 'socket', 'threading', 'matplotlib', 'structlog'} & set(sys.modules); "
        "print(sorted(bad))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == "[]"
