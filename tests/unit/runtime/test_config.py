"""One config model for TOML files and CLI options; a bad value is one line naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner
from pydantic import ValidationError

from wavepeer.cli.run import command as run_command
from wavepeer.cli.serve import command as serve_command
from wavepeer.runtime.config import PeerConfig, RunConfig, config_error_line, load_toml


def test_defaults_of_a_bare_peer() -> None:
    cfg = PeerConfig(peer=2, remotes={1: "127.0.0.1:9001"})
    assert cfg.listen_address == ("127.0.0.1", 9002)
    assert cfg.reconstruction == "passive"  # live sessions default to passive (physics.md)
    assert cfg.control().control_rate_hz == 1000
    assert cfg.duration_s is None


def test_toml_round_trip(tmp_path: Path) -> None:
    f = tmp_path / "peer.toml"
    # a remote on another host needs an explicit wider listen address
    f.write_text('peer = 2\npacket-rate = 64\nscheme = "reference"\nlisten = "0.0.0.0:9002"\n'
                 '[remotes]\n1 = "10.0.0.1:9001"\n'
                 '[params]\nb = 25.0\n')
    cfg = PeerConfig(**load_toml(f))
    assert cfg.packet_rate == 64 and cfg.scheme == "reference"
    assert cfg.remote_addresses() == {1: ("10.0.0.1", 9001)}
    assert cfg.physical().object_link.b == 25.0


@pytest.mark.parametrize(
    ("values", "field"),
    [
        ({"rate": "fast"}, "rate"),
        ({"rate": 0}, "rate"),
        ({"dof": 4}, "dof"),
        ({"scheme": "magic"}, "scheme"),
        ({"params": {"zzz": 1.0}}, "params"),
        ({"listen": "nohost"}, "listen"),
        ({"remotes": {2: "127.0.0.1:99999"}}, "remotes"),
        ({"key": "xyz"}, "key"),
    ],
)
def test_bad_value_is_one_line_naming_the_field(values: dict[str, object], field: str) -> None:
    base: dict[str, object] = {"peer": 1, "remotes": {2: "127.0.0.1:9002"}}
    with pytest.raises(ValidationError) as err:
        PeerConfig(**{**base, **values})
    line = config_error_line(err.value)
    assert "\n" not in line
    assert line.startswith(f"invalid {field}")


def test_core_checks_reach_the_model() -> None:
    with pytest.raises(ValidationError) as err:
        RunConfig(scenario="contact", scheme="reference")
    assert "reference scheme cannot render" in config_error_line(err.value)
    with pytest.raises(ValidationError):
        RunConfig(netem="delay banana")
    with pytest.raises(ValidationError):
        PeerConfig(peer=3, remotes={1: "127.0.0.1:9001"})  # outside 1..peers


def test_cli_bad_option_exits_2_naming_the_option() -> None:
    r = CliRunner().invoke(run_command, ["--rate", "0"])
    assert r.exit_code == 2
    assert "--rate" in r.output
    assert "Traceback" not in r.output
    r = CliRunner().invoke(serve_command, ["--peer", "1", "--remote", "nonsense"])
    assert r.exit_code == 2
    assert "--remote" in r.output


def test_cli_bad_toml_value_exits_2_naming_file_and_field(tmp_path: Path) -> None:
    f = tmp_path / "peer.toml"
    f.write_text('peer = 1\nrate = -5\n[remotes]\n2 = "127.0.0.1:9002"\n')
    r = CliRunner().invoke(serve_command, ["--config", str(f)])
    assert r.exit_code == 2
    err_lines = [ln for ln in r.output.splitlines() if ln.startswith("Error")]
    assert len(err_lines) == 1
    assert "peer.toml" in err_lines[0] and "invalid rate" in err_lines[0]
    f.write_text("peer = [\n")
    r = CliRunner().invoke(serve_command, ["--config", str(f)])
    assert r.exit_code == 2 and "not valid TOML" in r.output


def test_cli_model_level_error_is_one_line() -> None:
    r = CliRunner().invoke(run_command, ["--peers", "14"])
    assert r.exit_code == 2
    errors = [ln for ln in r.output.splitlines() if ln.startswith("Error")]
    assert len(errors) == 1 and "stability bound" in errors[0]
