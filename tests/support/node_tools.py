"""Foxglove's @mcap/core under node, for the tests: installed once with npm into ~/.cache/scanbatch-tests."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import pytest

FOXGLOVE = Path(__file__).parent / "foxglove"
CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "scanbatch-tests"


def node_modules() -> Path:
    """The folder holding tests/foxglove/package.json's packages (installed once, cached by the file's hash);
    skips when node and npm are missing or the registry cannot be reached."""
    if not shutil.which("node") or not shutil.which("npm"):
        pytest.skip("node and npm are not installed: Foxglove's @mcap/core cannot run here")
    digest = hashlib.sha256((FOXGLOVE / "package.json").read_bytes()).hexdigest()[:12]
    target = CACHE / f"foxglove-{digest}"
    if not (target / "node_modules" / "@mcap" / "core").exists():
        target.mkdir(parents=True, exist_ok=True)
        shutil.copy(FOXGLOVE / "package.json", target / "package.json")
        done = subprocess.run(
            ["npm", "install", "--no-audit", "--no-fund", "--silent"],
            cwd=target,
            capture_output=True,
            text=True,
            timeout=300,
        )
        if done.returncode != 0:
            pytest.skip(f"npm could not install @mcap/core (no registry?): {done.stderr.strip()[:200]}")
    return target


def node_script(script: Path) -> Path:
    """``script`` copied beside the installed packages (node resolves imports from the script's folder)."""
    target = node_modules() / script.name
    partial = target.with_name(f".{script.name}.{os.getpid()}")
    shutil.copy(script, partial)
    os.replace(partial, target)  # test workers copy it side by side
    return target
