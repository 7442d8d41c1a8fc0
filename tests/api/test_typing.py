"""The public API is typed: ``mypy --strict`` passes on a user's script (examples/api.py) and on the API modules,
and the modules behind the command line pass at mypy's default strictness."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
API = ["scanbatch/__init__.py", "scanbatch/api"]
FACE = [  # the command line, the job and the views of a run
    "scanbatch/cli",
    "scanbatch/job",
    "scanbatch/report",
    "scanbatch/plot",
    "scanbatch/info.py",
    "scanbatch/console.py",
    "scanbatch/chain/chain_set.py",
]


def _mypy(*args: str) -> subprocess.CompletedProcess[str]:
    pytest.importorskip("mypy")
    env = os.environ | {"MYPYPATH": str(ROOT)}  # scanbatch as a user's installed copy would give it (py.typed)
    command = [sys.executable, "-m", "mypy", "--no-incremental", "--follow-imports=silent", *args]
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)


def test_a_users_script_passes_mypy_strict():
    done = _mypy("--strict", "examples/api.py")
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_api_modules_pass_mypy_strict():
    done = _mypy("--strict", *API)
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_command_line_job_and_views_pass_mypy():
    done = _mypy(*FACE)
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_package_says_it_is_typed():
    assert (ROOT / "scanbatch" / "py.typed").is_file()
    import scanbatch

    assert set(scanbatch.__all__) <= set(dir(scanbatch))
    for name in scanbatch.__all__:
        assert getattr(scanbatch, name) is not None
