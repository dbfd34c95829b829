"""Real time: the control thread, the session protocol and the asyncio Peer API.

The only layer with threads, clocks and event loops (see docs/RUNTIME.md).
"""

from __future__ import annotations

from wavepeer.runtime.config import PeerConfig, RunConfig
from wavepeer.runtime.peer import Peer

__all__ = ["Peer", "PeerConfig", "RunConfig"]
