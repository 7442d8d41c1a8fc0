"""The job's transforms, in one room: the TF topics read into a buffer as they go past, the scans held back until
it can answer for them, and the filtered scans written as point clouds.

Nothing here runs (and scipy is not imported) unless a chain looks frames up or clouds are asked for.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.chain_set import ChainSet
from scanbatch.codec import Layout
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.io import Connection, RawMessage
from scanbatch.job.batching import Batcher, Pending
from scanbatch.job.summary import RunSummary, TopicSummary
from scanbatch.job.topics import taken_error
from scanbatch.scan import ScanBatch
from scanbatch.tf.gate import DEFAULT_WAIT_NS, TfGate

if TYPE_CHECKING:
    from scanbatch.tf.feed import TfFeed
    from scanbatch.tf.messages import TransformRecord

DYNAMIC_TOPICS = ("/tf",)
STATIC_TOPICS = ("/tf_static",)


@dataclass(frozen=True)
class TfOptions:
    """Where the transforms come from and where clouds go (a chain that needs no transforms ignores them)."""

    topics: tuple[str, ...] = DYNAMIC_TOPICS  # tf2_msgs/TFMessage topics of dynamic transforms
    static_topics: tuple[str, ...] = STATIC_TOPICS
    required: tuple[str, ...] = ()  # TF topics the user named, which must be in the recording
    static_transforms: tuple[TransformRecord, ...] = ()  # transforms the recording lacks (--static-transform)
    wait_ns: int = DEFAULT_WAIT_NS  # log time a scan waits for its transforms
    cloud_topics: Mapping[str | None, str] = field(default_factory=dict)  # scan topic (None: any) -> cloud topic
    cloud_frame: str | None = None


def tf_feed(options: TfOptions | None = None) -> TfFeed:
    """A feed of the recording's TF topics (and the given static transforms) into one transform buffer."""
    from scanbatch.tf.feed import TfFeed  # loads scipy

    options = options or TfOptions()
    return TfFeed(options.topics, options.static_topics, options.static_transforms, options.required)


def static_record(
    parent: str, child: str, x: float, y: float, z: float, yaw: float, pitch: float, roll: float
) -> TransformRecord:
    """A static transform as static_transform_publisher takes it (metres; radians, Z-Y-X), checked."""
    import math

    from scanbatch.tf.buffer import static_transform  # loads scipy: only when transforms are given

    if not parent or not child or parent.lstrip("/") == child.lstrip("/"):
        raise ScanbatchError(f"--static-transform {parent!r} {child!r}: give two different frame names")
    if not all(math.isfinite(v) for v in (x, y, z, yaw, pitch, roll)):
        raise ScanbatchError(f"--static-transform {parent} {child}: x y z yaw pitch roll must be finite numbers")
    return static_transform(parent, child, x, y, z, yaw, pitch, roll)


OnBatch = Callable[[list[Pending], np.ndarray], None]  # filter a batch of released scans (with their versions)


class HeldScans:
    """A topic's scans held back until the transforms can answer for them (see scanbatch.tf.gate), released in
    order as batches, each scan with the buffer version of its release."""

    def __init__(self, gate: TfGate, batcher: Batcher, on_batch: OnBatch) -> None:
        self.gate = gate
        self.batcher = batcher
        self.on_batch = on_batch
        self.pending: list[Pending] = []

    def add(self, message: RawMessage, layout: Layout) -> None:
        self.pending.append((message, layout))
        self.gate.admit(message.data, layout, message.log_time)
        self.release(message.log_time)

    def release(self, now_ns: int, final: bool = False) -> None:
        """Filter the oldest held scans the transforms can answer for (or that waited long enough); ``final``:
        the end of the input answers every one."""
        ready = len(self.pending) if final else self.gate.advance(now_ns)
        if not (final or self.gate.urgent or ready >= self.batcher.batch_size):
            return
        take, self.pending = self.pending[:ready], self.pending[ready:]
        versions = self.gate.taken(len(take))
        start = 0
        for batch in self.batcher.split(take):
            self.on_batch(batch, versions[start : start + len(batch)])
            start += len(batch)


class Clouds:
    """A topic's filtered scans as sensor_msgs/PointCloud2 in one frame, each at its scan's log time."""

    def __init__(self, frame: str, handle: Any, chain: FilterChain, summary: TopicSummary) -> None:
        self.frame = frame
        self.handle = handle  # the cloud topic's output connection
        self.flavour = chain.flavour
        self.summary = summary

    def encode(self, out: ScanBatch, encoding: str, context: FilterContext) -> list[bytes | None]:
        """One cloud per scan of ``out`` (None where the transform into the cloud frame is missing)."""
        from scanbatch.filters.kernels.frame_aware import as_of, buffer_of, note_failures
        from scanbatch.tf.cloud import encode_clouds
        from scanbatch.tf.project import project

        buffer = buffer_of(context)
        points = project(out, self.frame, buffer, self.flavour, as_of=as_of(context, out))
        note_failures(buffer, f"cloud {self.summary.cloud_topic}", points)
        clouds = encode_clouds(out, points, self.frame, encoding)
        self.summary.clouds_out += sum(c is not None for c in clouds)
        self.summary.clouds_failed += sum(c is None for c in clouds)
        return clouds


class ScanTopic(Protocol):
    """What the stage needs of a scan topic of the job."""

    chain: FilterChain
    summary: TopicSummary
    batcher: Batcher

    def filter(self, scans: list[Pending], versions: np.ndarray | None = None) -> None: ...


AddConnection = Callable[[Connection, str], Any]  # the writer's add_connection


class TopicTransforms(NamedTuple):
    """What the tf stage gives one scan topic: the context its chain runs in, the scans held back, clouds."""

    context: FilterContext
    held: HeldScans | None
    clouds: Clouds | None


class TfStage:
    """The TF stream of one run and the scan topics that wait for it."""

    def __init__(self, options: TfOptions) -> None:
        self.options = options
        self.feed = tf_feed(options)
        self.held: list[HeldScans] = []
        self.cloud_topics: set[str] = set()  # the clouds' output topics
        self._default_cloud: str | None = None  # the scan topic whose clouds the default --cloud-topic takes

    @classmethod
    def create(cls, options: TfOptions, chains: ChainSet) -> TfStage | None:
        """The stage, when a chain looks transforms up or clouds are asked for; None (no cost) otherwise."""
        if options.cloud_frame is None and not chains.needs_transforms:
            return None
        return cls(options)

    @property
    def connection_ids(self) -> frozenset[int]:
        """The input connections that carry transforms."""
        return self.feed.connection_ids

    def watch(self, connection: Connection) -> None:
        self.feed.watch(connection)

    def attach(
        self, run: ScanTopic, connection: Connection, add_connection: AddConnection, in_use: Collection[str]
    ) -> TopicTransforms:
        """A new scan topic's transforms: the buffer for its chain, a gate when its chain or its clouds look
        transforms up, and its cloud output (whose topic must not be one of the topics ``in_use``)."""
        targets = list(run.chain.tf_frames())
        clouds = None
        frame = self.options.cloud_frame
        cloud_topic = self._cloud_topic(connection.topic) if frame is not None else None
        if frame is not None and cloud_topic is not None:
            if cloud_topic in in_use or cloud_topic in self.cloud_topics:
                raise taken_error(cloud_topic)
            self.cloud_topics.add(cloud_topic)
            run.summary.cloud_topic = cloud_topic
            handle = add_connection(_cloud_like(connection, cloud_topic), cloud_topic)
            clouds = Clouds(frame, handle, run.chain, run.summary)
            targets.append(frame)
        held = None
        if targets:
            gate = TfGate(self.feed.buffer, tuple(dict.fromkeys(targets)), self.options.wait_ns)
            held = HeldScans(gate, run.batcher, run.filter)
            self.held.append(held)
        return TopicTransforms(FilterContext(tf=self.feed.buffer), held, clouds)

    def _cloud_topic(self, topic: str) -> str | None:
        named = self.options.cloud_topics
        if topic in named:
            return named[topic]
        if None not in named:
            return None
        if self._default_cloud is not None:
            raise ScanbatchError(
                f"--cloud-topic {named[None]} would take the clouds of several scan topics "
                f"({self._default_cloud}, {topic}); give --cloud-topic SCAN_TOPIC=CLOUD_TOPIC for each"
            )
        self._default_cloud = topic
        return named[None]

    def message(self, message: RawMessage) -> None:
        """Release the held scans whose wait ended before this message, then take its transforms (if TF)."""
        for held in self.held:
            held.release(message.log_time)
        if self.feed.add(message):
            for held in self.held:
                held.release(message.log_time)
            self.feed.prune(held.gate for held in self.held)

    def finish(self, summary: RunSummary) -> None:
        """Every named TF topic must have been there; the run summary gets what the transforms did."""
        self.feed.check()
        summary.transforms = self.feed.summary()


def _cloud_like(like: Connection, topic: str) -> Connection:
    from scanbatch.tf.cloud import cloud_connection

    return cloud_connection(like, topic)


def with_versions(context: FilterContext, versions: np.ndarray | None) -> FilterContext:
    """The context of a batch of released scans: their "latest" lookups as of their release."""
    return context if versions is None else dataclasses.replace(context, tf_as_of=versions)
