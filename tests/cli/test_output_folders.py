"""What an OUTPUT folder may be: a .db3 path stands for its bag, a folder that is not a bag is never replaced."""

from __future__ import annotations

from range_cases import simulated
from recordings import write_recording


def test_a_db3_path_guards_its_own_bag(tmp_path, range_chain, run_cli):
    bag = write_recording(tmp_path / "victim", "rosbag2", "sqlite3", simulated(5))
    before = sorted(p.name for p in bag.iterdir())
    db3 = next(bag.glob("*.db3"))
    for target in (bag, bag / "inside.mcap"):
        result = run_cli("filter", db3, target, "--chain", range_chain, "--force")
        assert result.exit_code == 2 and ("is the INPUT" in result.stderr or "inside the INPUT" in result.stderr)
    assert sorted(p.name for p in bag.iterdir()) == before


def test_force_never_replaces_a_folder_that_is_not_a_bag(tmp_path, range_chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", simulated(5))
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "important.txt").write_text("keep me")
    result = run_cli("filter", source, precious, "--chain", range_chain, "--force")
    assert result.exit_code == 2 and "not a ROS 2 bag" in result.stderr
    assert (precious / "important.txt").read_text() == "keep me"
    assert run_cli("filter", source, ".", "--chain", range_chain, "--force").exit_code == 2
