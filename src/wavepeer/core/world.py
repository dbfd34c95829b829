"""One peer's world: its bodies, contacts and wave endpoints, stepped once per control tick.

`PeerWorld.step` is the one step function both drivers call: the virtual-time simulator
(`wavepeer.sim`) and the real-time control thread (`wavepeer.runtime`). It owns no clock:
the step index and the human force come in, outgoing wave samples go out. Packets that
are due are handed in beforehand with `deliver`.

State values are Python floats for one run, or numpy arrays holding one value per run
for batched sweeps (see `wavepeer.core.ops`); the arithmetic is the same code either way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from wavepeer.core.kernel import compile_world
from wavepeer.core.ops import ARRAY_OPS, FLOAT_OPS, Ops
from wavepeer.core.params import ControlParams, WaveLinkParams, packet_step
from wavepeer.core.samples import ChannelSample, WaveSample
from wavepeer.errors import ConfigError

BodyKind = Literal["device", "object", "proxy"]
ContactKind = Literal["points", "spheres", "tip_cube", "cube_wall"]
EndpointKind = Literal["pd", "observer", "velocity"]
KERNELS = ("auto", "compiled", "generic")


@dataclass(frozen=True, slots=True)
class BodySpec:
    """A point mass; `owner` is the user it stands for (device, proxy) or the site (object)."""

    name: str
    kind: BodyKind
    owner: int
    mass: float
    damping: float
    x0: tuple[float, ...]
    radius: float = 0.0
    half_width: float = 0.0


@dataclass(frozen=True, slots=True)
class ContactSpec:
    """A unilateral penalty contact between bodies `a` and `b` (indices in the world).

    points: 1-D, `a` is the left body; spheres: 2-3 DOF tips; tip_cube: `a` a tip, `b` the
    cube; cube_wall: `a` the cube against a fixed wall at `wall` on `side` (-1 left, +1 right).
    """

    name: str
    kind: ContactKind
    a: int
    b: int
    K: float
    B: float
    wall: float = 0.0
    side: int = 0


@dataclass(frozen=True, slots=True)
class EndpointSpec:
    """One end of a wave link at this site.

    `link` names the link across sites; `out_channel`/`in_channel` are the channel ids in
    packets to/from `remote` (see `wavepeer.core.samples`).
    """

    name: str
    link: str
    body: int
    remote: int
    out_channel: int
    in_channel: int
    kind: EndpointKind
    params: WaveLinkParams


@dataclass(frozen=True, slots=True)
class WorldSpec:
    """Everything needed to build one peer's world; the same at every start of a session."""

    peer: int
    control: ControlParams
    bodies: tuple[BodySpec, ...]
    contacts: tuple[ContactSpec, ...]
    endpoints: tuple[EndpointSpec, ...]
    device: int  # index of this site's own haptic device
    force_limit: float

    @property
    def dof(self) -> int:
        return self.control.dof

    @property
    def remotes(self) -> tuple[int, ...]:
        return tuple(sorted({e.remote for e in self.endpoints}))

    def body_index(self, name: str) -> int:
        for i, body in enumerate(self.bodies):
            if body.name == name:
                return i
        raise KeyError(name)


class _Endpoint:
    """Mutable state of one endpoint (per axis lists of floats or arrays)."""

    __slots__ = (
        "B",
        "E_in",
        "E_out",
        "E_pkt",
        "E_rel",
        "F",
        "K",
        "U_in",
        "U_out",
        "U_pkt",
        "U_rel",
        "b",
        "body",
        "den",
        "fresh",
        "gain",
        "kind",
        "last_seq",
        "p",
        "rate",
        "root2b",
        "s",
        "seq_out",
        "spec",
        "steps_left",
        "u_in",
        "u_out",
        "u_pkt",
        "x0",
    )

    def __init__(self, spec: EndpointSpec, x0: tuple[float, ...], zero: Any, dof: int, dt: float) -> None:
        self.spec = spec
        self.kind = spec.kind
        self.body = spec.body
        self.b = spec.params.b
        self.K = spec.params.K_T
        self.B = spec.params.B_T
        self.s = math.sqrt(2.0 / self.b)
        self.root2b = math.sqrt(2.0 * self.b)
        self.den = 1.0 + self.K * dt / self.b + self.B / self.b
        self.x0 = x0
        z = [zero] * dof
        self.p = list(z)
        self.F = list(z)
        self.u_in = list(z)
        self.U_in = list(z)
        self.u_out = list(z)
        self.U_out = list(z)
        self.E_in = list(z)  # cumulative wave energy taken in (J), per axis
        self.E_out = list(z)  # cumulative wave energy put out (J), per axis
        # latest received packet for this channel (zero-order hold)
        self.u_pkt = list(z)
        self.U_pkt = list(z)
        self.E_pkt = list(z)
        self.last_seq: Any = -1 if not isinstance(zero, np.ndarray) else np.full(zero.shape, -1)
        self.fresh: Any = False if not isinstance(zero, np.ndarray) else np.zeros(zero.shape, bool)
        # passive reconstruction state
        self.U_rel = list(z)
        self.E_rel = list(z)
        self.rate = list(z)
        self.steps_left: Any = 0 if not isinstance(zero, np.ndarray) else np.zeros(zero.shape, np.int64)
        self.seq_out = 0
        # share of the coupling force applied to the body (1.0; the watchdog fades it)
        self.gain = 1.0


class PeerWorld:
    """The world of one peer site. See the module docstring."""

    def __init__(self, spec: WorldSpec, batch: int | None = None, kernel: str = "auto") -> None:
        """`kernel`: "auto" (compiled on floats, generic on batches), "compiled" or "generic"
        (this readable reference code). Both give bit-identical results."""
        if kernel not in KERNELS:
            raise ConfigError(f"kernel must be one of {KERNELS}, got {kernel!r}")
        if kernel == "compiled" and batch is not None:
            raise ConfigError("kernel='compiled' runs the float path only (batch=None)")
        self.spec = spec
        control = spec.control
        self.peer = spec.peer
        self.dof = d = control.dof
        self.dt = control.dt
        self.batch = batch
        self.ops: Ops = FLOAT_OPS if batch is None else ARRAY_OPS
        zero: Any = 0.0 if batch is None else np.zeros(batch)
        self._zero = zero
        self.passive = control.reconstruction == "passive"
        self.M = control.packet_interval_steps
        nb = len(spec.bodies)
        self.mass = [b.mass for b in spec.bodies]
        self.damp = [b.damping for b in spec.bodies]
        self.X: list[list[Any]] = [[zero + b.x0[a] for a in range(d)] for b in spec.bodies]
        self.V: list[list[Any]] = [[zero + 0.0 for _ in range(d)] for _ in spec.bodies]
        self.F: list[list[Any]] = [[zero] * d for _ in range(nb)]
        self.endpoints = [
            _Endpoint(e, spec.bodies[e.body].x0, zero, d, self.dt) for e in spec.endpoints
        ]
        self._by_remote_channel: dict[tuple[int, int], _Endpoint] = {}
        for ep in self.endpoints:
            key = (ep.spec.remote, ep.spec.in_channel)
            if key in self._by_remote_channel:
                raise ConfigError(f"two endpoints at peer {self.peer} listen to {key}")
            self._by_remote_channel[key] = ep
        self._out_by_remote: dict[int, list[_Endpoint]] = {}
        for ep in self.endpoints:
            self._out_by_remote.setdefault(ep.spec.remote, []).append(ep)
        self._seq: dict[int, int] = dict.fromkeys(self._out_by_remote, 0)
        # per remote: packets it sent before this step predate a resync and are ignored
        self._floor: dict[int, int] = {}
        self.contacts = spec.contacts
        self.contact_force: list[Any] = [zero] * len(spec.contacts)  # normal force magnitude
        self.penetration: list[Any] = [zero] * len(spec.contacts)
        self.rendered: list[Any] = [zero] * d  # force rendered to the device (after clamp)
        self.human: list[Any] = [zero] * d
        self.clamp_steps: Any = 0 if batch is None else np.zeros(batch, np.int64)
        self.dissipated: Any = zero
        self._next_k = 0
        self._next_packet = 0
        self.steps_done = 0
        # The compiled kernel binds the containers above that are mutated in place (X[i],
        # V[i], contact_force, penetration, rendered, _seq and the endpoint lists other than
        # u_pkt/U_pkt/E_pkt/u_in/U_in): never rebind those, update them in place.
        self._kernel: Callable[[int, Sequence[Any]], list[WaveSample]] | None = None
        self._state_values: Callable[[], list[Any]] | None = None
        self._step_values: Callable[[], list[Any]] | None = None
        self.kernel = "compiled" if kernel == "compiled" or (kernel == "auto" and batch is None) \
            else "generic"
        if self.kernel == "compiled":
            self._kernel, self._state_values, self._step_values = compile_world(self)
            # Bound as instance attributes so that `world.step(...)` is one call, not two
            # (~0.15 us of a ~2 us step); the methods below dispatch too, for unbound calls.
            setattr(self, "step", self._kernel)  # noqa: B010
            setattr(self, "state_values", self._state_values)  # noqa: B010
            setattr(self, "step_values", self._step_values)  # noqa: B010

    # ---------------------------------------------------------------- packets in
    def deliver(self, sample: WaveSample) -> bool:
        """Hand in a packet that is due now; returns False when it is older than one held.

        Of several due, the highest sequence number wins; an older one never moves a
        channel backwards (zero-order hold of the newest).
        """
        took = False
        floor = self._floor.get(sample.sender)
        if floor is not None and sample.step < floor:
            return False  # the remote's integrals before a resync are on the old baseline
        for ch in sample.channels:
            ep = self._by_remote_channel.get((sample.sender, ch.channel))
            if ep is None:
                continue
            if self.batch is None:
                if sample.seq <= ep.last_seq:
                    continue
                ep.last_seq = sample.seq
                ep.fresh = True
                ep.u_pkt = list(ch.u)
                ep.U_pkt = list(ch.U)
                ep.E_pkt = list(ch.E)
                took = True
            else:
                newer = np.asarray(sample.seq) > ep.last_seq
                ep.last_seq = np.where(newer, sample.seq, ep.last_seq)
                ep.fresh = ep.fresh | newer
                ep.u_pkt = [np.where(newer, ch.u[a], ep.u_pkt[a]) for a in range(self.dof)]
                ep.U_pkt = [np.where(newer, ch.U[a], ep.U_pkt[a]) for a in range(self.dof)]
                ep.E_pkt = [np.where(newer, ch.E[a], ep.E_pkt[a]) for a in range(self.dof)]
                took = True
        return took

    def is_packet_step(self, n: int) -> bool:
        while self._next_packet < n:
            self._next_k += 1
            self._next_packet = packet_step(self._next_k, self.spec.control.control_rate_hz,
                                            self.spec.control.packet_rate_hz)
        return self._next_packet == n

    # ---------------------------------------------------------------- the step
    def step(self, n: int, human: Sequence[Any]) -> list[WaveSample]:
        """Control step n (physics.md order): reconstruct, forces, contacts, waves, send, integrate."""
        if self._kernel is not None:
            return self._kernel(n, human)
        ops = self.ops
        d = self.dof
        dt = self.dt
        X = self.X
        V = self.V
        zero = self._zero
        F = [[zero] * d for _ in X]
        self.F = F
        # (1) incoming waves for this step
        for ep in self.endpoints:
            if self.passive:
                self._reconstruct_passive(ep)
            else:
                ep.u_in = ep.u_pkt
                ep.U_in = ep.U_pkt
            ep.fresh = False if self.batch is None else np.zeros(self.batch, bool)
        # (2) external (human) forces act on the device, outside the safety clamp
        self.human = list(human)
        # (3) contacts from the state at step n
        cf = self.contact_force
        pen = self.penetration
        for ci, c in enumerate(self.contacts):
            kind = c.kind
            if kind == "points":
                xa = X[c.a][0]
                xb = X[c.b][0]
                depth = (self.spec.bodies[c.a].radius + self.spec.bodies[c.b].radius) - (xb - xa)
                rate = V[c.a][0] - V[c.b][0]
                f = c.K * depth + c.B * rate
                f = f * ((depth > 0.0) & (f > 0.0)) if self.batch is not None else (
                    f if (depth > 0.0 and f > 0.0) else 0.0)
                F[c.a][0] = F[c.a][0] - f
                F[c.b][0] = F[c.b][0] + f
                cf[ci] = f
                pen[ci] = depth
            elif kind == "spheres":
                self._sphere_contact(ci, c, F)
            elif kind == "tip_cube":
                self._tip_cube_contact(ci, c, F)
            else:
                self._wall_contact(ci, c, F)
        # (4) wave endpoints from the state at step n
        half_dt = 0.5 * dt
        for ep in self.endpoints:
            xb = X[ep.body]
            vb = V[ep.body]
            x0 = ep.x0
            u_in = ep.u_in
            U_in = ep.U_in
            E_in = ep.E_in
            E_out = ep.E_out
            u_out = ep.u_out
            U_out = ep.U_out
            if ep.kind == "velocity":
                r = ep.root2b
                for a in range(d):
                    u_out[a] = r * vb[a] - u_in[a]
                    U_out[a] = r * (xb[a] - x0[a]) - U_in[a]
            else:
                s = ep.s
                b = ep.b
                K = ep.K
                B = ep.B
                den = ep.den
                p = ep.p
                Fe = ep.F
                felt = ep.kind == "pd"
                g = ep.gain
                Fb = F[ep.body]
                for a in range(d):
                    f = (K * ((xb[a] - x0[a]) - U_in[a] * s - p[a] / b) + B * (vb[a] - u_in[a] * s)) / den
                    pa = p[a] + f * dt
                    p[a] = pa
                    Fe[a] = f
                    u_out[a] = u_in[a] + f * s
                    U_out[a] = U_in[a] + pa * s
                    if felt:
                        Fb[a] = Fb[a] - f * g
            for a in range(d):
                E_out[a] = E_out[a] + u_out[a] * u_out[a] * half_dt
                E_in[a] = E_in[a] + u_in[a] * u_in[a] * half_dt
        # safety clamp on what the device renders; the human force is not clamped
        dev = self.spec.device
        Fd = F[dev]
        if d == 1:
            norm = abs(Fd[0])
        else:
            sq = Fd[0] * Fd[0]
            for a in range(1, d):
                sq = sq + Fd[a] * Fd[a]
            norm = ops.sqrt(sq)
        limit = self.spec.force_limit
        ratio = limit / ops.maximum(norm, limit)
        self.clamp_steps = self.clamp_steps + (norm > limit)
        rendered = self.rendered
        for a in range(d):
            rendered[a] = Fd[a] * ratio
            Fd[a] = rendered[a] + human[a]
        # (5) outgoing waves on packet steps
        out: list[WaveSample] = []
        if self.is_packet_step(n):
            for remote, eps in self._out_by_remote.items():
                seq = self._seq[remote]
                self._seq[remote] = seq + 1
                out.append(WaveSample(
                    self.peer, remote, seq, n,
                    tuple(ChannelSample(ep.spec.out_channel, tuple(ep.u_out), tuple(ep.U_out),
                                        tuple(ep.E_out)) for ep in eps),
                ))
        # (6) integrate every body: semi-implicit Euler
        for i in range(len(X)):
            m = self.mass[i]
            bd = self.damp[i]
            xi = X[i]
            vi = V[i]
            Fi = F[i]
            for a in range(d):
                vn = vi[a] + dt * (Fi[a] - bd * vi[a]) / m
                vi[a] = vn
                xi[a] = xi[a] + dt * vn
        self.steps_done = n + 1
        return out

    # ---------------------------------------------------------------- helpers
    def _reconstruct_passive(self, ep: _Endpoint) -> None:
        """Energy-bounded reconstruction of an incoming channel (see docs/PHYSICS.md).

        On a new packet, the remaining wave integral U_pkt - U_rel is played out as a
        constant wave over the next M steps (one packet interval); the wave is clipped so
        the energy released, sum u_in^2/2 dt, never exceeds the energy E the sender has put
        into the channel, and the budget left is spread evenly over the steps left to play
        (a constant wave releases the most integral for a given energy, so a catch-up after
        a lost packet never releases less than the new increment). U_in is the integral of
        what was released, so position and wave stay consistent and no delay can make the
        channel a source of energy.
        """
        where = self.ops.where
        dt = self.dt
        M = self.M
        fresh = ep.fresh
        steps_left = where(fresh, M, ep.steps_left)
        playing = steps_left > 0
        u_in: list[Any] = [self._zero] * self.dof
        U_in: list[Any] = [self._zero] * self.dof
        sqrt = self.ops.sqrt
        maximum = self.ops.maximum
        for a in range(self.dof):
            rate = where(fresh, (ep.U_pkt[a] - ep.U_rel[a]) / (M * dt), ep.rate[a])
            ep.rate[a] = rate
            u = where(playing, rate, 0.0)
            budget = maximum(ep.E_pkt[a] - ep.E_rel[a], 0.0)
            # spread what is left of the budget over the rest of the playout
            cap = sqrt(2.0 * budget / (maximum(steps_left, 1) * dt))
            u = where(u > cap, cap, where(u < -cap, -cap, u))
            ep.U_rel[a] = ep.U_rel[a] + u * dt
            ep.E_rel[a] = ep.E_rel[a] + u * u * (0.5 * dt)
            u_in[a] = u
            U_in[a] = ep.U_rel[a]
        ep.u_in = u_in
        ep.U_in = U_in
        ep.steps_left = where(playing, steps_left - 1, 0)

    def _sphere_contact(self, ci: int, c: ContactSpec, F: list[list[Any]]) -> None:
        ops = self.ops
        d = self.dof
        Xa, Xb, Va, Vb = self.X[c.a], self.X[c.b], self.V[c.a], self.V[c.b]
        diff = [Xb[a] - Xa[a] for a in range(d)]
        sq = diff[0] * diff[0]
        for a in range(1, d):
            sq = sq + diff[a] * diff[a]
        dist = ops.sqrt(sq)
        safe = ops.maximum(dist, 1e-12)
        normal = [diff[a] / safe for a in range(d)]
        depth = (self.spec.bodies[c.a].radius + self.spec.bodies[c.b].radius) - dist
        rate = (Va[0] - Vb[0]) * normal[0]
        for a in range(1, d):
            rate = rate + (Va[a] - Vb[a]) * normal[a]
        f = c.K * depth + c.B * rate
        f = f * ((depth > 0.0) & (f > 0.0)) if self.batch is not None else (
            f if (depth > 0.0 and f > 0.0) else 0.0)
        for a in range(d):
            F[c.a][a] = F[c.a][a] - f * normal[a]
            F[c.b][a] = F[c.b][a] + f * normal[a]
        self.contact_force[ci] = f
        self.penetration[ci] = depth

    def _tip_cube_contact(self, ci: int, c: ContactSpec, F: list[list[Any]]) -> None:
        """Tip (sphere or point) against an axis-aligned cube: push out along least penetration."""
        where = self.ops.where
        d = self.dof
        Xp, Xc, Vp, Vc = self.X[c.a], self.X[c.b], self.V[c.a], self.V[c.b]
        reach = self.spec.bodies[c.b].half_width + self.spec.bodies[c.a].radius
        pens = []
        signs = []
        for a in range(d):
            dx = Xp[a] - Xc[a]
            sgn = where(dx > 0.0, 1.0, -1.0)
            signs.append(sgn)
            pens.append(reach - sgn * dx)
        batched = self.batch is not None
        inside: Any = True if not batched else np.ones(self.batch, bool)
        for a in range(d):
            inside = inside & (pens[a] > 0.0)
        fmag: Any = self._zero
        depth_sel: Any = self._zero
        for a in range(d):
            sel = inside
            for o in range(d):
                if o < a:
                    sel = sel & (pens[a] < pens[o])
                elif o > a:
                    sel = sel & (pens[a] <= pens[o])
            rate = -signs[a] * (Vp[a] - Vc[a])
            f = c.K * pens[a] + c.B * rate
            act = sel & (f > 0.0)
            f = f * act if batched else (f if act else 0.0)
            push = f * signs[a]
            F[c.a][a] = F[c.a][a] + push
            F[c.b][a] = F[c.b][a] - push
            fmag = fmag + f
            depth_sel = where(sel, pens[a], depth_sel)
        # outside the cube the penetration reported is the largest (least negative) gap
        if not batched:
            if not inside:
                depth_sel = min(pens)
        else:
            depth_sel = np.where(inside, depth_sel, np.minimum.reduce(pens))
        self.contact_force[ci] = fmag
        self.penetration[ci] = depth_sel

    def _wall_contact(self, ci: int, c: ContactSpec, F: list[list[Any]]) -> None:
        w = self.spec.bodies[c.a].half_width
        x = self.X[c.a][0]
        v = self.V[c.a][0]
        if c.side < 0:
            depth = c.wall - (x - w)
            rate = -v
        else:
            depth = (x + w) - c.wall
            rate = v
        f = c.K * depth + c.B * rate
        f = f * ((depth > 0.0) & (f > 0.0)) if self.batch is not None else (
            f if (depth > 0.0 and f > 0.0) else 0.0)
        F[c.a][0] = F[c.a][0] + (f if c.side < 0 else -f)
        self.contact_force[ci] = f
        self.penetration[ci] = depth

    # ---------------------------------------------------------------- read-outs
    def state_values(self) -> list[Any]:
        """Every position then every velocity, body by body, axis by axis (a trace row)."""
        if self._state_values is not None:
            return self._state_values()
        row: list[Any] = []
        for xi in self.X:
            row.extend(xi)
        for vi in self.V:
            row.extend(vi)
        return row

    def step_values(self) -> list[Any]:
        """Contact forces, penetrations, rendered and human force, then each endpoint's
        energy sum_axes (E_out - E_in): what one step produced (a trace row)."""
        if self._step_values is not None:
            return self._step_values()
        row: list[Any] = list(self.contact_force)
        row.extend(self.penetration)
        row.extend(self.rendered)
        row.extend(self.human)
        for ep in self.endpoints:
            e = ep.E_out[0] - ep.E_in[0]
            for a in range(1, self.dof):
                e = e + (ep.E_out[a] - ep.E_in[a])
            row.append(e)
        return row

    def set_link_gain(self, remote: int, gain: float) -> None:
        """Scale the coupling forces that links to `remote` apply to bodies at this site.

        The watchdog fades a silent peer's links to 0 (and back to 1 when packets return) so
        that its proxy and object coupling let go without a force step. The waves are still
        computed and sent; 1.0 leaves every result bit-identical.
        """
        if not (isinstance(gain, int | float) and 0.0 <= gain <= 1.0):
            raise ConfigError(f"link gain must be in [0, 1], got {gain!r}")
        found = False
        for ep in self.endpoints:
            if ep.spec.remote == remote:
                ep.gain = float(gain)
                found = True
        if not found:
            raise ConfigError(f"peer {self.peer} has no link to peer {remote}")

    def resync_links(self, remote: int, step: int) -> None:
        """Relax every endpoint toward `remote` at the bodies' current positions.

        Why: after a peer restarts, the wave integrals and momenta at the two ends of its
        links are on different baselines (its own start from 0, ours carry the old totals),
        so the coupling would pull the copies together with a force step and, under
        `passive`, our spent energy budget would mute the link. Both ends call this at an
        agreed session `step`: x0 is re-based to the body's position, p, U/E accumulators,
        receive and passive state go to zero, and packets `remote` sent before `step` are
        ignored from now on. The position part of the coupling is then exactly 0, and under
        `hold` the damping part too (under `passive` the body's own velocity is damped
        until the remote's first re-based packet). Lists are zeroed in place (the
        compiled kernel holds them); x0 is a kernel literal, so the kernel is regenerated.
        """
        eps = [ep for ep in self.endpoints if ep.spec.remote == remote]
        if not eps:
            raise ConfigError(f"peer {self.peer} has no link to peer {remote}")
        zero = self._zero
        batched = self.batch is not None
        for ep in eps:
            x0: tuple[Any, ...] = tuple(x + 0.0 for x in self.X[ep.body])  # a copy (arrays too)
            ep.x0 = x0
            for lst in (ep.p, ep.F, ep.u_out, ep.U_out, ep.E_in, ep.E_out, ep.U_rel, ep.E_rel, ep.rate):
                for a in range(self.dof):
                    lst[a] = zero + 0.0
            # rebound every step by the kernel and by deliver: fresh lists are fine
            # hold: a pd end hears a remote moving with its body, so the damping term
            # B (v - u_in s) is 0 too until the remote's first re-based packet
            ep.u_pkt = [self.V[ep.body][a] / ep.s + 0.0 if ep.kind != "velocity" and not self.passive
                        else zero for a in range(self.dof)]
            ep.U_pkt = [zero] * self.dof
            ep.E_pkt = [zero] * self.dof
            ep.u_in = [zero] * self.dof
            ep.U_in = [zero] * self.dof
            ep.fresh = False if not batched else np.zeros(self.batch, bool)
            ep.steps_left = 0 if not batched else np.zeros(self.batch, np.int64)
        self._floor[remote] = int(step)
        if self.kernel == "compiled":
            self._kernel, self._state_values, self._step_values = compile_world(self)
            setattr(self, "step", self._kernel)  # noqa: B010
            setattr(self, "state_values", self._state_values)  # noqa: B010
            setattr(self, "step_values", self._step_values)  # noqa: B010

    def resync_floor(self, remote: int) -> int | None:
        """The step before which packets from `remote` are ignored (None: never resynced)."""
        return self._floor.get(remote)

    def shared_state(self) -> dict[str, tuple[tuple[float, ...], tuple[float, ...]]]:
        """What a rejoining peer adopts: (position, velocity) by role, floats.

        Roles are "object" (this site's object copy) and "user<j>" (our own device for j =
        this peer, our proxy of peer j's device otherwise). Float path only.
        """
        out: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {}
        for i, body in enumerate(self.spec.bodies):
            role = "object" if body.kind == "object" else f"user{body.owner}"
            out[role] = (tuple(float(v) for v in self.X[i]), tuple(float(v) for v in self.V[i]))
        return out

    def adopt(self, state: dict[str, tuple[tuple[float, ...], tuple[float, ...]]],
              device: bool = False) -> list[str]:
        """Move our object copy and proxies to a running peer's `shared_state`, in place.

        Our own device moves only with `device=True`: a physical device is the user's hand
        and cannot be moved (the links then hold the offset to the other copies); a
        simulated one (the live runs' constant-force model) may start where the others'
        proxies of it are. A role the state lacks is left alone. Returns the names of the
        bodies moved. Call `resync_links` afterwards: the baselines must be re-based at
        the new positions.
        """
        moved: list[str] = []
        for i, body in enumerate(self.spec.bodies):
            if body.kind == "device" and not device:
                continue
            role = "object" if body.kind == "object" else f"user{body.owner}"
            got = state.get(role)
            if got is None:
                continue
            x, v = got
            if len(x) != self.dof or len(v) != self.dof or not all(
                    math.isfinite(c) for c in (*x, *v)):
                raise ConfigError(f"state for {role} must be {self.dof} finite values")
            for a in range(self.dof):
                self.X[i][a] = self._zero + float(x[a])
                self.V[i][a] = self._zero + float(v[a])
            moved.append(body.name)
        return moved

    def link_gain(self, remote: int) -> float:
        """The current gain of the links to `remote` (see `set_link_gain`)."""
        for ep in self.endpoints:
            if ep.spec.remote == remote:
                return ep.gain
        raise ConfigError(f"peer {self.peer} has no link to peer {remote}")

    def link_energy_parts(self) -> dict[str, Any]:
        """Per link: this site's endpoint energy sum_axes (E_out - E_in) (J)."""
        parts: dict[str, Any] = {}
        for ep in self.endpoints:
            e = ep.E_out[0] - ep.E_in[0]
            for a in range(1, self.dof):
                e = e + (ep.E_out[a] - ep.E_in[a])
            parts[ep.spec.link] = e
        return parts

    def kinetic_energy(self) -> Any:
        ke: Any = self._zero
        for i, vi in enumerate(self.V):
            for a in range(self.dof):
                ke = ke + 0.5 * self.mass[i] * vi[a] * vi[a]
        return ke

    def has_non_finite(self) -> bool:
        for rows in (self.X, self.V):
            for row in rows:
                for val in row:
                    if not np.all(np.isfinite(val)):
                        return True
        return False
