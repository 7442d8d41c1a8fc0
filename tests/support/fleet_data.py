"""Fleets (tests/fleet/; a plugin of tests/conftest.py): a small dataset of every recording family in nested
folders, and the one-recording CLI to compare with."""

from __future__ import annotations

import filecmp
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from recordings import scans_from_batch, write_recording

from scanbatch.cli import cli
from scanbatch.io.paths.destination import TEMPORARY_NAME
from scanbatch.simulate import simulate_scans

CHAIN = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.5, upper_threshold: 4.0}
- name: speckle
  type: laser_filters/LaserScanSpeckleFilter
  params: {filter_type: 0, max_range: 5.0, max_range_difference: 0.1, filter_window: 2}
"""

RECORDINGS, SCANS = 4, 600  # slow_data: recordings that take a good part of a second each

# where each recording of the dataset is, below its folder, and how it is written (family, detail)
DATASET = {
    "site_a/run1.mcap": ("mcap", "cdr"),
    "site_a/run2.bag": ("rosbag1", "lz4"),
    "site_b/bag_sqlite": ("rosbag2", "sqlite3"),
    "site_b/deep/bag_mcap": ("rosbag2", "mcap"),
}


def make_dataset(folder: Path, scans: int = 40, seed: int = 1) -> Path:
    """The DATASET below ``folder``, plus files that are not recordings (a text file, a hidden one)."""
    recordings = scans_from_batch(simulate_scans(scans, beams=90, fov=4.7, seed=seed))
    for relative, (family, detail) in DATASET.items():
        path = folder / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        write_recording(path, family, detail, recordings)
    (folder / "site_a" / "notes.txt").write_text("not a recording\n")
    (folder / "site_a" / ".hidden.mcap").write_bytes(b"skipped: hidden")
    return folder


@pytest.fixture(scope="module")
def chain_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("chain") / "chain.yaml"
    path.write_text(CHAIN)
    return path


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """The dataset (module-wide: read-only for the tests)."""
    return make_dataset(tmp_path_factory.mktemp("fleet") / "data")


@pytest.fixture(scope="module")
def reference(dataset, chain_file, tmp_path_factory) -> Path:
    """Each recording of the dataset filtered on its own by `scanbatch filter IN OUT` (same relative path)."""
    out = tmp_path_factory.mktemp("reference")
    runner = CliRunner()
    for relative in DATASET:
        (out / relative).parent.mkdir(parents=True, exist_ok=True)
        args = ["filter", str(dataset / relative), str(out / relative), "-c", str(chain_file), "-q"]
        result = runner.invoke(cli, args, catch_exceptions=False)
        assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def slow_data(tmp_path_factory) -> tuple[Path, Path]:
    """Recordings that take a good part of a second each, and the chain."""
    folder = tmp_path_factory.mktemp("slow")
    data = folder / "data"
    data.mkdir()
    first = write_recording(data / "r0.mcap", "mcap", "cdr", scans_from_batch(simulate_scans(SCANS, beams=720, seed=4)))
    for k in range(1, RECORDINGS):
        shutil.copy(first, data / f"r{k}.mcap")
    chain = folder / "chain.yaml"
    chain.write_text(CHAIN)
    return data, chain


def writing(
    out: Path, process: subprocess.Popen[str], name: str = "*", seen: frozenset[int] = frozenset(), timeout: float = 60
) -> tuple[str, int]:
    """Wait (for the event, not a time) until a worker is writing an output (``name``, by a worker not ``seen``);
    the output's name and the pid in its temporary's name."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        for path in out.glob(f".{name}.scanbatch-*") if out.exists() else ():
            if (match := TEMPORARY_NAME.fullmatch(path.name)) and int(match["pid"]) not in seen:
                return match["name"], int(match["pid"])
        time.sleep(0.005)
    raise AssertionError(f"no worker started writing; the run ended: {process.communicate()}")


def same_tree(a: Path, b: Path, relative: str) -> bool:
    """Whether the recording at ``relative`` (a file, or a ROS 2 bag folder) is byte for byte the same in both."""
    left, right = a / relative, b / relative
    if left.is_file():
        return filecmp.cmp(left, right, shallow=False)
    names = sorted(p.name for p in left.iterdir())
    return names == sorted(p.name for p in right.iterdir()) and all(
        filecmp.cmp(left / n, right / n, shallow=False) for n in names
    )


def scanbatch(
    *args: str | Path, env: dict[str, str] | None = None, timeout: float = 120
) -> subprocess.CompletedProcess[str]:
    """The real command, as a process."""
    return subprocess.run(
        [sys.executable, "-m", "scanbatch", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


def temporaries(folder: Path) -> list[Path]:
    """scanbatch's temporaries left anywhere below ``folder``."""
    return [p for p in folder.rglob("*") if ".scanbatch-" in p.name and p.name != ".scanbatch-manifest"]
