"""Reruns: the same command skips what is done, redoes what is stale, refuses what it did not write."""

from __future__ import annotations

import json
import os
from pathlib import Path

from fleet_data import CHAIN, make_dataset


def _run(run_cli, *args) -> dict:
    result = run_cli("filter", *args, "--json", "-j", "2")
    document = json.loads(result.stdout)
    assert document["exit_code"] == result.exit_code
    return document


def _status(document: dict) -> dict[str, str]:
    return {Path(r["input"]).name: r["status"] for r in document["recordings"]}


def _stamps(folder: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in folder.rglob("*") if ".scanbatch-manifest" not in p.parts}


def test_a_rerun_skips_what_is_done_and_redoes_what_changed(tmp_path, run_cli):
    data = make_dataset(tmp_path / "data", scans=20)
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN)
    out = tmp_path / "out"
    first = _run(run_cli, data, out, "-c", chain)
    assert set(_status(first).values()) == {"filtered"}
    before = _stamps(out)

    again = _run(run_cli, data, out, "-c", chain)
    assert set(_status(again).values()) == {"skipped"} and _stamps(out) == before
    assert again["totals"]["scans_in"] == first["totals"]["scans_in"]  # the dataset's totals, from the manifest
    assert again["recordings"][0]["topics"] == first["recordings"][0]["topics"]

    os.utime(data / "site_a" / "run2.bag")  # touched: its modification time tells a changed input
    (out / "site_b" / "deep" / "bag_mcap" / "metadata.yaml").unlink()  # an output damaged since
    stale = _status(_run(run_cli, data, out, "-c", chain))
    assert stale == {"run1.mcap": "skipped", "run2.bag": "filtered", "bag_sqlite": "skipped", "bag_mcap": "filtered"}

    chain.write_text(CHAIN.replace("upper_threshold: 4.0", "upper_threshold: 3.0"))  # another chain: all redone
    assert set(_status(_run(run_cli, data, out, "-c", chain)).values()) == {"filtered"}
    assert set(_status(_run(run_cli, data, out, "-c", chain, "--batch-size", "7")).values()) == {"filtered"}
    assert set(_status(_run(run_cli, data, out, "-c", chain, "--batch-size", "7")).values()) == {"skipped"}
    assert set(_status(_run(run_cli, data, out, "-c", chain, "--batch-size", "7", "-f")).values()) == {"filtered"}


def test_max_changed_decides_the_exit_code_of_skipped_recordings_too(tmp_path, run_cli):
    data = make_dataset(tmp_path / "data", scans=10)
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN)
    out = tmp_path / "out"
    assert _run(run_cli, data, out, "-c", chain)["exit_code"] == 0
    strict = _run(run_cli, data, out, "-c", chain, "--max-changed", "1%")
    assert set(_status(strict).values()) == {"skipped"} and strict["exit_code"] == 4
    assert all(r["exit_code"] == 4 and "--max-changed 1%" in r["error"] for r in strict["recordings"])


def test_an_output_this_fleet_did_not_write_is_refused_without_force_the_others_go_on(tmp_path, run_cli):
    data = make_dataset(tmp_path / "data", scans=10)
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN)
    out = tmp_path / "out"
    (out / "site_a").mkdir(parents=True)
    (out / "site_a" / "run1.mcap").write_bytes(b"someone else's")
    document = _run(run_cli, data, out, "-c", chain)
    refused = next(r for r in document["recordings"] if r["input"].endswith("run1.mcap"))
    assert refused["status"] == "failed" and refused["exit_code"] == 2 and "exists; use --force" in refused["error"]
    assert (out / "site_a" / "run1.mcap").read_bytes() == b"someone else's"
    assert document["totals"]["filtered"] == 3 and document["exit_code"] == 2
    forced = _run(run_cli, data, out, "-c", chain, "--force")
    assert forced["exit_code"] == 0 and (out / "site_a" / "run1.mcap").read_bytes()[:5] == b"\x89MCAP"


def test_two_runs_into_one_outdir_at_once_are_refused(tmp_path, run_cli):
    data = make_dataset(tmp_path / "data", scans=10)
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN)
    out = tmp_path / "out"
    out.mkdir()
    import fcntl

    holder = os.open(out, os.O_RDONLY)
    fcntl.flock(holder, fcntl.LOCK_EX)  # as a run under way holds it
    try:
        busy = run_cli("filter", data, out, "-c", chain)
        assert busy.exit_code == 2 and "another scanbatch run is writing into it" in busy.stderr
    finally:
        os.close(holder)
    assert run_cli("filter", data, out, "-c", chain, "-q", "-j", "2").exit_code == 0
