"""What the commands share: chain, topic and transform options parsed into the library's terms."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from scanbatch.cli.shell import warn
from scanbatch.errors import ScanbatchError


def parse_chains(
    values: tuple[str, ...], nodes: tuple[str, ...] = ()
) -> tuple[dict[str | None, str], dict[str | None, str]]:
    """``--chain FILE`` (all topics) and ``--chain TOPIC=FILE`` (one topic), and ``--node [TOPIC=]NODE``, as the
    chain and node mappings ``filter_recording`` takes (the key None: every other topic)."""
    node_of: dict[str | None, str] = {}
    for value in nodes:
        topic, sep, node = value.rpartition("=")
        if (sep and not topic) or not node:
            raise ScanbatchError(f"--node {value!r}: write NODE or TOPIC=NODE, e.g. /scan_rear=rear_filter")
        node_of[topic or None] = node
    paths: dict[str | None, str] = {}
    for value in values:
        key: str | None = None
        path = value
        if not Path(value).exists() and "=" in value:
            key, path = value.split("=", 1)
        if key in paths:
            what = f"topic {key}" if key else "all topics"
            raise ScanbatchError(f"--chain given twice for {what}")
        paths[key] = path
    return paths, node_of


def say_chain_warnings(warnings: list[str], strict: bool) -> None:
    """Say each warning of a chain once (or, with --strict, refuse the first)."""
    if strict and warnings:
        more = len(warnings) - 1
        others = f"; {more} more warning{'s' if more > 1 else ''}" if more else ""
        raise ScanbatchError(f"{warnings[0]} (refused: --strict{others})")
    for note in warnings:
        warn(note)


NODE_HELP = "The node whose chain to read, in a file with chains for several nodes."


def parse_renames(values: tuple[str, ...]) -> dict[str, str]:
    renames: dict[str, str] = {}
    for value in values:
        source, sep, target = value.partition("=")
        if not sep or not source or not target:
            raise ScanbatchError(f"--output-topic {value!r}: write SRC=DST, e.g. /scan=/scan_clean")
        if target in renames.values():
            raise ScanbatchError(f"--output-topic {value!r}: two topics cannot both be filtered into {target}")
        renames[source] = target
    return renames


def parse_cloud_topics(values: tuple[str, ...]) -> dict[str | None, str]:
    """``--cloud-topic [SCAN_TOPIC=]TOPIC`` as scan topic (None: any) -> cloud topic."""
    clouds: dict[str | None, str] = {}
    for value in values:
        source, sep, target = value.rpartition("=")
        if (sep and not source) or not target:
            raise ScanbatchError(f"--cloud-topic {value!r}: write TOPIC or SCAN_TOPIC=TOPIC, e.g. /scan=/cloud")
        clouds[source or None] = target
    return clouds


def stdout_open(what: str) -> None:
    """Refuse to start when standard output is closed (``>&-``) and ``what`` would go there."""
    if sys.stdout is None:
        raise ScanbatchError(f"standard output is closed; {what} would be lost (redirect it to a file or /dev/null)")


def max_chunk_option(command: Callable) -> Callable:
    """``--max-chunk-size SIZE``: the most a chunk (or compressed message) may decompress to; larger is damage."""
    from scanbatch.io import DEFAULT_MAX_CHUNK, format_size, parse_size

    def parse(_ctx: click.Context, _param: click.Parameter, value: Any) -> int:
        try:
            return parse_size(value) if isinstance(value, str) else value
        except ScanbatchError as err:
            raise click.BadParameter(str(err).split(": ", 1)[1]) from None

    return click.option(
        "--max-chunk-size",
        "max_chunk",
        metavar="SIZE",
        default=format_size(DEFAULT_MAX_CHUNK),
        show_default=True,
        callback=parse,
        help="The most a chunk or compressed message may decompress to (memory); a larger one is damage.",
    )(command)


def percent(ctx: click.Context, param: click.Parameter, value: str | None) -> float | None:
    """``--max-changed 20%`` (or ``20``): a percentage from 0 to 100."""
    if value is None:
        return None
    try:
        percent = float(value.strip().removesuffix("%"))
    except ValueError:
        percent = math.nan
    if not 0 <= percent <= 100:
        raise click.BadParameter(f"{value!r}: give a percentage from 0 to 100, e.g. 20%")
    return percent
