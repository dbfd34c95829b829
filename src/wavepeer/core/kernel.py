"""Compiled step kernels: `PeerWorld.step` specialised to one `WorldSpec`, bit for bit.

Why: the generic step interprets the spec on every tick (loops over bodies, axes, contacts
and endpoints, attribute lookups, the `ops` indirection), which costs ~15 us per world step
on floats. The real-time thread steps up to 8 worlds of 3 DOF per 1 ms tick and sweeps want
hundreds of times real time, so the float path is generated instead: Python source unrolled
over axes, bodies, contacts and endpoints, every value a local variable, every parameter a
literal (`repr` of a float round-trips exactly), every branch on the spec resolved at
generation time. It is compiled once per distinct source and bound to one world.

Bit-identity with the generic path is the contract (tests/unit/core/test_kernel.py checks
it trace by trace). Every IEEE operation of the generic code is kept, in the same order and
grouping (`v + dt * (F - b*v) / m` stays exactly that). The only rewrites are exact ones:

- constant subexpressions (0.5*dt, M*dt, r_a + r_b, w + r) are computed once in Python with
  the same operations; `x - 0.0` becomes `x`;
- the cube contact's sign factor: `s*dx` with s = +-1.0 becomes `dx` or `-dx` and `a + (-b)`
  becomes `a - b` (IEEE defines them equal; only a NaN's sign bit may differ);
- the force 0.0 of an inactive contact is not added (that changes at most the sign of a
  zero) unless the product could be NaN (sphere normals of non-finite positions);
- the safety clamp: `limit / max(norm, limit)` is exactly 1.0 unless the clamp binds, so
  the rendered force is the force itself then; `abs(f)` is `f` or `-f`.

The kernel reads and writes the very state the generic path keeps on the `PeerWorld` and
its endpoints. Containers that the generic path mutates in place (X[i], V[i], endpoint
p/F/u_out/U_out/E_in/E_out/U_rel/E_rel/rate, contact_force, penetration, rendered, the
sequence counters) are bound once; the ones it rebinds (u_pkt, U_pkt, E_pkt, u_in, U_in,
F, human) and the scalars are read and written as attributes every step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import lru_cache
from types import CodeType
from typing import TYPE_CHECKING, Any

from wavepeer.core.samples import ChannelSample, WaveSample
from wavepeer.errors import ConfigError

if TYPE_CHECKING:
    from wavepeer.core.world import PeerWorld, WorldSpec

StepFn = Callable[[int, Sequence[Any]], list[WaveSample]]
RowFn = Callable[[], list[Any]]


class _Emitter:
    """Indented source lines plus a table of constants that have no exact literal."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.depth = 0
        self.consts: list[object] = []

    def __call__(self, line: str) -> None:
        self.lines.append("    " * self.depth + line)

    def indent(self) -> None:
        self.depth += 1

    def dedent(self) -> None:
        self.depth -= 1

    def lit(self, value: object) -> str:
        """An exact source literal for a number (floats via repr, which round-trips)."""
        if isinstance(value, bool):
            return repr(value)
        if isinstance(value, int):
            return repr(value) if value >= 0 else f"({value!r})"
        if isinstance(value, float) and math.isfinite(value):
            text = repr(value)
            return f"({text})" if text.startswith("-") else text
        # inf, nan, numpy scalars, ...: pass the object itself, never a re-parsed text
        self.consts.append(value)
        return f"_K[{len(self.consts) - 1}]"


def _is_pos_zero(value: float) -> bool:
    return value == 0.0 and math.copysign(1.0, value) > 0.0


def _check_supported(spec: WorldSpec, batch: int | None) -> None:
    if batch is not None:
        raise ConfigError("the compiled kernel runs the float path only (batch=None); use kernel='generic'")
    for c in spec.contacts:
        if c.kind not in ("points", "spheres", "tip_cube", "cube_wall"):
            raise ConfigError(f"no compiled kernel for contact kind {c.kind!r}")
    for e in spec.endpoints:
        if e.kind not in ("pd", "observer", "velocity"):
            raise ConfigError(f"no compiled kernel for endpoint kind {e.kind!r}")


def generate_source(world: PeerWorld) -> tuple[str, list[object]]:
    """Python source of a factory `_factory(w, eps, _K)` returning (step, state_values,
    step_values) specialised to `world`'s spec, plus the constant table `_K`."""
    spec = world.spec
    _check_supported(spec, world.batch)
    em = _Emitter()
    lit = em.lit
    d = spec.dof
    dt = world.dt
    DT = lit(dt)
    HALF = lit(0.5 * dt)
    nb = len(spec.bodies)
    eps = world.endpoints
    ax = range(d)

    # ------------------------------------------------------------ factory prologue
    em("def _factory(w, eps, _K, _WS, _CS, _tnew, _sqrt):")
    em.indent()
    for i in range(nb):
        em(f"X{i} = w.X[{i}]")
        em(f"V{i} = w.V[{i}]")
    for e in range(len(eps)):
        em(f"ep{e} = eps[{e}]")
        for attr, short in (("p", "P"), ("F", "EF"), ("u_out", "UO"), ("U_out", "UUO"),
                            ("E_in", "EI"), ("E_out", "EO"), ("U_rel", "UR"), ("E_rel", "ER"),
                            ("rate", "RT")):
            em(f"{short}{e} = ep{e}.{attr}")
    em("CF = w.contact_force")
    em("PN = w.penetration")
    em("RD = w.rendered")
    em("SEQ = w._seq")

    # ------------------------------------------------------------ the step
    em("")
    em("def step(n, human):")
    em.indent()
    # lists the world owns have exactly `dof` entries: unpack them in one instruction
    # (packet lists come from outside and are indexed, as the generic path does)
    def unpack(name: str, src: str) -> None:
        em(f"{', '.join(f'{name}_{a}' for a in ax)}, = {src}")

    for i in range(nb):
        unpack(f"x{i}", f"X{i}")
        unpack(f"v{i}", f"V{i}")

    # (1) incoming waves
    em("# (1) incoming waves for this step")
    M = world.M
    for e in range(len(eps)):
        if not world.passive:
            em(f"up{e} = ep{e}.u_pkt")
            em(f"Up{e} = ep{e}.U_pkt")
            em(f"ep{e}.u_in = up{e}")
            em(f"ep{e}.U_in = Up{e}")
            for a in ax:
                em(f"ui{e}_{a} = up{e}[{a}]")
                em(f"Ui{e}_{a} = Up{e}[{a}]")
        else:
            em(f"fr = ep{e}.fresh")
            em(f"sl = {lit(M)} if fr else ep{e}.steps_left")
            em("pl = sl > 0")
            em(f"Up = ep{e}.U_pkt")
            em(f"Ep = ep{e}.E_pkt")
            for a in ax:
                em("if fr:")
                em(f"    r = (Up[{a}] - UR{e}[{a}]) / {lit(M * dt)}")
                em("else:")
                em(f"    r = RT{e}[{a}]")
                em(f"RT{e}[{a}] = r")
                em("u = r if pl else 0.0")
                em(f"bg = Ep[{a}] - ER{e}[{a}]")
                em("if not bg >= 0.0:")
                em("    bg = 0.0")
                em(f"cap = _sqrt(2.0 * bg / ((sl if sl >= 1 else 1) * {DT}))")
                em("if u > cap:")
                em("    u = cap")
                em("elif u < -cap:")
                em("    u = -cap")
                em(f"Ur = UR{e}[{a}] + u * {DT}")
                em(f"UR{e}[{a}] = Ur")
                em(f"ER{e}[{a}] = ER{e}[{a}] + u * u * {HALF}")
                em(f"ui{e}_{a} = u")
                em(f"Ui{e}_{a} = Ur")
            em(f"ep{e}.u_in = [{', '.join(f'ui{e}_{a}' for a in ax)}]")
            em(f"ep{e}.U_in = [{', '.join(f'Ui{e}_{a}' for a in ax)}]")
            em(f"ep{e}.steps_left = sl - 1 if pl else 0")
        em(f"ep{e}.fresh = False")

    # (2) human force
    em("# (2) external (human) forces")
    em("w.human = list(human)")
    for a in ax:
        em(f"h{a} = human[{a}]")

    # which bodies receive forces before the clamp (their accumulators start at 0.0)
    forced: set[int] = {spec.device}
    for c in spec.contacts:
        forced.add(c.a)
        if c.kind != "cube_wall":
            forced.add(c.b)
    for ep in eps:
        if ep.kind == "pd":
            forced.add(ep.body)
    for i in sorted(forced):
        for a in ax:
            em(f"F{i}_{a} = 0.0")

    # (3) contacts
    em("# (3) contacts from the state at step n")
    for ci, c in enumerate(spec.contacts):
        em(f"# contact {c.name} ({c.kind})")
        K = lit(c.K)
        B = lit(c.B)
        A, Bb = c.a, c.b
        if c.kind == "points":
            rsum = spec.bodies[A].radius + spec.bodies[Bb].radius
            em(f"dep = {lit(rsum)} - (x{Bb}_0 - x{A}_0)")
            em(f"f = {K} * dep + {B} * (v{A}_0 - v{Bb}_0)")
            em("if dep > 0.0 and f > 0.0:")
            em(f"    F{A}_0 -= f")
            em(f"    F{Bb}_0 += f")
            em("else:")
            em("    f = 0.0")
            em(f"CF[{ci}] = f")
            em(f"PN[{ci}] = dep")
        elif c.kind == "spheres":
            rsum = spec.bodies[A].radius + spec.bodies[Bb].radius
            for a in ax:
                em(f"df{a} = x{Bb}_{a} - x{A}_{a}")
            em(f"dist = _sqrt({' + '.join(f'df{a} * df{a}' for a in ax)})")
            em(f"dep = {lit(rsum)} - dist")

            def normal() -> None:
                em("safe = dist if dist >= 1e-12 else 1e-12")
                for a in ax:
                    em(f"nr{a} = df{a} / safe")

            def push(fv: str, A: int = A, Bb: int = Bb) -> None:
                for a in ax:
                    em(f"fn = {fv} * nr{a}")
                    em(f"F{A}_{a} -= fn")
                    em(f"F{Bb}_{a} += fn")

            # the normal, rate and force only matter while touching (f is gated to 0.0
            # otherwise); an inactive contact adds 0.0*normal, which is a signed zero
            # unless the normal is NaN (non-finite positions): then add it as the generic does
            em("if dep > 0.0:")
            em.indent()
            normal()
            em(f"f = {K} * dep + {B} * ({' + '.join(f'(v{A}_{a} - v{Bb}_{a}) * nr{a}' for a in ax)})")
            em("if f > 0.0:")
            em.indent()
            push("f")
            em.dedent()
            em("else:")
            em("    f = 0.0")
            em.dedent()
            em("else:")
            em.indent()
            em("f = 0.0")
            em("if dist - dist != 0.0:")
            em.indent()
            normal()
            push("0.0")
            em.dedent()
            em.dedent()
            em(f"CF[{ci}] = f")
            em(f"PN[{ci}] = dep")
        elif c.kind == "tip_cube":
            reach = spec.bodies[Bb].half_width + spec.bodies[A].radius
            R = lit(reach)
            for a in ax:
                em(f"dx = x{A}_{a} - x{Bb}_{a}")
                em(f"sg{a} = dx > 0.0")
                em(f"pe{a} = {R} - dx if sg{a} else {R} + dx")
            em(f"if {' and '.join(f'pe{a} > 0.0' for a in ax)}:")
            em.indent()
            # the axis of least penetration, ties to the lowest axis (as the generic masks)
            for a in ax:
                conds = [f"pe{a} < pe{o}" for o in ax if o < a] + [f"pe{a} <= pe{o}" for o in ax if o > a]
                if d == 1:
                    pass
                elif a == 0:
                    em(f"if {' and '.join(conds)}:")
                elif a < d - 1:
                    em(f"elif {' and '.join(conds)}:")
                else:
                    em("else:")
                if d > 1:
                    em.indent()
                em(f"if sg{a}:")
                em(f"    f = {K} * pe{a} - {B} * (v{A}_{a} - v{Bb}_{a})")
                em("    if f > 0.0:")
                em(f"        F{A}_{a} += f")
                em(f"        F{Bb}_{a} -= f")
                em("    else:")
                em("        f = 0.0")
                em("else:")
                em(f"    f = {K} * pe{a} + {B} * (v{A}_{a} - v{Bb}_{a})")
                em("    if f > 0.0:")
                em(f"        F{A}_{a} -= f")
                em(f"        F{Bb}_{a} += f")
                em("    else:")
                em("        f = 0.0")
                em(f"PN[{ci}] = pe{a}")
                if d > 1:
                    em.dedent()
            em(f"CF[{ci}] = f")
            em.dedent()
            em("else:")
            em.indent()
            em(f"CF[{ci}] = 0.0")
            em("m = pe0")
            for a in range(1, d):
                em(f"if pe{a} < m:")
                em(f"    m = pe{a}")
            em(f"PN[{ci}] = m")
            em.dedent()
        else:  # cube_wall
            hw = spec.bodies[A].half_width
            if c.side < 0:
                em(f"dep = {lit(c.wall)} - (x{A}_0 - {lit(hw)})")
                em(f"f = {K} * dep - {B} * v{A}_0")
                em("if dep > 0.0 and f > 0.0:")
                em(f"    F{A}_0 += f")
            else:
                em(f"dep = (x{A}_0 + {lit(hw)}) - {lit(c.wall)}")
                em(f"f = {K} * dep + {B} * v{A}_0")
                em("if dep > 0.0 and f > 0.0:")
                em(f"    F{A}_0 -= f")
            em("else:")
            em("    f = 0.0")
            em(f"CF[{ci}] = f")
            em(f"PN[{ci}] = dep")

    # (4) wave endpoints
    em("# (4) wave endpoints from the state at step n")
    for e, ep in enumerate(eps):
        bi = ep.body
        x0 = ep.x0
        em(f"# endpoint {ep.spec.name} ({ep.kind})")

        def rel(a: int, bi: int = bi, x0: tuple[float, ...] = x0) -> str:
            return f"x{bi}_{a}" if _is_pos_zero(x0[a]) else f"(x{bi}_{a} - {lit(x0[a])})"

        if ep.kind != "velocity":
            unpack(f"p{e}", f"P{e}")
        if ep.kind == "pd":
            em(f"g{e} = ep{e}.gain")
        unpack(f"eo{e}", f"EO{e}")
        unpack(f"ei{e}", f"EI{e}")
        for a in ax:
            if ep.kind == "velocity":
                r = lit(ep.root2b)
                em(f"uo{e}_{a} = {r} * v{bi}_{a} - ui{e}_{a}")
                em(f"Uo{e}_{a} = {r} * {rel(a)} - Ui{e}_{a}")
            else:
                s = lit(ep.s)
                em(f"f = ({lit(ep.K)} * ({rel(a)} - Ui{e}_{a} * {s} - p{e}_{a} / {lit(ep.b)}) + "
                   f"{lit(ep.B)} * (v{bi}_{a} - ui{e}_{a} * {s})) / {lit(ep.den)}")
                em(f"pa = p{e}_{a} + f * {DT}")
                em(f"P{e}[{a}] = pa")
                em(f"EF{e}[{a}] = f")
                em(f"uo{e}_{a} = ui{e}_{a} + f * {s}")
                em(f"Uo{e}_{a} = Ui{e}_{a} + pa * {s}")
                if ep.kind == "pd":
                    em(f"F{bi}_{a} -= f * g{e}")
            em(f"UO{e}[{a}] = uo{e}_{a}")
            em(f"UUO{e}[{a}] = Uo{e}_{a}")
            em(f"Eo{e}_{a} = eo{e}_{a} + uo{e}_{a} * uo{e}_{a} * {HALF}")
            em(f"EO{e}[{a}] = Eo{e}_{a}")
            em(f"EI{e}[{a}] = ei{e}_{a} + ui{e}_{a} * ui{e}_{a} * {HALF}")

    # safety clamp on what the device renders (the human force is not clamped)
    em("# safety clamp on the rendered force, then the human force")
    dv = spec.device
    L = lit(spec.force_limit)
    if d == 1:
        em(f"if F{dv}_0 > {L}:")
        em(f"    r0 = F{dv}_0 * ({L} / F{dv}_0)")
        em("    w.clamp_steps += 1")
        em(f"elif F{dv}_0 < -{L}:")
        em(f"    r0 = F{dv}_0 * ({L} / -F{dv}_0)")
        em("    w.clamp_steps += 1")
        em("else:")
        em(f"    r0 = F{dv}_0")
    else:
        em(f"nm = _sqrt({' + '.join(f'F{dv}_{a} * F{dv}_{a}' for a in ax)})")
        em(f"if nm > {L}:")
        em(f"    ratio = {L} / nm")
        for a in ax:
            em(f"    r{a} = F{dv}_{a} * ratio")
        em("    w.clamp_steps += 1")
        em("else:")
        for a in ax:
            em(f"    r{a} = F{dv}_{a}")
    for a in ax:
        em(f"RD[{a}] = r{a}")
        em(f"F{dv}_{a} = r{a} + h{a}")

    # (5) outgoing waves on packet steps
    em("# (5) outgoing waves on packet steps")
    cr = spec.control.control_rate_hz
    pr = spec.control.packet_rate_hz
    em("npk = w._next_packet")
    em("if npk < n:")
    em("    k = w._next_k")
    em("    while npk < n:")
    em("        k += 1")
    em(f"        npk = -(-(k * {cr}) // {pr})")
    em("    w._next_k = k")
    em("    w._next_packet = npk")
    em("if npk == n:")
    em.indent()
    samples = []
    for remote, reps in world._out_by_remote.items():
        em(f"s{remote} = SEQ[{remote}]")
        em(f"SEQ[{remote}] = s{remote} + 1")
        chans = []
        for ep in reps:
            e = eps.index(ep)
            tup = [", ".join(f"{v}{e}_{a}" for a in ax) + ("," if d == 1 else "") for v in ("uo", "Uo", "Eo")]
            chans.append(f"_tnew(_CS, ({ep.spec.out_channel}, ({tup[0]}), ({tup[1]}), ({tup[2]})))")
        samples.append(f"_tnew(_WS, ({spec.peer}, {remote}, s{remote}, n, ({', '.join(chans)},)))")
    em(f"out = [{', '.join(samples)}]")
    em.dedent()
    em("else:")
    em("    out = []")

    # (6) integrate: semi-implicit Euler, then the human's work on the device
    em("# (6) integrate every body: semi-implicit Euler")
    for i, body in enumerate(spec.bodies):
        m = lit(body.mass)
        bd = lit(body.damping)
        for a in ax:
            Fi = f"F{i}_{a}" if i in forced else "0.0"
            em(f"v{i}_{a} = v{i}_{a} + {DT} * ({Fi} - {bd} * v{i}_{a}) / {m}")
            em(f"V{i}[{a}] = v{i}_{a}")
            em(f"X{i}[{a}] = x{i}_{a} + {DT} * v{i}_{a}")
    rows = ", ".join("[" + ", ".join(f"F{i}_{a}" if i in forced else "0.0" for a in ax) + "]"
                     for i in range(nb))
    em(f"w.F = [{rows}]")
    em("w.steps_done = n + 1")
    em("return out")
    em.dedent()

    # ------------------------------------------------------------ read-outs for recording
    em("")
    em("def state_values():")
    vals = [f"X{i}[{a}]" for i in range(nb) for a in ax] + [f"V{i}[{a}]" for i in range(nb) for a in ax]
    em(f"    return [{', '.join(vals)}]")
    em("")
    em("def step_values():")
    nc = len(spec.contacts)
    vals = [f"CF[{c}]" for c in range(nc)] + [f"PN[{c}]" for c in range(nc)]
    vals += [f"RD[{a}]" for a in ax] + ["*w.human"]
    for e in range(len(eps)):
        vals.append(" + ".join(f"(EO{e}[{a}] - EI{e}[{a}])" if a else f"EO{e}[{a}] - EI{e}[{a}]" for a in ax))
    em(f"    return [{', '.join(vals)}]")
    em("")
    em("return step, state_values, step_values")
    em.dedent()
    return "\n".join(em.lines) + "\n", em.consts


@lru_cache(maxsize=512)
def _compile(source: str) -> CodeType:
    return compile(source, "<wavepeer.core.kernel>", "exec")


def compile_world(world: PeerWorld) -> tuple[StepFn, RowFn, RowFn]:
    """The compiled (step, state_values, step_values) functions bound to `world`'s state."""
    source, consts = generate_source(world)
    namespace: dict[str, Any] = {}
    exec(_compile(source), namespace)
    factory = namespace["_factory"]
    fns: tuple[StepFn, RowFn, RowFn] = factory(world, list(world.endpoints), consts, WaveSample,
                                               ChannelSample, tuple.__new__, math.sqrt)
    return fns


def kernel_source(world: PeerWorld) -> str:
    """The generated source for `world` (for reading and debugging)."""
    return generate_source(world)[0]
