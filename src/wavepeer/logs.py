"""Loggers for wavepeer's modules: structured (structlog) and quiet by default.

structlog's own default prints every event, debug included, to stdout; a library embedded in
someone's program must not. The first wavepeer logger sets a warnings-only filter on stderr
unless the application has configured structlog itself (then its configuration wins, also
when it configures later). The CLI configures level and format (`runtime.logs`).
"""

from __future__ import annotations

import logging
import sys
from typing import Any

import structlog


def get_logger(name: str) -> Any:
    """A structlog logger for `name`, with the quiet default in place."""
    if not structlog.is_configured():
        structlog.configure(
            wrapper_class=structlog.make_filtering_bound_logger(logging.WARNING),
            logger_factory=structlog.PrintLoggerFactory(file=sys.stderr),
        )
    return structlog.get_logger(name)
