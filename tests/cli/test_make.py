"""The Makefile (issue 13 item 24): `make demo` installs scanbatch with its plot extra only, not the test tools."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]


def _dry_run(target: str, tmp_path: Path) -> list[str]:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    done = subprocess.run(
        ["make", "-n", target, f"VENV={tmp_path / 'venv'}"], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def test_make_demo_installs_the_package_and_the_plot_extra_only(tmp_path):
    installs = [line for line in _dry_run("demo", tmp_path) if "pip install" in line]
    assert len(installs) == 1 and installs[0].endswith("-e '.[plot]'")


def test_make_test_installs_the_test_tools(tmp_path):
    installs = [line for line in _dry_run("test", tmp_path) if "pip install" in line]
    assert len(installs) == 1 and installs[0].endswith("-e '.[test]'")
