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
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import ChainConfig
from scanbatch.chain.follow import Followed
from scanbatch.chain.replay import Replay
from scanbatch.io import Connection, RawMessage


class _Waiting:
    """One scan topic's batches held until the recording has gone past them, in order."""

    def __init__(self, run: Callable[..., None]) -> None:
        self.run = run  # filters one held batch: run(*item)
        self.items: deque[tuple[int, tuple[Any, ...]]] = deque()  # (last log time, the batch's arguments)


class SwitchStage:
    """Windows, conditions and recorded parameter changes for the chains of one run."""

    def __init__(self, chains: Iterable[FilterChain], replay: Replay | None = None) -> None:
        self.followed = Followed(chains, replay)
        self.replay = replay
        self.origin_ns: int | None = None  # the log time of the recording's first message
        self.horizon_ns: int | None = None  # the latest log time seen so far
        self._waiting: list[_Waiting] = []
        self._followed: list[tuple[FilterChain, str | None]] = []  # chains placed in the recording, their node

    @staticmethod
    def create(
        configs: Mapping[str | None, ChainConfig], chains: Iterable[FilterChain], nodes: Mapping[str | None, str] | None
    ) -> SwitchStage | None:
        """The stage for a run's chains (``nodes``: each chain's node whose recorded changes are replayed, None for
        no replay); None when no chain switches and nothing is replayed (then nothing costs anything)."""
        chains = list(chains)
        if nodes is None and not any(chain.switched for chain in chains):
            return None
        replay = None if nodes is None else Replay([(nodes[key], config) for key, config in configs.items()])
        return SwitchStage(chains, replay)

    @property
    def connection_ids(self) -> frozenset[int]:
        return self.followed.connection_ids

    def watch(self, connection: Connection) -> bool:
        return self.followed.watch(connection)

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

    def waiting(self, run: Callable[..., None]) -> _Waiting:
        """A scan topic's queue of held batches; ``run(*item)`` filters one."""
        queue = _Waiting(run)
        self._waiting.append(queue)
        return queue

    def hold(self, queue: _Waiting, last_ns: int, *item: Any) -> None:
        queue.items.append((last_ns, item))
        self.release()

    def release(self, final: bool = False) -> None:
        """Filter the held batches the recording has gone past (all of them at its end), each topic in order."""
        horizon = self.horizon_ns
        for queue in self._waiting:
            while queue.items and (final or (horizon is not None and queue.items[0][0] < horizon)):
                last, item = queue.items.popleft()
                if self.followed.evaluated_ns is None or last > self.followed.evaluated_ns:
                    self.followed.evaluated_ns = last
                queue.run(*item)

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
