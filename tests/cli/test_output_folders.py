"""What an OUTPUT folder may be: a .db3 path stands for its bag, a folder that is not a bag is never replaced."""

from __future__ import annotations

import pytest
from recordings import read_back, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans

CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"


@pytest.fixture
def chain(tmp_path):
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


def _scans(n=30, beams=60, seed=8):
    return scans_from_batch(simulate_scans(n, beams=beams, seed=seed))


def _originals(path):
    kept = [m for m in read_back(path) if not m.topic.endswith("_filtered") and m.topic != "/cloud"]
    return sorted((m.topic, m.log_time, m.data) for m in kept)


def test_a_db3_path_guards_its_own_bag(tmp_path, chain, run_cli):
    bag = write_recording(tmp_path / "victim", "rosbag2", "sqlite3", _scans(5))
    before = sorted(p.name for p in bag.iterdir())
    db3 = next(bag.glob("*.db3"))
    for target in (bag, bag / "inside.mcap"):
        result = run_cli("filter", db3, target, "--chain", chain, "--force")
        assert result.exit_code == 2 and ("is the INPUT" in result.stderr or "inside the INPUT" in result.stderr)
    assert sorted(p.name for p in bag.iterdir()) == before


def test_force_never_replaces_a_folder_that_is_not_a_bag(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(5))
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "important.txt").write_text("keep me")
    result = run_cli("filter", source, precious, "--chain", chain, "--force")
    assert result.exit_code == 2 and "not a ROS 2 bag" in result.stderr
    assert (precious / "important.txt").read_text() == "keep me"
    assert run_cli("filter", source, ".", "--chain", chain, "--force").exit_code == 2
