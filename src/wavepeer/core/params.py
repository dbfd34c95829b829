"""Physical and control parameters, defaulting to the paper's values (Sec. 5).

Parameters are per link kind (object links, proxy links) and per body (each device its
own mass and damping) so that studies can vary them independently. Plain frozen
dataclasses: the core stays free of pydantic, which validates at the edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

from wavepeer.errors import ConfigError

Scheme = Literal["proposed", "reference"]
DeviceLink = Literal["observer", "bilateral", "velocity"]
Reconstruction = Literal["hold", "passive"]
Topology = Literal["mesh", "star", "ring"]
ScenarioName = Literal["cooperative", "contact"]

SCHEMES: tuple[Scheme, ...] = ("proposed", "reference")
DEVICE_LINKS: tuple[DeviceLink, ...] = ("observer", "bilateral", "velocity")
RECONSTRUCTIONS: tuple[Reconstruction, ...] = ("hold", "passive")
TOPOLOGIES: tuple[Topology, ...] = ("mesh", "star", "ring")
SCENARIOS: tuple[ScenarioName, ...] = ("cooperative", "contact")


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class WaveLinkParams:
    """Wave impedance b (Ns/m) and the PD gains K_T (N/m), B_T (Ns/m) of a wave link."""

    b: float = 50.0
    K_T: float = 2000.0
    B_T: float = 200.0

    def __post_init__(self) -> None:
        _positive("b", self.b)
        _non_negative("K_T", self.K_T)
        _non_negative("B_T", self.B_T)

    def scaled(self, divisor: float) -> WaveLinkParams:
        """The whole impedance divided (average-position coordination for N > 2)."""
        return WaveLinkParams(self.b / divisor, self.K_T / divisor, self.B_T / divisor)


@dataclass(frozen=True, slots=True)
class ContactParams:
    """Penalty contact stiffness K_VC (N/m) and damping B_VC (Ns/m)."""

    K: float = 4000.0
    B: float = 3.0

    def __post_init__(self) -> None:
        _non_negative("K_VC", self.K)
        _non_negative("B_VC", self.B)


@dataclass(frozen=True, slots=True)
class DeviceParams:
    """A haptic device's mass m_HD (kg) and damping b_HD (Ns/m); its proxies inherit them."""

    mass: float = 0.1
    damping: float = 0.0

    def __post_init__(self) -> None:
        _positive("m_HD", self.mass)
        _non_negative("b_HD", self.damping)


@dataclass(frozen=True, slots=True)
class PhysicalParams:
    """Everything physical about a scene. Defaults: the paper's Sec. 5."""

    m_O: float = 0.25
    b_O: float = 0.0
    cube_half_width: float = 0.02
    device: DeviceParams = field(default_factory=DeviceParams)
    # Per-peer overrides of the device: ((peer, DeviceParams), ...).
    devices: tuple[tuple[int, DeviceParams], ...] = ()
    object_link: WaveLinkParams = field(default_factory=WaveLinkParams)
    proxy_link: WaveLinkParams = field(default_factory=WaveLinkParams)
    contact: ContactParams = field(default_factory=ContactParams)
    # Contacts between users (device-proxy, proxy-proxy); None = same as `contact`.
    user_contact: ContactParams | None = None
    # Tip radius of devices and proxies (m); None = 0 in 1 DOF, 5 mm in 2-3 DOF.
    r_tip: float | None = None
    # Safety clamp on the force rendered to a device (Euclidean norm, N).
    force_limit: float = 9.0
    # Optional rigid enclosure along x: (left wall, right wall) positions in m.
    walls: tuple[float, float] | None = None
    human_force: float = 3.0  # F_h1 (N), along +push_axis
    # Axis (0 = x, 1 = y, 2 = z) along which the scene is laid out and pushed (< dof).
    push_axis: int = 0

    def __post_init__(self) -> None:
        _positive("m_O", self.m_O)
        _non_negative("b_O", self.b_O)
        _positive("cube_half_width", self.cube_half_width)
        _positive("force_limit", self.force_limit)
        if self.r_tip is not None:
            _non_negative("r_tip", self.r_tip)
        if not math.isfinite(self.human_force):
            raise ConfigError(f"human_force must be finite, got {self.human_force!r}")
        if self.push_axis not in (0, 1, 2):
            raise ConfigError(f"push_axis must be 0, 1 or 2, got {self.push_axis!r}")
        if self.walls is not None:
            lo, hi = self.walls
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ConfigError(f"walls must be (left, right) with left < right, got {self.walls!r}")

    def device_of(self, peer: int) -> DeviceParams:
        for p, d in self.devices:
            if p == peer:
                return d
        return self.device

    def tip_radius(self, dof: int) -> float:
        if self.r_tip is not None:
            return self.r_tip
        return 0.0 if dof == 1 else 0.005

    def user_contact_params(self) -> ContactParams:
        return self.user_contact if self.user_contact is not None else self.contact

    def with_value(self, name: str, value: float) -> PhysicalParams:
        """A copy with one parameter changed, by the names people use (for sweeps).

        `b`, `K_T`, `B_T` set both link kinds; `object_b`, `proxy_K_T`, ... one kind;
        `K_VC`, `B_VC` the contacts; `m_HD`, `b_HD` the default device.
        """
        if name in ("b", "K_T", "B_T"):
            return replace(self, object_link=_set_link(self.object_link, name, value),
                           proxy_link=_set_link(self.proxy_link, name, value))
        for kind in ("object", "proxy"):
            prefix = kind + "_"
            if name.startswith(prefix) and name[len(prefix):] in ("b", "K_T", "B_T"):
                field_name = name[len(prefix):]
                if kind == "object":
                    return replace(self, object_link=_set_link(self.object_link, field_name, value))
                return replace(self, proxy_link=_set_link(self.proxy_link, field_name, value))
        if name == "K_VC":
            return replace(self, contact=replace(self.contact, K=value))
        if name == "B_VC":
            return replace(self, contact=replace(self.contact, B=value))
        if name == "m_HD":
            return replace(self, device=replace(self.device, mass=value))
        if name == "b_HD":
            return replace(self, device=replace(self.device, damping=value))
        if name == "m_O":
            return replace(self, m_O=value)
        if name == "b_O":
            return replace(self, b_O=value)
        if name == "cube_half_width":
            return replace(self, cube_half_width=value)
        if name == "r_tip":
            return replace(self, r_tip=value)
        if name == "force_limit":
            return replace(self, force_limit=value)
        if name == "human_force":
            return replace(self, human_force=value)
        raise ConfigError(f"unknown parameter {name!r}; known: {', '.join(sorted(PARAM_NAMES))}")


def _set_link(link: WaveLinkParams, name: str, value: float) -> WaveLinkParams:
    if name == "b":
        return replace(link, b=value)
    if name == "K_T":
        return replace(link, K_T=value)
    return replace(link, B_T=value)


PARAM_NAMES = frozenset(
    {"b", "K_T", "B_T", "K_VC", "B_VC", "m_HD", "b_HD", "m_O", "b_O", "cube_half_width", "r_tip",
     "force_limit", "human_force"}
    | {f"{k}_{f}" for k in ("object", "proxy") for f in ("b", "K_T", "B_T")}
)


@dataclass(frozen=True, slots=True)
class ControlParams:
    """How the scene is controlled and sampled: scheme, sizes, rates, options."""

    scheme: Scheme = "proposed"
    scenario: ScenarioName = "cooperative"
    n_peers: int = 2
    dof: int = 1
    device_link: DeviceLink = "observer"
    reconstruction: Reconstruction = "hold"
    topology: Topology = "mesh"
    control_rate_hz: int = 1000
    packet_rate_hz: int = 128

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ConfigError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if self.scenario not in SCENARIOS:
            raise ConfigError(f"scenario must be one of {SCENARIOS}, got {self.scenario!r}")
        if self.device_link not in DEVICE_LINKS:
            raise ConfigError(f"device_link must be one of {DEVICE_LINKS}, got {self.device_link!r}")
        if self.reconstruction not in RECONSTRUCTIONS:
            raise ConfigError(
                f"reconstruction must be one of {RECONSTRUCTIONS}, got {self.reconstruction!r}"
            )
        if self.topology not in TOPOLOGIES:
            raise ConfigError(f"topology must be one of {TOPOLOGIES}, got {self.topology!r}")
        if not isinstance(self.n_peers, int) or self.n_peers < 2:
            raise ConfigError(f"n_peers must be an integer >= 2, got {self.n_peers!r}")
        if self.dof not in (1, 2, 3):
            raise ConfigError(f"dof must be 1, 2 or 3, got {self.dof!r}")
        if not isinstance(self.control_rate_hz, int) or not 1 <= self.control_rate_hz <= 100_000:
            raise ConfigError(f"control_rate_hz must be an integer in 1..100000, got {self.control_rate_hz!r}")
        if not isinstance(self.packet_rate_hz, int) or not 1 <= self.packet_rate_hz <= self.control_rate_hz:
            raise ConfigError(
                f"packet_rate_hz must be an integer in 1..control_rate_hz ({self.control_rate_hz}), "
                f"got {self.packet_rate_hz!r}"
            )
        if self.scenario == "contact" and self.scheme == "reference":
            raise ConfigError("the reference scheme cannot render user-to-user contact (scenario 'contact')")

    @property
    def dt(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def dt_ns(self) -> int:
        """Control step in integer nanoseconds (exact for rates that divide 1e9)."""
        return 1_000_000_000 // self.control_rate_hz

    @property
    def packet_interval_steps(self) -> int:
        """ceil(f_ctrl / f_pkt): the longest gap between packet steps."""
        return -(-self.control_rate_hz // self.packet_rate_hz)


def packet_step(k: int, control_rate_hz: int, packet_rate_hz: int) -> int:
    """The k-th packet step, n_k = ceil(k * f_ctrl / f_pkt), in integers."""
    return -(-(k * control_rate_hz) // packet_rate_hz)


def latency_steps(delay_ns: int, dt_ns: int) -> int:
    """L = max(1, ceil(T_d/dt)) in integer nanoseconds: a packet always needs one step."""
    if delay_ns < 0:
        raise ConfigError(f"delay must be >= 0, got {delay_ns} ns")
    return max(1, -(-delay_ns // dt_ns))
