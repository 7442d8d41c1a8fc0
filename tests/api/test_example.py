"""examples/api.py, the README's Python API walk-through, runs as a user would run it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from recordings import read_back

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "api.py"


def test_the_api_example_runs(tmp_path):
    done = subprocess.run([sys.executable, str(EXAMPLE), str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[1] == "  /scan: sensor_msgs/msg/LaserScan [cdr], 400 messages"
    assert "chain chain.yaml: 400 scans out" in done.stdout
    assert "footprint with a static transform: 256 of 256 scans passed" in done.stdout
    assert lines[-1].startswith("refused (exit code 2): <chain text>:2: filter 'r' has unknown type")
    written = read_back(tmp_path / "office_filtered.mcap")
    assert sum(m.topic == "/scan_filtered" for m in written) == 400 and len(written) == 1301
