"""The one place where a fleet meets the one-recording job, ``scanbatch.api.run.filter_recording`` (what
``scanbatch filter`` runs): checking the options once, filtering one recording, and the summary as data.
Everything else in scanbatch.fleet goes through these functions.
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
    "scanbatch.api.run",
    "scanbatch.report.text",
    "scanbatch.io.mcap.reader",
    "scanbatch.io.mcap.writer",
    "scanbatch.io.rosbag1.reader",
    "scanbatch.io.rosbag1.writer",
    "scanbatch.io.rosbag2.reader",
    "scanbatch.io.rosbag2.sqlite_writer",
    "scanbatch.io.rosbag2.mcap_storage",
)

#: A chain file's path or a chain's YAML text; or a mapping of topic (None: every other topic) to one of those.
ChainsSource = str | os.PathLike[str] | Mapping[str | None, "str | os.PathLike[str]"]

_SUFFIX_FAMILY = {".mcap": "mcap", ".bag": "rosbag1"}


def read_chains(
    chain: ChainsSource, node: str | Mapping[str | None, str] | None, flavour: str | None
) -> tuple[ChainText, ...]:
    """Read the chains as ``scanbatch filter`` does: one for every scan topic or one per topic, each for its node
    (a topic with a node but no chain of its own reads the default chain's file for that node)."""
    from scanbatch.api.chain import serves_only_borrowers, topic_chains
    from scanbatch.chain.config import parse_chain

    given, nodes, borrowed = topic_chains(chain, node)
    chains = []
    for topic, source in given.items():
        name, text = _chain_text(source)
        wanted = nodes.get(topic, nodes.get(None))
        try:
            parse_chain(text, name, flavour, wanted)
        except ScanbatchError:
            if not serves_only_borrowers(topic, borrowed, nodes):
                raise
            continue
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
    from scanbatch.api.chain import chain_set
    from scanbatch.api.output_choice import choose_output
    from scanbatch.api.run import cut_options, tf_options

    if options.replace and options.output_topics:
        raise ScanbatchError("--replace and --output-topic exclude each other")
    notes = chain_set(_chains(options), None, options.flavour, options.disable, _active(options)).warnings
    if options.strict and notes:
        more = len(notes) - 1
        more_text = f"; {more} more warning{'s' if more > 1 else ''}" if more else ""
        raise ScanbatchError(f"{notes[0]} (refused: --strict{more_text})")
    tf_options(**_tf(options))  # the transform and cloud options
    cut_options(  # --start/--end, the topic patterns; --encoding against --format's family where it is given
        options.start,
        options.end,
        options.include_topics,
        options.exclude_topics,
        options.format or "mcap",
        options.encoding if options.format else None,
        options.skip_unconvertible,
    )
    if options.format:  # --storage and --compression against --format (else against each output's family)
        name = {"mcap": "x.mcap", "rosbag1": "x.bag"}.get(options.format, "x")
        choose_output(name, options.format, options.storage, options.compression)
    return list(notes)


def filter_one(source: str | IO[bytes], name: str, output: str, options: RecordingOptions, force: bool) -> Any:
    """Filter one recording into ``output`` as ``scanbatch filter SOURCE OUTPUT`` does (``filter_recording``: the
    output checks, the output written beside and renamed into place, the lost-data accounting) and return its
    RunSummary.

    ``source`` is a path, or an MCAP file opened for reading (object storage, read with ranged reads) whose name
    is ``name``. Without ``options.format`` the output is of the input's family. Raises ScanbatchError for a
    recording that cannot be filtered, before any output exists.
    """
    from scanbatch.api.run import filter_recording
    from scanbatch.io import MCAP, detect_input

    family = detect_input(source)[0] if isinstance(source, str) else MCAP
    claimed = _SUFFIX_FAMILY.get(Path(output).suffix.lower())
    if options.format is None and claimed not in (None, family):
        raise ScanbatchError(f"{name}: its content is a {family} recording, not what its name says; give --format")
    summary = filter_recording(
        source if isinstance(source, str) else name,
        output,
        _chains(options),
        node={c.topic: c.node for c in options.chains if c.node} or None,  # --replay-params' node, as --node says
        flavour=options.flavour,
        disable=options.disable,
        active=_active(options),
        replay_params=options.replay_params,
        topics=options.topics,
        output_topics=dict(options.output_topics),
        replace=options.replace,
        format=options.format,
        storage=options.storage,
        compression=options.compression,
        batch_size=options.batch_size,
        max_chunk_size=options.max_chunk_size,
        start=options.start,
        end=options.end,
        include_topics=options.include_topics,
        exclude_topics=options.exclude_topics,
        encoding=options.encoding,
        skip_unconvertible=options.skip_unconvertible,
        force=force,
        strict=options.strict,
        on_warning=_said_before,
        opened=None if isinstance(source, str) else source,  # type: ignore[arg-type]
        **_tf(options),
    )
    summary.input = name
    return summary


def _active(options: RecordingOptions) -> dict[str, list[str]] | None:
    """--active as ``filter_recording`` takes it (None: the chain files' own windows)."""
    return {name: list(spans) for name, spans in options.active} or None


def _said_before(note: str) -> None:
    """A chain's warnings are said once, where the run starts (check_options), not for every recording."""


def _chains(options: RecordingOptions) -> dict[str | None, Any]:
    """The chains as ``filter_recording`` takes them: topic -> Chain, each parsed once per worker."""
    return {c.topic: _parsed(c, options.flavour) for c in options.chains}


@functools.lru_cache(maxsize=64)
def _parsed(chain: ChainText, flavour: str | None) -> Any:
    """A chain's Chain (its config is immutable), parsed once per worker: YAML costs more than filtering a small
    file."""
    from scanbatch.api.chain import Chain
    from scanbatch.chain.chain import FilterChain
    from scanbatch.chain.config import parse_chain

    return Chain(FilterChain(parse_chain(chain.text, chain.source, flavour, chain.node), flavour=flavour))


def _tf(options: RecordingOptions) -> dict[str, Any]:
    return {
        "tf_topics": options.tf_topics,
        "tf_static_topics": options.tf_static_topics,
        "static_transforms": options.static_transforms,
        "tf_wait": options.tf_wait,
        "cloud_topic": dict(options.cloud_topics) or None,
        "cloud_frame": options.cloud_frame,
    }


def summary_dict(summary: Any) -> dict[str, Any]:
    """A run summary as plain data, the fields of ``scanbatch filter --json``."""
    from scanbatch.report.text import summary_dict as as_dict

    return as_dict(summary)


def summary_from_dict(data: dict[str, Any]) -> Any:
    """The RunSummary that ``summary_dict`` made ``data`` of (a recording done before, kept in the manifest)."""
    from scanbatch.chain.chain import FilterStats
    from scanbatch.job.summary import RunSummary, TopicSummary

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
    from scanbatch.report.text import over_limit as lines

    return lines(summary, max_changed)
