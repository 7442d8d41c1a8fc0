"""`--scheduler`: the same jobs on a real Dask distributed cluster, a scheduler and two workers started as processes
on 127.0.0.1 (`dask scheduler`, `dask worker`), its outputs byte for byte those of a local run."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fleet_data import DATASET, RECORDINGS, same_tree, scanbatch, temporaries, writing

distributed = pytest.importorskip("distributed", reason="the dask extra (make test installs it)")

DASK = Path(sys.executable).with_name("dask")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler and two single-threaded workers (one recording at a time each), as a cluster would run them.
    A task whose worker dies is tried once more (allowed-failures 1), then given up as KilledWorker."""
    folder = tmp_path_factory.mktemp("dask")
    address_file = folder / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1"}
    common = ["--no-dashboard"]
    processes = [
        subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--scheduler-file", address_file, *common],
            stdout=subprocess.DEVNULL,
            stderr=(folder / "scheduler.log").open("w"),
            env=env,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        for k in range(2):
            worker = [DASK, "worker", "--scheduler-file", address_file, "--nthreads", "1", "--name", f"w{k}", *common]
            log = (folder / f"worker{k}.log").open("w")
            processes.append(subprocess.Popen(worker, stdout=subprocess.DEVNULL, stderr=log, env=env))
        address = json.loads(address_file.read_text())["address"]
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for group in (processes[1:], processes[:1]):  # the workers, while the scheduler can still see them go
            for process in group:
                process.terminate()
            for process in group:
                try:
                    process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()


def test_a_dask_cluster_writes_what_a_local_run_writes_byte_for_byte(cluster, dataset, reference, chain_file, tmp_path):
    out = tmp_path / "on_dask"
    done = scanbatch("filter", dataset, out, "-c", chain_file, "--scheduler", cluster, "--json")
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    assert document["totals"]["workers"] == f"2 Dask workers at {cluster}"
    assert len({r["worker"] for r in document["recordings"]}) == 2  # both workers took recordings
    for relative in DATASET:
        assert same_tree(reference, out, relative), relative
    assert not temporaries(out)
    again = json.loads(scanbatch("filter", dataset, out, "-c", chain_file, "--scheduler", cluster, "--json").stdout)
    assert {r["status"] for r in again["recordings"]} == {"skipped"}  # the manifest, as for a local run


def test_an_unreachable_scheduler_is_one_line_exit_2_before_any_work(dataset, chain_file, tmp_path):
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = tmp_path / "out"
    done = scanbatch("filter", dataset, out, "-c", chain_file, "--scheduler", f"tcp://127.0.0.1:{port}")
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert f"--scheduler tcp://127.0.0.1:{port}: unreachable" in done.stderr
    assert not out.exists()


def test_a_dask_worker_killed_mid_recording_has_its_recording_tried_again(cluster, slow_data, tmp_path):
    data, chain = slow_data
    out = tmp_path / "out"
    run = subprocess.Popen(
        [sys.executable, "-m", "scanbatch", "filter", data, out, "-c", chain, "--scheduler", cluster, "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _, pid = writing(out, run)
    os.kill(pid, signal.SIGKILL)  # its nanny starts a new worker; the scheduler gives the task out again
    stdout, stderr = run.communicate(timeout=120)
    assert run.returncode == 0, stderr
    assert json.loads(stdout)["totals"]["filtered"] == RECORDINGS
    local = tmp_path / "local.mcap"  # the recordings are copies of one: each output is what one run makes of it
    assert scanbatch("filter", data / "r0.mcap", local, "-c", chain, "-q").returncode == 0
    for k in range(RECORDINGS):
        assert (out / f"r{k}.mcap").read_bytes() == local.read_bytes()
    assert not temporaries(tmp_path)


def test_a_recording_that_kills_its_dask_workers_is_named_and_the_others_finish(cluster, slow_data, tmp_path):
    data, chain = slow_data
    out = tmp_path / "out"
    run = subprocess.Popen(
        [sys.executable, "-m", "scanbatch", "filter", data, out, "-c", chain, "--scheduler", cluster, "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    victim, pid = writing(out, run)
    os.kill(pid, signal.SIGKILL)
    os.kill(writing(out, run, victim, frozenset({pid}))[1], signal.SIGKILL)  # its second try, wherever it runs
    stdout, stderr = run.communicate(timeout=120)
    assert run.returncode == 1, stderr
    document = json.loads(stdout)
    named = next(r for r in document["recordings"] if r["input"].endswith(victim))
    assert named["status"] == "failed" and "the Dask workers running it died each time" in named["error"]
    assert document["totals"]["filtered"] == RECORDINGS - 1 and not (out / victim).exists()
