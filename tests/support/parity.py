"""The C++ parity vectors in tests/data/parity: load a case, build its recording, compare the output."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from recordings import Scan, decode_scan, encoding_of, read_back, scan_from_json, write_recording

FIELDS = ("angle_min", "angle_max", "angle_increment", "time_increment", "scan_time", "range_min", "range_max")


def load_cases(parity_dir: Path) -> list[dict]:
    names = [entry["name"] for entry in json.loads((parity_dir / "index.json").read_text())]
    return [json.loads((parity_dir / f"{name}.json").read_text()) for name in names]


def build_input(case: dict, path: Path, family: str, detail: str) -> Path:
    scans = [scan_from_json(s) for s in case["inputs"]]
    # Log times strictly increasing in input order: the C++ harness fed the inputs in this order.
    base = 10**9
    log_times = [base + i * 10**6 for i in range(len(scans))]
    return write_recording(
        path, family, detail, scans, others=False, log_times=log_times, transforms=case["transforms"]
    )


def output_scans(path: Path, family: str, detail: str, topic: str = "/scan_filtered") -> list[tuple[int, object]]:
    """(log time, rosbags message) of every scan on ``topic``, in log-time order."""
    encoding = encoding_of(family, detail)
    stored = sorted((m for m in read_back(path) if m.topic == topic), key=lambda m: m.log_time)
    return [(m.log_time, decode_scan(m.data, encoding)) for m in stored]


def _value(v) -> float:
    return float(np.float32(float(v)))


def _close(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= 1e-6 * max(1.0, abs(a), abs(b))


def compare_scan(expected: dict, actual, where: str) -> list[str]:
    """Differences between a parity-vector LaserScan and a decoded output scan (empty: equal)."""
    problems = []
    h = expected["header"]
    got = (actual.header.stamp.sec, actual.header.stamp.nanosec, actual.header.frame_id)
    if got != (h["stamp_sec"], h["stamp_nsec"], h["frame_id"]):
        problems.append(f"{where}: header {got} != {(h['stamp_sec'], h['stamp_nsec'], h['frame_id'])}")
    for name in FIELDS:
        if not _close(_value(expected[name]), float(getattr(actual, name))):
            problems.append(f"{where}: {name} {getattr(actual, name)} != {expected[name]}")
    for name in ("ranges", "intensities"):
        want = [_value(v) for v in expected[name]]
        have = [float(v) for v in getattr(actual, name)]
        if len(want) != len(have):
            problems.append(f"{where}: {name} has {len(have)} values, want {len(want)}")
            continue
        bad = [i for i, (w, g) in enumerate(zip(want, have)) if not _close(w, g)]
        if bad:
            i = bad[0]
            problems.append(f"{where}: {name}[{i}] = {have[i]}, want {want[i]} ({len(bad)} values differ)")
    return problems


def expected_outputs(case: dict) -> list[dict]:
    """The outputs that must appear on /scan_filtered (update() returned true), in input order."""
    return [o["scan"] for o in case["outputs"] if o["ok"]]


__all__ = ["Scan", "build_input", "compare_scan", "expected_outputs", "load_cases", "output_scans"]
