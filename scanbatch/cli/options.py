"""What the commands share: chain, topic and transform options parsed into the library's terms."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from scanbatch.chain.config import ChainConfig, load_chain
from scanbatch.cli.shell import warn
from scanbatch.errors import ScanbatchError


def parse_chains(
    values: tuple[str, ...], compat: str | None, nodes: tuple[str, ...] = ()
) -> dict[str | None, ChainConfig]:
    """``--chain FILE`` (all topics) and ``--chain TOPIC=FILE`` (one topic), each read for its ``--node``.

    ``--node TOPIC=NODE`` with a chain for all topics reads that file's NODE for TOPIC: one file may hold
    the chains of several nodes (a front and a rear laser's).
    """
    node_of: dict[str | None, str] = {}
    for value in nodes:
        topic, sep, node = value.rpartition("=")
        if (sep and not topic) or not node:
            raise ScanbatchError(f"--node {value!r}: write NODE or TOPIC=NODE, e.g. /scan_rear=rear_filter")
        node_of[topic or None] = node
    paths: dict[str | None, str] = {}
    for value in values:
        topic: str | None = None
        path = value
        if not Path(value).exists() and "=" in value:
            topic, path = value.split("=", 1)
        if topic in paths:
            what = f"topic {topic}" if topic else "all topics"
            raise ScanbatchError(f"--chain given twice for {what}")
        paths[topic] = path
    borrowed = False
    for topic in node_of:
        if topic is not None and topic not in paths:
            if None not in paths:
                raise ScanbatchError(f"--node {topic}={node_of[topic]}: no --chain for topic {topic}")
            paths[topic] = paths[None]
            borrowed = True
    chains = {}
    for topic, path in paths.items():
        try:
            chains[topic] = load_chain(path, compat, node_of.get(topic, node_of.get(None)))
        except ScanbatchError:
            if topic is not None or not borrowed or None in node_of:
                raise
            # FILE holds several nodes' chains and --node TOPIC=NODE took its nodes: it serves those topics only
    return chains


def chain_warnings(chains: list[Any], strict: bool) -> None:
    """Say each warning of the chains once (or, with --strict, refuse the first)."""
    notes = list(dict.fromkeys(note for chain in chains for note in chain.warnings))
    if strict and notes:
        more = len(notes) - 1
        more = f"; {more} more warning{'s' if more > 1 else ''}" if more else ""
        raise ScanbatchError(f"{notes[0]} (refused: --strict{more})")
    for note in notes:
        warn(note)


NODE_HELP = "The node whose chain to read, in a file with chains for several nodes."


def parse_renames(values: tuple[str, ...]) -> dict[str, str]:
    renames = {}
    for value in values:
        source, sep, target = value.partition("=")
        if not sep or not source or not target:
            raise ScanbatchError(f"--output-topic {value!r}: write SRC=DST, e.g. /scan=/scan_clean")
        if target in renames.values():
            raise ScanbatchError(f"--output-topic {value!r}: two topics cannot both be filtered into {target}")
        renames[source] = target
    return renames


def parse_tf_options(
    tf_topics: tuple[str, ...],
    tf_static_topics: tuple[str, ...],
    static_transforms: tuple[tuple, ...],
    tf_wait: float,
    cloud_topics: tuple[str, ...],
    cloud_frame: str | None,
) -> dict[str, Any]:
    """tf: the transform and point-cloud options of ``filter`` as FilterOptions fields."""
    records = []
    for parent, child, *numbers in static_transforms:
        from scanbatch.tf.buffer import static_transform  # loads scipy: only when transforms are given

        if not parent or not child or parent.lstrip("/") == child.lstrip("/"):
            raise ScanbatchError(f"--static-transform {parent!r} {child!r}: give two different frame names")
        if not all(math.isfinite(v) for v in numbers):
            raise ScanbatchError(f"--static-transform {parent} {child}: x y z yaw pitch roll must be finite numbers")
        records.append(static_transform(parent, child, *numbers))
    clouds: dict[str | None, str] = {}
    for value in cloud_topics:
        source, sep, target = value.rpartition("=")
        if (sep and not source) or not target:
            raise ScanbatchError(f"--cloud-topic {value!r}: write TOPIC or SCAN_TOPIC=TOPIC, e.g. /scan=/cloud")
        clouds[source or None] = target
    if clouds and not cloud_frame:
        raise ScanbatchError("--cloud-topic needs --cloud-frame FRAME, the frame the clouds are given in")
    if cloud_frame and not clouds:
        raise ScanbatchError("--cloud-frame needs --cloud-topic TOPIC, where the clouds go")
    return {
        "tf_topics": tf_topics or ("/tf",),
        "tf_static_topics": tf_static_topics or ("/tf_static",),
        "tf_required": tf_topics + tf_static_topics,
        "static_transforms": tuple(records),
        "tf_wait_ns": wait_ns(tf_wait),
        "cloud_topics": clouds,
        "cloud_frame": cloud_frame or None,
    }


def wait_ns(seconds: float) -> int:
    """--tf-wait in nanoseconds: ``inf`` (or any wait longer than a recording) waits until the end of the input."""
    if math.isnan(seconds):
        raise ScanbatchError("--tf-wait nan: give a number of seconds (inf waits until the end of the input)")
    return min(round(seconds * 1e9) if math.isfinite(seconds) else 1 << 62, 1 << 62)


def stdout_open(what: str) -> None:
    """Refuse to start when standard output is closed (``>&-``) and ``what`` would go there."""
    if sys.stdout is None:
        raise ScanbatchError(f"standard output is closed; {what} would be lost (redirect it to a file or /dev/null)")


def max_chunk_option(command: Callable) -> Callable:
    """``--max-chunk-size SIZE``: the most a chunk (or compressed message) may decompress to; larger is damage."""
    from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, format_size, parse_size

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


