"""INPUT... -> recordings, and where each output goes: real folders, files and bags on disk."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from fleet_data import DATASET, make_dataset

from scanbatch.errors import EXIT_UNREADABLE, ScanbatchError, UnreadableInputError
from scanbatch.fleet.discovery import discover
from scanbatch.fleet.layout import output_name, plan
from scanbatch.fleet.storage import Store


def _found(*inputs: str | Path) -> dict[str, bool]:
    """path -> is a ROS 2 bag folder."""
    return {f.path: f.folder for f in discover([str(i) for i in inputs]).recordings}


def _outputs(outdir: Path, *inputs: str | Path, format: str | None = None) -> dict[str, str]:
    """input -> output, below OUTDIR."""
    found = discover([str(i) for i in inputs])
    return {p.found.path: p.relative for p in plan(found, Store(), str(outdir), format)}


def test_a_folder_is_searched_recursively_and_each_bag_folder_is_one_recording(dataset):
    found = _found(dataset)
    assert found == {str(dataset / relative): family == "rosbag2" for relative, (family, _) in DATASET.items()}


def test_hidden_entries_text_files_and_folders_reached_through_links_are_passed_over(tmp_path):
    data = make_dataset(tmp_path / "data")
    elsewhere = make_dataset(tmp_path / "elsewhere")
    (data / "linked").symlink_to(elsewhere, target_is_directory=True)
    (data / ".cache").mkdir()
    (data / ".cache" / "x.mcap").write_bytes(b"")
    assert sorted(_found(data)) == sorted(str(data / r) for r in DATASET)


def test_the_files_of_one_bag_without_metadata_are_one_recording_but_mcap_files_side_by_side_are_several(tmp_path):
    bag = tmp_path / "data" / "split"
    bag.mkdir(parents=True)
    for name in ("run_0.db3", "run_1.db3"):
        (bag / name).write_bytes(b"SQLite format 3\x00")
    runs = tmp_path / "data" / "runs"
    runs.mkdir()
    for name in ("a.mcap", "b.mcap"):
        (runs / name).write_bytes(b"x")
    assert _found(tmp_path / "data") == {str(bag): True, str(runs / "a.mcap"): False, str(runs / "b.mcap"): False}


def test_named_recordings_bags_and_storage_files_stand_for_themselves_and_their_bag(dataset):
    storage = next((dataset / "site_b" / "bag_sqlite").glob("*.db3"))
    found = _found(dataset / "site_a" / "run1.mcap", storage, dataset / "site_b" / "deep" / "bag_mcap")
    assert found == {
        str(dataset / "site_a" / "run1.mcap"): False,
        str(dataset / "site_b" / "bag_sqlite"): True,
        str(dataset / "site_b" / "deep" / "bag_mcap"): True,
    }


def test_a_file_named_explicitly_is_taken_whatever_its_name(tmp_path):
    odd = tmp_path / "recording.dat"
    odd.write_bytes(b"whatever: its content decides when it is read")
    assert _found(odd) == {str(odd): False}


def test_globs_the_shell_did_not_expand_are_expanded_and_a_recording_named_twice_counts_once(dataset):
    found = _found(f"{dataset}/**/*.mcap", f"{dataset}/site_a/run*", dataset / "site_a" / "run1.mcap")
    assert found == {
        str(dataset / "site_a" / "run1.mcap"): False,
        str(dataset / "site_b" / "deep" / "bag_mcap"): True,  # its storage file matched: it stands for its bag
        str(dataset / "site_a" / "run2.bag"): False,
    }


def test_inputs_that_do_not_exist_or_match_nothing_are_refused_before_any_work(dataset):
    with pytest.raises(ScanbatchError, match="no such file or directory"):
        discover([str(dataset), str(dataset / "missing.mcap")])
    with pytest.raises(ScanbatchError, match="matches nothing"):
        discover([f"{dataset}/*.db3"])


def test_folders_without_recordings_are_noted_and_no_recording_at_all_is_exit_3(dataset, tmp_path):
    (tmp_path / "empty").mkdir()
    found = discover([str(dataset), str(tmp_path / "empty")])
    assert found.notes == [f"{tmp_path / 'empty'}: holds no recording (.mcap, .bag, ROS 2 bag)"]
    with pytest.raises(UnreadableInputError) as refused:
        discover([str(tmp_path / "empty")])
    assert refused.value.exit_code == EXIT_UNREADABLE


def test_local_and_object_storage_inputs_do_not_mix(dataset):
    with pytest.raises(ScanbatchError, match="different places"):
        discover([str(dataset), "s3://bucket/data/"])


def test_outdir_mirrors_the_paths_below_the_folders_the_inputs_name(dataset, tmp_path):
    out = tmp_path / "out"
    assert _outputs(out, dataset) == {str(dataset / r): r for r in DATASET}
    assert _outputs(out, dataset / "site_a", dataset / "site_b") == {str(dataset / r): r for r in DATASET}
    run1, bag = dataset / "site_a" / "run1.mcap", dataset / "site_b" / "bag_sqlite"
    assert _outputs(out, run1, bag) == {str(run1): "site_a/run1.mcap", str(bag): "site_b/bag_sqlite"}
    assert _outputs(out, dataset / "site_b" / "deep")[str(dataset / "site_b" / "deep" / "bag_mcap")] == "bag_mcap"


def test_only_format_changes_the_names():
    assert output_name("run.mcap", False, None) == "run.mcap"
    assert output_name("run.mcap", False, "rosbag1") == "run.bag"
    assert output_name("run.bag", False, "rosbag2") == "run"
    assert output_name("run.v2", True, "mcap") == "run.v2.mcap"
    assert output_name("run.v2", True, "rosbag2") == "run.v2"
    assert output_name("odd.dat", False, "mcap") == "odd.dat.mcap"
    assert output_name("lone.db3", False, None) == "lone"  # a ROS 2 bag's database: its output is a bag folder


def test_two_recordings_for_one_output_are_refused_before_any_work(dataset, tmp_path):
    twin = tmp_path / "twin"
    twin.mkdir()
    os.link(dataset / "site_a" / "run1.mcap", twin / "run1.mcap")
    os.link(dataset / "site_a" / "run2.bag", twin / "run1.bag")
    with pytest.raises(ScanbatchError, match="would both be written to"):
        _outputs(tmp_path / "out", twin, format="mcap")
    (twin / "x.bag").write_bytes(b"")
    (twin / "x").mkdir()
    (twin / "x" / "y.mcap").write_bytes(b"")
    (twin / "x" / "z.mcap").write_bytes(b"")  # two recordings: a folder searched, not a bag
    with pytest.raises(ScanbatchError, match="would lie inside the output"):
        _outputs(tmp_path / "out", twin / "x.bag", twin / "x", format="rosbag2")


def test_an_outdir_inside_an_input_folder_or_an_output_over_an_input_is_refused(dataset, tmp_path):
    with pytest.raises(ScanbatchError, match="lies inside the INPUT folder"):
        _outputs(dataset / "site_a" / "clean", dataset)
    with pytest.raises(ScanbatchError, match="is the INPUT"):
        _outputs(dataset / "site_a", dataset / "site_a" / "run1.mcap")
    inner = tmp_path / "out" / "a" / "b.mcap"  # a.bag's output would be the ROS 2 bag folder out/a
    inner.parent.mkdir(parents=True)
    inner.write_bytes(b"")
    (tmp_path / "a.bag").write_bytes(b"")
    with pytest.raises(ScanbatchError, match="would hold the INPUT"):
        _outputs(tmp_path / "out", tmp_path / "a.bag", inner, format="rosbag2")
