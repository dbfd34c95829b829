"""Lockstep virtual-time runs of N peer worlds: deterministic, faster than real time.

`run_single` steps Python-float worlds (the same `PeerWorld.step` the real-time thread
calls) through any `SimLink`; `run_batch` steps numpy-array worlds holding one run per
element for many constant delays at once (sweeps). Both give bit-identical numbers.
"""

from __future__ import annotations

import heapq
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wavepeer.core.params import ControlParams, PhysicalParams, latency_steps, packet_step
from wavepeer.core.samples import ChannelSample, WaveSample
from wavepeer.core.scenes import build_worlds, human_force
from wavepeer.core.world import PeerWorld, WorldSpec
from wavepeer.errors import ConfigError
from wavepeer.sim.links import ConstantDelayLink, SimLink

AXES = "xyz"


def n_steps(duration_s: float, control: ControlParams) -> int:
    """N = round(D / dt)."""
    if not duration_s > 0:
        raise ConfigError(f"duration must be > 0, got {duration_s!r}")
    return round(duration_s * control.control_rate_hz)


@dataclass
class Traces:
    """Recorded samples. State columns have N+1 rows (before each step, and the final state);
    per-step columns (forces, energies) have N rows."""

    dt: float
    state: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    per_step: dict[str, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def t(self) -> NDArray[np.float64]:
        return self.state["t_s"]

    def body_x(self, body: str, dof: int) -> NDArray[np.float64]:
        """(samples, dof) positions of one body (runs as a trailing axis in batches)."""
        return np.stack([self.state[f"{body}.{AXES[a]}_m"] for a in range(dof)], axis=1)


def _state_columns(spec: WorldSpec) -> list[str]:
    cols = []
    for body in spec.bodies:
        cols += [f"{body.name}.{AXES[a]}_m" for a in range(spec.dof)]
    for body in spec.bodies:
        cols += [f"{body.name}.v{AXES[a]}_m_s" for a in range(spec.dof)]
    return cols


def _step_columns(spec: WorldSpec) -> list[str]:
    cols = [f"{c.name}.force_N" for c in spec.contacts]
    cols += [f"{c.name}.depth_m" for c in spec.contacts]
    dev = spec.bodies[spec.device].name
    cols += [f"{dev}.rendered_{AXES[a]}_N" for a in range(spec.dof)]
    cols += [f"{dev}.human_{AXES[a]}_N" for a in range(spec.dof)]
    cols += [f"{e.name}.energy_J" for e in spec.endpoints]
    return cols


def _state_row(w: PeerWorld) -> list[Any]:
    return w.state_values()


def _step_row(w: PeerWorld) -> list[Any]:
    return w.step_values()


@dataclass
class RunOutput:
    """What a lockstep run produced: traces plus per-site and per-link counters."""

    control: ControlParams
    phys: PhysicalParams
    specs: list[WorldSpec]
    traces: Traces
    steps: int
    clamp_steps: dict[int, Any]
    packets: dict[str, int]
    stale_ignored: int
    non_finite: bool


def _link_energy_columns(specs: list[WorldSpec], traces: Traces) -> None:
    """Sum both endpoints of every link: link.energy_J (the passivity observer)."""
    links: dict[str, list[str]] = {}
    for spec in specs:
        for e in spec.endpoints:
            links.setdefault(e.link, []).append(f"{e.name}.energy_J")
    for link, cols in links.items():
        total = np.array(traces.per_step[cols[0]], dtype=np.float64)
        for c in cols[1:]:
            total += traces.per_step[c]
        traces.per_step[f"{link}.energy_J"] = total


def run_single(
    control: ControlParams,
    phys: PhysicalParams,
    duration_s: float,
    links: Mapping[tuple[int, int], SimLink],
    human: Mapping[int, Sequence[float]] | None = None,
    kernel: str = "auto",
) -> RunOutput:
    """One run on Python floats; `links[(i, j)]` carries packets from peer i to peer j.

    `kernel` picks `PeerWorld`'s step ("auto"/"compiled" or "generic"; bit-identical)."""
    specs = build_worlds(control, phys)
    worlds = [PeerWorld(s, kernel=kernel) for s in specs]
    N = n_steps(duration_s, control)
    forces = {s.peer: tuple(human[s.peer]) if human and s.peer in human else human_force(control, phys, s.peer)
              for s in specs}
    by_peer = {w.peer: w for w in worlds}
    for (i, j) in links:
        if i not in by_peer or j not in by_peer:
            raise ConfigError(f"link {i}->{j} names a peer outside 1..{control.n_peers}")
    inbox: dict[int, list[tuple[int, int, int, WaveSample]]] = {w.peer: [] for w in worlds}
    state_rows: list[list[list[Any]]] = [[] for _ in worlds]
    step_rows: list[list[list[Any]]] = [[] for _ in worlds]
    counter = 0
    sent = delivered = stale = 0
    for n in range(N):
        for wi, w in enumerate(worlds):
            box = inbox[w.peer]
            while box and box[0][0] <= n:
                _, _, _, sample = heapq.heappop(box)
                delivered += 1
                if not w.deliver(sample):
                    stale += 1
            state_rows[wi].append(_state_row(w))
        for wi, w in enumerate(worlds):
            out = w.step(n, forces[w.peer])
            step_rows[wi].append(_step_row(w))
            for sample in out:
                link = links.get((sample.sender, sample.receiver))
                if link is None:
                    raise ConfigError(f"no simulated link {sample.sender}->{sample.receiver}")
                sent += 1
                for due, s in link.schedule(sample, n):
                    counter += 1
                    heapq.heappush(inbox[s.receiver], (due, s.seq, counter, s))
    for wi, w in enumerate(worlds):
        state_rows[wi].append(_state_row(w))
    traces = Traces(control.dt)
    traces.state["t_s"] = np.arange(N + 1, dtype=np.float64) * np.float64(control.dt)
    for wi, spec in enumerate(specs):
        sarr = np.asarray(state_rows[wi], dtype=np.float64)
        for k, col in enumerate(_state_columns(spec)):
            traces.state[col] = sarr[:, k]
        parr = np.asarray(step_rows[wi], dtype=np.float64).reshape(N, -1)
        for k, col in enumerate(_step_columns(spec)):
            traces.per_step[col] = parr[:, k]
    _link_energy_columns(specs, traces)
    non_finite = any(w.has_non_finite() for w in worlds)
    return RunOutput(control, phys, specs, traces, N,
                     {w.peer: w.clamp_steps for w in worlds},
                     {"sent": sent, "delivered": delivered}, stale, non_finite)


def constant_links(control: ControlParams, delay_ns: int | Mapping[tuple[int, int], int]) -> dict[
        tuple[int, int], SimLink]:
    """Constant one-way delay links for every ordered peer pair."""
    links: dict[tuple[int, int], SimLink] = {}
    for i in range(1, control.n_peers + 1):
        for j in range(1, control.n_peers + 1):
            if i == j:
                continue
            d = delay_ns if isinstance(delay_ns, int) else delay_ns.get((i, j), 0)
            links[(i, j)] = ConstantDelayLink(d, control.dt_ns)
    return links


# ------------------------------------------------------------------------- batched runs


class _BatchHistory:
    """Every packet one directed pair sent, as arrays over runs, for gathering by delay."""

    def __init__(self, latency: NDArray[np.int64], max_packets: int) -> None:
        self.latency = latency
        self.steps = np.zeros(max_packets, np.int64)
        self.count = 0
        self.template: WaveSample | None = None
        self.values: NDArray[np.float64] | None = None  # (packet, field, run)
        self.current = np.full(latency.shape, -1, np.int64)
        self.runs = np.arange(latency.shape[0])
        self.max_packets = max_packets

    def append(self, n: int, sample: WaveSample) -> None:
        flat = [v for ch in sample.channels for part in (ch.u, ch.U, ch.E) for v in part]
        if self.values is None:
            self.template = sample
            self.values = np.zeros((self.max_packets, len(flat), self.latency.shape[0]))
        self.values[self.count] = flat
        self.steps[self.count] = n
        self.count += 1

    def due(self, n: int) -> WaveSample | None:
        """The newest packet due at step n for each run, or None when nothing changed."""
        if self.count == 0 or self.values is None or self.template is None:
            return None
        idx = np.searchsorted(self.steps[: self.count], n - self.latency, side="right") - 1
        if np.array_equal(idx, self.current):
            return None
        self.current = idx
        got = idx >= 0
        rows = self.values[np.where(got, idx, 0), :, self.runs]  # (run, field)
        rows = np.where(got[:, None], rows, 0.0).T  # (field, run)
        chans = []
        k = 0
        for ch in self.template.channels:
            d = len(ch.u)
            u = tuple(rows[k + a] for a in range(d))
            U = tuple(rows[k + d + a] for a in range(d))
            E = tuple(rows[k + 2 * d + a] for a in range(d))
            k += 3 * d
            chans.append(ChannelSample(ch.channel, u, U, E))
        t = self.template
        return WaveSample(t.sender, t.receiver, idx, n, tuple(chans))  # type: ignore[arg-type]


@dataclass
class BatchOutput:
    control: ControlParams
    phys: PhysicalParams
    specs: list[WorldSpec]
    delays_ns: NDArray[np.int64]
    traces: Traces
    steps: int
    clamp_steps: dict[int, NDArray[np.int64]]
    non_finite: NDArray[np.bool_]


def run_batch(
    control: ControlParams,
    phys: PhysicalParams,
    duration_s: float,
    delays_ns: Sequence[int],
) -> BatchOutput:
    """Many runs that differ only in their constant one-way delay, stepped together."""
    delays = np.asarray(delays_ns, dtype=np.int64)
    B = int(delays.shape[0])
    if B == 0:
        raise ConfigError("run_batch needs at least one delay")
    specs = build_worlds(control, phys)
    worlds = [PeerWorld(s, batch=B) for s in specs]
    N = n_steps(duration_s, control)
    lat = np.asarray([latency_steps(int(d), control.dt_ns) for d in delays], dtype=np.int64)
    max_packets = len(packet_steps_until(N, control)) + 1
    hist = {(i, j): _BatchHistory(lat, max_packets) for i in range(1, control.n_peers + 1)
            for j in range(1, control.n_peers + 1) if i != j}
    forces = {s.peer: human_force(control, phys, s.peer) for s in specs}
    state_rows: list[list[list[Any]]] = [[] for _ in worlds]
    step_rows: list[list[list[Any]]] = [[] for _ in worlds]
    for n in range(N):
        for wi, w in enumerate(worlds):
            for j in w.spec.remotes:
                sample = hist[(j, w.peer)].due(n)
                if sample is not None:
                    w.deliver(sample)
            state_rows[wi].append(_state_row(w))
        for wi, w in enumerate(worlds):
            out = w.step(n, forces[w.peer])
            step_rows[wi].append(_step_row(w))
            for sample in out:
                hist[(sample.sender, sample.receiver)].append(n, sample)
    for wi, w in enumerate(worlds):
        state_rows[wi].append(_state_row(w))
    traces = Traces(control.dt)
    traces.state["t_s"] = np.arange(N + 1, dtype=np.float64) * np.float64(control.dt)
    for wi, spec in enumerate(specs):
        sarr = np.asarray(state_rows[wi], dtype=np.float64)  # (N+1, cols, B): states are arrays
        for k, col in enumerate(_state_columns(spec)):
            traces.state[col] = sarr[:, k, :]
        cols = _step_columns(spec)
        parr = np.empty((N, len(cols), B))
        for n, row in enumerate(step_rows[wi]):
            for k, val in enumerate(row):
                parr[n, k, :] = val
        for k, col in enumerate(cols):
            traces.per_step[col] = parr[:, k, :]
    _link_energy_columns(specs, traces)
    non_finite = np.zeros(B, bool)
    for arr in traces.state.values():
        if arr.ndim == 2:
            non_finite |= ~np.all(np.isfinite(arr), axis=0)
    return BatchOutput(control, phys, specs, delays, traces, N,
                       {w.peer: np.asarray(w.clamp_steps) for w in worlds}, non_finite)


def packet_steps_until(N: int, control: ControlParams) -> list[int]:
    """All packet steps below N (for tests and plots)."""
    out = []
    k = 0
    while (s := packet_step(k, control.control_rate_hz, control.packet_rate_hz)) < N:
        out.append(s)
        k += 1
    return out
