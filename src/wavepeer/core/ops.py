"""Elementwise primitives for the two ways the core runs.

The world's arithmetic is written once against these: with `FLOAT_OPS` every state
value is a Python float (one run; the real-time path), with `ARRAY_OPS` a numpy array
holding one value per run (batched sweeps). IEEE arithmetic makes both bit-identical.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np


class Ops(Protocol):
    """What the world needs beyond + - * /."""

    batched: bool

    def where(self, cond: Any, a: Any, b: Any) -> Any: ...

    def maximum(self, a: Any, b: Any) -> Any: ...

    def sqrt(self, a: Any) -> Any: ...

    def any_true(self, cond: Any) -> bool: ...


class FloatOps:
    """Scalar primitives: a single run on Python floats."""

    batched = False

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return a if cond else b

    @staticmethod
    def maximum(a: Any, b: Any) -> Any:
        return a if a >= b else b

    @staticmethod
    def sqrt(a: Any) -> Any:
        return math.sqrt(a)

    @staticmethod
    def any_true(cond: Any) -> bool:
        return bool(cond)


class ArrayOps:
    """Vector primitives: one value per run in a numpy array."""

    batched = True

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return np.where(cond, a, b)

    @staticmethod
    def maximum(a: Any, b: Any) -> Any:
        return np.maximum(a, b)

    @staticmethod
    def sqrt(a: Any) -> Any:
        return np.sqrt(a)

    @staticmethod
    def any_true(cond: Any) -> bool:
        return bool(np.any(cond))


FLOAT_OPS: Ops = FloatOps()
ARRAY_OPS: Ops = ArrayOps()
