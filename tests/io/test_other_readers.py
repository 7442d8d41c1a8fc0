"""Other tools open scanbatch's outputs: Foxglove's @mcap/core (node) for MCAP, ROS1's own rosbag for bags."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

import pytest
from node_tools import FOXGLOVE, node_script
from recordings import read_back, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans

SYSTEM_PYTHON = "/usr/bin/python3"
CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"


@pytest.fixture
def chain(tmp_path):
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


@pytest.fixture(scope="session")
def foxglove_reader() -> Path:
    """tests/foxglove/read_mcap.mjs beside its installed npm packages."""
    return node_script(FOXGLOVE / "read_mcap.mjs")


def _foxglove(script: Path, path: Path) -> dict:
    done = subprocess.run(["node", str(script), str(path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _python_view(path: Path) -> dict:
    out: dict[str, dict] = {}
    for m in read_back(path):
        entry = out.setdefault(m.topic, {"count": 0, "bytes": 0})
        entry["count"] += 1
        entry["bytes"] += len(m.data)
    return out


def _scans(n=40):
    return scans_from_batch(simulate_scans(n, beams=150, seed=2))


@pytest.mark.parametrize(
    "family,detail,name",
    [("mcap", "cdr", "a.mcap"), ("mcap", "ros1", "b.mcap"), ("rosbag1", "lz4", "c.bag"), ("rosbag2", "sqlite3", "d")],
)
def test_foxglove_opens_mcap_outputs_by_index_and_as_a_checked_stream(
    family, detail, name, tmp_path, chain, run_cli, foxglove_reader
):
    source = write_recording(tmp_path / name, family, detail, _scans(), chunk_size=30_000)
    output = tmp_path / "out.mcap"
    assert run_cli("filter", source, output, "--chain", chain, "-q").exit_code == 0
    seen = _foxglove(foxglove_reader, output)
    python = _python_view(output)
    for view in ("indexed", "stream"):
        assert {t: {"count": v["count"], "bytes": v["bytes"]} for t, v in seen[view]["byTopic"].items()} == python
    assert seen["indexed"]["statistics"] == sum(v["count"] for v in python.values())
    assert seen["stream"]["footer"] and seen["stream"]["done"]
    if family == "mcap":
        assert seen["indexed"]["metadata"] == ["robot"] and seen["indexed"]["attachments"] == ["calib.yaml"]


def test_foxglove_opens_a_piped_output(tmp_path, chain, foxglove_reader):
    import sys

    source = write_recording(tmp_path / "a.mcap", "mcap", "cdr", _scans())
    done = subprocess.run(
        [sys.executable, "-m", "scanbatch", "filter", "-", "-", "--chain", str(chain)],
        input=source.read_bytes(),
        capture_output=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    output = tmp_path / "piped.mcap"
    output.write_bytes(done.stdout)
    seen = _foxglove(foxglove_reader, output)
    assert seen["indexed"]["byTopic"]["/scan_filtered"]["count"] == 40
    assert seen["stream"]["byTopic"] == seen["indexed"]["byTopic"]


ROSBAG_SCRIPT = """
import hashlib, json, sys, rosbag
bag = rosbag.Bag(sys.argv[1])
out = {}
for topic, raw, t in bag.read_messages(raw=True):
    entry = out.setdefault(topic, {"count": 0, "sha": hashlib.sha256()})
    entry["count"] += 1
    entry["sha"].update(raw[1])
print(json.dumps({t: {"count": e["count"], "sha": e["sha"].hexdigest()} for t, e in out.items()}))
"""


@pytest.fixture(scope="session")
def ros1_rosbag() -> str:
    """Debian's python3-rosbag: the real ROS1 Python API (.ci/run installs it with apt-get when root)."""
    if not Path(SYSTEM_PYTHON).exists():
        pytest.skip(f"{SYSTEM_PYTHON} is absent: ROS1's rosbag (Debian python3-rosbag) cannot run here")
    probe = subprocess.run([SYSTEM_PYTHON, "-c", "import rosbag, roslz4"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("Debian's python3-rosbag is not installed (.ci/run installs it with apt-get when run as root)")
    return SYSTEM_PYTHON


def _rosbag_view(python: str, path: Path) -> dict:
    done = subprocess.run([python, "-c", ROSBAG_SCRIPT, str(path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _rosbags_view(path: Path) -> dict:
    out: dict[str, dict] = {}
    for m in sorted(read_back(path), key=lambda m: m.log_time):
        entry = out.setdefault(m.topic, {"count": 0, "sha": hashlib.sha256()})
        entry["count"] += 1
        entry["sha"].update(m.data)
    return {t: {"count": e["count"], "sha": e["sha"].hexdigest()} for t, e in out.items()}


@pytest.mark.parametrize(
    "family,detail", [("rosbag1", "none"), ("rosbag1", "bz2"), ("rosbag1", "lz4"), ("mcap", "ros1")]
)
def test_ros1_rosbag_reads_bag_outputs(family, detail, tmp_path, chain, run_cli, ros1_rosbag):
    """Including lz4: rosbags' own lz4 chunks are unreadable by ROS1 (roslz4 wants other frame settings)."""
    source = write_recording(tmp_path / ("in.bag" if family == "rosbag1" else "in.mcap"), family, detail, _scans())
    output = tmp_path / "out.bag"
    assert run_cli("filter", source, output, "--chain", chain, "-q").exit_code == 0
    assert _rosbag_view(ros1_rosbag, output) == _rosbags_view(output)
    if detail == "lz4":
        info = subprocess.run(
            [
                ros1_rosbag,
                "-c",
                "import rosbag, sys; print(rosbag.Bag(sys.argv[1]).get_compression_info().compression)",
                str(output),
            ],
            capture_output=True,
            text=True,
        )
        assert info.stdout.strip() == "lz4"
