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


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_docking_mcap_is_what_make_docking_writes(tmp_path):
    _load(EXAMPLES / "docking" / "make_docking.py", "make_docking").main(tmp_path / "docking.mcap")
    assert (tmp_path / "docking.mcap").read_bytes() == (EXAMPLES / "docking" / "docking.mcap").read_bytes()


def test_the_docking_chain_clears_the_box_while_docking_only(tmp_path, run_cli):
    """The plate ahead is removed while /docking/active is true, and seen before and after (backing off)."""
    docking = _load(EXAMPLES / "docking" / "make_docking.py", "make_docking")
    output = tmp_path / "out.mcap"
    chain = EXAMPLES / "docking" / "chain.yaml"
    result = run_cli("filter", EXAMPLES / "docking" / "docking.mcap", output, "--chain", chain, "--json")
    assert result.exit_code == 0, result.output
    (box,) = json.loads(result.stdout)["topics"][0]["filters"]
    begin, end = docking.DOCKING
    assert (box["scans"], box["scans_inactive"]) == ((end - begin) * 20, 400 - (end - begin) * 20)
    raw, out = _scans(output, "/scan"), _scans(output, "/scan_filtered")
    t = np.arange(400) / 20.0
    ahead = 180 + np.arange(-10, 11)  # the beams straight ahead (angle 0 is beam 180)
    base = docking.base_x(t)
    plate = docking.PLATE[0] - base  # the plate's x in base_link; the box holds 0.1 < x < 1.0
    plate_in_box = (plate > 0.1) & (plate < 1.0)
    clear = np.abs(plate - 1.0) > 0.03  # not at the box's face, where the range noise decides
    cleared = np.isnan(out[:, ahead]).any(axis=1) & ~np.isnan(raw[:, ahead]).any(axis=1)
    on = (t > begin) & (t <= end)  # the message at a change is logged 2 µs after the scan of that instant
    assert (cleared == (on & plate_in_box))[clear].all()
    assert (plate_in_box & ~on).sum() > 20  # backing off: in the box, and seen
    assert (out[~on].view(np.uint32) == raw[~on].view(np.uint32)).all()  # off: scans pass unchanged


def test_the_docking_report_says_when_the_box_was_off(tmp_path, run_cli):
    """--report: the filter table counts the scans the box passed on while off; the timeline is drawn from the
    run's own per-scan record (its strip of active spans: tests/plot)."""
    page = tmp_path / "run.md"
    chain, recording = EXAMPLES / "docking" / "chain.yaml", EXAMPLES / "docking" / "docking.mcap"
    result = run_cli("filter", recording, tmp_path / "o.mcap", "-c", chain, "--report", page)
    assert result.exit_code == 0, result.output
    text = page.read_text()
    assert "| dock_box | LaserScanBoxFilter | 160 (off for 240) | 6561 |" in text
    assert "    dock_box [LaserScanBoxFilter]: changed 6561 beams, off for 240 of 400 scans" in result.stderr
