"""``scanbatch check`` (a chain file) and ``scanbatch filters`` (the filter types)."""

from __future__ import annotations

import json

import click

from scanbatch.chain.config import load_chain
from scanbatch.cli import COMMANDS
from scanbatch.cli.options import NODE_HELP, say_chain_warnings, stdout_open
from scanbatch.cli.shell import handles_errors
from scanbatch.flavour import FLAVOURS


@click.command("filters", short_help=COMMANDS["filters"][2])
@click.argument("name", required=False)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output (every detail).")
@handles_errors
def filters_command(name: str | None, as_json: bool) -> None:
    """List the filter types, or show NAME's (a type, or its start): parameters, defaults, differences from the C++."""
    from scanbatch.filters.catalog import catalog, catalog_text, find_entries, short_text

    stdout_open("the list of filters")
    entries = catalog() if name is None else find_entries(catalog(), name)
    if as_json:
        click.echo(json.dumps(entries, indent=2))
    else:
        click.echo(short_text(entries) if name is None else catalog_text(entries))


@click.command("check", short_help=COMMANDS["check"][2])
@click.argument("chain_path", metavar="CHAIN")
@click.option("--compat", type=click.Choice(FLAVOURS), help="Read the chain as this laser_filters release.")
@click.option("--node", metavar="NODE", help=NODE_HELP)
@click.option("--strict", is_flag=True, help="A chain ROS reads otherwise than it seems to say is an error.")
@handles_errors
def check_command(chain_path: str, compat: str | None, node: str | None, strict: bool) -> None:
    """Validate a chain file without a recording; print every filter's parameters as it runs with them."""
    from scanbatch.chain.chain import FilterChain
    from scanbatch.chain.effective import parameters_text

    stdout_open("the verdict")
    chain = FilterChain(load_chain(chain_path, compat, node))
    say_chain_warnings(chain.warnings, strict)
    where = f", node {chain.config.node}" if chain.config.node else ""
    click.echo(f"{chain_path}: ok, {len(chain.stats)} filters, read as {chain.flavour}{where}")
    if chain.stats:
        click.echo(parameters_text(chain))
