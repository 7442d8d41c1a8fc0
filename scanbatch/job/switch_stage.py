"""The job's switching filters, in one room: where the recording starts, the topics their conditions (and
``--replay-params``' recorded changes) are read from, and the batches held until those are known for them.

Nothing here runs unless a chain has windows or conditions, or parameters are replayed.

A batch is filtered once the recording has gone past its last scan's log time (a message logged later was
seen, or the input ended): every condition message and parameter change logged at or before its scans has
been read by then, wherever it lies in the recording (the same chunk, another chunk copied whole, another
encoding), so the result does not depend on how scans are batched. A recording far out of log-time order
can still bring one late; that is counted and said.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping

import numpy as np

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.chain_set import ChainSet
from scanbatch.chain.config import ChainConfig
from scanbatch.chain.follow import Followed
from scanbatch.chain.replay import Replay
from scanbatch.io import Chunk, Connection, RawMessage, Table
from scanbatch.job.batching import Pending

OnBatch = Callable[[list[Pending], "np.ndarray | None"], None]  # filter a batch (with its tf versions) now


class SwitchedScans:
    """One scan topic's batches, held until the recording has gone past them, then filtered in order by a chain
    placed in the recording (``FilterChain.follow``) before its first batch."""

    def __init__(self, stage: SwitchStage, chain: FilterChain, config: ChainConfig, node: str | None, run: OnBatch):
        self.stage = stage
        self.chain = chain
        self.config = config
        self.node = node  # whose recorded parameter changes the chain replays (None: none)
        self.run = run
        self.items: deque[tuple[int, list[Pending], np.ndarray | None]] = deque()  # (last log time, batch, versions)

    def hold(self, scans: list[Pending], versions: np.ndarray | None = None) -> None:
        self.items.append((max(message.log_time for message, _ in scans), scans, versions))
        self.stage.release()

    def release(self, horizon: int | None, final: bool) -> None:
        while self.items and (final or (horizon is not None and self.items[0][0] < horizon)):
            last, scans, versions = self.items.popleft()
            self.stage.reached(last)
            self.stage.follow(self.chain, self.config, self.node)
            self.run(scans, versions)


class SwitchStage:
    """Windows, conditions and recorded parameter changes for the chains of one run."""

    def __init__(self, chains: ChainSet, nodes: Mapping[str | None, str] | None = None) -> None:
        replay = None if nodes is None else Replay([(nodes[key], config) for key, config in chains.configs.items()])
        self.chains = chains
        self.nodes = nodes
        self.followed = Followed(chains, replay)
        self.replay = replay
        self.origin_ns: int | None = None  # the log time of the recording's first message
        self.horizon_ns: int | None = None  # the latest log time seen so far
        self._topics: list[SwitchedScans] = []
        self._followed: list[tuple[FilterChain, str | None]] = []  # chains placed in the recording, their node

    @classmethod
    def create(cls, chains: ChainSet, nodes: Mapping[str | None, str] | None) -> SwitchStage | None:
        """The stage for a run's chains (``nodes``: per chain key, the node whose recorded changes are replayed;
        None: no replay); None when no chain switches and nothing is replayed (then nothing costs anything)."""
        if nodes is None and not any(chain.switched for chain in chains):
            return None
        return cls(chains, nodes)

    def attach(self, topic: str, chain: FilterChain, run: OnBatch) -> SwitchedScans | None:
        """A new scan topic's held batches (``run`` filters one), or None when its chain neither switches nor
        replays anything (its batches are filtered at once)."""
        if self.nodes is None and not chain.switched:
            return None
        key = self.chains.key(topic)
        node = None if self.nodes is None else self.nodes[key]
        switched = SwitchedScans(self, chain, self.chains.configs[key], node, run)
        self._topics.append(switched)
        return switched

    @property
    def connection_ids(self) -> frozenset[int]:
        return self.followed.connection_ids

    def watch(self, connection: Connection) -> bool:
        return self.followed.watch(connection)

    def chunk(self, chunk: Chunk | Table) -> None:
        """A chunk (or table) goes by: the recording's first message is in the first one."""
        if self.origin_ns is None:
            first = next(iter(chunk.messages()), None)
            if first is not None:
                self.start(first.log_time)

    def start(self, log_time: int) -> None:
        """The log time of the recording's first message (the origin of windows given in seconds)."""
        if self.origin_ns is None:
            self.origin_ns = log_time

    def see(self, message: RawMessage) -> None:
        """A message the job reads (any topic): it moves the horizon on, and a followed one is taken in."""
        self.start(message.log_time)
        if message.connection.id in self.followed.connection_ids:
            self.followed.add(message)
        if self.horizon_ns is None or message.log_time > self.horizon_ns:
            self.horizon_ns = message.log_time
            self.release()

    def follow(self, chain: FilterChain, config: ChainConfig, node: str | None) -> None:
        """Place a topic's chain in the recording before it filters its first batch."""
        if chain.activity is not None:
            return
        queues = None if self.replay is None or node is None else self.replay.queues_for(node, config)
        chain.follow(self.origin_ns or 0, self.followed.timelines, queues)
        self._followed.append((chain, node))

    def release(self, final: bool = False) -> None:
        """Filter the held batches the recording has gone past (all of them at its end), each topic in order."""
        for topic in self._topics:
            topic.release(self.horizon_ns, final)

    def reached(self, last_ns: int) -> None:
        """A batch whose last scan was logged at ``last_ns`` is filtered now (a message before it comes late)."""
        if self.followed.evaluated_ns is None or last_ns > self.followed.evaluated_ns:
            self.followed.evaluated_ns = last_ns

    def finish(self, seen: Mapping[str, Connection]) -> list[str]:
        """After the input: the held batches filtered, a missing condition topic refused (ScanbatchError), the
        changes after the last scan taken, and what to say (one line each)."""
        self.release(final=True)
        self.followed.check(seen)
        notes = self.followed.notes(seen)
        for chain, _ in self._followed:
            assert chain.activity is not None
            chain.activity.finish()
            notes += chain.activity.startup_notes()
        return list(dict.fromkeys(notes))

    def check(self, seen: Mapping[str, Connection]) -> None:
        """Refuse a condition topic the recording does not have (once its connections are known)."""
        self.followed.check(seen)
