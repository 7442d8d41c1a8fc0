"""`scanbatch filter INPUT... OUTDIR` on one machine: every family in nested folders, in worker processes, each
output byte for byte what `scanbatch filter IN OUT` makes of its recording; each recording on its own."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest
from fleet_data import DATASET, make_dataset, same_tree, scanbatch, temporaries
from recordings import read_back

from scanbatch.fleet.adapter import PRELOAD
from scanbatch.fleet.run import filter_recordings


def test_a_folder_of_every_family_goes_into_outdir_as_one_run_per_recording_would_write_it(
    dataset, reference, chain_file, tmp_path, run_cli
):
    out = tmp_path / "clean"
    result = run_cli("filter", dataset, out, "-c", chain_file, "--jobs", "2")
    assert result.exit_code == 0, result.stderr
    for relative in DATASET:
        assert same_tree(reference, out, relative), relative
    files = [p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()]
    stray = [f for f in files if not f.startswith((".scanbatch-manifest/", *DATASET))]
    assert stray == []  # the text file and the hidden file are not recordings: nothing of them in OUTDIR
    assert not temporaries(out)
    assert "4 recordings: 4 filtered" in result.stderr and "on 2 local worker processes" in result.stderr


def test_several_inputs_and_format_mirror_their_common_folder(dataset, chain_file, tmp_path, run_cli):
    out = tmp_path / "as_files"
    named = (dataset / "site_a" / "run2.bag", dataset / "site_b")
    result = run_cli("filter", *named, out, "-c", chain_file, "--format", "mcap", "-q", "-j", "1")
    assert result.exit_code == 0, result.stderr
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*.mcap")) == [
        "site_a/run2.mcap",
        "site_b/bag_sqlite.mcap",
        "site_b/deep/bag_mcap.mcap",
    ]
    assert {m.topic for m in read_back(out / "site_b" / "bag_sqlite.mcap")} >= {"/scan", "/scan_filtered"}


def test_each_recording_is_on_its_own_and_the_exit_code_is_the_worst(tmp_path, chain_file):
    data = make_dataset(tmp_path / "data", scans=20)
    (data / "site_a" / "empty.bag").write_bytes(b"")  # not a recording: 3
    whole = (data / "site_a" / "run1.mcap").read_bytes()
    (data / "site_b" / "cut.mcap").write_bytes(whole[: len(whole) * 2 // 3])  # cut off: data lost, 1
    out = tmp_path / "out"
    done = scanbatch("filter", data, out, "-c", chain_file, "--json", "-j", "2")
    assert done.returncode == 3, done.stderr
    document = json.loads(done.stdout)  # the one document on stdout
    by_input = {Path(r["input"]).name: r for r in document["recordings"]}
    assert by_input["empty.bag"]["status"] == "failed" and by_input["empty.bag"]["exit_code"] == 3
    assert "empty file" in by_input["empty.bag"]["error"]
    assert by_input["cut.mcap"]["status"] == "filtered" and by_input["cut.mcap"]["exit_code"] == 1
    assert by_input["cut.mcap"]["data_lost"] is True and by_input["cut.mcap"]["damage"]
    for name in ("run1.mcap", "run2.bag", "bag_sqlite", "bag_mcap"):
        assert by_input[name]["status"] == "filtered" and by_input[name]["exit_code"] == 0
    assert (out / "site_b" / "cut.mcap").is_file() and not (out / "site_a" / "empty.bag").exists()
    totals = document["totals"]
    assert (totals["recordings"], totals["filtered"], totals["failed"], totals["data_lost"]) == (6, 5, 1, 1)
    assert document["exit_code"] == 3 and document["error"] == "1 of 6 recordings failed"
    assert any("cut.mcap" in w for w in document["warnings"])  # the damage, said as warnings
    assert done.stderr == ""  # with --json, everything is in the document


def test_json_has_todays_summary_per_recording_and_the_totals(dataset, chain_file, tmp_path, run_cli):
    single = run_cli("filter", dataset / "site_a" / "run1.mcap", tmp_path / "one.mcap", "-c", chain_file, "--json")
    fleet = run_cli("filter", dataset, tmp_path / "out", "-c", chain_file, "--json", "-j", "2")
    assert single.exit_code == 0 and fleet.exit_code == 0, fleet.stderr
    one, many = json.loads(single.stdout), json.loads(fleet.stdout)
    row = next(r for r in many["recordings"] if r["input"].endswith("run1.mcap"))
    summary_fields = set(one) - {"warnings", "error", "exit_code"}
    assert summary_fields <= set(row)
    assert row["topics"][0]["scans_in"] == one["topics"][0]["scans_in"] == 40
    assert [t["beams_changed"] for t in row["topics"]] == [t["beams_changed"] for t in one["topics"]]
    totals = many["totals"]
    assert totals["scans_in"] == 4 * 40 and totals["filtered"] == 4 and totals["exit_code"] == 0
    assert totals["input_bytes"] == sum(r["input_bytes"] for r in many["recordings"]) > 0
    assert all(0 < mb < 300 for mb in totals["worker_peak_rss_mb"].values())


@pytest.mark.parametrize("suffix", [".html", ".md"])
def test_report_is_one_page_with_a_row_per_recording_and_the_totals(dataset, chain_file, tmp_path, run_cli, suffix):
    page = tmp_path / f"run{suffix}"
    result = run_cli("filter", dataset, tmp_path / "out", "-c", chain_file, "--report", page, "-q", "-j", "2")
    assert result.exit_code == 0, result.stderr
    text = page.read_text()
    for relative in DATASET:
        assert text.count(str(dataset / relative)) == 1
    assert "4 filtered" in text and "160 in" in text  # the totals: recordings and scans
    again = run_cli("filter", dataset, tmp_path / "out", "-c", chain_file, "--report", page, "-q")
    assert again.exit_code == 2 and "exists; use --force" in again.stderr  # an output as any other


def test_the_python_api_returns_the_summaries(dataset, chain_file, tmp_path):
    package = importlib.import_module("scanbatch")  # (`scanbatch` here runs the command)
    assert package.filter_recordings is filter_recordings and "filter_recordings" in package.__all__
    heard = []
    summary = package.filter_recordings([dataset], tmp_path / "out", chain_file, jobs=2, on_result=heard.append)
    assert [r.status for r in summary.recordings] == ["filtered"] * 4 and summary.exit_code == 0
    assert sorted(r.input for r in heard) == sorted(str(dataset / r) for r in DATASET)
    run1 = summary.recordings[[r.input for r in summary.recordings].index(str(dataset / "site_a" / "run1.mcap"))]
    assert run1.summary.topics[0].scans_in == 40 and run1.summary.output_format == "mcap"
    again = filter_recordings(dataset, tmp_path / "out", chain_file, jobs=1)
    assert [r.status for r in again.recordings] == ["skipped"] * 4
    assert again.recordings[0].summary.topics[0].beams_changed == summary.recordings[0].summary.topics[0].beams_changed


def test_refusals_come_before_any_work(dataset, chain_file, tmp_path, run_cli):
    out = tmp_path / "out"
    for args, words in [
        ((dataset, dataset / "site_a" / "new"), "lies inside the INPUT folder"),
        ((dataset, tmp_path / "nothing_here", out), "no such file or directory"),
        ((f"{dataset}/*.db3", out), "matches nothing"),
        ((dataset, out, "--disable", "nope"), "--disable nope"),
        ((dataset, out, "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1"), "exclude each other"),
        ((dataset, "-", "-q"), "takes one recording"),
        ((dataset, chain_file), "is a file; give a folder"),  # an OUTDIR that cannot be written
        ((dataset, out, "--start", "5", "--end", "2"), "--start"),  # the cut's options, checked once too
        ((dataset, out, "--include-topic-regex", "("), "--include-topic-regex"),
        ((dataset, out, "--format", "rosbag1", "--encoding", "cdr"), "--encoding cdr"),
        ((dataset / "site_a" / "run1.mcap", out / "one.mcap", "-j", "2"), "--jobs runs several recordings"),
    ]:
        result = run_cli("filter", *args, "-c", chain_file)
        assert result.exit_code == 2 and words in result.stderr, (args, result.stderr)
        assert result.stderr.count("\n") == 1
    assert not out.exists() and not (dataset / "site_a" / "new").exists()


def test_the_modules_a_worker_preloads_exist():
    for name in PRELOAD:  # the fork server imports them; a stale name would cost every worker its start-up
        importlib.import_module(name)


def test_a_terminal_sees_progress_over_recordings_and_bytes(dataset, chain_file, tmp_path):
    import os
    import pty
    import subprocess
    import sys

    leader, follower = pty.openpty()  # stderr a terminal, as in a shell
    command = [sys.executable, "-m", "scanbatch", "filter", dataset, tmp_path / "out", "-c", chain_file, "-j", "1"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=follower)
    os.close(follower)
    seen = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # the run ended and closed the terminal
            break
        if not chunk:
            break
        seen += chunk
    os.close(leader)
    assert process.wait(timeout=60) == 0, seen
    text = seen.decode(errors="replace")
    assert "filtering" in text and "1/4 recordings" in text and "4/4 recordings" in text
    assert "100%" in text and "4 recordings: 4 filtered" in text


def test_the_cut_and_switching_options_reach_every_recording(dataset, chain_file, tmp_path, run_cli):
    """--start/--end, the topic patterns and --active go to each recording of a fleet as to a single run."""
    options = ["--start", "0.5", "--end", "3", "--include-topic-regex", "/scan", "--active", "speckle=1:"]
    out = tmp_path / "fleet"
    result = run_cli("filter", dataset, out, "-c", chain_file, "-q", "-j", "1", *options)
    assert result.exit_code == 0, result.stderr
    single = tmp_path / "single"
    for relative in DATASET:
        (single / relative).parent.mkdir(parents=True, exist_ok=True)
        one = run_cli("filter", dataset / relative, single / relative, "-c", chain_file, "-q", *options)
        assert one.exit_code == 0, one.stderr
        assert same_tree(single, out, relative), relative
    mcap = {m.topic for m in read_back(out / "site_a" / "run1.mcap")}
    assert mcap == {"/scan", "/scan_filtered"}  # the other originals were left out
