"""Reliability and security building blocks, pure and clock-free: pre-shared keys, the
anti-replay window and the admission gate the runtime runs on every datagram."""

from __future__ import annotations

from wavepeer.security.gate import (
    REASONS,
    Address,
    Admitted,
    Gate,
    GateLimits,
    Rejected,
    RejectReason,
    max_datagram_size,
)
from wavepeer.security.keys import (
    DEFAULT_KEY_BYTES,
    KEY_MAX_BYTES,
    KEY_MIN_BYTES,
    check_key,
    format_key,
    generate_key,
    key_fingerprint,
    load_key_file,
    parse_key,
    write_key_file,
)
from wavepeer.security.replay import DEFAULT_WINDOW, ReplayWindow, Verdict

__all__ = [
    "DEFAULT_KEY_BYTES",
    "DEFAULT_WINDOW",
    "KEY_MAX_BYTES",
    "KEY_MIN_BYTES",
    "REASONS",
    "Address",
    "Admitted",
    "Gate",
    "GateLimits",
    "RejectReason",
    "Rejected",
    "ReplayWindow",
    "Verdict",
    "check_key",
    "format_key",
    "generate_key",
    "key_fingerprint",
    "load_key_file",
    "max_datagram_size",
    "parse_key",
    "write_key_file",
]
