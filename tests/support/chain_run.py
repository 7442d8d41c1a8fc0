"""Helpers for filter tests: a filter configured from chain YAML, a batch from plain ranges, a CLI run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml
from parity import output_scans
from recordings import Scan, output_name, write_recording

from scanbatch.chain.config import parse_chain
from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.registry import build_filter
from scanbatch.scan import ScanBatch


def chain_yaml(filter_type: str, params: dict[str, Any], flavour: str = "ros1", name: str = "f") -> str:
    """A one-filter chain in the ROS1 (``scan_filter_chain``) or ROS 2 (``ros__parameters``) layout."""
    entry = {"name": name, "type": filter_type, "params": params}
    if flavour == "ros1":
        return yaml.safe_dump({"scan_filter_chain": [entry]})
    return yaml.safe_dump({"scan_to_scan_filter_chain": {"ros__parameters": {"filter1": entry}}})


def configure(filter_type: str, params: dict[str, Any], flavour: str = "ros1") -> ScanFilter:
    """The filter as a chain of that flavour configures it (raises ScanbatchError like the CLI)."""
    config = parse_chain(chain_yaml(filter_type, params, flavour), "chain.yaml")
    return build_filter(config.filters[0], config.flavour)


def bare_batch(ranges: Any, inc: float = 0.01) -> ScanBatch:
    """A batch of float32 ``ranges`` with only angle_increment set (every other field zero)."""
    ranges = np.atleast_2d(np.asarray(ranges, np.float32))
    batch = ScanBatch.empty(*ranges.shape, 0)
    batch.ranges[:] = ranges
    batch.angle_increment[:] = np.float32(inc)
    return batch


def identical_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shape and identical float32 bits (NaN payloads and the sign of zero included)."""
    return a.shape == b.shape and np.array_equal(a.view(np.uint32), b.view(np.uint32))


def make_batch(ranges: Any, **fields: Any) -> ScanBatch:
    """A batch of float32 ``ranges`` (n, beams); per-scan fields given as scalars or length-n sequences."""
    ranges = np.array(ranges, np.float32, ndmin=2)
    batch = ScanBatch.empty(len(ranges), ranges.shape[1], 0)
    batch.ranges[:] = ranges
    batch.range_min[:], batch.range_max[:], batch.angle_increment[:] = 0.05, 10.0, 0.01
    batch.frame_id[:] = "laser"
    for name, value in fields.items():
        getattr(batch, name)[:] = value
    return batch


def run(filt: ScanFilter, batch: ScanBatch) -> np.ndarray:
    """The filtered ranges; also checks that the input batch was left untouched."""
    before = batch.ranges.copy()
    out = filt.update(batch, FilterContext())
    assert before.tobytes() == batch.ranges.tobytes(), "the filter wrote into its input"
    return out.ranges


def same_bits(a: Any, b: Any) -> bool:
    """Equal as float32 arrays, NaN equal to NaN and -0.0 told from 0.0."""
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    if a.shape != b.shape:
        return False
    nan = np.isnan(a)
    return bool((nan == np.isnan(b)).all() and (a.view(np.uint32) == b.view(np.uint32))[~nan].all())


def run_cli_chain(run_cli, tmp_path: Path, chain_text: str, scans: list[Scan], family: str = "mcap"):
    """Run ``scanbatch filter`` on a recording of ``scans``: (click result, output LaserScan messages)."""
    detail = {"mcap": "cdr", "rosbag1": "none", "rosbag2": "sqlite3"}[family]
    source = tmp_path / output_name(family, "in")
    write_recording(source, family, detail, scans, others=False, log_times=[10**9 + i for i in range(len(scans))])
    chain = tmp_path / "chain.yaml"
    chain.write_text(chain_text)
    output = tmp_path / output_name(family, "out")
    result = run_cli("filter", source, output, "--chain", chain, "--quiet")
    messages = [m for _, m in output_scans(output, family, detail)] if result.exit_code == 0 else []
    return result, messages
