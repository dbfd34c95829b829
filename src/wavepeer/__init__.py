"""wavepeer: peer-to-peer networked haptics with remote dynamic proxies and wave variables."""

from __future__ import annotations

__version__ = "0.1.0"
