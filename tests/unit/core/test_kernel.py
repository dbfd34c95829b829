"""The compiled step kernel must be bit-identical to the generic `PeerWorld.step`.

Equality is `np.array_equal(..., equal_nan=True)` on every trace column: for non-zero
numbers `==` means the same bits; only the sign of a zero and a NaN's payload may differ.
"""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wavepeer.core.kernel import kernel_source
from wavepeer.core.params import ControlParams, PhysicalParams, WaveLinkParams
from wavepeer.core.samples import ChannelSample, WaveSample
from wavepeer.core.scenes import build_worlds, human_force
from wavepeer.core.world import PeerWorld
from wavepeer.errors import ConfigError, StabilityError
from wavepeer.sim.runner import constant_links, run_batch, run_single


@dataclass(frozen=True)
class Case:
    scheme: str
    scenario: str
    dof: int
    n_peers: int
    device_link: str
    reconstruction: str
    packet_rate_hz: int
    delay_ms: int
    walls: bool

    def control(self) -> ControlParams:
        return ControlParams(scheme=self.scheme, scenario=self.scenario, dof=self.dof,  # type: ignore[arg-type]
                             n_peers=self.n_peers, device_link=self.device_link,  # type: ignore[arg-type]
                             reconstruction=self.reconstruction,  # type: ignore[arg-type]
                             packet_rate_hz=self.packet_rate_hz)

    def phys(self) -> PhysicalParams:
        return PhysicalParams(walls=(-0.05, 0.05)) if self.walls else PhysicalParams()


def _matrix() -> list[Case]:
    cases = []
    for scheme, scenario, dof, n, link, rec, rate, delay, walls in itertools.product(
        ("proposed", "reference"), ("cooperative", "contact"), (1, 2, 3), (2, 3, 4),
        ("observer", "bilateral", "velocity"), ("hold", "passive"), (128, 1000), (0, 10, 200),
        (False, True),
    ):
        if scheme == "reference" and (scenario == "contact" or link != "observer"):
            continue  # the reference scheme has no proxies: no contact, no device link
        if scenario == "contact" and walls:
            continue  # walls constrain the cube, which the contact scene has none of
        case = Case(scheme, scenario, dof, n, link, rec, rate, delay, walls)
        try:
            build_worlds(case.control(), case.phys())
        except StabilityError:
            continue  # refused before any world (or kernel) exists
        cases.append(case)
    return cases


MATRIX = _matrix()
# A fixed sample that still takes every value of every factor (checked below).
SAMPLE = random.Random(20240601).sample(MATRIX, 48)


def _assert_runs_identical(case: Case, steps: int) -> None:
    control = case.control()
    duration = steps / control.control_rate_hz
    outs = [run_single(control, case.phys(), duration, constant_links(control, case.delay_ms * 1_000_000),
                       kernel=k) for k in ("generic", "auto")]
    gen, comp = outs
    for part in ("state", "per_step"):
        a, b = getattr(gen.traces, part), getattr(comp.traces, part)
        assert a.keys() == b.keys()
        for col in a:
            assert np.array_equal(a[col], b[col], equal_nan=True), (case, col)
    assert gen.clamp_steps == comp.clamp_steps
    assert gen.packets == comp.packets
    assert gen.stale_ignored == comp.stale_ignored
    assert gen.non_finite == comp.non_finite


def test_sample_covers_every_factor_value() -> None:
    for field in Case.__dataclass_fields__:
        assert {getattr(c, field) for c in SAMPLE} == {getattr(c, field) for c in MATRIX}, field


@pytest.mark.parametrize("case", SAMPLE, ids=str)
def test_compiled_matches_generic_traces(case: Case) -> None:
    _assert_runs_identical(case, 400)


@pytest.mark.slow
@pytest.mark.parametrize("case", MATRIX, ids=str)
def test_compiled_matches_generic_full_matrix(case: Case) -> None:
    _assert_runs_identical(case, 600)


def test_unstable_runs_stay_identical_through_overflow() -> None:
    """A diverging run (inf, then NaN) must diverge the same way in both kernels."""
    # dt * B_T / m_HD = 1000 >> 2: the proxy links blow up within 0.5 s
    phys = PhysicalParams(proxy_link=WaveLinkParams(b=1e6, K_T=2000.0, B_T=1e5))
    control = ControlParams(dof=3, scenario="contact", packet_rate_hz=1000, device_link="bilateral")
    gen, comp = (run_single(control, phys, 0.5, constant_links(control, 3_000_000), kernel=k)
                 for k in ("generic", "auto"))
    assert gen.non_finite and comp.non_finite
    for col in gen.traces.state:
        assert np.array_equal(gen.traces.state[col], comp.traces.state[col], equal_nan=True), col
    for col in gen.traces.per_step:
        assert np.array_equal(gen.traces.per_step[col], comp.traces.per_step[col], equal_nan=True), col


# --------------------------------------------------------------------------- whole state


def _snapshot(w: PeerWorld) -> list[Any]:
    """Everything the generic step reads or writes, in a comparable form."""
    snap: list[Any] = [w.X, w.V, w.F, w.contact_force, w.penetration, w.rendered, w.human,
                       w.clamp_steps, w.steps_done, w._next_k, w._next_packet,
                       dict(w._seq)]
    for ep in w.endpoints:
        snap.append([getattr(ep, name) for name in (
            "p", "F", "u_in", "U_in", "u_out", "U_out", "E_in", "E_out", "u_pkt", "U_pkt", "E_pkt",
            "fresh", "last_seq", "U_rel", "E_rel", "rate", "steps_left", "seq_out")])
    return snap


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return type(a) is type(b) and bool(a == b)


CONTROLS = [
    ControlParams(dof=1),
    ControlParams(dof=3, reconstruction="passive", packet_rate_hz=1000),
    ControlParams(dof=2, n_peers=3, device_link="bilateral", reconstruction="passive"),
    ControlParams(dof=1, scenario="contact", device_link="velocity"),
    ControlParams(dof=3, scenario="contact", n_peers=3),
    ControlParams(dof=2, scheme="reference"),
    ControlParams(dof=3, n_peers=3, device_link="bilateral"),
]

number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=-5.0, max_value=5.0),
    st.integers(min_value=-10, max_value=10),
)


@st.composite
def scripts(draw: st.DrawFn) -> tuple[int, list[Any]]:
    ci = draw(st.integers(0, len(CONTROLS) - 1))
    control = CONTROLS[ci]
    d = control.dof
    ops: list[Any] = []
    n = 0
    nb = len(build_worlds(control)[0].bodies)
    # positions on a coarse grid: exact ties of penetration depths, coincident tips, walls
    grid = st.sampled_from([-0.06, -0.025, -0.02, -0.015, -0.005, 0.0, 0.005, 0.015, 0.02, 0.025, 0.06])
    for _ in range(draw(st.integers(1, 40))):
        kind = draw(st.integers(0, 4))
        if kind == 0:
            ops.append(("place", [[draw(grid) for _ in range(d)] for _ in range(nb)],
                        [[draw(st.sampled_from([-1.0, 0.0, 0.5])) for _ in range(d)] for _ in range(nb)]))
        elif kind < 3:
            sender = draw(st.integers(1, control.n_peers + 1))
            chans = tuple(
                ChannelSample(ch, tuple(draw(number) for _ in range(d + extra)),
                              tuple(draw(number) for _ in range(d + extra)),
                              tuple(draw(number) for _ in range(d + extra)))
                for ch in draw(st.lists(st.integers(0, 3), max_size=3))
                for extra in [draw(st.integers(0, 1))]
            )
            ops.append(("deliver", WaveSample(sender, 1, draw(st.integers(-2, 30)), n, chans)))
        else:
            human = tuple(draw(number) for _ in range(d + draw(st.integers(0, 1))))
            ops.append(("step", n, human))
            n += draw(st.integers(1, 12))
    return ci, ops


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scripts())
def test_compiled_accepts_what_generic_accepts(script: tuple[int, list[Any]]) -> None:
    """Arbitrary packets (stale, duplicate, NaN, ints, extra axes), human forces and body
    placements, at arbitrary step gaps: same outgoing WaveSamples, same whole state, same
    exceptions."""
    ci, ops = script
    spec = build_worlds(CONTROLS[ci])[0]
    gen = PeerWorld(spec, kernel="generic")
    comp = PeerWorld(spec, kernel="compiled")
    assert gen.kernel == "generic" and comp.kernel == "compiled"
    for op in ops:
        if op[0] == "place":  # in place, as the kernel holds these lists
            for w in (gen, comp):
                for i in range(len(w.X)):
                    w.X[i][:] = op[1][i]
                    w.V[i][:] = op[2][i]
            continue
        results = []
        for w in (gen, comp):
            try:
                results.append(("ok", w.deliver(op[1]) if op[0] == "deliver" else w.step(op[1], op[2])))
            except Exception as exc:  # both must fail alike, and then the run is over
                results.append(("raised", type(exc)))
        assert results[0][0] == results[1][0], results
        if results[0][0] == "raised":
            assert results[0][1] is results[1][1]
            return
        assert _same(results[0][1], results[1][1])
        assert _same(_snapshot(gen), _snapshot(comp))
        assert _same(gen.state_values(), comp.state_values())
        assert _same(gen.step_values(), comp.step_values())


# --------------------------------------------------------------------------- wiring


def test_kernel_option_is_validated_and_chosen() -> None:
    spec = build_worlds(ControlParams())[0]
    assert PeerWorld(spec).kernel == "compiled"
    assert PeerWorld(spec, batch=4).kernel == "generic"
    with pytest.raises(ConfigError, match="kernel"):
        PeerWorld(spec, kernel="fast")
    with pytest.raises(ConfigError, match="float path"):
        PeerWorld(spec, batch=4, kernel="compiled")
    with pytest.raises(ConfigError, match="kernel"):
        run_single(ControlParams(), PhysicalParams(), 0.01, constant_links(ControlParams(), 0), kernel="x")


def test_unbound_step_call_uses_the_same_kernel() -> None:
    control = ControlParams(dof=2)
    spec = build_worlds(control)[0]
    a, b = PeerWorld(spec), PeerWorld(spec, kernel="generic")
    h = human_force(control, PhysicalParams(), 1)
    for n in range(50):
        assert PeerWorld.step(a, n, h) == b.step(n, h)
    assert PeerWorld.state_values(a) == b.state_values()
    assert PeerWorld.step_values(a) == b.step_values()


def test_generic_path_keeps_the_containers_the_kernel_binds() -> None:
    """The compiled kernel holds the in-place containers; nothing may rebind them."""
    control = ControlParams(dof=3, reconstruction="passive", packet_rate_hz=1000)
    specs = build_worlds(control)
    w = PeerWorld(specs[0], kernel="generic")
    other = PeerWorld(specs[1], kernel="generic")

    def ids() -> list[int]:
        held = [w.X, w.V, *w.X, *w.V, w.contact_force, w.penetration, w.rendered, w._seq]
        for ep in w.endpoints:
            held += [ep.p, ep.F, ep.u_out, ep.U_out, ep.E_in, ep.E_out, ep.U_rel, ep.E_rel, ep.rate]
        return [id(x) for x in held]

    before = ids()
    h = human_force(control, PhysicalParams(), 1)
    for n in range(20):
        for sample in other.step(n, (0.0, 0.0, 0.0)):
            w.deliver(sample)
        w.step(n, h)
    assert ids() == before


def test_generated_source_is_specialised() -> None:
    """No loops over the spec and no attribute lookups on parameters in the step."""
    w = PeerWorld(build_worlds(ControlParams(dof=3, n_peers=3))[0])
    src = kernel_source(w)
    body = "\n".join(line.split("#")[0] for line in src[src.index("def step("):src.index("def state_values")]
                     .splitlines())
    assert "for " not in body
    for attr in (".spec", ".mass", ".damp", ".K", ".B", ".den", "ops."):
        assert attr not in body, attr
    assert "0.001" in body  # dt folded as an exact literal


def test_batch_runs_still_match_single_runs() -> None:
    """The batch path (generic) and the float path (compiled) agree bit for bit."""
    control = ControlParams(dof=2)
    delays = [0, 10_000_000, 40_000_000]
    batch = run_batch(control, PhysicalParams(), 0.3, delays)
    for k, delay in enumerate(delays):
        single = run_single(control, PhysicalParams(), 0.3, constant_links(control, delay))
        for col, arr in single.traces.state.items():
            ref = batch.traces.state[col]
            assert np.array_equal(arr, ref[:, k] if ref.ndim == 2 else ref), col
        for col, arr in single.traces.per_step.items():
            assert np.array_equal(arr, batch.traces.per_step[col][:, k]), col


@pytest.mark.parametrize("dof", [2, 3])
def test_cube_contact_ties_pick_the_same_axis(dof: int) -> None:
    """Equal penetrations on two or three axes: both kernels push along the lowest axis."""
    control = ControlParams(dof=dof, scheme="reference")
    spec = build_worlds(control)[0]
    tip, cube = 0, spec.body_index("O1")
    placements = {p[:dof] for p in itertools.permutations((0.015, 0.015, 0.0))}
    placements |= {(0.015,) * dof, (-0.015,) * dof, (0.015, -0.015, 0.015)[:dof]}
    for place in sorted(placements):
        worlds = [PeerWorld(spec, kernel=k) for k in ("generic", "compiled")]
        for w in worlds:
            w.X[tip][:] = place
            w.X[cube][:] = [0.0] * dof
            w.step(0, (0.0,) * dof)
        gen, comp = worlds
        assert gen.contact_force[0] > 0.0
        assert _same(_snapshot(gen), _snapshot(comp)), place


def test_link_gain_fades_coupling_identically_in_both_kernels() -> None:
    """The watchdog's fade: a gain below 1 scales the felt coupling, the same in both paths."""
    spec = build_worlds(ControlParams())[1]
    runs = []
    for kernel in ("generic", "compiled"):
        w = PeerWorld(spec, kernel=kernel)
        for n in range(200):
            if n == 50:
                w.set_link_gain(1, 0.25)
            w.step(n, (0.0,))
            w.X[0][0] += 1e-5  # push the device so the proxy link has work to do
        runs.append((list(w.X[2]), list(w.V[2]), w.link_gain(1)))
    assert runs[0] == runs[1]
    assert runs[0][2] == 0.25
    with pytest.raises(ConfigError):
        PeerWorld(spec).set_link_gain(1, 1.5)
    with pytest.raises(ConfigError):
        PeerWorld(spec).set_link_gain(7, 0.5)
