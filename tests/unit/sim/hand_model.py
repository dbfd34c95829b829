"""A literal transcription of physics.md for two peers in 1 DOF, written without the core.

It shares no code with `wavepeer.core`: every equation is typed again from the page, so
that a mistake in the world's bookkeeping (ordering, latency, channel routing) shows up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

K_VC, B_VC = 4000.0, 3.0
K_T, B_T, b = 2000.0, 200.0, 50.0
m_O, m_HD = 0.25, 0.1
w = 0.02
F_h = 3.0
dt = 0.001


@dataclass
class Body:
    x: float
    v: float = 0.0
    m: float = m_HD
    f: float = 0.0


@dataclass
class PD:
    """PD endpoint state: momentum, incoming wave (held) and outgoing wave."""

    x0: float
    p: float = 0.0
    u_in: float = 0.0
    U_in: float = 0.0
    u_out: float = 0.0
    U_out: float = 0.0

    def step(self, body: Body, felt: bool) -> None:
        s = math.sqrt(2.0 / b)
        x = body.x - self.x0
        F = (K_T * (x - self.U_in * s - self.p / b) + B_T * (body.v - self.u_in * s)) / (
            1.0 + K_T * dt / b + B_T / b)
        self.p = self.p + F * dt
        self.u_out = self.u_in + F * s
        self.U_out = self.U_in + self.p * s
        if felt:
            body.f -= F


def contact(left: Body, right: Body) -> float:
    d = left.x - right.x
    dd = left.v - right.v
    f = K_VC * d + B_VC * dd
    if d > 0 and f > 0:
        left.f -= f
        right.f += f
        return f
    return 0.0


def tip_cube(tip: Body, cube: Body) -> None:
    dx = tip.x - cube.x
    sgn = 1.0 if dx > 0 else -1.0
    pen = w - sgn * dx
    rate = -sgn * (tip.v - cube.v)
    f = K_VC * pen + B_VC * rate
    if pen > 0 and f > 0:
        tip.f += f * sgn
        cube.f -= f * sgn


def packet_steps(n_max: int) -> set[int]:
    return {-(-(k * 1000) // 128) for k in range(n_max)}


@dataclass
class Site:
    D: Body
    C: Body | None  # the cube copy
    R: Body | None  # remote dynamic proxy of the other peer
    obj: PD | None
    dev: PD | None  # device-side endpoint of this peer's proxy link (observer)
    rdp: PD | None  # proxy-side endpoint of the other peer's proxy link
    human: float
    trace: list[tuple[float, ...]] = field(default_factory=list)


def run(scheme: str, scenario: str, delay_steps: int, steps: int) -> list[list[tuple[float, ...]]]:
    """States (x, v of every body) before each step and at the end, per site."""
    sites = []
    for i in (1, 2):
        if scenario == "cooperative":
            xd = -w if i == 1 else w
            D = Body(xd)
            C = Body(0.0, m=m_O / 2)
        else:
            xd = 0.0
            D = Body(xd)
            C = None
        proposed = scheme == "proposed"
        xr = (w if i == 1 else -w) if scenario == "cooperative" else 0.0
        R = Body(xr) if proposed else None
        sites.append(Site(D, C, R,
                          PD(0.0) if C is not None else None,
                          PD(xd) if proposed else None,
                          PD(xr) if proposed else None,
                          F_h if i == 1 else 0.0))
    pk = packet_steps(steps + 10)
    inflight: list[tuple[int, int, tuple[float, ...]]] = []  # (due step, receiver index, waves)
    traces: list[list[tuple[float, ...]]] = [[], []]

    def state(s: Site) -> tuple[float, ...]:
        bodies = [bd for bd in (s.D, s.C, s.R) if bd is not None]
        return tuple(bd.x for bd in bodies) + tuple(bd.v for bd in bodies)

    for n in range(steps):
        # (1) take packets due (in order sent: the newest wins)
        for due, recv, waves in list(inflight):
            if due <= n:
                s = sites[recv]
                ou, oU, du, dU, ru, rU = waves
                if s.obj is not None:
                    s.obj.u_in, s.obj.U_in = ou, oU
                if s.rdp is not None:  # other's device endpoint feeds my proxy of them
                    s.rdp.u_in, s.rdp.U_in = du, dU
                if s.dev is not None:  # other's proxy of me feeds my device endpoint
                    s.dev.u_in, s.dev.U_in = ru, rU
                inflight.remove((due, recv, waves))
        for k, s in enumerate(sites):
            traces[k].append(state(s))
        for k, s in enumerate(sites):
            for bd in (s.D, s.C, s.R):
                if bd is not None:
                    bd.f = 0.0
            # (3) contacts
            if s.C is not None:
                tip_cube(s.D, s.C)
                if s.R is not None:
                    tip_cube(s.R, s.C)
            if s.R is not None:
                if scenario == "cooperative":
                    # D1 left of RDP21 at site 1; RDP12 left of D2 at site 2
                    contact(s.D, s.R) if k == 0 else contact(s.R, s.D)
                else:
                    contact(s.D, s.R) if k == 0 else contact(s.R, s.D)
            # (4) waves
            if s.obj is not None and s.C is not None:
                s.obj.step(s.C, felt=True)
            if s.dev is not None:
                s.dev.step(s.D, felt=False)
            if s.rdp is not None and s.R is not None:
                s.rdp.step(s.R, felt=True)
            # clamp on the device, then the human force
            fd = s.D.f
            if abs(fd) > 9.0:
                fd = 9.0 * (1 if fd > 0 else -1)
            s.D.f = fd + s.human
            # (5) send
            if n in pk:
                waves = (
                    s.obj.u_out if s.obj else 0.0, s.obj.U_out if s.obj else 0.0,
                    s.dev.u_out if s.dev else 0.0, s.dev.U_out if s.dev else 0.0,
                    s.rdp.u_out if s.rdp else 0.0, s.rdp.U_out if s.rdp else 0.0,
                )
                inflight.append((n + max(1, delay_steps), 1 - k, waves))
            # (6) integrate
            for bd in (s.D, s.C, s.R):
                if bd is not None:
                    bd.v = bd.v + dt * bd.f / bd.m
                    bd.x = bd.x + dt * bd.v
    for k, s in enumerate(sites):
        traces[k].append(state(s))
    return traces
