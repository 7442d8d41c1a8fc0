"""A fleet under faults, as real processes: Ctrl-C, SIGTERM, a worker killed once and a worker killed twice. What
was finished is complete and kept, nothing is half-written, no worker is left running, and a rerun goes on."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fleet_data import RECORDINGS, SCANS, temporaries, writing
from recordings import read_back

from scanbatch.fleet.run import filter_recordings


def _start(*args: str | Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "scanbatch", "filter", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a shell gives a job: Ctrl-C goes to all of it
    )


def _gone(pid: int, timeout: float = 30) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.01)
    return False


def _complete(out: Path) -> list[str]:
    """The outputs in OUTDIR, each read back whole (every message, the summary) by an independent reader."""
    names = sorted(p.name for p in out.glob("*.mcap"))
    for name in names:
        assert sum(m.topic == "/scan_filtered" for m in read_back(out / name)) == SCANS
    return names


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_keeps_what_was_finished_leaves_nothing_half_written_and_a_rerun_goes_on(
    slow_data, tmp_path, signum
):
    data, chain = slow_data
    out = tmp_path / "out"
    process = _start(data, out, "-c", chain, "-j", "2")
    _, worker = writing(out, process)
    if signum == signal.SIGINT:
        os.killpg(process.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the whole group, workers too
    else:
        process.send_signal(signal.SIGTERM)  # `kill PID`: the run itself stops its workers
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 128 + signum, stderr
    assert stderr.count("\n") == 1 and "complete and kept" in stderr and "goes on from there" in stderr
    assert _gone(worker), "a worker outlived its run"
    assert not temporaries(tmp_path)
    finished = _complete(out)
    rerun = subprocess.run(
        [sys.executable, "-m", "scanbatch", "filter", data, out, "-c", chain, "-j", "2", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    document = json.loads(rerun.stdout)
    assert rerun.returncode == 0, rerun.stderr
    status = {Path(r["input"]).name: r["status"] for r in document["recordings"]}
    skipped = sorted(n for n, s in status.items() if s == "skipped")
    # an output put in place in the instant of the interrupt (one per worker at most) is complete, but its
    # summary did not reach the manifest: the rerun does it again
    assert set(skipped) <= set(finished) and len(skipped) >= len(finished) - 2
    assert _complete(out) == [f"r{k}.mcap" for k in range(RECORDINGS)]


def test_a_worker_killed_mid_recording_is_replaced_and_its_recording_tried_again(slow_data, tmp_path):
    data, chain = slow_data
    out = tmp_path / "out"
    process = _start(data, out, "-c", chain, "-j", "2")
    os.kill(writing(out, process)[1], signal.SIGKILL)  # as the kernel's OOM killer would
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 0, stderr
    assert "its worker process died (killed, or out of memory) while it was filtered; it is tried again" in stderr
    assert _complete(out) == [f"r{k}.mcap" for k in range(RECORDINGS)]
    clean = tmp_path / "clean"
    assert filter_recordings(data, clean, chain, jobs=1).exit_code == 0
    for k in range(RECORDINGS):
        assert (out / f"r{k}.mcap").read_bytes() == (clean / f"r{k}.mcap").read_bytes()
    assert not temporaries(tmp_path)


def test_a_recording_whose_worker_dies_again_on_its_own_is_named_and_the_others_finish(slow_data, tmp_path):
    data, chain = slow_data
    out = tmp_path / "out"
    process = _start(data, out, "-c", chain, "-j", "1", "--json")
    victim, first = writing(out, process)
    os.kill(first, signal.SIGKILL)
    _, again = writing(out, process, victim, frozenset({first}))  # tried again, on its own, by a new worker
    os.kill(again, signal.SIGKILL)
    stdout, _ = process.communicate(timeout=120)
    assert process.returncode == 1
    document = json.loads(stdout)
    named = next(r for r in document["recordings"] if r["input"].endswith(victim))
    assert named["status"] == "failed" and named["exit_code"] == 1 and "worker process died" in named["error"]
    assert document["totals"]["filtered"] == RECORDINGS - 1 and not (out / victim).exists()
    assert not temporaries(tmp_path)
