"""Elementwise primitives for the two ways the core runs.

The world's arithmetic is written once against these: with `FLOAT_OPS` every state
value is a Python float (one run; the real-time path), with `ARRAY_OPS` a numpy array
holding one value per run (batched sweeps). IEEE arithmetic makes both bit-identical.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class FloatOps:
    """Scalar primitives: a single run on Python floats."""

    batched = False

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return a if cond else b

    @staticmethod
    def maximum(a: Any, b: Any) -> Any:
        return a if a >= b else b

    sqrt = staticmethod(math.sqrt)

    @staticmethod
    def any_true(cond: Any) -> bool:
        return bool(cond)


class ArrayOps:
    """Vector primitives: one value per run in a numpy array."""

    batched = True
    where = staticmethod(np.where)
    maximum = staticmethod(np.maximum)
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def any_true(cond: Any) -> bool:
        return bool(np.any(cond))


Ops = type[FloatOps] | type[ArrayOps]
FLOAT_OPS: Ops = FloatOps
ARRAY_OPS: Ops = ArrayOps
