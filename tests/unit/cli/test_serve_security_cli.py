"""serve/run options of the live defences: key file, watchdog, loopback by default.
A bad value is one line naming the option (exit 2), never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from wavepeer.cli import main
from wavepeer.runtime.config import PeerConfig
from wavepeer.security.keys import generate_key, write_key_file


def test_a_remote_on_another_host_with_a_loopback_listen_says_how_to_fix_it() -> None:
    r = CliRunner().invoke(main, ["serve", "--peer", "1", "--remote", "2=10.0.0.2:9002"])
    assert r.exit_code == 2
    assert "Traceback" not in r.output
    line = [ln for ln in r.output.splitlines() if "Error" in ln]
    assert len(line) == 1 and "--listen 0.0.0.0:9001" in line[0] and "10.0.0.2" in line[0]


def test_binding_wider_is_explicit_and_then_allowed() -> None:
    assert PeerConfig(peer=1, remotes={2: "127.0.0.1:9002"}).listen_address == ("127.0.0.1", 9001)
    cfg = PeerConfig(peer=1, listen="0.0.0.0:9001", remotes={2: "10.0.0.2:9002"})
    assert cfg.listen_address == ("0.0.0.0", 9001)
    # loopback names are loopback
    assert PeerConfig(peer=1, remotes={2: "localhost:9002"}).remotes == {2: "localhost:9002"}


@pytest.mark.parametrize("cmd", ["serve", "run"])
def test_a_missing_or_loose_key_file_names_the_option(cmd: str, tmp_path: Path) -> None:
    extra = ["--remote", "2=127.0.0.1:9002"] if cmd == "serve" else []
    r = CliRunner().invoke(main, [cmd, *extra, "--key-file", str(tmp_path / "nope.key")])
    assert r.exit_code == 2 and "--key-file" in r.output and "Traceback" not in r.output
    loose = tmp_path / "loose.key"
    loose.write_text(generate_key().hex() + "\n")
    loose.chmod(0o644)
    r = CliRunner().invoke(main, [cmd, *extra, "--key-file", str(loose)])
    assert r.exit_code == 2 and "--key-file" in r.output


def test_a_good_key_file_is_loaded(tmp_path: Path) -> None:
    key = write_key_file(tmp_path / "k.key", generate_key())
    cfg = PeerConfig(peer=1, remotes={2: "127.0.0.1:9002"}, key_file=str(tmp_path / "k.key"))
    assert cfg.key_bytes == key
    with pytest.raises(ValueError, match="not both"):
        PeerConfig(peer=1, remotes={2: "127.0.0.1:9002"}, key_file=str(tmp_path / "k.key"),
                   key=key.hex())


@pytest.mark.parametrize(("flag", "value"), [("--watchdog-stale", "0"), ("--watchdog-fade", "-1"),
                                             ("--watchdog-fade", "1000")])
def test_bad_watchdog_values_name_the_option(flag: str, value: str) -> None:
    r = CliRunner().invoke(main, ["serve", "--remote", "2=127.0.0.1:9002", flag, value])
    assert r.exit_code == 2 and flag in r.output and "Traceback" not in r.output


def test_watchdog_options_reach_the_config() -> None:
    cfg = PeerConfig(peer=1, remotes={2: "127.0.0.1:9002"}, watchdog_stale_s=0.2,
                     watchdog_fade_s=0.1)
    wd = cfg.watchdog()
    assert wd.stale_after_ns == 200_000_000 and wd.fade_ns == 100_000_000
