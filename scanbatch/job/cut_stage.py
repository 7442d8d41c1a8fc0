"""The job's cut, in one room: --start/--end, the original topics it copies, and their conversion to the output's
encoding. What to keep is scanbatch.selection.cut's choice; this is where the job applies it to connections,
messages and chunks.

Nothing here runs unless a run trims, leaves topics out or converts: a plain run copies every record as before.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from scanbatch.io import Chunk, Connection, DamageLog, RawMessage, SourceInfo, Table, family_of

if TYPE_CHECKING:  # loaded by a run that cuts (a plain run's start-up does without them)
    from scanbatch.selection.cut import Cut, CutSummary, Route
    from scanbatch.selection.topics import TopicSelection
    from scanbatch.selection.window import TimeRange

Write = Callable[[RawMessage], None]  # the job's: write an original (converted where its route says so)


@dataclass(frozen=True)
class CutOptions:
    """What the output holds of the originals: their time range, their topics, their encoding."""

    time_range: TimeRange | None = None  # --start/--end (None: every message)
    topics: TopicSelection | None = None  # --include/--exclude-topic-regex (None: every topic)
    encoding: str | None = None  # the one encoding the output holds (a bag's, or MCAP's --encoding); None: as read
    skip_unconvertible: bool = False  # leave out the topics that cannot be converted instead of refusing

    def active(self, held: str | None) -> bool:
        """Whether there is anything to do to an input whose every message has encoding ``held`` (a bag's; None:
        any, an MCAP file's)."""
        trims = self.time_range is not None and not self.time_range.whole
        selects = self.topics is not None and not self.topics.everything
        return trims or selects or (self.encoding is not None and self.encoding != held)


class CutStage:
    """The job's side of a ``Cut``: connections routed, originals placed in the range and written or left out,
    chunks copied whole, left unread or read."""

    def __init__(self, cut: Cut) -> None:
        from scanbatch.selection.cut import Where

        self.cut = cut
        self._in, self._before = Where.IN, Where.BEFORE

    @classmethod
    def create(
        cls,
        options: CutOptions,
        family: str,
        source: SourceInfo,
        static_topics: tuple[str, ...],
        tf_wait_ns: int,
    ) -> CutStage | None:
        """The stage of a run that cuts or converts into ``family`` (None for a plain run); a range that misses the
        recording's span as its index states it is refused here, before any work."""
        if not options.active(family_of(source.family).encoding):
            return None
        from scanbatch.convert import Converter
        from scanbatch.selection.cut import Cut

        cut = Cut(
            options.time_range,
            options.topics,
            static_topics=static_topics,
            converter=Converter(options.encoding, family) if options.encoding is not None else None,
            skip_unconvertible=options.skip_unconvertible,
            tf_lag_ns=tf_wait_ns,
        )
        cut.begin(source.first_ns, source.last_ns)
        return cls(cut)

    # -- connections -----------------------------------------------------------------------------------

    def gather(self, connections: list[Connection]) -> None:
        """The connections an index lists up front, before they are routed (latching of converted topics)."""
        self.cut.prepare(connections)

    def route(self, connection: Connection) -> Route:
        return self.cut.route(connection)

    def check(self) -> None:
        """Refuse (one line) the topics that cannot be converted: before the first message is written."""
        self.cut.check()

    # -- messages --------------------------------------------------------------------------------------

    def admit(self, message: RawMessage, write: Write, transforms: Callable[[RawMessage], None] | None) -> bool:
        """Whether a message lies in the range (then the job filters and copies it); one before --start or at or
        after --end is kept (static transforms, latched state) or left out here, its transforms still read
        around the range (``transforms``) for frame-aware filters."""
        cut = self.cut
        if cut.trims:
            where = cut.where(message.log_time)
            if where is not self._in:
                if transforms is not None and cut.feeds_tf(message.log_time):
                    transforms(message)
                if where is self._before:
                    if (kept := cut.keep_before_start(message)) is not None:
                        write(kept)
                else:
                    cut.leave_out(message)
                return False
        if cut.before.holding:
            self.release(write)
        return True

    def release(self, write: Write) -> None:
        """The latched messages held from before --start, ahead of the range (or at the end of the input)."""
        for kept in self.cut.release():
            write(kept)

    def copied(self, message: RawMessage) -> bool:
        """Whether an original of the range is written (False: its topic is left out, and counted)."""
        if self.cut.routes[message.connection.id].copied:
            return True
        self.cut.leave_out(message)
        return False

    def payload(self, message: RawMessage) -> bytes | None:
        """An original's bytes as the output holds them (None: it does not convert; counted as lost)."""
        return self.cut.payload(message)

    # -- chunks and tables -----------------------------------------------------------------------------

    def take_apart(
        self, record: Chunk | Table, transforms: frozenset[int], followed: frozenset[int] = frozenset()
    ) -> tuple[Iterable[RawMessage], int] | None:
        """None when ``record`` may be copied whole (wholly inside the range, every connection copied as it is);
        else the messages to read of it one by one, and how many were left out unread (those of connections
        left out, or a chunk wholly outside the range: counted, never decompressed). ``transforms``: the
        connections the job reads transforms from, also around the range; ``followed``: those switching
        filters follow (conditions, parameter changes), read wherever they lie before the range's end."""
        from scanbatch.selection.cut import ChunkPlan

        cut = self.cut
        if isinstance(record, Table):  # never held: copied whole when nothing of it is cut or converted
            return None if not cut.trims and cut.copied_as_is(record.channel_ids) else (record.messages(), 0)
        span = record.span
        plan, ids = (
            cut.chunk_plan(span[0], span[1], record.channel_ids, transforms, followed)
            if span is not None
            else (ChunkPlan.READ, record.channel_ids)
        )
        if plan is ChunkPlan.COPY:
            cut.in_range(record.message_count)
            return None
        unread = {i: n for i, n in record.counts.items() if i not in ids}
        cut.skipped(unread)
        if plan is ChunkPlan.SKIP:
            return [], sum(unread.values())
        messages = record.messages() if ids == record.channel_ids else record.messages_of(ids)
        record.release()  # the messages are copies: the decompressed content can go
        return messages, sum(unread.values())

    # -- the end ---------------------------------------------------------------------------------------

    def finish(self, write: Write, damage: DamageLog) -> CutSummary:
        """Write the latched messages still held, name the messages that did not convert, say what was cut."""
        self.release(write)
        for topic, count in self.cut.losses():
            damage.note(
                f"{count} messages of {topic} do not decode as their recorded definition and cannot be converted",
                "they were left out",
                lost=True,
            )
        return self.cut.finish()
