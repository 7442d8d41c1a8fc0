"""The scanbatch command line: parse, call the library, print. Exit codes are in scanbatch.errors.

One module per command (or small group): filter, info, check (check and filters), plot; the options they share
in options.py, and how a Unix command says things in shell.py. A command's module is imported only when that
command runs (or shows its help), so ``scanbatch --help`` and every command start without the others' imports.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

import click

from scanbatch.cli.shell import ScanbatchGroup
from scanbatch.version import __version__

# name -> (module, command, what `scanbatch --help` says of it)
COMMANDS = {
    "check": ("scanbatch.cli.check", "check_command", "Validate a chain file and print its filters' parameters."),
    "filter": ("scanbatch.cli.filter", "filter_command", "Filter the scans of INPUT into OUTPUT (with the originals)."),
    "filters": ("scanbatch.cli.check", "filters_command", "List the filter types, or show one's parameters."),
    "info": ("scanbatch.cli.info", "info_command", "Show what recordings hold: format, span, topics, first scans."),
    "plot": ("scanbatch.cli.plot", "plot_command", "Draw one scan before and after the chain (and the run over time)."),
}


class _Commands(ScanbatchGroup):
    """The group, loading each command's module on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        module, attribute, _ = COMMANDS[name]
        command: click.Command = getattr(import_module(module), attribute)
        return command

    def format_commands(self, ctx: click.Context, formatter: Any) -> None:
        with formatter.section("Commands"):
            formatter.write_dl([(name, short) for name, (_, _, short) in sorted(COMMANDS.items())])


@click.group(name="scanbatch", cls=_Commands, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="scanbatch")
def cli() -> None:
    """Clean the LaserScans in MCAP, ROS1 bag and ROS 2 bag recordings with laser_filters chains."""
