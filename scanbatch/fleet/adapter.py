"""The one place where a fleet meets the one-recording job: checking the options once, filtering one recording,
and the summary as data. Everything else in scanbatch.fleet goes through these functions.

Until ``scanbatch.filter_recording`` (the command line's job for one recording, as a function) is on main, this
calls the same internals ``scanbatch filter`` calls; switching to it is an edit of this module alone.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

from scanbatch.errors import ScanbatchError
from scanbatch.fleet.options import ChainText, RecordingOptions

#: What a worker process imports before its first recording (the job, the readers and writers of every family), so
#: that the local pool's server imports them once and each worker it forks starts with them.
PRELOAD = (
    "scanbatch.fleet.work",
    "scanbatch.cli",
    "scanbatch.pipeline",
    "scanbatch.io.mcap",
    "scanbatch.io.mcap_writer",
    "scanbatch.io.rosbag1",
    "scanbatch.io.rosbag2",
    "scanbatch.io.rosbag2_mcap",
)

#: A chain file's path or a chain's YAML text; or a mapping of topic (None: every other topic) to one of those.
ChainsSource = str | os.PathLike[str] | Mapping[str | None, "str | os.PathLike[str]"]

_SUFFIX_FAMILY = {".mcap": "mcap", ".bag": "rosbag1"}


def read_chains(
    chain: ChainsSource, node: str | Mapping[str | None, str] | None, flavour: str | None
) -> tuple[ChainText, ...]:
    """Read the chains as ``scanbatch filter`` does: one for every scan topic or one per topic, each for its node
    (a topic with a node but no chain of its own reads the default chain's file for that node)."""
    from scanbatch.chain.config import parse_chain

    given = dict(chain) if isinstance(chain, Mapping) else {None: chain}
    nodes = dict(node) if isinstance(node, Mapping) else {} if node is None else {None: node}
    borrowed = False
    for topic in nodes:
        if topic is not None and topic not in given:
            if None not in given:
                raise ScanbatchError(f"--node {topic}={nodes[topic]}: no --chain for topic {topic}")
            given[topic] = given[None]
            borrowed = True
    chains = []
    for topic, source in given.items():
        name, text = _chain_text(source)
        wanted = nodes.get(topic, nodes.get(None))
        try:
            parse_chain(text, name, flavour, wanted)
        except ScanbatchError:
            if topic is not None or not borrowed or None in nodes:
                raise
            continue  # the file holds several nodes' chains and the nodes given took them: it serves those only
        chains.append(ChainText(topic, name, text, wanted))
    return tuple(chains)


def _chain_text(source: str | os.PathLike[str]) -> tuple[str, str]:
    """(name, YAML text) of a chain file, or of YAML text given as such (a string holding a line break)."""
    from scanbatch.bounded_yaml import read_text
    from scanbatch.chain.config import MAX_CHAIN_BYTES

    if isinstance(source, str) and "\n" in source:
        return "<chain text>", source
    path = Path(source)
    try:
        return str(path), read_text(path, MAX_CHAIN_BYTES)
    except FileNotFoundError:
        raise ScanbatchError(f"{path}: chain file not found") from None
    except (OSError, ValueError) as err:
        raise ScanbatchError(f"{path}: cannot read chain file: {err}") from None


def check_options(options: RecordingOptions) -> list[str]:
    """Check everything about the options that does not depend on a recording, before any work, as ``scanbatch
    filter`` does before it reads; return the chains' warnings (with ``strict``, the first is an error)."""
    from scanbatch.chain.chain import FilterChain, check_disabled
    from scanbatch.output_choice import choose_output

    if options.replace and options.output_topics:
        raise ScanbatchError("--replace and --output-topic exclude each other")
    configs = _configs(options)
    check_disabled(configs.values(), options.disable)
    notes = list(
        dict.fromkeys(
            note for c in configs.values() for note in FilterChain(c, options.disable, options.flavour).warnings
        )
    )
    if options.strict and notes:
        more = len(notes) - 1
        more_text = f"; {more} more warning{'s' if more > 1 else ''}" if more else ""
        raise ScanbatchError(f"{notes[0]} (refused: --strict{more_text})")
    _filter_options(options, configs)  # the transform and cloud options
    if options.format:  # --storage and --compression against --format (else against each output's family)
        name = {"mcap": "x.mcap", "rosbag1": "x.bag"}.get(options.format, "x")
        choose_output(name, options.format, options.storage, options.compression)
    return notes


def filter_one(source: str | IO[bytes], name: str, output: str, options: RecordingOptions, force: bool) -> Any:
    """Filter one recording into ``output`` as ``scanbatch filter SOURCE OUTPUT`` does (output checks, the output
    written beside and renamed into place, the lost-data accounting) and return its RunSummary.

    ``source`` is a path, or an MCAP file opened for reading (object storage, read with ranged reads) whose name
    is ``name``. Without ``options.format`` the output is of the input's family. Raises ScanbatchError for a
    recording that cannot be filtered, before any output exists.
    """
    from scanbatch.cli import _filter_into
    from scanbatch.io import MCAP, detect_input, open_reader
    from scanbatch.io.destination import check_output, input_guards
    from scanbatch.io.mcap import McapReader
    from scanbatch.output_choice import choose_output

    filter_options = _filter_options(options, _configs(options))
    if isinstance(source, str):
        family, recording = detect_input(source)
        guards = input_guards(source, recording, [], stdin=False)
    else:
        family, guards = MCAP, []
    claimed = _SUFFIX_FAMILY.get(Path(output).suffix.lower())
    if options.format is None and claimed not in (None, family):
        raise ScanbatchError(f"{name}: its content is a {family} recording, not what its name says; give --format")
    destination = check_output(output, guards, force)
    choice = choose_output(output, options.format or family, options.storage, options.compression)
    if isinstance(source, str):
        reader = open_reader(source, options.strict, options.max_chunk_size)
    else:
        reader = McapReader(source, name, options.strict, max_chunk=options.max_chunk_size)
    try:
        summary = _filter_into(reader, destination, choice, filter_options, None)
    finally:
        reader.close()
    summary.input = name
    return summary


def _configs(options: RecordingOptions) -> dict[str | None, Any]:
    return {c.topic: _parsed(c, options.flavour) for c in options.chains}


@functools.lru_cache(maxsize=64)
def _parsed(chain: ChainText, flavour: str | None) -> Any:
    """A chain's ChainConfig (immutable), parsed once per worker: YAML costs more than filtering a small file."""
    from scanbatch.chain.config import parse_chain

    return parse_chain(chain.text, chain.source, flavour, chain.node)


def _filter_options(options: RecordingOptions, configs: dict[str | None, Any]) -> Any:
    from scanbatch.cli import _parse_tf_options
    from scanbatch.pipeline import FilterOptions

    tf = _parse_tf_options(
        options.tf_topics,
        options.tf_static_topics,
        options.static_transforms,
        options.tf_wait,
        tuple(f"{topic}={cloud}" if topic else cloud for topic, cloud in options.cloud_topics),
        options.cloud_frame,
    )
    return FilterOptions(
        chains=configs,
        topics=options.topics,
        output_topics=dict(options.output_topics),
        replace=options.replace,
        disabled=options.disable,
        compat=options.flavour,
        batch_size=options.batch_size,
        **tf,
    )


def summary_dict(summary: Any) -> dict[str, Any]:
    """A run summary as plain data, the fields of ``scanbatch filter --json``."""
    from scanbatch.report import summary_dict as as_dict

    return as_dict(summary)


def summary_from_dict(data: dict[str, Any]) -> Any:
    """The RunSummary that ``summary_dict`` made ``data`` of (a recording done before, kept in the manifest)."""
    from scanbatch.chain.chain import FilterStats
    from scanbatch.pipeline import RunSummary, TopicSummary

    def fields(cls: type, row: dict[str, Any]) -> dict[str, Any]:
        names = {f.name for f in dataclasses.fields(cls)}
        return {k: v for k, v in row.items() if k in names}

    topics = []
    for row in data.get("topics", []):
        stats = [FilterStats(**fields(FilterStats, f)) for f in row.get("filters", [])]
        topics.append(TopicSummary(**(fields(TopicSummary, row) | {"filters": stats})))
    return RunSummary(**(fields(RunSummary, data) | {"topics": topics}))


def over_limit(summary: Any, max_changed: float) -> list[str]:
    """``--max-changed PCT``: a line for every topic whose chain changed more than PCT % of its beams."""
    from scanbatch.report import over_limit as lines

    return lines(summary, max_changed)
