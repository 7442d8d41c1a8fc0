"""``scanbatch plot``: one scan before and after the chain, and the run over time."""

from __future__ import annotations

import click

from scanbatch.chain.config import load_chain
from scanbatch.cli import COMMANDS
from scanbatch.cli.options import NODE_HELP, say_chain_warnings, stdout_open
from scanbatch.cli.shell import handles_errors
from scanbatch.errors import ScanbatchError
from scanbatch.flavour import FLAVOURS


@click.command("plot", short_help=COMMANDS["plot"][2])
@click.argument("input_path", metavar="INPUT")
@click.option("-t", "--topic", help="The LaserScan topic to plot (default: the recording's only one, else /scan).")
@click.option(
    "-c", "--chain", "chain_path", metavar="FILE", help="Run this chain (default: compare with TOPIC_filtered)."
)
@click.option("--node", metavar="NODE", help=NODE_HELP)
@click.option("--filtered-topic", metavar="TOPIC", help="Without --chain: the filtered scans' topic.")
@click.option(
    "--at", type=click.FloatRange(0), metavar="SECONDS", help="The scan nearest this many seconds after the first."
)
@click.option("--index", type=click.IntRange(0), metavar="N", help="The N-th scan of the topic (0-based; default 0).")
@click.option("--timeline", is_flag=True, help="Also draw every scan of the run over time (FILE_timeline.png).")
@click.option("--compat", type=click.Choice(FLAVOURS), help="Behave as this laser_filters release.")
@click.option("--disable", "disabled", multiple=True, metavar="NAME", help="Skip the filter of this name. Repeatable.")
@click.option("-o", "--output", "output_path", required=True, metavar="FILE", help="The figure: .png or .svg.")
@click.option("-f", "--force", is_flag=True, help="Replace the figure files if they exist.")
@handles_errors
def plot_command(
    input_path: str,
    topic: str | None,
    chain_path: str | None,
    node: str | None,
    filtered_topic: str | None,
    at: float | None,
    index: int | None,
    timeline: bool,
    compat: str | None,
    disabled: tuple[str, ...],
    output_path: str,
    force: bool,
) -> None:
    """Draw one scan of INPUT in its laser's x/y plane: raw points, filtered points, and which filter removed what.

    With --chain the chain runs on that scan filter by filter; without, TOPIC is compared with the
    recording's TOPIC_filtered (a `scanbatch filter` output). Needs matplotlib (scanbatch[plot]).
    """
    from scanbatch.plot.command import PlotRequest, result_lines, run_plot

    if at is not None and index is not None:
        raise ScanbatchError("--at and --index exclude each other")
    stdout_open("what the plot shows")
    if chain_path is None and (disabled or compat or node):
        raise ScanbatchError("--disable, --compat and --node need --chain")
    chain = load_chain(chain_path, compat, node) if chain_path else None
    request = PlotRequest(
        input_path, output_path, topic, chain, disabled, compat, filtered_topic, at, index, timeline, force
    )
    if request.chains is not None:
        say_chain_warnings(request.chains.warnings, strict=False)
    result = run_plot(request)
    click.echo("\n".join(result_lines(result)))
