"""Chains for Python callers: ``load_chain`` a laser_filters YAML file (or its text) and ``apply`` it to batches."""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from scanbatch.chain.chain import FilterChain, FilterStats
from scanbatch.chain.chain_set import ChainSet
from scanbatch.chain.config import ChainConfig, check_active, parse_chain, with_active
from scanbatch.chain.config import load_chain as load_chain_file
from scanbatch.chain.switches import active_windows
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.scan import ScanBatch

if TYPE_CHECKING:
    from scanbatch.api.recording import Recording
    from scanbatch.tf.buffer import TransformBuffer

#: A chain file's path, or the YAML text of a chain (a string holding a line break).
ChainSource = str | os.PathLike[str]
TEXT_SOURCE = "<chain text>"  # how errors and summaries name a chain given as YAML text
#: ``--active``: filter name -> its windows, each ``"FROM:TO"`` in seconds after the recording's first message.
ActiveWindows = Mapping[str, str | Sequence[str]]


def load_config(source: ChainSource, flavour: str | None = None, node: str | None = None) -> ChainConfig:
    """The chain a file (or YAML text) holds, read as ROS reads it (see scanbatch.chain.config)."""
    if isinstance(source, str) and "\n" in source:
        return parse_chain(source, TEXT_SOURCE, flavour, node)
    return load_chain_file(os.fspath(source), flavour, node)


def load_chain(
    source: ChainSource, flavour: str | None = None, node: str | None = None, active: ActiveWindows | None = None
) -> Chain:
    """A laser_filters chain from a YAML file or its text.

    ``flavour`` (``"ros1"``: as Noetic, ``"ros2"``: as the newest ROS 2 release) overrides the one the file's
    layout implies, as ``--compat`` does; ``node`` picks one node's chain in a file holding several; ``active``
    replaces the windows of the filters it names, as ``--active`` does (``{"dock_box": "12.5:40"}``).
    Raises ScanbatchError (with the file and line) for a chain ROS would refuse.
    """
    config = load_config(source, flavour, node)
    if active:
        config = with_active_windows({None: config}, active)[None]
    return Chain(FilterChain(config, flavour=flavour))


def with_active_windows(
    configs: Mapping[str | None, ChainConfig], active: ActiveWindows
) -> dict[str | None, ChainConfig]:
    """The chains with the windows of the filters ``active`` names replaced; a name no chain has is refused."""
    windows = active_windows(active)
    check_active(list(configs.values()), windows)
    return {key: with_active(config, windows) for key, config in configs.items()}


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
    per scan topic, in time order.

    A chain whose filters switch on and off (``active`` windows, ``when`` conditions) must ``follow`` the
    recording its batches come from before the first ``apply``; each scan then goes by its ``log_times_ns``."""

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
    def switched(self) -> bool:
        """Whether a filter has windows or a condition (then ``follow`` a recording before ``apply``)."""
        return self._chain.switched

    def follow(self, recording: Recording, *, replay_params: bool = False, node: str | None = None) -> list[str]:
        """Place the chain in ``recording`` (``scanbatch.open``): the origin of its windows (the recording's first
        message), what its conditions' topics say over it, and with ``replay_params`` the parameter changes
        recorded for the node (the one the chain file names, else ``node``, else scan_to_scan_filter_chain),
        each from its log time on, as ``--replay-params``. Reads the recording's first message and the topics
        followed; a condition topic it lacks is a ScanbatchError. Returns what was read around (notes)."""
        from scanbatch.api.recording import follow_chain
        from scanbatch.chain.replay import replay_node

        if self._chain.activity is not None:
            raise ScanbatchError("the chain follows a recording already: load the chain again for another")
        return follow_chain(recording, self._chain, replay_node(self.config, node) if replay_params else None)

    @property
    def stats(self) -> list[FilterStats]:
        """Per filter, what it did in every call so far."""
        return list(self._chain.stats)

    def apply(self, batch: ScanBatch, transforms: TransformBuffer | None = None) -> ChainResult:
        """Filter ``batch``; ``transforms`` (``Recording.transforms()``, ``static_transforms(...)``) for the
        frame-aware filters, which fail every scan whose frames they cannot look up without them."""
        n = len(batch)
        if self._chain.switched and self._chain.activity is None:
            raise ScanbatchError("the chain switches filters on and off: call chain.follow(recording) first")
        before = [(s.scans, s.beams_changed, s.scans_failed, s.scans_inactive) for s in self._chain.stats]
        rows = batch.replace(index=np.arange(n, dtype=np.int64), ok=np.ones(n, bool))
        runs = self._chain.runs(rows, FilterContext(tf=transforms))
        passed = np.zeros(n, bool)
        for run in runs:
            passed[run.index] = True
        stats = [
            FilterStats(
                s.name,
                s.type,
                s.enabled,
                s.scans - b[0],
                s.beams_changed - b[1],
                s.scans_failed - b[2],
                s.scans_inactive - b[3],
            )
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
    active: ActiveWindows | None = None,
) -> ChainSet:
    """The chains of a run: one for every scan topic, or a mapping of topic (None: the others) to chain.

    ``node`` picks the node's chain in a file with several; a mapping gives each topic its node, and a topic
    with a node but no chain of its own reads the default chain's file for that node (one file may hold a
    front and a rear laser's chains). ``disable`` names filters to skip, ``active`` gives filters windows (as
    ``load_chain``); an unknown name is an error.
    """
    given, nodes, borrowed = topic_chains(chains, node)
    configs: dict[str | None, ChainConfig] = {}
    for topic, source in given.items():
        if isinstance(source, Chain):
            configs[topic] = source.config
            continue
        try:
            configs[topic] = load_config(source, flavour, nodes.get(topic, nodes.get(None)))
        except ScanbatchError:
            if not serves_only_borrowers(topic, borrowed, nodes):
                raise
    if active:
        configs = with_active_windows(configs, active)
    return ChainSet(configs, disable, flavour)


def topic_chains(
    chains: Any, node: str | Mapping[str | None, str] | None
) -> tuple[dict[str | None, Any], dict[str | None, str], bool]:
    """Each topic's chain (None: the others') and node, as --chain and --node give them; a topic with a node but
    no chain of its own borrows the default chain's file (the third value: whether one did)."""
    given: dict[str | None, Any] = dict(chains) if isinstance(chains, Mapping) else {None: chains}
    nodes: dict[str | None, str] = dict(node) if isinstance(node, Mapping) else {} if node is None else {None: node}
    borrowed = False
    for topic in nodes:
        if topic is not None and topic not in given:
            if None not in given:
                raise ScanbatchError(f"--node {topic}={nodes[topic]}: no --chain for topic {topic}")
            given[topic] = given[None]
            borrowed = True
    return given, nodes, borrowed


def serves_only_borrowers(topic: str | None, borrowed: bool, nodes: Mapping[str | None, str]) -> bool:
    """Whether the default chain's file, which holds no chain for the default node, may be passed over: it holds
    several nodes' chains and the topics given those nodes took them (it serves those only)."""
    return topic is None and borrowed and None not in nodes


def static_transforms(*transforms: tuple[str, str, float, float, float, float, float, float]) -> TransformBuffer:
    """A transform buffer holding static transforms, each ``(parent, child, x, y, z, yaw, pitch, roll)`` in metres
    and radians as static_transform_publisher takes them, for ``Chain.apply``."""
    from scanbatch.job.tf_stage import static_record
    from scanbatch.tf.buffer import TransformBuffer

    buffer = TransformBuffer()
    for transform in transforms:
        buffer.set_transform(static_record(*transform), static=True, pinned=True)
    return buffer
