"""The two baselines scanbatch is measured against, one process each, as a user would run them.

  python bench/baselines.py copy  FORMAT INPUT OUTPUT          # the copy floor: read every message, write it unchanged
  python bench/baselines.py naive FORMAT INPUT OUTPUT CHAIN    # the naive script: rosbags-deserialise each scan,
                                                               # run the chain on that one scan, serialise, write

Both use the format's own library with the input's compression (MCAP zstd, ROS1 lz4, ROS 2 sqlite3).
The naive script runs scanbatch's filters on a one-scan batch: the same numpy code, vectorised within
the scan, so the comparison isolates batching and I/O.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Reader as Bag1Reader
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import Reader as Bag2Reader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_typestore

SCAN = "sensor_msgs/msg/LaserScan"
Transform = Callable[[str, str, bytes], bytes | None]  # (topic, msgtype, payload) -> filtered payload or None


def copy_mcap(source: Path, target: Path, transform: Transform | None) -> None:
    with source.open("rb") as stream, target.open("wb") as out:
        reader = make_reader(stream)
        writer = McapWriter(out, compression=CompressionType.ZSTD)
        writer.start(profile=reader.get_header().profile, library="baseline")
        summary = reader.get_summary()
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        channels = {}
        for cid, ch in summary.channels.items():
            channels[cid] = writer.register_channel(ch.topic, ch.message_encoding, schemas[ch.schema_id], ch.metadata)
        filtered = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            writer.add_message(
                channels[channel.id], message.log_time, message.data, message.publish_time, message.sequence
            )
            if transform and (payload := transform(channel.topic, schema.name, message.data)) is not None:
                if channel.id not in filtered:
                    filtered[channel.id] = writer.register_channel(
                        channel.topic + "_filtered",
                        channel.message_encoding,
                        schemas[channel.schema_id],
                        channel.metadata,
                    )
                writer.add_message(
                    filtered[channel.id], message.log_time, payload, message.publish_time, message.sequence
                )
        writer.finish()


def copy_rosbag1(source: Path, target: Path, transform: Transform | None) -> None:
    from scanbatch.io.rosbag1.format import ros_lz4_compress

    writer = Bag1Writer(target)
    writer.set_compression(Bag1Writer.CompressionFormat.LZ4)
    writer.compressor = ros_lz4_compress
    with Bag1Reader(source) as reader, writer:
        conns, filtered = {}, {}
        for c in reader.connections:
            conns[c.id] = writer.add_connection(
                c.topic,
                c.msgtype,
                msgdef=c.msgdef.data,
                md5sum=c.digest,
                callerid=c.ext.callerid,
                latching=c.ext.latching,
            )
        for c, t, data in reader.messages():
            writer.write(conns[c.id], t, data)
            if transform and (payload := transform(c.topic, c.msgtype, data)) is not None:
                if c.id not in filtered:
                    filtered[c.id] = writer.add_connection(
                        c.topic + "_filtered", c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest, callerid=c.ext.callerid
                    )
                writer.write(filtered[c.id], t, payload)


def copy_rosbag2(source: Path, target: Path, transform: Transform | None) -> None:
    with Bag2Reader(source) as reader, Bag2Writer(target, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns, filtered = {}, {}
        for c in reader.connections:
            conns[c.id] = writer.add_connection(
                c.topic,
                c.msgtype,
                msgdef=c.msgdef.data,
                rihs01=c.digest,
                offered_qos_profiles=c.ext.offered_qos_profiles,
            )
        for c, t, data in reader.messages():
            writer.write(conns[c.id], t, data)
            if transform and (payload := transform(c.topic, c.msgtype, data)) is not None:
                if c.id not in filtered:
                    filtered[c.id] = writer.add_connection(
                        c.topic + "_filtered", c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest
                    )
                writer.write(filtered[c.id], t, payload)


COPIERS = {"mcap": copy_mcap, "rosbag1": copy_rosbag1, "rosbag2": copy_rosbag2}


def naive_transform(chain_path: Path, ros1: bool) -> Transform:
    """Per scan: deserialise with rosbags, run the chain on a batch of one, serialise with rosbags."""
    from scanbatch.chain.chain import FilterChain
    from scanbatch.chain.config import load_chain
    from scanbatch.filters.base import FilterContext
    from scanbatch.scan import GEOMETRY_FIELDS, ScanBatch

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    config = load_chain(chain_path)
    chains: dict[str, FilterChain] = {}
    context = FilterContext()

    def transform(topic: str, msgtype: str, data: bytes) -> bytes | None:
        if msgtype not in (SCAN, "sensor_msgs/LaserScan"):
            return None
        msg = store.deserialize_ros1(data, SCAN) if ros1 else store.deserialize_cdr(data, SCAN)
        batch = ScanBatch.empty(1, len(msg.ranges), len(msg.intensities))
        batch.ranges[0] = msg.ranges
        batch.intensities[0] = msg.intensities
        for name in GEOMETRY_FIELDS:
            getattr(batch, name)[0] = getattr(msg, name)
        batch.frame_id[0] = msg.header.frame_id
        chain = chains.setdefault(topic, FilterChain(config))
        out = chain.update(batch, context)
        if not len(out):
            return None
        msg.ranges = np.ascontiguousarray(out.ranges[0])
        msg.intensities = np.ascontiguousarray(out.intensities[0])
        return bytes(store.serialize_ros1(msg, SCAN) if ros1 else store.serialize_cdr(msg, SCAN))

    return transform


def main(argv: list[str]) -> None:
    mode, fmt, source, target = argv[:4]
    transform = naive_transform(Path(argv[4]), fmt == "rosbag1") if mode == "naive" else None
    COPIERS[fmt](Path(source), Path(target), transform)


if __name__ == "__main__":
    main(sys.argv[1:])
