"""``scanbatch info``: what recordings hold."""

from __future__ import annotations

import json
import sys

import click

from scanbatch.cli import COMMANDS
from scanbatch.cli.options import max_chunk_option, stdout_open
from scanbatch.cli.shell import handles_errors, warn
from scanbatch.errors import EXIT_DAMAGED, ScanbatchError


@click.command("info", short_help=COMMANDS["info"][2])
@click.argument("input_paths", metavar="INPUT...", nargs=-1, required=True)
@click.option("--full", is_flag=True, help="Read every message (default: the recording's summary where it has one).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output (a list with several INPUTs).")
@max_chunk_option
@handles_errors
def info_command(input_paths: tuple[str, ...], full: bool, as_json: bool, max_chunk: int) -> None:
    """Show each INPUT's format, compression, time span and topics; per scan topic its rate and first scan
    (frame, beams, angles, ranges, intensities), as a chain author needs them."""
    from scanbatch.info import info_dict, info_lines, inspect

    stdout_open("the description")
    documents, code = [], 0
    for path in input_paths:
        try:
            info, lost = inspect(path, full, max_chunk)
        except ScanbatchError as err:  # one bad INPUT among several: say so, go on with the others
            if len(input_paths) == 1:
                raise
            documents.append({"path": path, "error": str(err), "exit_code": err.exit_code})
            if not as_json:
                click.echo(f"scanbatch: error: {err}", err=True)
            code = max(code, err.exit_code)
            continue
        code = max(code, EXIT_DAMAGED if lost else 0)
        documents.append(info_dict(info))
        if not as_json:
            click.echo("\n".join(info_lines(info)))
        for note in info.damage:  # on stderr either way (and in the JSON's "damage")
            warn(f"{info.path}: {note}")
    if as_json:
        click.echo(json.dumps(documents[0] if len(input_paths) == 1 else documents, indent=2))
    sys.exit(code)
