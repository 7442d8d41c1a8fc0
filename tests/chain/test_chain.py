"""FilterChain with a filter whose output beam count differs from scan to scan (runs of equal shape)."""

from __future__ import annotations

import numpy as np
import pytest
from angular_oracle import batch_of, bounds, scan
from recordings import Scan, decode_scan, read_back, write_recording

from scanbatch.chain.chain import FilterChain, FilterStats
from scanbatch.chain.config import parse_chain
from scanbatch.filters.base import FilterContext, ScanFilter

CHAIN = """scan_filter_chain:
- name: cut
  type: laser_filters/LaserScanAngularBoundsFilter
  params: {lower_angle: -0.6, upper_angle: 0.6}
- name: far
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 2.5, lower_replacement_value: -1.0}
"""


class Recorder(ScanFilter):
    """Passes scans through and records the order and shapes it saw (a stand-in for a temporal filter)."""

    stateful = True

    def __init__(self) -> None:
        super().__init__(None, "ros1")
        self.seen: list[tuple[int, int]] = []

    def update(self, batch, context):
        self.seen += [(int(i), batch.beams) for i in batch.index]
        return batch


def chain_with_recorder(text: str = CHAIN) -> tuple[FilterChain, Recorder]:
    chain = FilterChain(parse_chain(text, "chain.yaml"))
    recorder = Recorder()
    chain.stages.append((recorder, FilterStats("rec", "test/Recorder")))
    return chain, recorder


def alternating(n: int = 6) -> list[dict]:
    """5-beam scans whose angle_min alternates, so the cut keeps 3 and 2 beams in turn."""
    return [scan([1, 2, 3, 4, 5], [1, 2, 3, 4, 5], angle_min=-1.0 if j % 2 == 0 else -0.9) for j in range(n)]


def test_runs_keep_time_order_through_later_filters():
    chain, recorder = chain_with_recorder()
    runs = chain.runs(batch_of(alternating()), FilterContext())
    assert [r.index.tolist() for r in runs] == [[0], [1], [2], [3], [4], [5]]
    assert recorder.seen == [(0, 3), (1, 2), (2, 3), (3, 2), (4, 3), (5, 2)]
    assert runs[0].ranges.tolist() == [[-1.0, 3.0, 4.0]]  # the range filter ran on the cut scan
    (cut, far), rec = chain.stats, chain.stages[-1][1]
    assert (cut.scans, far.scans, rec.scans) == (6, 6, 6)
    assert cut.beams_changed == 3 * 2 + 3 * 3  # beams removed per scan
    assert far.beams_changed == 6  # the 2.0 every cut scan keeps (beams 1..3, or beams 1..2)
    assert runs[1].ranges.tolist() == [[-1.0, 3.0]]


def test_equal_counts_stay_one_batch_and_update_joins_what_it_can():
    chain, recorder = chain_with_recorder()
    scans = [scan([1, 2, 3, 4, 5], angle_min=a) for a in (-1.0, -0.5, -1.0)]  # 3 beams kept from each
    out = chain.update(batch_of(scans), FilterContext())
    assert out.ranges.tolist() == [[-1, 3, 4], [-1, -1, 3], [-1, 3, 4]]
    assert [i for i, _ in recorder.seen] == [0, 1, 2]
    with pytest.raises(ValueError, match=r"use FilterChain\.runs"):
        chain.update(batch_of(alternating()), FilterContext())


def test_failed_scans_leave_their_run():
    chain, _ = chain_with_recorder()
    scans = alternating(4)
    scans[1]["time_increment"] = float("nan")  # the cut skips beams of scan 1: its stamp cannot be computed
    runs = chain.runs(batch_of(scans), FilterContext())
    assert [r.index.tolist() for r in runs] == [[0], [2], [3]]
    assert chain.stats[0].scans_failed == 1


def test_cli_writes_every_scan_of_uneven_runs_in_order(tmp_path, run_cli):
    dicts = alternating(7)
    scans = [
        Scan(d["ranges"], d["intensities"], angle_min=d["angle_min"], angle_increment=0.5, sec=100 + j)
        for j, d in enumerate(dicts)
    ]
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans)
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN.split("- name: far")[0])
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "--chain", chain, "--quiet", "--batch-size", "4")
    assert result.exit_code == 0, result.output
    stored = [m for m in read_back(output) if m.topic == "/scan_filtered"]
    got = [decode_scan(m.data, "cdr") for m in stored]
    assert [m.header.stamp.sec for m in got] == [100 + j for j in range(7)]
    for d, msg in zip(dicts, got):
        want = bounds(d, -0.6, 0.6)
        assert np.asarray(msg.ranges).tolist() == want.ranges
        assert np.asarray(msg.intensities).tolist() == want.intensities
        assert np.float32(msg.angle_min) == np.float32(want.angle_min)
