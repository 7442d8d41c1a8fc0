"""Every corpus recording (tests/corpus.py) through `scanbatch info` and `scanbatch filter` into every output family.

Checked with readers that are not scanbatch's (tests/corpus_view.py): every original message is in the output
(topic, log and publish time, bytes), every connection with its type, definition and metadata (as far as the
output family can hold them, the rest named in a warning), attachments and metadata records; the filtered
topic has one message per scan; or the refusal is one line with the documented exit code. Into a bag of the other
encoding every message is converted (each at its log time; field for field in tests/convert), or the topics that
cannot be are named in one line. The entries marked
``fast`` run in every `make test`; `pytest -m corpus` runs the rest.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
import zstandard
from corpus import (
    VARIANTS_SCRIPT,
    Entry,
    data_entries,
    mcap_python_entries,
    mcap_variant_entries,
    other_entries,
    rosbags_entries,
    write_mcap_variants,
)
from corpus_view import ConnectionView, View, check_indexed, view_any

CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"
SCAN_TYPES = {"sensor_msgs/LaserScan", "sensor_msgs/msg/LaserScan"}
TARGETS = {  # output family -> (OUTPUT name, extra options)
    "mcap": ("out.mcap", ()),
    "rosbag1": ("out.bag", ()),
    "rosbag2": ("out", ()),
    "rosbag2-sqlite3": ("out", ("--storage", "sqlite3")),
}
KEPT_METADATA = {  # the connection metadata an output family holds (None: every key)
    "mcap": None,
    "rosbag1": {"callerid", "latching"},
    "rosbag2": None,
    "rosbag2-sqlite3": {"offered_qos_profiles", "topic_type_hash"},
}
ADDED_METADATA = {"rosbag2-sqlite3": {"topic_type_hash"}}  # what a family may add (a hash it computed)
KEEPS_PUBLISH_TIME = {"mcap", "rosbag2"}
KEEPS_EXTRAS = {"mcap", "rosbag2"}

_variant_files: dict[str, Path] = {}


def _entries() -> list[Entry]:
    variants = mcap_variant_entries(lambda: _variant_files)
    return data_entries() + variants + mcap_python_entries() + rosbags_entries() + other_entries()


ENTRIES = _entries()


def _params(targets):
    return [
        pytest.param(entry, target, id=f"{entry.name}-{target}", marks=() if entry.fast else pytest.mark.corpus)
        for entry in ENTRIES
        for target in targets
    ]


@pytest.fixture(scope="session")
def variant_files(tmp_path_factory) -> dict[str, Path]:
    from node_tools import node_script

    _variant_files.update(write_mcap_variants(node_script(VARIANTS_SCRIPT), tmp_path_factory.mktemp("variants")))
    return _variant_files


@pytest.fixture
def source(request, tmp_path) -> tuple[Entry, Path]:
    entry = request.node.callspec.params["entry"]
    if entry.source == "@mcap/core":
        request.getfixturevalue("variant_files")
    folder = tmp_path / "input"
    folder.mkdir()
    return entry, entry.make(folder)


def _one_error_line(result) -> str:
    lines = result.stderr.splitlines()
    assert "Traceback" not in result.output
    errors = [line for line in lines if line.startswith("scanbatch: error: ")]
    assert len(errors) == 1 and all(line.startswith("scanbatch: ") for line in lines), result.stderr
    return errors[0]


@pytest.mark.parametrize("entry,target", _params(["info"]))
def test_info(entry, target, source, run_cli):
    _, path = source
    result = run_cli("info", path, "--json")
    if entry.unreadable:
        assert result.exit_code == 3, result.output
        _one_error_line(result)
        return
    assert result.exit_code == (1 if entry.lossy else 0), result.output
    assert "Traceback" not in result.output
    shown = {t["topic"]: t["messages"] for t in json.loads(result.stdout)["topics"]}
    view = view_any(path)
    assert shown == {topic: view.count(topic) for topic in view.connections}


@pytest.mark.parametrize("entry,target", _params(TARGETS))
def test_filter(entry, target, source, run_cli, tmp_path):
    _, path = source
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN)
    name, options = TARGETS[target]
    output = tmp_path / name
    result = run_cli("filter", path, output, "--chain", chain, "--json", *options)
    if entry.fleet and not name.endswith((".mcap", ".bag")):  # a folder of several recordings: each into the
        # folder OUTPUT, on its own (README, "Fleets"); into one output file it is refused (3), as below
        assert "Traceback" not in result.output
        document = json.loads(result.stdout)
        recordings = document["recordings"]
        assert len(recordings) == len(list(Path(path).iterdir())) and document["exit_code"] == result.exit_code
        assert result.exit_code == max((r["exit_code"] for r in recordings), key=[0, 4, 1, 3, 2].index)
        for r in recordings:  # filtered into OUTDIR, or refused in one line with nothing written
            assert (r["status"] == "filtered") == Path(r["output"]).exists() and (r["status"] != "filtered") == bool(
                r["error"] and "\n" not in r["error"]
            ), r
        assert any(r["status"] == "filtered" for r in recordings)
        return
    if entry.unreadable:
        assert result.exit_code == 3, result.output
        _one_error_line(result)
        assert not output.exists()
        return
    view = view_any(path)
    if _converts(view, target):
        _check_conversion(view, output, target, result)
        return
    refusal = _refusal(view, target)
    if refusal is not None:
        assert result.exit_code == 2, result.output
        assert refusal in _one_error_line(result)
        assert not output.exists()
        return
    assert result.exit_code == (1 if entry.lossy else 0), result.output
    assert all(line.startswith("scanbatch: ") for line in result.stderr.splitlines()), result.stderr
    summary = json.loads(result.stdout)
    out = view_any(output)
    scan_topics = [t for t, cs in view.connections.items() if {c.type for c in cs} & SCAN_TYPES]
    filtered = {f"{t}_filtered" for t in scan_topics}
    _check_messages(view, out, target, filtered)
    _check_filtered(view, out, scan_topics, summary)
    _check_connections(view, out, target)
    _check_extras(view, out, target, "\n".join([result.stderr, *summary.get("warnings", [])]))
    _check_readers(output, out, target)


def _held(target: str) -> str | None:
    return "ros1" if target == "rosbag1" else "cdr" if target.startswith("rosbag2") else None


def _converts(view: View, target: str) -> bool:
    """Whether the output family holds another encoding than some of the input's messages have."""
    held = _held(target)
    return held is not None and any(c.encoding != held for cs in view.connections.values() for c in cs)


def _check_conversion(view: View, output: Path, target: str, result) -> None:
    """Converted (each message at its log time, field for field in tests/convert), or refused in one line
    naming the topics that cannot be, with no output."""
    if result.exit_code == 2:
        line = _one_error_line(result)
        converter = "cannot convert to" in line and "--skip-unconvertible" in line  # what the converter refuses
        writer = f"a {'ROS1' if target == 'rosbag1' else 'ROS 2'} bag holds {_held(target)} messages only" in line
        assert converter or writer, line  # (the writer: a bag's other format, where its family needs no conversion)
        assert any(f"{topic} " in line for topic in view.connections), line
        assert not output.exists()
        return
    assert result.exit_code in (0, 1), result.output
    summary = json.loads(result.stdout)
    assert summary["selection"]["converted_to"] == _held(target)
    out = view_any(output)
    scan_topics = [t for t, cs in view.connections.items() if {c.type for c in cs} & SCAN_TYPES]
    filtered = {f"{t}_filtered" for t in scan_topics}
    times: Counter = Counter()
    for key, n in view.messages.items():  # messages of one topic and log time may differ in their bytes: add up
        times[(key[0], key[1])] += n
    got: Counter = Counter()
    for key, n in out.messages.items():
        if key[0] not in filtered:
            got[(key[0], key[1])] += n
    assert got == times
    assert {c.encoding for cs in out.connections.values() for c in cs} <= {_held(target)}
    _check_readers(output, out, target)


def _refusal(view: View, target: str) -> str | None:
    """The words of the refusal an output family owes this input, or None."""
    connections = [c for cs in view.connections.values() for c in cs]
    if target.startswith("rosbag2") and any(not c.type for c in connections):
        return "a ROS 2 bag needs each topic's type"
    return None


def _check_messages(view: View, out: View, target: str, filtered: set[str]) -> None:
    """Every original message, unchanged, and no other (besides the filtered scans)."""
    expected = Counter()
    publish = target in KEEPS_PUBLISH_TIME and out.verbatim  # rosbags' reader gives no publish times
    for (topic, log_time, publish_time, sha), n in view.messages.items():
        kept = (log_time if publish_time is None else publish_time) if publish else None
        expected[(topic, log_time, kept, sha)] += n
    got = Counter({key: n for key, n in out.messages.items() if key[0] not in filtered})
    assert got == expected


def _check_filtered(view: View, out: View, scan_topics: list[str], summary: dict) -> None:
    """One filtered scan per input scan (the range filter fails none), at the scan's log time."""
    by_topic = {t["topic"]: t for t in summary["topics"]}
    assert set(by_topic) == set(scan_topics)
    for topic in scan_topics:
        stats = by_topic[topic]
        assert stats["scans_in"] == view.count(topic) and stats["scans_dropped"] == 0
        times = Counter(key[1] for key, n in view.messages.items() for _ in range(n) if key[0] == topic)
        got = Counter(key[1] for key, n in out.messages.items() for _ in range(n) if key[0] == f"{topic}_filtered")
        assert sum(got.values()) == stats["scans_out"] == view.count(topic) - stats["scans_undecodable"]
        if not stats["scans_undecodable"]:
            assert got == times


def _comparable(connection: ConnectionView, target: str, source_family: str, verbatim: bool) -> tuple:
    """What of a connection an output family keeps, in a form both sides can be compared in."""
    ros1 = target == "rosbag1" or source_family == "rosbag1"
    kind = connection.type.replace("/msg/", "/") if ros1 else connection.type
    if target == "rosbag1" or not verbatim:
        encoding = None
    elif connection.definition_encoding is None:  # a ROS1 bag's
        encoding = "ros1msg"
    else:
        encoding = connection.definition_encoding
    return kind, connection.encoding, connection.definition, encoding


def _check_connections(view: View, out: View, target: str) -> None:
    verbatim = view.verbatim and out.verbatim
    for topic, connections in view.connections.items():
        assert topic in out.connections, topic
        want = {_comparable(c, target, view.family, verbatim) for c in connections}
        got = {_comparable(c, target, view.family, verbatim) for c in out.connections[topic]}
        assert got == want, topic
        if verbatim:
            for connection in connections:
                assert _metadata_kept(connection, out.connections[topic], target), (topic, connection.metadata)


def _metadata_kept(connection: ConnectionView, stored: set[ConnectionView], target: str) -> bool:
    """Some output connection holds every metadata key of ``connection`` its family can hold, value for value,
    and nothing else but what the family adds."""
    kept, added = KEPT_METADATA[target], ADDED_METADATA.get(target, set())
    want = {k: v for k, v in connection.metadata if kept is None or k in kept}
    if target == "rosbag2-sqlite3" and want.get("topic_type_hash") == "":
        del want["topic_type_hash"]  # its column holds '' for a hash the input does not know
    return any(
        {k: v for k, v in other.metadata if k in want} == want and set(other.meta()) - set(want) <= added
        for other in stored
    )


def _check_extras(view: View, out: View, target: str, stderr: str) -> None:
    """Attachments and metadata records are kept where the family can hold them, else each is named."""
    own = "rosbag2"  # rosbag2's description of the bag: a ROS 2 output writes its own
    if target in KEEPS_EXTRAS:
        assert sorted(out.attachments) == sorted(view.attachments)
        theirs = [m for m in view.metadata if target == "mcap" or m[0] != own]
        assert sorted(m for m in out.metadata if target == "mcap" or m[0] != own) == sorted(theirs)
        if target == "rosbag2" and out.verbatim:  # (rosbags' view of a compressed bag has no records)
            assert [m[0] for m in out.metadata].count(own) == 1
        return
    assert not out.attachments
    for name, *_ in view.attachments:
        assert f"attachment {name!r} was not copied" in stderr
    for name, _ in view.metadata:
        if not (target == "rosbag2-sqlite3" and name == own):
            assert f"metadata {name!r} was not copied" in stderr


def _check_readers(output: Path, out: View, target: str) -> None:
    """The output opens in the tools users read such files with."""
    if target == "mcap":
        assert check_indexed(output) == out.total
    elif target == "rosbag2":
        for packed in output.glob("*.mcap.zstd"):  # a bag compressed per file: its MCAP, unpacked
            with packed.open("rb") as stream:
                (output.parent / packed.stem).write_bytes(zstandard.ZstdDecompressor().stream_reader(stream).read())
        storage = sorted(output.glob("*.mcap")) or sorted(output.parent.glob("*.mcap"))
        assert sum(check_indexed(f) for f in storage) == out.total
    if target.startswith("rosbag2"):
        from rosbags.rosbag2 import Reader

        with Reader(output) as reader:
            assert sum(1 for _ in reader.messages()) == out.total
