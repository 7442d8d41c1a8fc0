"""Faults while writing, as real processes: signals, a full disk, a vanished folder, no permission."""

from __future__ import annotations

import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from recordings import read_back, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans

CHAIN = """scan_filter_chain:
- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}
- name: s
  type: laser_filters/LaserScanSpeckleFilter
  params: {filter_type: 1, max_range: 5.0, max_range_difference: 0.1, filter_window: 3}
"""


@pytest.fixture(scope="module")
def big_inputs(tmp_path_factory):
    """Recordings big enough that a run takes a good fraction of a second."""
    folder = tmp_path_factory.mktemp("big")
    scans = scans_from_batch(simulate_scans(1500, beams=720, seed=4))
    chain = folder / "chain.yaml"
    chain.write_text(CHAIN)
    return {
        "mcap": write_recording(folder / "in.mcap", "mcap", "cdr", scans),
        "rosbag1": write_recording(folder / "in.bag", "rosbag1", "lz4", scans),
        "rosbag2": write_recording(folder / "in_bag2", "rosbag2", "sqlite3", scans),
        "chain": chain,
    }


def _start(args, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "scanbatch", "filter", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        **kwargs,
    )


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if ".scanbatch-" in p.name]


def _wait_until_writing(process: subprocess.Popen, folder: Path, timeout: float = 60.0) -> bool:
    """Wait (event-driven, not a fixed sleep) until the run has its temporary output beside OUTPUT: it is past
    start-up and its checks, mid-run. False when the process ended first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            return False
        if _leftovers(folder):
            return True
        time.sleep(0.005)
    raise AssertionError("the run never started writing")


def _digest(path: Path) -> list[tuple[str, int, float]]:
    files = sorted(path.rglob("*")) if path.is_dir() else [path]
    return [(p.name, p.stat().st_size, p.stat().st_mtime) for p in files if p.is_file()]


@pytest.mark.parametrize(
    "fmt,suffix", [("mcap", ".mcap"), ("rosbag1", ".bag"), ("rosbag2", ""), ("rosbag2", "_sqlite")]
)
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_mid_run_leaves_no_output(fmt, suffix, signum, big_inputs, tmp_path):
    source = big_inputs[fmt]
    before = _digest(source)
    rng = random.Random(f"{fmt}{signum}")
    for attempt in range(2):
        output = tmp_path / f"out{attempt}{suffix}"
        storage = ["--storage", "sqlite3"] if suffix == "_sqlite" else []  # sqlite3 to sqlite3: a file copy
        process = _start([source, output, "--chain", big_inputs["chain"], "--quiet", *storage])
        if _wait_until_writing(process, tmp_path):
            time.sleep(rng.random() * 0.2)  # somewhere in the run
            process.send_signal(signum)
        _, stderr = process.communicate(timeout=60)
        assert b"Traceback" not in stderr
        if process.returncode == 0:  # finished before the signal: then the output must be whole
            assert len(read_back(output)) > 0
            continue
        if process.returncode == -signum:  # before Python handles signals (start-up) or after (exiting)
            assert not _leftovers(tmp_path)
            assert not output.exists() or len(read_back(output)) > 0  # nothing, or the whole result
            continue
        assert process.returncode == 128 + signum, stderr  # 130 for SIGINT, 143 for SIGTERM, as shells count
        assert f"interrupted ({signal.Signals(signum).name})".encode() in stderr
        assert not _leftovers(tmp_path)
        assert not output.exists() or len(read_back(output)) > 0  # absent, or whole if it was already in place
    assert _digest(source) == before


def _limited(size: int):
    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))

    return limit


@pytest.mark.parametrize(
    "fmt,suffix", [("mcap", ".mcap"), ("rosbag1", ".bag"), ("rosbag2", ""), ("mcap", "_dir"), ("rosbag2", "_sqlite")]
)
def test_a_full_disk_fails_cleanly(fmt, suffix, big_inputs, tmp_path):
    """RLIMIT_FSIZE makes every file larger than 2 MB fail to grow, like a disk that is full."""
    output = tmp_path / f"out{suffix}"
    args = [big_inputs[fmt], output, "--chain", big_inputs["chain"], "--quiet"]
    if suffix == "_dir":
        args += ["--format", "rosbag2", "--storage", "sqlite3"]
    if suffix == "_sqlite":  # the input database copied as a file, on a thread
        args += ["--storage", "sqlite3"]
    process = _start(args, preexec_fn=_limited(2_000_000))
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 1, stderr
    assert b"Traceback" not in stderr and b"internal error" not in stderr, stderr
    assert stderr.decode().startswith("scanbatch: error:") and stderr.count(b"\n") == 1
    assert any(word in stderr.lower() for word in (b"too large", b"full", b"disk i/o error")), stderr
    assert not output.exists() and not _leftovers(tmp_path)


def test_a_really_full_tmpfs(big_inputs, tmp_path):
    """A 3 MB tmpfs: ENOSPC from the kernel, not just a resource limit."""
    mount = tmp_path / "small"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.decode().strip()}); the RLIMIT_FSIZE test covers it")
    try:
        output = mount / "out.mcap"
        process = _start([big_inputs["mcap"], output, "--chain", big_inputs["chain"], "--quiet"])
        _, stderr = process.communicate(timeout=120)
        assert process.returncode == 1, stderr
        assert b"No space left on device" in stderr and b"Traceback" not in stderr
        assert not list(mount.iterdir())
    finally:
        subprocess.run(["umount", str(mount)], check=False)


def test_the_output_folder_disappearing(big_inputs, tmp_path):
    folder = tmp_path / "vanishing"
    folder.mkdir()
    output = folder / "out.mcap"
    process = _start([big_inputs["mcap"], output, "--chain", big_inputs["chain"], "--quiet"])
    _wait_until_writing(process, folder)
    shutil.rmtree(folder, ignore_errors=True)
    _, stderr = process.communicate(timeout=60)
    assert b"Traceback" not in stderr
    if process.returncode != 0:  # 2: gone before the run checked it; 1: gone while writing
        assert process.returncode in (1, 2) and stderr.decode().startswith("scanbatch: error:")
    assert not output.exists()


SETPRIV = shutil.which("setpriv")
# root without the capabilities that bypass file permissions, so permissions apply to it too
NO_DAC = [SETPRIV, "--bounding-set", "-dac_override,-dac_read_search", "--inh-caps", "-dac_override,-dac_read_search"]


@pytest.mark.skipif(os.geteuid() != 0 or not SETPRIV, reason="needs root and util-linux's setpriv to drop capabilities")
def test_no_permission_to_read_or_write(tmp_path):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans_from_batch(simulate_scans(5, beams=30)))
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN)
    locked = tmp_path / "locked.mcap"
    shutil.copy(source, locked)
    os.chown(locked, 65534, 65534)
    os.chmod(locked, 0o600)
    readonly = tmp_path / "readonly"
    readonly.mkdir()
    os.chown(readonly, 65534, 65534)
    os.chmod(readonly, 0o755)

    def run(*args):
        return subprocess.run(
            [*NO_DAC, sys.executable, "-m", "scanbatch", "filter", *map(str, args)], capture_output=True, timeout=60
        )

    done = run(locked, tmp_path / "a.mcap", "--chain", chain)
    assert done.returncode == 2 and b"permission denied" in done.stderr.lower(), done.stderr
    done = run(source, readonly / "b.mcap", "--chain", chain)
    assert done.returncode == 2 and b"permission denied" in done.stderr.lower(), done.stderr
    assert b"Traceback" not in done.stderr
    assert not list(readonly.iterdir()) and not (tmp_path / "a.mcap").exists()


def test_an_interrupt_python_wrapped_in_another_error_is_still_the_interrupt():
    """A signal landing inside an import (a dataclass field's __set_name__) reaches the command as a RuntimeError
    caused by the interrupt: it is the interrupt (143), not an internal error."""
    import click
    from click.testing import CliRunner

    from scanbatch.cli.shell import handles_errors
    from scanbatch.errors import Interrupted

    @click.command()
    @handles_errors
    def wrapped() -> None:
        try:
            raise Interrupted(signal.SIGTERM)
        except Interrupted as err:
            raise RuntimeError("Error calling __set_name__ on 'Field' instance") from err

    result = CliRunner().invoke(wrapped)
    assert result.exit_code == 143 and "interrupted (SIGTERM)" in result.stderr, result.stderr
    assert "internal error" not in result.stderr
