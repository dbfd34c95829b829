"""The `wavepeer` command line: one click group, one module per subcommand."""

from __future__ import annotations

import importlib

import click

from wavepeer import __version__

# Subcommand modules, each exposing `command` (a click.Command). Imported lazily so that
# `wavepeer --help` stays fast and a broken optional part does not take the CLI down.
_SUBCOMMANDS: dict[str, str] = {}


def register(name: str, module: str) -> None:
    """Make `wavepeer NAME` load `module.command` on first use."""
    _SUBCOMMANDS[name] = module


class _LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(_SUBCOMMANDS))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in _SUBCOMMANDS:
            mod = importlib.import_module(_SUBCOMMANDS[cmd_name])
            cmd = mod.command
            assert isinstance(cmd, click.Command)
            return cmd
        return super().get_command(ctx, cmd_name)


@click.group(cls=_LazyGroup)
@click.version_option(__version__, prog_name="wavepeer")
def main() -> None:
    """Peer-to-peer networked haptics: remote dynamic proxies over wave variables."""
    # Quiet by default: warnings and errors only, on stderr (`serve`/`run` take --log-level).
    from wavepeer.runtime.logs import configure_logging

    configure_logging()


# Registered subcommands (module path -> `command`).
for _name, _module in {
    "experiment": "wavepeer.cli.experiment",
    "sweep": "wavepeer.cli.sweep",
    "netem": "wavepeer.cli.netem",
    "serve": "wavepeer.cli.serve",
    "run": "wavepeer.cli.run",
    "analyze": "wavepeer.cli.analyze",
    "faults": "wavepeer.cli.faults",
    "keygen": "wavepeer.cli.keygen",
    "blast": "wavepeer.cli.blast",
}.items():
    register(_name, _module)
