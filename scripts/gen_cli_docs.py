"""Write docs/CLI.md from the commands' own --help (tests/unit/cli/test_cli_docs.py keeps it current).

    .venv/bin/python scripts/gen_cli_docs.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import click
from click.testing import CliRunner

from wavepeer.cli import _SUBCOMMANDS, main

OUT = Path(__file__).resolve().parents[1] / "docs" / "CLI.md"


def render() -> str:
    runner = CliRunner()
    parts = ["# Command line\n",
             "Generated from each command's `--help` by `scripts/gen_cli_docs.py`. Durations read as\n"
             "people write them (`200ms`, `0.2s`, `2s`); a bad value is a one-line error naming the\n"
             "option (exit code 2).\n"]
    top = runner.invoke(main, ["--help"], prog_name="wavepeer", terminal_width=100)
    parts.append("## wavepeer\n\n```\n" + top.output.rstrip() + "\n```\n")
    for name in sorted(_SUBCOMMANDS):
        res = runner.invoke(main, [name, "--help"], prog_name="wavepeer", terminal_width=100)
        parts.append(f"## wavepeer {name}\n\n```\n" + res.output.rstrip() + "\n```\n")
        cmd = main.get_command(click.Context(main), name)
        if isinstance(cmd, click.Group):
            for sub in sorted(cmd.list_commands(click.Context(cmd))):
                r2 = runner.invoke(main, [name, sub, "--help"], prog_name="wavepeer", terminal_width=100)
                parts.append(f"### wavepeer {name} {sub}\n\n```\n" + r2.output.rstrip() + "\n```\n")
    return "\n".join(parts)


if __name__ == "__main__":
    text = render()
    if "--check" in sys.argv:
        sys.exit(0 if OUT.exists() and OUT.read_text() == text else 1)
    OUT.write_text(text)
    print(f"wrote {OUT}")
