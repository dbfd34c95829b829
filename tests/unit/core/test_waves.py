"""The PD endpoint's closed form against a direct solve of the paper's eqs. 8, 10, 12."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from wavepeer.core.waves import pd_endpoint, velocity_endpoint, wave_power

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
positive = st.floats(1.0, 500.0)


def direct_solve(x: float, v: float, p_prev: float, u_in: float, U_in: float,
                 b: float, K: float, B: float, dt: float) -> tuple[float, float, float]:
    """Unknowns (F, x_d, v_d) from eq. 8, eq. 10 and eq. 12 with p = p_prev + F dt, solved as a
    linear system (no algebra done by hand)."""
    # eq. 8:  F = -B (v_d - v) - K (x_d - x)          ->  F + K x_d + B v_d = K x + B v
    # eq. 10: (b + B) v_d = u_in sqrt(2b) + B v + K (x - x_d)   ->  K x_d + (b + B) v_d = ...
    # eq. 12: x_d = U_in sqrt(2/b) + (p_prev + F dt) / b        ->  -dt/b F + x_d = ...
    A = np.array([[1.0, K, B], [0.0, K, b + B], [-dt / b, 1.0, 0.0]])
    rhs = np.array([K * x + B * v, u_in * math.sqrt(2 * b) + B * v + K * x,
                    U_in * math.sqrt(2 / b) + p_prev / b])
    F, x_d, v_d = np.linalg.solve(A, rhs)
    return float(F), float(x_d), float(v_d)


@settings(max_examples=300, deadline=None)
@given(finite, finite, finite, finite, finite, positive, st.floats(0.0, 5000.0), st.floats(0.0, 500.0),
       st.sampled_from([1e-4, 5e-4, 1e-3, 2e-3]))
def test_closed_form_equals_direct_solve(x: float, v: float, p_prev: float, u_in: float, U_in: float,
                                         b: float, K: float, B: float, dt: float) -> None:
    r = pd_endpoint(x, v, p_prev, u_in, U_in, b, K, B, dt)
    F, x_d, v_d = direct_solve(x, v, p_prev, u_in, U_in, b, K, B, dt)
    scale = 1.0 + abs(F) + K * (abs(x) + abs(U_in) + abs(p_prev)) + B * (abs(v) + abs(u_in))
    assert abs(r.F - F) <= 1e-9 * scale
    assert abs(r.x_d - x_d) <= 1e-9 * (1.0 + abs(x_d) + abs(U_in) + abs(p_prev))
    # eq. 9 and 11: the outgoing wave and wave integral follow from F and p
    assert math.isclose(r.u_out, u_in + F * math.sqrt(2 / b), rel_tol=1e-9, abs_tol=1e-9 * scale)
    assert math.isclose(r.U_out, U_in + (p_prev + F * dt) * math.sqrt(2 / b), rel_tol=1e-9,
                        abs_tol=1e-9 * scale)
    # the decoded velocity is consistent with the outgoing wave: v_d = (u_in + u_out)/sqrt(2b)
    assert math.isclose(v_d, (u_in + r.u_out) / math.sqrt(2 * b), rel_tol=1e-9, abs_tol=1e-9 * scale)


def test_pd_endpoint_at_rest_sends_nothing() -> None:
    r = pd_endpoint(0.0, 0.0, 0.0, 0.0, 0.0, 50.0, 2000.0, 200.0, 1e-3)
    assert r == (0.0, 0.0, 0.0, 0.0, 0.0)


def test_velocity_endpoint_and_power() -> None:
    u, U = velocity_endpoint(0.01, 0.5, 0.2, 0.001, 50.0)
    assert math.isclose(u, math.sqrt(100.0) * 0.5 - 0.2)
    assert math.isclose(U, math.sqrt(100.0) * 0.01 - 0.001)
    assert wave_power(2.0, 1.0) == 1.5
