"""Choosing the event loop: uvloop when installed (about 5x the datagram rate of asyncio's
default loop on this machine, see benchmarks/bench_transport.py), asyncio's loop otherwise.

The runtime and the CLI call these instead of `asyncio.run` so the choice lives in one place.
"""

from __future__ import annotations

import asyncio
import importlib.util
from collections.abc import Coroutine
from typing import Any, TypeVar

T = TypeVar("T")


def uvloop_available() -> bool:
    """True when uvloop can be imported (it is a Linux/macOS-only dependency)."""
    return importlib.util.find_spec("uvloop") is not None


def new_event_loop(use_uvloop: bool | None = None) -> asyncio.AbstractEventLoop:
    """A fresh loop: uvloop if `use_uvloop` is None/True and available, else asyncio's."""
    if use_uvloop is not False and uvloop_available():
        import uvloop

        loop: asyncio.AbstractEventLoop = uvloop.new_event_loop()
        return loop
    if use_uvloop:
        from wavepeer.errors import TransportError

        raise TransportError("uvloop was requested but is not installed")
    return asyncio.new_event_loop()


def install_best_loop() -> str:
    """Make uvloop the default loop policy when available; returns "uvloop" or "asyncio"."""
    if uvloop_available():
        import uvloop

        asyncio.set_event_loop_policy(uvloop.EventLoopPolicy())
        return "uvloop"
    return "asyncio"


def loop_name(loop: asyncio.AbstractEventLoop) -> str:
    """ "uvloop" or "asyncio": for logs and benchmark tables."""
    return "uvloop" if type(loop).__module__.startswith("uvloop") else "asyncio"


def run(main: Coroutine[Any, Any, T], *, use_uvloop: bool | None = None) -> T:
    """`asyncio.run` with the loop chosen by `new_event_loop`."""
    with asyncio.Runner(loop_factory=lambda: new_event_loop(use_uvloop)) as runner:
        return runner.run(main)
