"""Shared option types: durations, delay lists and ranges, --param, comma-separated choices.

Every type fails through `self.fail`, so a bad value is a one-line click error naming
the option (exit code 2), never a traceback.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import click

from wavepeer.core.params import PARAM_NAMES, PhysicalParams
from wavepeer.errors import ConfigError
from wavepeer.netem.units import parse_duration_ns

MAX_SWEEP_POINTS = 100_000

if TYPE_CHECKING:  # click >= 8.2 makes ParamType generic; older clicks cannot subscript it
    _ParamType = click.ParamType[Any, Any]
else:
    _ParamType = click.ParamType
_UNIT = re.compile(r"^[0-9.eE+-]*([a-zA-Zµ]*)$")


class Duration(_ParamType):
    """ "200ms", "0.2s", "2s" -> integer nanoseconds; a bare number takes `default_unit`."""

    name = "duration"

    def __init__(self, default_unit: str = "ms", positive: bool = False) -> None:
        self.default_unit = default_unit
        self.positive = positive

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        try:
            ns = parse_duration_ns(str(value), default_unit=self.default_unit, what="duration")
        except ConfigError as err:
            self.fail(str(err), param, ctx)
        if self.positive and ns <= 0:
            self.fail(f"{value!r} must be > 0", param, ctx)
        return ns


def _unit_of(token: str) -> str:
    m = _UNIT.match(token.strip())
    return m.group(1) if m else ""


def parse_delay_list(text: str, default_unit: str = "ms") -> list[int]:
    """ "0,50,100ms" (a trailing unit applies to bare values), "0:500:1ms" (inclusive end), or a mix.

    Returns sorted unique delays in integer nanoseconds.
    """
    items = [s.strip() for s in text.split(",")]
    if not text.strip() or any(not s for s in items):
        raise ConfigError(f"bad delay list {text!r}: empty item")
    trailing = _unit_of(items[-1].split(":")[-1]) or default_unit
    out: set[int] = set()
    for item in items:
        parts = [p.strip() for p in item.split(":")]
        if len(parts) == 1:
            out.add(parse_duration_ns(parts[0], default_unit=trailing, what="delay"))
            continue
        if len(parts) != 3:
            raise ConfigError(f"bad delay range {item!r}: use START:STOP:STEP, e.g. 0:500:1ms")
        unit = _unit_of(parts[2]) or trailing
        start, stop, step = (parse_duration_ns(p, default_unit=unit, what="delay") for p in parts)
        if step <= 0:
            raise ConfigError(f"bad delay range {item!r}: the step must be > 0")
        if stop < start:
            raise ConfigError(f"bad delay range {item!r}: STOP is below START")
        count = (stop - start) // step + 1
        if len(out) + count > MAX_SWEEP_POINTS:
            raise ConfigError(f"bad delay range {item!r}: more than {MAX_SWEEP_POINTS} delays")
        out.update(range(start, stop + 1, step))
    return sorted(out)


class DelayList(_ParamType):
    name = "delays"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> list[int]:
        if isinstance(value, list):
            return value
        try:
            return parse_delay_list(str(value))
        except ConfigError as err:
            self.fail(str(err), param, ctx)


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError as err:
        raise ConfigError(f"{text!r} is not a number") from err
    if not math.isfinite(v):
        raise ConfigError(f"{text!r} is not a finite number")
    return v


def parse_param(text: str, many: bool) -> tuple[str, tuple[float, ...]]:
    """ "b=10,25,50" or "b=10:50:10" (inclusive) -> ("b", (10.0, 25.0, 50.0)); checked against PhysicalParams."""
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or not name or not values.strip():
        raise ConfigError(f"expected NAME=VALUE, got {text!r}")
    if name not in PARAM_NAMES:
        raise ConfigError(f"unknown parameter {name!r}; known: {', '.join(sorted(PARAM_NAMES))}")
    out: list[float] = []
    for item in values.split(","):
        parts = item.split(":")
        if len(parts) == 3:
            a, b, s = (_float(p) for p in parts)
            if s <= 0 or b < a:
                raise ConfigError(f"bad range {item!r}: use START:STOP:STEP with STEP > 0, STOP >= START")
            n = math.floor((b - a) / s + 1e-9) + 1
            if n > MAX_SWEEP_POINTS:
                raise ConfigError(f"bad range {item!r}: too many values")
            out += [a + k * s for k in range(n)]
        elif len(parts) == 1:
            out.append(_float(item))
        else:
            raise ConfigError(f"bad value {item!r}")
    if not many and len(out) != 1:
        raise ConfigError(f"{name} takes one value here, got {len(out)}")
    base = PhysicalParams()
    for v in out:
        base.with_value(name, v)  # raises ConfigError on a value the physics refuses
    return name, tuple(dict.fromkeys(out))


class ParamSpec(_ParamType):
    """`--param NAME=VALUE` (or NAME=V1,V2,... / START:STOP:STEP when `many`)."""

    name = "NAME=VALUE"

    def __init__(self, many: bool) -> None:
        self.many = many

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> tuple[str, tuple[float, ...]]:
        if isinstance(value, tuple):
            return value
        try:
            return parse_param(str(value), self.many)
        except ConfigError as err:
            self.fail(str(err), param, ctx)


class ChoiceList(_ParamType):
    """Comma-separated choices ("proposed,reference"), order kept, duplicates dropped."""

    name = "list"

    def __init__(self, choices: Sequence[str]) -> None:
        self.choices = tuple(choices)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> tuple[str, ...]:
        if isinstance(value, tuple):
            return value
        items = [s.strip() for s in str(value).split(",")]
        bad = [s for s in items if s not in self.choices]
        if bad or not items:
            self.fail(f"{', '.join(repr(b) for b in bad) or 'empty'}: choose from {', '.join(self.choices)}",
                      param, ctx)
        return tuple(dict.fromkeys(items))


def merge_params(specs: Sequence[tuple[str, tuple[float, ...]]]) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """Repeated --param options; a name given twice is an error."""
    seen: dict[str, tuple[float, ...]] = {}
    for name, values in specs:
        if name in seen:
            raise click.BadParameter(f"{name} given twice", param_hint="--param")
        seen[name] = values
    return tuple(seen.items())


def format_ms(ns: int) -> str:
    return f"{ns / 1e6:g} ms"
