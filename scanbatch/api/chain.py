"""Chains for Python callers: ``load_chain`` a laser_filters YAML file (or its text) and ``apply`` it to batches."""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from scanbatch.chain.chain import FilterChain, FilterStats
from scanbatch.chain.chain_set import ChainSet
from scanbatch.chain.config import ChainConfig, parse_chain
from scanbatch.chain.config import load_chain as load_chain_file
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.scan import ScanBatch

if TYPE_CHECKING:
    from scanbatch.tf.buffer import TransformBuffer

#: A chain file's path, or the YAML text of a chain (a string holding a line break).
ChainSource = str | os.PathLike[str]
TEXT_SOURCE = "<chain text>"  # how errors and summaries name a chain given as YAML text


def load_config(source: ChainSource, flavour: str | None = None, node: str | None = None) -> ChainConfig:
    """The chain a file (or YAML text) holds, read as ROS reads it (see scanbatch.chain.config)."""
    if isinstance(source, str) and "\n" in source:
        return parse_chain(source, TEXT_SOURCE, flavour, node)
    return load_chain_file(os.fspath(source), flavour, node)


def load_chain(source: ChainSource, flavour: str | None = None, node: str | None = None) -> Chain:
    """A laser_filters chain from a YAML file or its text.

    ``flavour`` (``"ros1"``: as Noetic, ``"ros2"``: as the newest ROS 2 release) overrides the one the file's
    layout implies, as ``--compat`` does; ``node`` picks one node's chain in a file holding several.
    Raises ScanbatchError (with the file and line) for a chain ROS would refuse.
    """
    return Chain(FilterChain(load_config(source, flavour, node), flavour=flavour))


@dataclass
class ChainResult:
    """What ``Chain.apply`` did to a batch: the scans that passed, filtered, and what each filter did."""

    runs: list[ScanBatch]  # the output, as consecutive runs of one beam count (one run but for angular bounds)
    passed: np.ndarray  # (n,) bool: which scans of the input came out (a filter failed the others)
    stats: list[FilterStats]  # per filter, what it did in this call
    _empty: ScanBatch = field(repr=False, default_factory=lambda: ScanBatch.empty(0, 0, 0))

    @property
    def batch(self) -> ScanBatch:
        """The output as one batch; ``index`` holds each scan's row in the input batch."""
        if len(self.runs) == 1:
            return self.runs[0]
        if not self.runs:
            return self._empty
        if len({(r.beams, r.intensities.shape[1]) for r in self.runs}) > 1:
            raise ScanbatchError("the chain cut the scans to different beam counts: read ChainResult.runs")
        return ScanBatch.concatenate(self.runs)


class Chain:
    """A loaded chain. ``apply`` filters one batch after another, as a laser_filters node filters the scans of
    one laser: stateful filters (medians, speckle's history) keep what they saw across calls, so use one Chain
    per scan topic, in time order."""

    def __init__(self, chain: FilterChain) -> None:
        self._chain = chain

    @property
    def config(self) -> ChainConfig:
        return self._chain.config

    @property
    def flavour(self) -> str:
        """``"ros1"`` or ``"ros2"``: whose defaults and behaviour the filters follow."""
        return self._chain.flavour

    @property
    def names(self) -> list[str]:
        """The filters' names, in chain order."""
        return [stats.name for stats in self._chain.stats]

    @property
    def warnings(self) -> list[str]:
        """Where ROS reads the chain otherwise than it seems to say (ignored filters, clamped values)."""
        return list(self._chain.warnings)

    @property
    def stateful(self) -> bool:
        return self._chain.stateful

    @property
    def needs_transforms(self) -> bool:
        """Whether a filter looks frames up (give ``apply`` the recording's transforms)."""
        return bool(self._chain.tf_frames())

    @property
    def stats(self) -> list[FilterStats]:
        """Per filter, what it did in every call so far."""
        return list(self._chain.stats)

    def apply(self, batch: ScanBatch, transforms: TransformBuffer | None = None) -> ChainResult:
        """Filter ``batch``; ``transforms`` (``Recording.transforms()``, ``static_transforms(...)``) for the
        frame-aware filters, which fail every scan whose frames they cannot look up without them."""
        n = len(batch)
        before = [(s.scans, s.beams_changed, s.scans_failed) for s in self._chain.stats]
        rows = batch.replace(index=np.arange(n, dtype=np.int64), ok=np.ones(n, bool))
        runs = self._chain.runs(rows, FilterContext(tf=transforms))
        passed = np.zeros(n, bool)
        for run in runs:
            passed[run.index] = True
        stats = [
            FilterStats(s.name, s.type, s.enabled, s.scans - b[0], s.beams_changed - b[1], s.scans_failed - b[2])
            for s, b in zip(self._chain.stats, before, strict=True)
        ]
        return ChainResult(runs, passed, stats, rows.select(np.zeros(n, bool)))


#: One chain for every scan topic, or (a mapping) a chain per topic, the key None for the others.
ChainsSource = ChainSource | Chain | Mapping[str | None, ChainSource | Chain]


def chain_set(
    chains: ChainsSource,
    node: str | Mapping[str | None, str] | None = None,
    flavour: str | None = None,
    disable: Collection[str] = (),
) -> ChainSet:
    """The chains of a run: one for every scan topic, or a mapping of topic (None: the others) to chain.

    ``node`` picks the node's chain in a file with several; a mapping gives each topic its node, and a topic
    with a node but no chain of its own reads the default chain's file for that node (one file may hold a
    front and a rear laser's chains). ``disable`` names filters to skip; an unknown name is an error.
    """
    given: dict[str | None, ChainSource | Chain] = dict(chains) if isinstance(chains, Mapping) else {None: chains}
    nodes: dict[str | None, str] = dict(node) if isinstance(node, Mapping) else {} if node is None else {None: node}
    borrowed = False
    for topic in nodes:
        if topic is not None and topic not in given:
            if None not in given:
                raise ScanbatchError(f"--node {topic}={nodes[topic]}: no --chain for topic {topic}")
            given[topic] = given[None]
            borrowed = True
    configs: dict[str | None, ChainConfig] = {}
    for topic, source in given.items():
        if isinstance(source, Chain):
            configs[topic] = source.config
            continue
        try:
            configs[topic] = load_config(source, flavour, nodes.get(topic, nodes.get(None)))
        except ScanbatchError:
            if topic is not None or not borrowed or None in nodes:
                raise
            # the file holds several nodes' chains and the nodes given took them: it serves those topics only
    return ChainSet(configs, disable, flavour)


def static_transforms(*transforms: tuple[str, str, float, float, float, float, float, float]) -> TransformBuffer:
    """A transform buffer holding static transforms, each ``(parent, child, x, y, z, yaw, pitch, roll)`` in metres
    and radians as static_transform_publisher takes them, for ``Chain.apply``."""
    from scanbatch.job.tf_stage import static_record
    from scanbatch.tf.buffer import TransformBuffer

    buffer = TransformBuffer()
    for transform in transforms:
        buffer.set_transform(static_record(*transform), static=True, pinned=True)
    return buffer
