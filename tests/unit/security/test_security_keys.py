"""Pre-shared key files: round trip, every error, and `wavepeer keygen`."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
from click.testing import CliRunner

from wavepeer.cli import main
from wavepeer.errors import ConfigError, KeyFileError
from wavepeer.security.keys import (
    generate_key,
    key_fingerprint,
    load_key_file,
    parse_key,
    write_key_file,
)

posix = pytest.mark.skipif(os.name != "posix", reason="POSIX file modes")


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_round_trip_and_mode(tmp_path: Path) -> None:
    p = tmp_path / "peer.key"
    key = write_key_file(p)
    assert len(key) == 32 and load_key_file(p) == key
    assert p.read_text() == key.hex() + "\n"
    if os.name == "posix":
        assert _mode(p) == 0o600
    assert generate_key() != generate_key()
    assert len(generate_key(16)) == 16 and len(generate_key(64)) == 64
    with pytest.raises(ConfigError):
        generate_key(8)


def test_refuses_overwrite_unless_forced(tmp_path: Path) -> None:
    p = tmp_path / "peer.key"
    first = write_key_file(p)
    with pytest.raises(KeyFileError, match="exists"):
        write_key_file(p)
    assert load_key_file(p) == first
    if os.name == "posix":
        p.chmod(0o644)
    second = write_key_file(p, force=True)
    assert second != first and load_key_file(p) == second
    if os.name == "posix":
        assert _mode(p) == 0o600  # the replacement does not inherit the old mode
    assert [x.name for x in tmp_path.iterdir()] == ["peer.key"]  # no temp file left


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty"),
        ("zz" * 16, "not hex"),
        ("abc", "odd number"),
        ("00" * 15, "15 bytes"),
        ("00" * 65, "65 bytes"),
        ("00" * 16 + "\n" + "00" * 16, "one line"),
    ],
)
def test_bad_contents(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "k"
    p.write_text(text)
    p.chmod(0o600)
    with pytest.raises(KeyFileError, match=match) as info:
        load_key_file(p)
    assert info.value.path == str(p)


def test_missing_directory_binary_and_huge(tmp_path: Path) -> None:
    with pytest.raises(KeyFileError, match="does not exist"):
        load_key_file(tmp_path / "nope")
    with pytest.raises(KeyFileError, match="regular file"):
        load_key_file(tmp_path)
    b = tmp_path / "bin"
    b.write_bytes(b"\xff\xfe" * 20)
    b.chmod(0o600)
    with pytest.raises(KeyFileError, match="non-ASCII"):
        load_key_file(b)
    h = tmp_path / "huge"
    h.write_text("0" * 5000)
    h.chmod(0o600)
    with pytest.raises(KeyFileError, match="larger"):
        load_key_file(h)


@posix
@pytest.mark.parametrize("mode", [0o640, 0o604, 0o620, 0o666])
def test_loose_modes_are_refused(tmp_path: Path, mode: int) -> None:
    p = tmp_path / "k"
    key = write_key_file(p)
    p.chmod(mode)
    with pytest.raises(KeyFileError, match="chmod 600"):
        load_key_file(p)
    assert load_key_file(p, allow_insecure=True) == key


def test_parse_tolerates_whitespace_and_case() -> None:
    assert parse_key("  " + "AB" * 16 + "\r\n") == b"\xab" * 16
    fp = key_fingerprint(b"\x01" * 32)
    assert len(fp) == 16 and fp != key_fingerprint(b"\x02" * 32) and "01" * 8 not in fp


def test_keygen_cli(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "peer.key"
    r = runner.invoke(main, ["keygen", "--out", str(out)])
    assert r.exit_code == 0, r.output
    key = load_key_file(out)
    assert key_fingerprint(key) in r.output and key.hex() not in r.output
    if os.name == "posix":
        assert _mode(out) == 0o600
    r = runner.invoke(main, ["keygen", "--out", str(out)])
    assert r.exit_code == 2 and "--out" in r.output and "--force" in r.output
    assert "Traceback" not in r.output and load_key_file(out) == key
    r = runner.invoke(main, ["keygen", "--out", str(out), "--force", "--bytes", "48"])
    assert r.exit_code == 0 and len(load_key_file(out)) == 48
    r = runner.invoke(main, ["keygen", "--out", str(tmp_path / "x"), "--bytes", "8"])
    assert r.exit_code == 2 and "--bytes" in r.output
    r = runner.invoke(main, ["keygen", "--out", str(tmp_path / "no" / "dir" / "k")])
    assert r.exit_code == 2 and "cannot create" in r.output
