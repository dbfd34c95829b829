"""Every registered subcommand loads and answers --help."""

from __future__ import annotations

import importlib

import pytest
from click.testing import CliRunner

from wavepeer.cli import _SUBCOMMANDS, main


@pytest.mark.parametrize("name", sorted(_SUBCOMMANDS))
def test_subcommand_help(name: str) -> None:
    importlib.import_module(_SUBCOMMANDS[name])
    result = CliRunner().invoke(main, [name, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output


def test_version() -> None:
    result = CliRunner().invoke(main, ["--version"])
    assert result.exit_code == 0 and "wavepeer" in result.output
