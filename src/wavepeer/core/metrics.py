"""Experiment metrics (physics.md, Experiments): pure numpy on recorded samples."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class Coherency(NamedTuple):
    rms_m: float
    max_m: float


def pairwise_gap(positions: list[FloatArray]) -> FloatArray:
    """Largest pairwise distance between object copies at each sample.

    `positions` holds one (samples, dof) array per copy; for two copies in 1-DOF this is
    |x_O1 - x_O2|. The sign of e(t) = x_O1 - x_O2 is kept for two 1-DOF copies.
    """
    if len(positions) == 2 and positions[0].shape[1] == 1:
        return positions[0][:, 0] - positions[1][:, 0]
    gap = np.zeros(positions[0].shape[0])
    for i in range(len(positions)):
        for j in range(i + 1, len(positions)):
            gap = np.maximum(gap, np.linalg.norm(positions[i] - positions[j], axis=1))
    return gap


def coherency(positions: list[FloatArray]) -> Coherency:
    """RMS and max |e| over the N+1 samples."""
    e = pairwise_gap(positions)
    return Coherency(float(np.sqrt(np.mean(e * e))), float(np.max(np.abs(e))))


def quadratic_fit(t: FloatArray, x: FloatArray) -> tuple[float, float, float]:
    """Unweighted least squares x = c0 + c1 t + c2 t^2 (batched over trailing axes)."""
    A = np.stack([np.ones_like(t), t, t * t], axis=1)
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    return float(coef[0]), float(coef[1]), float(coef[2])


def apparent_mass(t: FloatArray, x: FloatArray, force: float) -> float:
    """M = F_h1 / a with a = 2 c2 of the quadratic fit of x_O1(t)."""
    _, _, c2 = quadratic_fit(t, x)
    a = 2.0 * c2
    return float(force / a) if a != 0.0 else float("inf")


def apparent_mass_batch(t: FloatArray, x: FloatArray, force: float) -> FloatArray:
    """`apparent_mass` for many runs at once: x is (samples, runs)."""
    A = np.stack([np.ones_like(t), t, t * t], axis=1)
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    a = 2.0 * coef[2]
    with np.errstate(divide="ignore"):
        return np.where(a != 0.0, force / np.where(a != 0.0, a, 1.0), np.inf)


def continuous_contact(penetrations: list[FloatArray], start_step: int) -> bool:
    """True when every site's penetration is > 0 at every step from `start_step` on."""
    return all(bool(np.all(p[start_step:] > 0.0)) for p in penetrations)


def contact_intervals(penetration: FloatArray, dt: float) -> int:
    """How many separate contact episodes (runs of penetration > 0)."""
    on = penetration > 0.0
    return int(np.count_nonzero(on[1:] & ~on[:-1]) + (1 if on.size and on[0] else 0))
