"""One validated configuration for live peers: CLI options and TOML files alike.

pydantic checks types and ranges; `config_error_line` turns a ValidationError into ONE
line naming the field, which the CLI reports with exit code 2. The core's own checks
(`ControlParams`, `PhysicalParams`) run in `control()` / `physical()`.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from wavepeer.core.params import ControlParams, PhysicalParams
from wavepeer.errors import ConfigError
from wavepeer.runtime.watchdog import WatchdogConfig
from wavepeer.transport.base import Address, parse_address

LogFormat = Literal["console", "json"]
LogLevel = Literal["debug", "info", "warning", "error"]


class LiveConfig(BaseModel):
    """What every live run shares (serve, run, the Peer API)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    scenario: Literal["cooperative", "contact"] = "cooperative"
    scheme: Literal["proposed", "reference"] = "proposed"
    peers: int = Field(2, ge=2, le=64)
    dof: int = Field(1, ge=1, le=3)
    device_link: Literal["observer", "bilateral", "velocity"] = "observer"
    reconstruction: Literal["passive", "hold"] = "passive"
    rate: int = Field(1000, ge=1, le=100_000, description="control steps per second")
    packet_rate: int = Field(128, ge=1, le=100_000, description="packets per second per link")
    duration_s: float | None = Field(3.0, gt=0, le=86_400)
    params: dict[str, float] = Field(default_factory=dict)
    seed: int = 0
    session: int = Field(1, ge=0, lt=2**64)
    spin_us: float = Field(500.0, ge=0, le=100_000)
    max_behind: int = Field(20, ge=0, le=100_000)
    spin_yield: bool = False  # release the GIL while spinning (several control threads per process)
    realtime: bool = True
    freeze_gc: bool = True
    stale_timeout_s: float = Field(1.0, gt=0, le=3600)
    handshake_timeout_s: float = Field(10.0, gt=0, le=3600)
    hello_rounds: int = Field(5, ge=1, le=64)
    start_lead_s: float = Field(0.3, ge=0, le=60)
    key: str | None = Field(None, description="pre-shared MAC key, hex (2..128 digits)")
    key_file: str | None = Field(None, description="pre-shared key file (`wavepeer keygen`, mode 0600)")
    watchdog_stale_s: float = Field(0.5, gt=0, le=3600, description="silence before a peer's links fade out")
    watchdog_fade_s: float = Field(0.3, gt=0, le=60, description="duration of the fade out / back in")
    log_format: LogFormat = "console"
    log_level: LogLevel = "warning"

    @field_validator("key")
    @classmethod
    def _hex_key(cls, v: str | None) -> str | None:
        if v is None:
            return v
        try:
            raw = bytes.fromhex(v)
        except ValueError:
            raise ValueError("must be hex digits") from None
        if not 1 <= len(raw) <= 64:
            raise ValueError("must be 1..64 bytes")
        return v

    @field_validator("key_file")
    @classmethod
    def _key_file(cls, v: str | None) -> str | None:
        if v is None:
            return v
        from wavepeer.errors import KeyFileError
        from wavepeer.security.keys import load_key_file

        try:
            load_key_file(v)
        except KeyFileError as err:
            raise ValueError(err.message) from None
        return v

    @field_validator("params")
    @classmethod
    def _known_params(cls, v: dict[str, float]) -> dict[str, float]:
        phys = PhysicalParams()
        for name, value in v.items():
            try:
                phys = phys.with_value(name, float(value))
            except ConfigError as err:
                raise ValueError(str(err)) from None
        return v

    @model_validator(mode="after")
    def _core_checks(self) -> LiveConfig:
        from wavepeer.core.scenes import build_worlds

        if self.key is not None and self.key_file is not None:
            raise ValueError("give the key either inline (key) or as a file (key_file), not both")

        try:
            build_worlds(self.control(), self.physical())  # also the stability bound
        except ConfigError as err:
            raise ValueError(str(err)) from None
        return self

    def control(self) -> ControlParams:
        return ControlParams(
            scheme=self.scheme, scenario=self.scenario, n_peers=self.peers, dof=self.dof,
            device_link=self.device_link, reconstruction=self.reconstruction,
            control_rate_hz=self.rate, packet_rate_hz=self.packet_rate,
        )

    def physical(self) -> PhysicalParams:
        phys = PhysicalParams()
        for name, value in self.params.items():
            phys = phys.with_value(name, float(value))
        return phys

    @property
    def key_bytes(self) -> bytes | None:
        """The pre-shared key (from `key_file` or the inline hex `key`), None without."""
        if self.key_file is not None:
            from wavepeer.security.keys import load_key_file

            return load_key_file(self.key_file)
        return bytes.fromhex(self.key) if self.key else None

    def watchdog(self) -> WatchdogConfig:
        """The liveness watchdog's configuration (`wavepeer.runtime.watchdog`)."""
        return WatchdogConfig.from_seconds(self.watchdog_stale_s, self.watchdog_fade_s)


class PeerConfig(LiveConfig):
    """One peer of a session (`wavepeer serve`, `wavepeer.Peer`)."""

    peer: int = Field(1, ge=1, le=65535)
    listen: str | None = None
    remotes: dict[int, str] = Field(default_factory=dict)
    duration_s: float | None = Field(None, gt=0, le=86_400)

    @field_validator("listen")
    @classmethod
    def _addr(cls, v: str | None) -> str | None:
        if v is not None:
            _address(v)
        return v

    @field_validator("remotes")
    @classmethod
    def _remotes(cls, v: dict[int, str]) -> dict[int, str]:
        for peer, addr in v.items():
            if peer < 1:
                raise ValueError(f"peer id {peer} must be >= 1")
            _address(addr)
        return v

    @model_validator(mode="after")
    def _members(self) -> PeerConfig:
        if self.peer > self.peers:
            raise ValueError(f"peer {self.peer} is outside 1..{self.peers} (peers={self.peers})")
        if self.peer in self.remotes:
            raise ValueError(f"peer {self.peer} lists itself as a remote")
        bad = [p for p in self.remotes if p > self.peers]
        if bad:
            raise ValueError(f"remote peer {bad[0]} is outside 1..{self.peers}")
        if not self.remotes:
            raise ValueError("at least one remote is needed (--remote PEER=HOST:PORT)")
        listen = self.listen_address
        if _is_loopback(listen[0]):
            for rid, addr in sorted(self.remote_addresses().items()):
                if not _is_loopback(addr[0]):
                    raise ValueError(
                        f"remote peer {rid} at {addr[0]}:{addr[1]} is on another host but this "
                        f"peer listens on loopback {listen[0]}:{listen[1]}, which it cannot "
                        f"reach: listen on an address it can reach, e.g. --listen "
                        f"0.0.0.0:{listen[1]} (binding wider than loopback is explicit)")
        return self

    @property
    def listen_address(self) -> Address:
        return _address(self.listen) if self.listen else ("127.0.0.1", 9000 + self.peer)

    def remote_addresses(self) -> dict[int, Address]:
        return {p: _address(a) for p, a in sorted(self.remotes.items())}


class RunConfig(LiveConfig):
    """The embedded run: N peers and the emulator in one process (`wavepeer run`)."""

    netem: str = "delay 200ms"
    emulator: Literal["relay", "impaired"] = "relay"

    @field_validator("netem")
    @classmethod
    def _netem(cls, v: str) -> str:
        from wavepeer.netem.spec import parse_netem

        try:
            parse_netem(v)
        except ConfigError as err:
            raise ValueError(str(err)) from None
        return v


def _is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and names that resolve only to them ("localhost")."""
    import ipaddress
    import socket

    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None, proto=socket.IPPROTO_UDP)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


def _address(text: str) -> Address:
    try:
        return parse_address(text)
    except Exception as err:
        raise ValueError(str(err)) from None


def config_error_line(err: ValidationError, source: str = "") -> str:
    """ONE line naming the first bad field (and how many more there are)."""
    errs = err.errors()
    first = errs[0]
    loc = ".".join(str(x) for x in first.get("loc", ())) or "config"
    msg = str(first.get("msg", "invalid value")).removeprefix("Value error, ")
    more = f" (and {len(errs) - 1} more)" if len(errs) > 1 else ""
    where = f"{source}: " if source else ""
    return f"{where}invalid {loc}: {msg}{more}"


def load_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file as a dict; dashes in keys become underscores (`packet-rate` works)."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"{p}: not valid TOML ({err})") from None
    out: dict[str, Any] = {}
    for k, v in doc.items():
        key = k.replace("-", "_")
        if key == "remotes" and isinstance(v, dict):
            v = {int(rk) if str(rk).isdigit() else rk: rv for rk, rv in v.items()}
        out[key] = v
    return out


def merge(file_values: dict[str, Any], cli_values: dict[str, Any]) -> dict[str, Any]:
    """CLI options given on the command line override the file's values."""
    out = dict(file_values)
    for k, v in cli_values.items():
        if v is not None:
            out[k] = v
    return out
