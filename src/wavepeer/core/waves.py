"""Wave-variable endpoints (paper eqs. 8-13, peer-to-peer symmetric form).

The PD endpoint's algebraic loop (eqs. 8, 10, 12) has a closed form; `pd_endpoint` is
that form for one axis, written as `physics.md` states it. `PeerWorld` evaluates the same
expressions inline on its hot path.
"""

from __future__ import annotations

import math
from typing import NamedTuple


class PDResult(NamedTuple):
    F: float  # coupling force; the body receives -F
    p: float  # momentum, the integral of F
    x_d: float  # decoded desired position
    u_out: float
    U_out: float


def pd_endpoint(
    x: float, v: float, p_prev: float, u_in: float, U_in: float,
    b: float, K_T: float, B_T: float, dt: float,
) -> PDResult:
    """One step of a PD endpoint on a body at displacement x with velocity v."""
    s = math.sqrt(2.0 / b)
    den = 1.0 + K_T * dt / b + B_T / b
    F = (K_T * (x - U_in * s - p_prev / b) + B_T * (v - u_in * s)) / den
    p = p_prev + F * dt
    x_d = U_in * s + p / b
    return PDResult(F, p, x_d, u_in + F * s, U_in + p * s)


def velocity_endpoint(x: float, v: float, u_in: float, U_in: float, b: float) -> tuple[float, float]:
    """A pure velocity source: u_out = sqrt(2b) v - u_in, U_out = sqrt(2b) x - U_in."""
    r = math.sqrt(2.0 * b)
    return r * v - u_in, r * x - U_in


def wave_power(u_out: float, u_in: float) -> float:
    """Power flowing from the site into the link at one endpoint: (u_out^2 - u_in^2)/2."""
    return 0.5 * (u_out * u_out - u_in * u_in)
