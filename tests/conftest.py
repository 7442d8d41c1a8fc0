"""Shared fixtures: run the CLI in-process, find ../shared."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).parent))

from scanbatch.cli import cli

SHARED = Path(os.environ.get("SCANBATCH_SHARED", Path(__file__).resolve().parents[2] / "shared"))
DATA = Path(__file__).parent / "data"  # recordings of other tools kept in the repository (see its README)


def needs_shared(sub: str) -> Path:
    """The path of ../shared/<sub>, or skip: a user's clone has no ../shared (CI always has it)."""
    path = SHARED / sub
    if not path.exists():
        pytest.skip(f"{path} is absent (the project's shared folder is not beside this clone)")
    return path


@pytest.fixture
def run_cli():
    """Invoke ``scanbatch`` in-process; returns click's Result (stdout, stderr, exit_code)."""
    runner = CliRunner()

    def invoke(*args: str | Path):
        return runner.invoke(cli, [str(a) for a in args], catch_exceptions=False)

    return invoke
