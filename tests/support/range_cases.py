"""What the CLI tests of output folders, topics, damaged chunks and sqlite3 bags share: a range chain, simulated
scans, and the originals an output holds."""

from __future__ import annotations

from recordings import read_back, scans_from_batch

from scanbatch.simulate import simulate_scans

RANGE_CHAIN = (
    "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"
)


def simulated(n=30, beams=60, seed=8):
    return scans_from_batch(simulate_scans(n, beams=beams, seed=seed))


def originals(path):
    """Every original message of an output (not the filtered scans, not a cloud), as (topic, log time, bytes)."""
    kept = [m for m in read_back(path) if not m.topic.endswith("_filtered") and m.topic != "/cloud"]
    return sorted((m.topic, m.log_time, m.data) for m in kept)
