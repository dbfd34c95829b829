"""Scene builders: the paper's two schemes and two experiments, for N peers and 1-3 DOF.

`build_worlds` returns one `WorldSpec` per peer. Every site builds the same scene from
the same parameters, so the initial conditions are common knowledge (physics.md).
"""

from __future__ import annotations

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.core.samples import CH_OBJECT, CH_PROXY_OF_RECEIVER, CH_PROXY_OF_SENDER
from wavepeer.core.world import (
    BodySpec,
    ContactKind,
    ContactSpec,
    EndpointKind,
    EndpointSpec,
    WorldSpec,
)
from wavepeer.errors import ConfigError, StabilityError

_DEVICE_ENDPOINT: dict[str, EndpointKind] = {
    "observer": "observer",
    "bilateral": "pd",
    "velocity": "velocity",
}

# Stability margin of an object copy under the explicit integrator: dt * c / m, with c the
# total damping its object links present (each acts like B_T*b / (b + B_T + K_T*dt)) and m
# its mass m_O/N. The largest margin that still runs depends on how often fresh waves
# arrive (a zero-order hold filters the fast loop). Measured with this simulator by
# bisecting m_O at zero delay (benchmarks/stability_bound.py), then rounded to what the
# N-peer runs confirm: with 128 Hz packets N = 11 runs and N = 12 diverges (margin 1.75 vs
# 1.90); with packets every step N = 2 runs and N = 3 diverges (0.32 vs 0.48).
# Keys: packet interval in control steps (ceil(f_ctrl/f_pkt)); larger intervals use the last.
MAX_COPY_MARGIN: dict[int, float] = {1: 0.40, 2: 0.99, 3: 1.30, 4: 1.30, 5: 1.80}


def max_copy_margin(packet_interval_steps: int) -> float:
    keys = sorted(MAX_COPY_MARGIN)
    for k in keys:
        if packet_interval_steps <= k:
            return MAX_COPY_MARGIN[k]
    return MAX_COPY_MARGIN[keys[-1]]


def object_edges(control: ControlParams) -> list[tuple[int, int]]:
    """Unordered object-link pairs of the topology (peers are 1..N)."""
    n = control.n_peers
    peers = range(1, n + 1)
    if control.topology == "mesh":
        return [(i, j) for i in peers for j in peers if i < j]
    if control.topology == "star":
        return [(1, j) for j in peers if j > 1]
    if n == 2:
        return [(1, 2)]
    return sorted({(min(i, i % n + 1), max(i, i % n + 1)) for i in peers})


def object_link_scale(control: ControlParams) -> dict[tuple[int, int], float]:
    """Average-position coordination: divide each object link's b, K_T, B_T by the degree.

    For the full mesh that is N - 1, so N = 2 stays the paper and every copy keeps the
    two-peer total coupling.
    """
    edges = object_edges(control)
    degree: dict[int, int] = {}
    for i, j in edges:
        degree[i] = degree.get(i, 0) + 1
        degree[j] = degree.get(j, 0) + 1
    return {(i, j): float(max(degree[i], degree[j])) for i, j in edges}


def copy_margin(control: ControlParams, phys: PhysicalParams) -> float:
    """Largest dt * c_links / m over the object copies (see MAX_COPY_MARGIN)."""
    if control.scenario != "cooperative":
        return 0.0
    dt = control.dt
    total: dict[int, float] = {}
    for (i, j), scale in object_link_scale(control).items():
        link = phys.object_link.scaled(scale)
        c = link.B_T * link.b / (link.b + link.B_T + link.K_T * dt)
        total[i] = total.get(i, 0.0) + c
        total[j] = total.get(j, 0.0) + c
    m = phys.m_O / control.n_peers
    return max(total.values()) * dt / m


def check_stability(control: ControlParams, phys: PhysicalParams) -> None:
    """Refuse configurations beyond the measured stability bound of the explicit integrator."""
    margin = copy_margin(control, phys)
    bound = max_copy_margin(control.packet_interval_steps)
    if margin > bound:
        raise StabilityError(
            f"n_peers={control.n_peers}, m_O={phys.m_O} kg at {control.control_rate_hz} Hz control / "
            f"{control.packet_rate_hz} Hz packets is beyond the measured stability bound: object copies "
            f"of {phys.m_O / control.n_peers:.4g} kg give dt*c/m = {margin:.3f} > {bound} (with the "
            "paper's parameters N = 11 is the most peers at 128 Hz packets, N = 2 with a packet every "
            "step); raise the control rate or m_O, or lower n_peers or the object-link gains"
        )


def initial_device_position(control: ControlParams, phys: PhysicalParams, peer: int) -> float:
    """x of device `peer` at t = 0 (other axes 0)."""
    r = phys.tip_radius(control.dof)
    if control.scenario == "cooperative":
        reach = phys.cube_half_width + r
        return -reach if peer == 1 else reach
    # contact: D_1 on the left, the others in a chain to its right, all just touching
    return -r if peer == 1 else r + 2.0 * r * (peer - 2)


def build_worlds(control: ControlParams, phys: PhysicalParams | None = None) -> list[WorldSpec]:
    """One world spec per peer (index 0 is peer 1)."""
    phys = phys if phys is not None else PhysicalParams()
    check_stability(control, phys)
    n = control.n_peers
    d = control.dof
    peers = list(range(1, n + 1))
    r = phys.tip_radius(d)

    if phys.push_axis >= d:
        raise ConfigError(f"push_axis={phys.push_axis} needs dof > {phys.push_axis}, got dof={d}")
    if phys.walls is not None and phys.push_axis != 0:
        raise ConfigError("enclosure walls are along x: use push_axis=0 with walls")

    def pos(x: float) -> tuple[float, ...]:
        v = [0.0] * d
        v[phys.push_axis] = x
        return tuple(v)

    edges = object_edges(control) if control.scenario == "cooperative" else []
    scales = object_link_scale(control) if edges else {}
    worlds: list[WorldSpec] = []
    for i in peers:
        dev_i = phys.device_of(i)
        bodies: list[BodySpec] = [
            BodySpec(f"D{i}", "device", i, dev_i.mass, dev_i.damping,
                     pos(initial_device_position(control, phys, i)), radius=r)
        ]
        cube = -1
        if control.scenario == "cooperative":
            cube = len(bodies)
            bodies.append(BodySpec(f"O{i}", "object", i, phys.m_O / n, phys.b_O, pos(0.0),
                                   half_width=phys.cube_half_width))
        proxies: dict[int, int] = {}
        if control.scheme == "proposed":
            for j in peers:
                if j == i:
                    continue
                dev_j = phys.device_of(j)
                proxies[j] = len(bodies)
                bodies.append(BodySpec(f"RDP{j}{i}" if n < 10 else f"RDP{j}_{i}", "proxy", j,
                                       dev_j.mass, dev_j.damping,
                                       pos(initial_device_position(control, phys, j)), radius=r))
        contacts: list[ContactSpec] = []
        tips = [0, *proxies.values()]
        if cube >= 0:
            for t in tips:
                contacts.append(ContactSpec(f"{bodies[t].name}-{bodies[cube].name}", "tip_cube", t, cube,
                                            phys.contact.K, phys.contact.B))
            if phys.walls is not None:
                lo, hi = phys.walls
                contacts.append(ContactSpec(f"{bodies[cube].name}-wallL", "cube_wall", cube, -1,
                                            phys.contact.K, phys.contact.B, wall=lo, side=-1))
                contacts.append(ContactSpec(f"{bodies[cube].name}-wallR", "cube_wall", cube, -1,
                                            phys.contact.K, phys.contact.B, wall=hi, side=1))
        uc = phys.user_contact_params()
        for ia, ta in enumerate(tips):
            for tb in tips[ia + 1:]:
                a, b = ta, tb
                kind: ContactKind
                if d == 1:
                    xa, xb = bodies[a].x0[0], bodies[b].x0[0]
                    if xb < xa or (xb == xa and bodies[b].owner < bodies[a].owner):
                        a, b = b, a
                    kind = "points"
                else:
                    kind = "spheres"
                contacts.append(ContactSpec(f"{bodies[a].name}-{bodies[b].name}", kind, a, b, uc.K, uc.B))
        endpoints: list[EndpointSpec] = []
        for (p, q) in edges:
            if i not in (p, q):
                continue
            j = q if i == p else p
            params = phys.object_link.scaled(scales[(p, q)]) if scales[(p, q)] != 1.0 else phys.object_link
            endpoints.append(EndpointSpec(f"O{i}~{j}", f"O{p}-{q}", cube, j, CH_OBJECT, CH_OBJECT, "pd",
                                          params))
        if control.scheme == "proposed":
            for j in peers:
                if j == i:
                    continue
                endpoints.append(EndpointSpec(f"D{i}~{j}", f"P{i}>{j}", 0, j, CH_PROXY_OF_SENDER,
                                              CH_PROXY_OF_RECEIVER, _DEVICE_ENDPOINT[control.device_link],
                                              phys.proxy_link))
                endpoints.append(EndpointSpec(f"RDP{j}{i}~{j}", f"P{j}>{i}", proxies[j], j,
                                              CH_PROXY_OF_RECEIVER, CH_PROXY_OF_SENDER, "pd",
                                              phys.proxy_link))
        worlds.append(WorldSpec(i, control, tuple(bodies), tuple(contacts), tuple(endpoints), 0,
                                phys.force_limit))
    return worlds


def human_force(control: ControlParams, phys: PhysicalParams, peer: int) -> tuple[float, ...]:
    """The experiments' constant human force: F_h1 along +x, nothing for the others."""
    v = [0.0] * control.dof
    v[phys.push_axis] = phys.human_force if peer == 1 else 0.0
    return tuple(v)
