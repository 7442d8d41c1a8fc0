"""The scanbatch command line: parse, call the library, print. Exit codes are in scanbatch.errors.

One module per command (or small group): filter, info, check (check and filters), plot; the options they share
in options.py, and how a Unix command says things in shell.py.
"""

from __future__ import annotations

import click

from scanbatch import __version__
from scanbatch.cli.shell import ScanbatchGroup


@click.group(name="scanbatch", cls=ScanbatchGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="scanbatch")
def cli() -> None:
    """Clean the LaserScans in MCAP, ROS1 bag and ROS 2 bag recordings with laser_filters chains."""


from scanbatch.cli.check import check_command, filters_command  # noqa: E402
from scanbatch.cli.filter import filter_command  # noqa: E402
from scanbatch.cli.info import info_command  # noqa: E402
from scanbatch.cli.plot import plot_command  # noqa: E402

for _command in (filter_command, info_command, filters_command, check_command, plot_command):
    cli.add_command(_command)
