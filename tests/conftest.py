"""Shared fixtures: run the CLI in-process; where the test data lives."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).parent / "support"))
from scanbatch.cli import cli

# The fleet tests' dataset and fixtures (tests/support/fleet_data.py): a conftest.py in tests/fleet/ would take the
# module name `conftest` from this one, which the other tests import names from.
pytest_plugins = ("fleet_data",)

DATA = Path(__file__).parent / "data"  # recordings of other tools kept in the repository (see its README)
PARITY = DATA / "parity"  # the C++ parity vectors (see their README)
REAL = DATA / "real"  # real scanner recordings


@pytest.fixture
def run_cli():
    """Invoke ``scanbatch`` in-process; returns click's Result (stdout, stderr, exit_code)."""
    runner = CliRunner()

    def invoke(*args: str | Path):
        return runner.invoke(cli, [str(a) for a in args], catch_exceptions=False)

    return invoke


@pytest.fixture
def range_chain(tmp_path):
    """A chain file of one range filter (tests/support/range_cases.py)."""
    from range_cases import RANGE_CHAIN

    path = tmp_path / "chain.yaml"
    path.write_text(RANGE_CHAIN)
    return path
