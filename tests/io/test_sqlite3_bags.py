"""ROS 2 sqlite3 bags: the file copy, the row copy, write-ahead logs and what metadata.yaml forgets."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from range_cases import originals, simulated
from recordings import ROS2_STORE, SCAN, _scan_message, read_back, write_recording


def _rows(db):
    import sqlite3

    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
        topics = dict(conn.execute("SELECT id, name FROM topics"))
        return topics, conn.execute("SELECT id, topic_id, timestamp, data FROM messages ORDER BY id").fetchall()


def test_sqlite_copy_counts_rows_not_metadata(tmp_path, range_chain, run_cli):
    """A topic whose metadata.yaml count is 0 still has its rows copied (they were silently dropped)."""
    bag = write_recording(tmp_path / "stale", "rosbag2", "sqlite3", simulated(10))
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    start = text.index("name: /tf")
    head, tail = text[:start], text[start:]
    meta.write_text(head[: head.rindex("message_count:")] + "message_count: 0\n    topic_metadata:\n      " + tail)
    output = tmp_path / "out"
    assert run_cli("filter", bag, output, "--chain", range_chain, "--storage", "sqlite3", "-q").exit_code == 0
    assert originals(output) == originals(bag)


def test_a_lone_db3_is_read_alone(tmp_path, range_chain, run_cli):
    bag = write_recording(tmp_path / "bag", "rosbag2", "sqlite3", simulated(7))
    loose = tmp_path / "loose"
    loose.mkdir()
    shutil.copy(next(bag.glob("*.db3")), loose / "run1.db3")
    write_recording(loose / "other.mcap", "mcap", "cdr", simulated(11))
    result = run_cli("filter", loose / "run1.db3", tmp_path / "out.mcap", "--chain", range_chain, "--json")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["topics"][0]["scans_in"] == 7


def test_a_sqlite3_bag_is_adopted_whole_with_new_topics_after_its_own(tmp_path, range_chain, run_cli):
    """sqlite3 to sqlite3: the output database starts as a file copy of the input (same rows, ids and topic
    ids); the filtered topics are created after the input's, so they take new ids; rosbags reads it all."""
    bag = write_recording(
        tmp_path / "in", "rosbag2", "sqlite3", simulated(40), more_scans={"/scan_rear": simulated(40, seed=9)}
    )
    output = tmp_path / "out"
    assert run_cli("filter", bag, output, "--chain", range_chain, "--storage", "sqlite3", "-q").exit_code == 0
    topics_in, rows_in = _rows(next(bag.glob("*.db3")))
    topics_out, rows_out = _rows(next(output.glob("*.db3")))
    assert {i: topics_out[i] for i in topics_in} == topics_in
    assert sorted(set(topics_out) - set(topics_in)) == [len(topics_in) + 1, len(topics_in) + 2]
    assert {topics_out[i] for i in set(topics_out) - set(topics_in)} == {"/scan_filtered", "/scan_rear_filtered"}
    assert rows_out[: len(rows_in)] == rows_in
    assert len(rows_out) == len(rows_in) + 80
    assert originals(output) == originals(bag)
    filtered = [m for m in read_back(output) if m.topic.endswith("_filtered")]
    assert len(filtered) == 80 and all(m.log_time > 0 for m in filtered)


def test_an_adopted_bag_keeps_a_topic_nothing_was_written_on(tmp_path, run_cli):
    """A chain that fails every scan still leaves its (empty) filtered topic in metadata.yaml and the db."""
    never = tmp_path / "never.yaml"
    never.write_text(
        "scan_filter_chain:\n- {name: f, type: laser_filters/LaserScanBoxFilter, params: {box_frame: nowhere,"
        " min_x: 0, max_x: 1, min_y: 0, max_y: 1, min_z: 0, max_z: 1}}\n"
    )
    bag = write_recording(tmp_path / "in", "rosbag2", "sqlite3", simulated(5))
    output = tmp_path / "out"
    result = run_cli("filter", bag, output, "--chain", never, "--storage", "sqlite3", "-q")
    assert result.exit_code == 0, result.output
    topics, _ = _rows(next(output.glob("*.db3")))
    assert "/scan_filtered" in topics.values()
    assert "/scan_filtered" in (output / "metadata.yaml").read_text()
    assert originals(output) == originals(bag)


def test_rows_still_in_a_write_ahead_log_are_not_missed(tmp_path, range_chain, run_cli):
    """A recorder that left its database in WAL mode, log not yet checkpointed: its rows are copied too."""
    import sqlite3

    bag = write_recording(tmp_path / "in", "rosbag2", "sqlite3", simulated(10))
    db = next(bag.glob("*.db3"))
    recorder = sqlite3.connect(db)
    try:
        recorder.execute("PRAGMA journal_mode=WAL")
        recorder.execute("PRAGMA wal_autocheckpoint=0")
        row = recorder.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id DESC LIMIT 1").fetchone()
        recorder.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)", (row[0], row[1] + 1, row[2])
        )
        recorder.commit()
        assert Path(f"{db}-wal").stat().st_size > 0
        output = tmp_path / "out"
        result = run_cli("filter", bag, output, "--chain", range_chain, "--storage", "sqlite3", "-q")
        assert result.exit_code == 0, result.output
        with sqlite3.connect(db) as fresh:
            count = fresh.execute("SELECT COUNT(*) FROM messages").fetchone()[0]
        _, rows_out = _rows(next(output.glob("*.db3")))
        assert len(rows_out) - len([m for m in read_back(output) if m.topic.endswith("_filtered")]) == count
    finally:
        recorder.close()


def test_a_topic_metadata_yaml_forgets_is_read_from_the_database(tmp_path, range_chain, run_cli):
    """A topic with messages in the .db3 but not in metadata.yaml: read from the database (it was dropped,
    and with the file copy its rows were relabelled as the filtered topic)."""
    import yaml

    bag = write_recording(tmp_path / "in", "rosbag2", "sqlite3", simulated(20))  # topics: /scan, /tf, /chatter
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["topics_with_message_count"] = [
        t for t in info["topics_with_message_count"] if t["topic_metadata"]["name"] != "/chatter"
    ]
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    output = tmp_path / "out"
    result = run_cli("filter", bag, output, "--chain", range_chain, "--storage", "sqlite3")
    assert result.exit_code == 0, result.output
    assert "metadata.yaml does not list /chatter" in result.stderr
    messages = read_back(output)
    assert sum(m.topic == "/scan_filtered" for m in messages) == 20
    assert sum(m.topic == "/chatter" for m in messages) == 3
    assert all(m.msgtype.endswith("LaserScan") for m in messages if m.topic == "/scan_filtered")


def _bag_with_a_broken_overflow_page(path):
    """/scan plus one 100 kB /chatter message whose overflow chain points past the end of the file."""
    from recordings import _qos, serialize
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Bag2Writer

    string = "std_msgs/msg/String"
    with Bag2Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        scan = writer.add_connection("/scan", SCAN, typestore=ROS2_STORE, offered_qos_profiles=[_qos(False)])
        chatter = writer.add_connection("/chatter", string, typestore=ROS2_STORE, offered_qos_profiles=[_qos(False)])
        for i, s in enumerate(simulated(20)):
            stamp = s.sec * 10**9 + s.nsec
            writer.write(scan, stamp, serialize(_scan_message(s, ROS2_STORE), SCAN, "cdr"))
            if i == 10:
                writer.write(chatter, stamp + 1, serialize(ROS2_STORE.types[string](data="x" * 100_000), string, "cdr"))
    db = path / f"{path.name}.db3"
    raw = bytearray(db.read_bytes())
    size = int.from_bytes(raw[16:18], "big")
    page = next(p for p in range(len(raw) // size) if raw[p * size + 4 : (p + 1) * size] == b"x" * (size - 4))
    raw[page * size : page * size + 4] = (0x7FFFFF00).to_bytes(4, "big")
    db.write_bytes(bytes(raw))
    return path


def test_a_damaged_database_is_not_copied_blind(tmp_path, range_chain, run_cli):
    """The file copy is checked: a damaged input is copied row by row instead, what could not be read is
    reported (exit 1), and the output passes sqlite's own check; --strict refuses it."""
    import sqlite3

    bag = _bag_with_a_broken_overflow_page(tmp_path / "in")
    output = tmp_path / "out"
    result = run_cli("filter", bag, output, "--chain", range_chain, "--storage", "sqlite3", "-q")
    assert result.exit_code == 1, result.output
    assert "the SQLite database is damaged" in result.stderr and "1 of its messages could not be read" in result.stderr
    with sqlite3.connect(f"file:{next(output.glob('*.db3'))}?mode=ro", uri=True) as conn:
        assert conn.execute("PRAGMA quick_check").fetchone()[0] == "ok"
    messages = read_back(output)
    assert sum(m.topic == "/scan" for m in messages) == 20 and sum(m.topic == "/scan_filtered" for m in messages) == 20
    assert not any(m.topic == "/chatter" for m in messages)
    refused = run_cli("filter", bag, tmp_path / "strict", "--chain", range_chain, "--storage", "sqlite3", "--strict")
    assert refused.exit_code == 1 and "refused: --strict" in refused.stderr
    assert not (tmp_path / "strict").exists()


def test_clouds_into_a_ros2_bag_keep_the_input_topic_ids(tmp_path, range_chain, run_cli):
    """A cloud topic is a new topic too: created after the input's, so the database is still adopted."""
    bag = write_recording(tmp_path / "in", "rosbag2", "sqlite3", simulated(10))
    output = tmp_path / "out"
    result = run_cli(
        "filter",
        bag,
        output,
        "--chain",
        range_chain,
        "--storage",
        "sqlite3",
        "--cloud-topic",
        "/cloud",
        "--cloud-frame",
        "laser",
        "-q",
    )
    assert result.exit_code == 0, result.output
    topics_in, rows_in = _rows(next(bag.glob("*.db3")))
    topics_out, rows_out = _rows(next(output.glob("*.db3")))
    assert {i: topics_out[i] for i in topics_in} == topics_in
    assert rows_out[: len(rows_in)] == rows_in
    assert sum(m.topic == "/cloud" for m in read_back(output)) == 10


def test_rows_in_a_write_ahead_log_are_read_message_by_message_too(tmp_path, range_chain, run_cli):
    """Where messages are read row by row (here: a bag of two storage files), a log's rows are read too (rosbags'
    reader, which scanbatch used there, skipped them, and scanbatch reported them lost); nothing is written
    beside the database."""
    import sqlite3

    import yaml

    bag = write_recording(tmp_path / "in", "rosbag2", "sqlite3", simulated(5))
    db = next(bag.glob("*.db3"))
    second = db.with_name("in_1.db3")
    shutil.copyfile(db, second)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = [db.name, second.name]
    info["files"] = info["files"] + [dict(info["files"][0], path=second.name)]
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    recorder = sqlite3.connect(second)
    try:
        recorder.execute("PRAGMA journal_mode=WAL")
        recorder.execute("PRAGMA wal_autocheckpoint=0")
        recorder.execute(
            "INSERT INTO messages (topic_id, timestamp, data) SELECT topic_id, timestamp + 1, data FROM messages"
        )
        recorder.commit()
        rows = [
            (topic, t, bytes(data))
            for conn in (sqlite3.connect(f"file:{db}?mode=ro", uri=True), recorder)
            for topic, t, data in conn.execute(
                "SELECT t.name, m.timestamp, m.data FROM messages m JOIN topics t ON m.topic_id = t.id"
            )
        ]
        beside = sorted(p.name for p in bag.iterdir())
        output = tmp_path / "out"
        result = run_cli("filter", bag, output, "--chain", range_chain, "--json")
        assert result.exit_code == 0, result.output
        assert json.loads(result.stdout)["messages_in"] == len(rows) == 33
        assert sorted(p.name for p in bag.iterdir()) == beside
    finally:
        recorder.close()
    kept = [m for m in read_back(output) if not m.topic.endswith("_filtered")]
    assert sorted((m.topic, m.log_time, m.data) for m in kept) == sorted(rows)
    assert sum(m.topic == "/scan_filtered" for m in read_back(output)) == 15
