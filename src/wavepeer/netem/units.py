"""Parsing and formatting of the quantities in netem specs: durations, percentages, rates.

Shared by the tc-style grammar (`wavepeer.netem.spec`) and the CLI options, so that
"200ms" means the same thing everywhere. Numbers are parsed exactly (via `Fraction`)
so that `format_*` followed by `parse_*` gives back the very same value, which is what
lets `format_netem` round-trip `parse_netem`.
"""

from __future__ import annotations

import re
from decimal import Decimal, localcontext
from fractions import Fraction
from typing import Final

from wavepeer.errors import NetemSpecError

__all__ = [
    "format_duration_ns",
    "format_percent",
    "format_rate_bps",
    "looks_numeric",
    "parse_duration_ns",
    "parse_percent",
    "parse_rate_bps",
]

# A plain decimal number: no sign handling beyond an optional leading '-', which is
# parsed so that the error can say "negative" rather than "not a number".
_NUMBER: Final = re.compile(r"^(?P<num>[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)(?P<unit>.*)$")
_LOOKS_NUMERIC: Final = re.compile(r"^[+-]?\.?\d")

_NS_PER: Final[dict[str, int]] = {
    "s": 1_000_000_000, "sec": 1_000_000_000, "secs": 1_000_000_000,
    "ms": 1_000_000, "msec": 1_000_000, "msecs": 1_000_000,
    "us": 1_000, "usec": 1_000, "usecs": 1_000, "µs": 1_000,
    "ns": 1, "nsec": 1, "nsecs": 1,
}  # fmt: skip

# tc's rate suffixes (case-insensitive, as tc): "bit" family in bits, "Bps" family in
# BYTES per second (so "1mbps" is 8 Mbit/s, exactly as `tc` reads it).
_BITS_PER: Final[dict[str, int]] = {
    "bit": 1, "kbit": 1_000, "mbit": 1_000_000, "gbit": 1_000_000_000,
    "tbit": 1_000_000_000_000,
    "kibit": 1024, "mibit": 1024**2, "gibit": 1024**3, "tibit": 1024**4,
    "bps": 8, "kbps": 8_000, "mbps": 8_000_000, "gbps": 8_000_000_000,
    "tbps": 8_000_000_000_000,
    "kibps": 8 * 1024, "mibps": 8 * 1024**2, "gibps": 8 * 1024**3, "tibps": 8 * 1024**4,
}  # fmt: skip

# Output units, largest first, for exact and short formatting.
_DURATION_OUT: Final = (("s", 1_000_000_000), ("ms", 1_000_000), ("us", 1_000), ("ns", 1))
_RATE_OUT: Final = (("Gbit", 1_000_000_000), ("Mbit", 1_000_000), ("Kbit", 1_000), ("bit", 1))


def looks_numeric(token: str) -> bool:
    """True if `token` starts like a number ("10ms", "25%", ".5"): tc's rule for optional arguments."""
    return _LOOKS_NUMERIC.match(token) is not None


def _split(text: str, what: str) -> tuple[Fraction, str]:
    m = _NUMBER.match(text.strip())
    if m is None:
        raise NetemSpecError(f"bad {what} {text!r}: not a number")
    return Fraction(m.group("num")), m.group("unit").strip()


def parse_duration_ns(text: str, *, default_unit: str | None = "ms", what: str = "time") -> int:
    """Parse "200ms", "0.2s", "2s", "1500us", "10ns" into integer nanoseconds.

    A bare number takes `default_unit`; with `default_unit=None` a bare number is an error
    (the netem grammar uses that, because tc's own bare unit changed between versions).
    Sub-nanosecond remainders are rounded to the nearest nanosecond.
    """
    value, unit = _split(text, what)
    if not unit:
        if default_unit is None:
            raise NetemSpecError(f"bad {what} {text!r}: needs a unit (e.g. {text}ms)")
        unit = default_unit
    scale = _NS_PER.get(unit.lower())
    if scale is None:
        raise NetemSpecError(f"bad {what} {text!r}: unknown unit {unit!r} (use s, ms, us or ns)")
    if value < 0:
        raise NetemSpecError(f"bad {what} {text!r}: must not be negative")
    return round(value * scale)


def parse_percent(text: str, *, what: str = "percentage") -> float:
    """Parse "1%", "0.5%" or a bare "1" (a percentage, as tc reads it) into a probability 0..1."""
    raw = text.strip()
    m = _NUMBER.match(raw[:-1] if raw.endswith("%") else raw)
    if m is None or m.group("unit"):
        raise NetemSpecError(f"bad {what} {text!r}: expected a percentage like 1% or 0.5%")
    value = Fraction(m.group("num"))
    if not 0 <= value <= 100:
        raise NetemSpecError(f"bad {what} {text!r}: must lie between 0% and 100%")
    return float(value / 100)


def parse_rate_bps(text: str, *, what: str = "rate") -> int:
    """Parse "1Mbit", "100kbit", "64KBps" (bytes, as tc) or a bare number (bit/s) into bit/s."""
    value, unit = _split(text, what)
    scale = _BITS_PER.get(unit.lower()) if unit else 1
    if scale is None:
        raise NetemSpecError(
            f"bad {what} {text!r}: unknown unit {unit!r} (use bit, kbit, mbit, gbit or kbps...)"
        )
    bps = round(value * scale)
    if bps < 1:
        raise NetemSpecError(f"bad {what} {text!r}: must be at least 1 bit/s")
    return bps


def format_duration_ns(ns: int) -> str:
    """Shortest exact text for `ns` ("200ms", "1500us", "0s"), parsed back to the same value."""
    if ns < 0:
        raise NetemSpecError(f"bad time {ns} ns: must not be negative")
    if ns == 0:
        return "0s"
    for unit, scale in _DURATION_OUT:
        if ns % scale == 0:
            return f"{ns // scale}{unit}"
    raise AssertionError("unreachable: 1 ns divides every integer")


def format_percent(p: float) -> str:
    """Text of probability `p` as a percentage ("1%", "0.5%") that `parse_percent` maps back to `p` exactly."""
    if not 0.0 <= p <= 1.0:
        raise NetemSpecError(f"bad probability {p!r}: must lie between 0 and 1")
    target = Fraction(p)
    for digits in range(1, 18):
        text = f"{p * 100:.{digits}g}"
        if "e" not in text and float(Fraction(text) / 100) == p:
            return f"{text}%"
    # Exact fallback: p is a dyadic rational, so 100*p has a finite decimal expansion.
    with localcontext() as ctx:
        ctx.prec = 1200
        exact = Decimal(target.numerator) * 100 / Decimal(target.denominator)
    return f"{format(exact.normalize(), 'f')}%"


def format_rate_bps(bps: int) -> str:
    """Shortest exact text for a rate in bit/s ("1Mbit", "1500Kbit", "7bit")."""
    if bps < 1:
        raise NetemSpecError(f"bad rate {bps} bit/s: must be at least 1 bit/s")
    for unit, scale in _RATE_OUT:
        if bps % scale == 0:
            return f"{bps // scale}{unit}"
    raise AssertionError("unreachable: 1 bit divides every integer")
