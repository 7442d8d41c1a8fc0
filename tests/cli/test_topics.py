"""Topics and connections: several connections of one topic, mixed encodings, clouds beside the schemas."""

from __future__ import annotations

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from range_cases import originals, simulated
from recordings import ROS2_STORE, SCAN, _scan_message, read_back, write_recording


def test_cloud_output_leaves_every_input_schema_in_place(tmp_path, range_chain, run_cli):
    """New schemas (PointCloud2) once took the id of an input schema not yet seen, so /tf decoded as a cloud."""
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", simulated())
    output = tmp_path / "out.mcap"
    result = run_cli(
        "filter", source, output, "--chain", range_chain, "--cloud-topic", "/cloud", "--cloud-frame", "laser", "-q"
    )
    assert result.exit_code == 0, result.output
    decoders = DecoderFactory()
    with output.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            decoded = decoders.decoder_for(channel.message_encoding, schema)(message.data)
            expected = {"/tf": "TFMessage", "/chatter": "String", "/cloud": "PointCloud2"}.get(
                channel.topic, "LaserScan"
            )
            assert type(decoded).__name__.endswith(expected), (channel.topic, schema.name)
    assert originals(output) == originals(source)


def test_several_connections_of_one_topic(tmp_path, range_chain, run_cli):
    """Two publishers of /scan (ROS1: two callerids) go to a ROS 2 bag, to MCAP and with --replace."""
    from recordings import ROS1_STORE, serialize
    from rosbags.rosbag1 import Writer

    source = tmp_path / "multi.bag"
    scans = simulated(10)
    with Writer(source) as writer:
        a = writer.add_connection("/scan", SCAN, typestore=ROS1_STORE, callerid="/front_driver")
        b = writer.add_connection("/scan", SCAN, typestore=ROS1_STORE, callerid="/other_driver")
        for k, scan in enumerate(scans):
            writer.write(a if k % 2 else b, 10**9 + k, serialize(_scan_message(scan, ROS1_STORE), SCAN, "ros1"))
    for target, extra in (("out.mcap", []), ("out.bag", []), ("rep.bag", ["--replace"])):
        output = tmp_path / target
        result = run_cli("filter", source, output, "--chain", range_chain, "-q", *extra)
        assert result.exit_code == 0, result.output
        stored = read_back(output)
        topic = "/scan" if extra else "/scan_filtered"
        assert len([m for m in stored if m.topic == topic]) == 10
        if target == "out.bag":
            callers = {m.connection["callerid"] for m in stored if m.topic == "/scan_filtered"}
            assert callers == {"/front_driver", "/other_driver"}  # each filtered scan keeps its publisher


def test_several_output_topics_may_not_merge(tmp_path, range_chain, run_cli):
    source = write_recording(
        tmp_path / "in.mcap", "mcap", "cdr", simulated(5), topic="/a", more_scans={"/b": simulated(5)}
    )
    result = run_cli(
        "filter",
        source,
        tmp_path / "o.mcap",
        "--chain",
        range_chain,
        "--output-topic",
        "/a=/x",
        "--output-topic",
        "/b=/x",
    )
    assert result.exit_code == 2 and "cannot both be filtered into /x" in result.stderr


def test_a_topic_mixing_encodings_keeps_each_on_its_own_channel(tmp_path, range_chain, run_cli):
    from mcap.writer import Writer
    from recordings import ROS1_STORE, serialize

    source = tmp_path / "mixed.mcap"
    scans = simulated(6)
    with source.open("wb") as stream:
        writer = Writer(stream)
        writer.start("", "tests")
        ids = {}
        for encoding, store, name, schema_encoding in (
            ("cdr", ROS2_STORE, SCAN, "ros2msg"),
            ("ros1", ROS1_STORE, "sensor_msgs/LaserScan", "ros1msg"),
        ):
            definition = store.generate_msgdef(SCAN, ros_version=2 if encoding == "cdr" else 1)[0].encode()
            ids[encoding] = writer.register_channel(
                "/scan", encoding, writer.register_schema(name, schema_encoding, definition)
            )
        for k, scan in enumerate(scans):
            encoding = "cdr" if k % 2 else "ros1"
            store = ROS2_STORE if encoding == "cdr" else ROS1_STORE
            writer.add_message(
                ids[encoding], 10**9 + k, serialize(_scan_message(scan, store), SCAN, encoding), 10**9 + k
            )
        writer.finish()
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", range_chain, "-q")
    assert result.exit_code == 0, result.output
    with output.open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == ""  # an MCAP input's profile is kept, even an empty one
        filtered = [(c.message_encoding, m.data) for _, c, m in reader.iter_messages() if c.topic == "/scan_filtered"]
    from recordings import decode_scan

    assert len(filtered) == 6
    for encoding, data in filtered:
        decode_scan(data, encoding)  # each payload decodes in its own channel's encoding
