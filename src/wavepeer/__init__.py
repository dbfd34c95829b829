"""wavepeer: peer-to-peer networked haptics with remote dynamic proxies and wave variables.

`simulate`, `sweep` and `load_recording` are loaded on first use (PEP 562), so that
`import wavepeer` stays light: no numpy-heavy experiment code, never matplotlib.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = ["__version__", "load_recording", "simulate", "sweep"]

if TYPE_CHECKING:
    from wavepeer.experiments.records import load_recording
    from wavepeer.experiments.run import simulate
    from wavepeer.experiments.sweep import sweep

_LAZY = {
    "simulate": "wavepeer.experiments.run",
    "sweep": "wavepeer.experiments.sweep",
    "load_recording": "wavepeer.experiments.records",
    "Peer": "wavepeer.runtime.peer",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'wavepeer' has no attribute {name!r}")
