"""The shipped example: office.mcap is what make_example.py writes, and chain.yaml shows what each filter is for."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
from recordings import decode_scan, read_back

from scanbatch.simulate import pose_at

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _make_example():
    spec = importlib.util.spec_from_file_location("make_example", EXAMPLES / "make_example.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _scans(path: Path, topic: str) -> np.ndarray:
    messages = sorted((m for m in read_back(path) if m.topic == topic), key=lambda m: m.log_time)
    return np.array([decode_scan(m.data, "cdr").ranges for m in messages], np.float32)


def test_office_mcap_is_what_make_example_writes(tmp_path):
    _make_example().main(tmp_path / "office.mcap")
    assert (tmp_path / "office.mcap").read_bytes() == (EXAMPLES / "office.mcap").read_bytes()


def test_the_example_chain_keeps_each_filter_to_its_job(tmp_path, run_cli):
    """Interpolation fills only the laser's own no-echo gaps, and nothing fills back what range cut."""
    output = tmp_path / "out.mcap"
    result = run_cli("filter", EXAMPLES / "office.mcap", output, "--chain", EXAMPLES / "chain.yaml", "--json")
    assert result.exit_code == 0, result.output
    assert result.stderr == ""  # no chain warning
    (topic,) = json.loads(result.stdout)["topics"]
    changed = {f["name"]: f["beams_changed"] for f in topic["filters"]}
    assert list(changed) == ["interpolation", "range", "speckle", "shadows"] and all(changed.values()), changed
    raw, out = _scans(output, "/scan"), _scans(output, "/scan_filtered")
    assert raw.shape == out.shape == (400, 720)
    finite = np.isfinite(out)
    assert ((out[finite] >= 0.2) & (out[finite] <= 6.0)).all()
    cut = np.isfinite(raw) & ((raw > 6.0) | (raw < 0.2))
    assert cut.sum() > 10_000 and np.isnan(out[cut]).all()  # range's cuts stay cut
    # the cabinet's no-echo beams (+inf) that interpolation filled lie on the north wall, where the cabinet is
    filled = np.isinf(raw) & finite
    assert filled.sum() > 1000 and not (finite & np.isnan(raw)).any()  # dropouts (NaN) are left alone
    example = _make_example()
    times = np.arange(len(raw)) / 40.0
    x, y, yaw = pose_at(times)
    angles = yaw[:, None] - np.float32(np.pi) + np.float32(2 * np.pi / 720) * np.arange(720)
    rows, beams = np.nonzero(filled)
    wall_y = y[rows] + out[rows, beams] * np.sin(angles[rows, beams])
    wall_x = x[rows] + out[rows, beams] * np.cos(angles[rows, beams])
    x0, x1, wall = example.CABINET
    on_wall = (np.abs(wall_y - wall) < 0.05) & (wall_x > x0 - 0.1) & (wall_x < x1 + 0.1)
    # all but a gap beside a stray echo (the mean of the wall and the echo; 23 beams of 400 scans)
    assert on_wall.mean() > 0.99, on_wall.mean()
