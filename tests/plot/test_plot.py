"""scanbatch plot: beams attributed to the filter that removed or changed them, the figures' content, the CLI."""

from __future__ import annotations

import functools
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from recordings import Scan, scans_from_batch, write_recording

from scanbatch.chain.chain import FilterChain, FilterStats
from scanbatch.chain.config import load_chain, parse_chain
from scanbatch.chain.record import NOT_FAILED
from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.plot.command import PlotRequest, run_plot, stage_words, timeline_path
from scanbatch.plot.figures import MAX_TIMELINE_POINTS, colour, scan_figure, timeline_figure
from scanbatch.plot.shapes import chain_shapes
from scanbatch.plot.timeline import Timeline
from scanbatch.plot.trace import NONE, is_point, trace_chain, trace_pair, xy
from scanbatch.scan import ScanBatch
from scanbatch.simulate import simulate_scans

CHAIN = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.5, upper_threshold: 8.0, lower_replacement_value: .nan, upper_replacement_value: .inf}
- name: dark
  type: laser_filters/LaserScanIntensityFilter
  params: {lower_threshold: 100, upper_threshold: 100000}
- name: bounds
  type: laser_filters/LaserScanAngularBoundsFilter
  params: {lower_angle: -0.8, upper_angle: 0.8}
"""
INTERP_CHAIN = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.5, upper_threshold: 8.0, lower_replacement_value: .nan, upper_replacement_value: .inf}
- name: interp
  type: laser_filters/InterpolationFilter
"""
INTENSITY_CHAIN = """scan_filter_chain:
- name: clip
  type: laser_filters/LaserScanIntensityFilter
  params: {lower_threshold: 0, upper_threshold: 1000, filter_override_range: false, filter_override_intensity: true}
"""
NAN = math.nan
# 12 beams from -1.1 rad by 0.2: bounds keep -0.7..0.7 (beams 2..9)
RANGES = [1.0, 0.3, 2.0, 0.2, 3.0, 9.0, 4.0, 5.0, NAN, 6.0, 7.0, 2.0]
INTENSITIES = [500, 500, 50, 500, 500, 500, 50, 500, 500, 500, 500, 500]
# by hand: range takes 0.3, 0.2 (<= 0.5) and 9.0 (>= 8); dark the intensity-50 beams; bounds cuts 0, 1, 10, 11
# (beam 1 was no point any more when cut; beam 8 never was one)
EXPECTED_REMOVED = {0: 2, 1: 0, 2: 1, 3: 0, 5: 0, 6: 1, 10: 2, 11: 2}


def one_scan(ranges, intensities=(), angle_min=-1.1, increment=0.2, stamp=(100, 0), frame="laser") -> ScanBatch:
    batch = ScanBatch.empty(1, len(ranges), len(intensities))
    batch.ranges[0] = ranges
    batch.intensities[0] = intensities
    batch.angle_min[:] = angle_min
    batch.angle_increment[:] = increment
    batch.angle_max[:] = np.float32(angle_min + increment * (len(ranges) - 1))
    batch.range_min[:] = 0.05
    batch.range_max[:] = 10.0
    batch.scan_time[:] = 0.1
    batch.stamp_sec[:], batch.stamp_nsec[:] = stamp
    batch.frame_id[:] = frame
    return batch


def chain_of(text: str) -> FilterChain:
    return FilterChain(parse_chain(text, "chain.yaml"))


class FailEvery(ScanFilter):
    """A test filter: fails the scans whose stamp second is a multiple of ``every``, changes nothing."""

    def __init__(self, every: int) -> None:
        super().__init__(None, "ros1")
        self.every = every

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        return batch.failed(batch.stamp_sec % self.every == 0)


def with_failing(chain: FilterChain, every: int, name: str = "fail") -> FilterChain:
    stats = FilterStats(name, "tests/FailEvery")
    chain.stats.append(stats)
    chain.stages.append((FailEvery(every), stats))
    return chain


def by_gid(fig, gid: str):
    found = [a for ax in fig.axes for a in (*ax.collections, *ax.lines) if a.get_gid() == gid]
    assert len(found) == 1, f"{gid}: {len(found)} artists"
    return found[0]


def offsets_of(fig, gid: str) -> np.ndarray:
    return np.asarray(by_gid(fig, gid).get_offsets())


def legend_labels(fig) -> list[str]:
    return [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


# -- tracing -------------------------------------------------------------------------------------------


def test_each_removed_beam_is_attributed_to_the_filter_that_removed_it():
    scan = one_scan(RANGES, INTENSITIES)
    trace = trace_chain(chain_of(CHAIN), scan)
    removed = {int(i): int(trace.removed_by[i]) for i in np.flatnonzero(trace.removed)}
    assert removed == EXPECTED_REMOVED
    assert np.flatnonzero(trace.final_points).tolist() == [4, 7, 9]
    assert trace.final is not None and trace.final.beams == 8
    assert trace.final_beam.tolist() == [NONE, NONE, 0, 1, 2, 3, 4, 5, 6, 7, NONE, NONE]
    assert trace.failed_by == NONE
    assert trace.names == ["range", "dark", "bounds"]
    assert not trace.moved.any()


def test_trace_counts_match_the_chain_statistics():
    scan = one_scan(RANGES, INTENSITIES)
    trace = trace_chain(chain_of(CHAIN), scan)
    chain = chain_of(CHAIN)
    chain.update(scan, FilterContext())
    assert trace.counts == [s.beams_changed for s in chain.stats] == [3, 2, 4]


def test_a_beam_filled_in_by_a_later_filter_is_changed_not_removed():
    scan = one_scan([1.0, 1.0, 9.0, 1.0, 1.0, math.inf, 2.0])
    trace = trace_chain(chain_of(INTERP_CHAIN), scan)
    # range makes beam 2 inf, interpolation fills it and the raw inf at 5: both are points of the output
    assert not trace.removed.any()
    assert np.flatnonzero(trace.moved).tolist() == [2, 5]
    assert trace.changed_by[2] == 0 and trace.changed_by[5] == 1
    assert trace.filled_by[2] == trace.filled_by[5] == 1 and (trace.filled_by == 1).sum() == 2
    assert trace.final is not None
    assert trace.final.ranges[0, 2] == pytest.approx(1.0) and trace.final.ranges[0, 5] == pytest.approx(1.5)


def test_the_words_say_a_refilled_beam_was_removed_and_filled_in_again_not_moved():
    """Issue 13 item 18: range sets beam 2 (9 m) to inf and interpolation fills it in: range did not move it."""
    scan = one_scan([1.0, 1.0, 9.0, 1.0, 1.0, math.inf, 2.0], [10.0] * 7)
    trace = trace_chain(chain_of(INTERP_CHAIN), scan)
    assert stage_words(trace, 0) == ["removed 0 points", "removed 1 that interp filled in again", "filled in 0"]
    assert stage_words(trace, 1) == ["removed 0 points", "filled in 2"]
    moved = trace_chain(chain_of(INTENSITY_CHAIN), one_scan([1.0, 2.0, 3.0], [100.0, 5000.0, 100.0]))
    assert stage_words(moved, 0) == ["removed 0 points", "gave 3 a new intensity", "filled in 0"]  # 0 or 1
    range_only = INTERP_CHAIN.split("- name: interp")[0]
    clamp = range_only.replace("upper_replacement_value: .inf", "upper_replacement_value: 5")
    clamped = trace_chain(chain_of(clamp), one_scan([1.0, 9.0, 2.0]))
    assert stage_words(clamped, 0) == ["removed 0 points", "moved 1", "filled in 0"]  # 9 m -> 5 m


def test_a_failed_scan_marks_every_raw_point():
    scan = one_scan(RANGES, INTENSITIES, stamp=(100, 0))
    trace = trace_chain(with_failing(chain_of(CHAIN), 10), scan)
    assert trace.failed_by == 3 and trace.final is None
    assert trace.removed.sum() == trace.raw_points.sum() == 11
    assert trace.removed_by[1] == 0 and trace.removed_by[2] == 1  # earlier filters keep their beams
    assert trace.removed_by[0] == 2  # cut before the failing filter ran
    assert np.flatnonzero(trace.removed_by == 3).tolist() == [4, 7, 9]  # the rest is the failing filter's


def test_pair_matches_beams_by_angle_when_the_output_is_cut():
    raw = one_scan(RANGES, INTENSITIES)
    out = one_scan([NAN, 0.2, 3.0, 9.0, 4.0, 5.5, 500, 6.0], [500] * 8, angle_min=-0.7)
    trace = trace_pair(raw, out, "the chain (/scan_filtered)")
    assert trace.final_beam.tolist() == [NONE, NONE, 0, 1, 2, 3, 4, 5, 6, 7, NONE, NONE]
    # cut points 0, 1, 10, 11; raw beam 2 now NaN; raw 6's intensity 50 -> 500; raw 7 moved (5 -> 5.5);
    # raw 8 NaN -> 500 m (no point either way)
    assert np.flatnonzero(trace.removed).tolist() == [0, 1, 2, 10, 11]
    assert np.flatnonzero(trace.moved).tolist() == [6, 7]
    assert trace.counts == [8]  # 4 cut + raw beams 2, 6, 7, 8 changed


def test_no_twin_means_dropped():
    raw = one_scan(RANGES, INTENSITIES)
    trace = trace_pair(raw, None, "c")
    assert trace.failed_by == 0 and trace.removed.sum() == 11


def test_points_are_what_laser_geometry_projects():
    scan = one_scan([0.04, 0.05, 9.99, 10.0, math.inf, NAN, 3.0])
    assert is_point(scan)[0].tolist() == [False, True, True, False, False, False, True]
    x, y = xy(scan)
    theta = np.float64(np.float32(-1.1)) + 6 * np.float64(np.float32(0.2))
    assert (x[6], y[6]) == pytest.approx((3 * math.cos(theta), 3 * math.sin(theta)))


# -- the scan figure -------------------------------------------------------------------------------------


def test_scan_figure_draws_raw_filtered_and_removed_points_in_filter_colours():
    scan = one_scan(RANGES, INTENSITIES)
    trace = trace_chain(chain_of(CHAIN), scan)
    fig = scan_figure(trace, "title")
    x, y = xy(scan)
    points = np.stack([x, y], axis=1)
    raw = [0, 1, 2, 3, 4, 5, 6, 7, 9, 10, 11]
    assert np.allclose(offsets_of(fig, "raw"), points[raw])
    assert np.allclose(offsets_of(fig, "filtered"), points[[4, 7, 9]], atol=1e-6)
    for stage, name in enumerate(["range", "dark", "bounds"]):
        beams = sorted(b for b, s in EXPECTED_REMOVED.items() if s == stage)
        artist = by_gid(fig, f"removed:{name}")
        assert np.allclose(artist.get_offsets(), points[beams])
        assert tuple(artist.get_facecolor()[0]) == to_rgba(colour(stage))
    assert legend_labels(fig) == [
        "raw (11 points)",
        "filtered (3 points)",
        "removed by range (3)",
        "removed by dark (2)",
        "removed by bounds (3)",
        "laser (laser)",
    ]
    ax = fig.axes[0]
    assert ax.get_aspect() == 1.0
    assert ax.get_xlabel() == "x (m) in laser" and ax.get_ylabel() == "y (m) in laser"


def test_scan_figure_circles_changed_points_at_their_new_place():
    scan = one_scan([1.0, 1.0, 9.0, 1.0, 1.0, math.inf, 2.0])
    trace = trace_chain(chain_of(INTERP_CHAIN), scan)
    fig = scan_figure(trace, "t")
    fx, fy = xy(trace.final)
    assert np.allclose(offsets_of(fig, "changed:range:filled:interp"), [[fx[2], fy[2]]])
    assert np.allclose(offsets_of(fig, "changed:interp"), [[fx[5], fy[5]]])
    assert tuple(by_gid(fig, "changed:range:filled:interp").get_edgecolor()[0]) == to_rgba(colour(0))
    assert tuple(by_gid(fig, "changed:interp").get_edgecolor()[0]) == to_rgba(colour(1))
    labels = legend_labels(fig)
    assert "changed by range, filled in by interp (1)" in labels and "changed by interp (1)" in labels


def test_scan_figure_says_when_the_scan_failed():
    trace = trace_chain(with_failing(chain_of(CHAIN), 10), one_scan(RANGES, INTENSITIES))
    fig = scan_figure(trace, "t")
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert any("fail failed this scan" in t for t in texts)
    assert "removed by fail (3)" in legend_labels(fig)
    assert not [a for a in fig.axes[0].collections if a.get_gid() == "filtered"]


# -- shapes ------------------------------------------------------------------------------------------------


class Passes(ScanFilter):
    """A stand-in for a frame-aware filter: its parameters are drawn, its scans pass unchanged."""

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        return batch


def _shape_chain(*stages: tuple[str, str, object]) -> FilterChain:
    chain = chain_of("scan_filter_chain: []")
    for name, kind, params in stages:
        stats = FilterStats(name, f"laser_filters/{kind}")
        filt = Passes(params, "ros1")
        chain.stats.append(stats)
        chain.stages.append((filt, stats))
    return chain


class _ShiftTf:
    """A stand-in transform buffer: every frame is the laser frame moved by (dx, 0)."""

    def __init__(self, dx: float) -> None:
        self.dx = dx

    def lookup(self, target, source, times):
        identity = SimpleNamespace(apply=lambda points: points)
        return SimpleNamespace(translation=np.array([[self.dx, 0.0, 0.0]]), rotation=[identity], ok=np.array([True]))


def test_shapes_of_footprint_box_and_polygon():
    chain = _shape_chain(
        ("foot", "LaserScanFootprintFilter", SimpleNamespace(inscribed_radius=0.3)),
        ("box", "LaserScanBoxFilter", SimpleNamespace(box_frame="laser", min_x=-1.0, max_x=2.0, min_y=-0.5, max_y=0.5)),
        (
            "poly",
            "StaticLaserScanPolygonFilter",
            SimpleNamespace(polygon=((1.0, 1.0), (-1.0, 1.0), (0.0, -1.0)), polygon_frame="laser", polygon_padding=0.1),
        ),
        ("range", "LaserScanRangeFilter", SimpleNamespace()),
    )
    foot, box, poly = chain_shapes(chain, "laser", 0)
    assert (foot.kind, foot.frame, foot.stage) == ("footprint", "base_link", 0)
    assert foot.x.tolist() == [-0.3, 0.3, 0.3, -0.3, -0.3] and foot.y.tolist() == [-0.3, -0.3, 0.3, 0.3, -0.3]
    assert "no transform to laser" in foot.note
    assert box.x.tolist() == [-1.0, 2.0, 2.0, -1.0, -1.0] and box.y.tolist() == [-0.5, -0.5, 0.5, 0.5, -0.5]
    assert box.note == ""
    assert np.allclose(poly.x, [1.1, -1.1, 0.0, 1.1]) and np.allclose(poly.y, [1.1, 1.1, -1.1, 1.1])


def test_shapes_move_into_the_laser_frame_with_a_transform():
    chain = _shape_chain(("foot", "LaserScanFootprintFilter", SimpleNamespace(inscribed_radius=0.5)))
    (foot,) = chain_shapes(chain, "laser", 0, _ShiftTf(-0.2))
    assert np.allclose(foot.x, [-0.7, 0.3, 0.3, -0.7, -0.7]) and foot.note == ""
    trace = trace_chain(chain, one_scan([1.0, 2.0]))
    fig = scan_figure(trace, "t", [foot])
    line = by_gid(fig, "shape:foot")
    assert np.allclose(line.get_xdata(), foot.x) and line.get_label() == "foot: footprint (base_link)"


# -- the recorder and the timeline ------------------------------------------------------------------------------


def _oracle_range_changes(ranges: np.ndarray) -> list[int]:
    """Beams the range filter above changes, by a plain loop: <= 0.5 -> NaN, >= 8 -> inf (inf stays inf)."""
    counts = []
    for row in ranges.astype(float):
        n = 0
        for r in row:
            if (r <= 0.5 and not math.isnan(r)) or (r >= 8.0 and r != math.inf):
                n += 1
        counts.append(n)
    return counts


def test_recorder_counts_each_filter_per_scan_and_the_failed_scans():
    batch = simulate_scans(12, beams=60, fov=4.0, seed=3)
    batch.stamp_sec[:], batch.stamp_nsec[:] = np.arange(100, 112), 0
    chain = with_failing(chain_of(INTERP_CHAIN.split("- name: interp")[0]), 4)
    plain = with_failing(chain_of(INTERP_CHAIN.split("- name: interp")[0]), 4)
    recorder = chain.record()
    for part in (batch.select(slice(0, 5)), batch.select(slice(5, 12))):
        part.index = np.arange(len(part))
        chain.runs(part, FilterContext())
        plain.runs(part, FilterContext())
    assert len(recorder) == 12 and recorder.names == ["range", "fail"]
    assert recorder.changed[:, 0].tolist() == _oracle_range_changes(batch.ranges)
    assert recorder.changed[:, 1].tolist() == [0] * 12
    failed = [s % 4 == 0 for s in range(100, 112)]
    assert recorder.failed_by.tolist() == [1 if f else NOT_FAILED for f in failed]
    assert recorder.beams.tolist() == [60] * 12
    assert recorder.stamp_ns.tolist() == [s * 10**9 for s in range(100, 112)]
    assert [s.beams_changed for s in chain.stats] == [s.beams_changed for s in plain.stats]
    assert chain.stats[0].beams_changed == sum(_oracle_range_changes(batch.ranges))
    best = int(np.argmax(_oracle_range_changes(batch.ranges)))
    assert recorder.worst_position == best
    assert np.array_equal(recorder.worst.ranges[0], batch.ranges[best], equal_nan=True)


def test_recorder_keeps_the_worst_scans_own_transform_version_for_its_replay():
    batch = simulate_scans(12, beams=60, fov=4.0, seed=3)
    chain = chain_of(INTERP_CHAIN.split("- name: interp")[0])
    recorder = chain.record()
    for start, end in ((0, 5), (5, 12)):
        part = batch.select(slice(start, end))
        part.index = np.arange(len(part))
        chain.runs(part, FilterContext(tf_as_of=np.arange(start, end) + 100))  # tf: the buffer version per scan
    best = int(np.argmax(_oracle_range_changes(batch.ranges)))
    assert recorder.context.tf_as_of.tolist() == [100 + best] and recorder.worst.index.tolist() == [0]


def test_timeline_figure_plots_each_filter_share_and_the_dropped_scans():
    stamps = np.array([0, 1, 2, 3, 4], np.int64) * 10**9 // 2 + 5 * 10**9
    changed = np.array([[10, 0], [20, 5], [0, 0], [50, 0], [5, 1]])
    timeline = Timeline("/scan", ["range", "fail"], stamps, np.full(5, 100), changed, np.array([-1, 1, -1, -1, 1]))
    fig = timeline_figure(timeline, "/scan through c.yaml", mark_x=1.5)
    share = by_gid(fig, "share:range")
    assert share.get_xdata().tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert share.get_ydata().tolist() == [10.0, 20.0, 0.0, 50.0, 5.0]
    assert share.get_color() == colour(0) and share.get_label() == "range (85 beams in all)"
    dropped = by_gid(fig, "dropped:fail")
    assert np.asarray(dropped.get_offsets())[:, 0].tolist() == [0.5, 2.0]
    assert tuple(dropped.get_facecolor()[0]) == to_rgba(colour(1))
    assert fig.axes[1].get_xlabel() == "time since the first scan (s, header stamps)"
    assert fig.axes[0].get_title(loc="left") == "/scan through c.yaml: 5 scans over 2.0 s, 2 dropped"


def test_long_timelines_keep_their_spikes():
    n = 3 * MAX_TIMELINE_POINTS
    changed = np.zeros((n, 1), np.int64)
    changed[7777] = 90
    timeline = Timeline(
        "/scan", ["range"], np.arange(n, dtype=np.int64) * 25_000_000, np.full(n, 100), changed, np.full(n, -1)
    )
    line = by_gid(timeline_figure(timeline, "t"), "share:range")
    assert len(line.get_ydata()) <= MAX_TIMELINE_POINTS
    assert max(line.get_ydata()) == 90.0


# -- the command on real recordings ----------------------------------------------------------------------------


@pytest.fixture
def recording(tmp_path) -> Path:
    batch = simulate_scans(20, beams=90, fov=4.7, seed=1, rate=10.0)
    return write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans_from_batch(batch))


@pytest.fixture
def chain_file(tmp_path) -> Path:
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN.replace("-0.8", "-1.5").replace("0.8}", "1.5}"))
    return path


def test_cli_plot_with_a_chain(run_cli, recording, chain_file, tmp_path):
    out = tmp_path / "scan.png"
    result = run_cli("plot", recording, "--chain", chain_file, "--index", "7", "--timeline", "-o", out)
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert Path(timeline_path(str(out))).read_bytes()[:4] == b"\x89PNG"
    assert result.output.splitlines()[0].startswith("/scan: scan 7 at 0.700 s: 90 beams")
    assert f"wrote {out}" in result.output


@pytest.mark.parametrize(("family", "detail"), [("mcap", "cdr"), ("rosbag2", "sqlite3"), ("rosbag2", "mcap")])
def test_plot_with_a_chain_matches_the_chain_run(chain_file, tmp_path, family, detail):
    scans = scans_from_batch(simulate_scans(20, beams=90, fov=4.7, seed=1, rate=10.0))
    recording = write_recording(tmp_path / ("in.mcap" if family == "mcap" else "in"), family, detail, scans)
    config = load_chain(chain_file)
    result = run_plot(PlotRequest(str(recording), str(tmp_path / "s.svg"), chain=config, index=7, timeline=True))
    assert result.picked.number == 7
    batch = simulate_scans(20, beams=90, fov=4.7, seed=1, rate=10.0)
    assert np.array_equal(result.trace.raw.ranges[0], batch.ranges[7], equal_nan=True)
    chain = FilterChain(config)
    expected = chain.update(batch.select(np.array([7])), FilterContext())
    assert np.array_equal(result.trace.final.ranges, expected.ranges, equal_nan=True)
    assert result.trace.counts == [s.beams_changed for s in chain.stats]
    # the timeline: the chain over all 20 scans, per scan, equals the chain over each scan alone
    timeline = result.timeline
    assert timeline is not None and len(timeline) == 20
    for i in (0, 7, 19):
        single = FilterChain(config)
        single.update(batch.select(np.array([i])), FilterContext())
        assert timeline.changed[i].tolist() == [s.beams_changed for s in single.stats]
    line = by_gid(result.figures[1], "share:range")
    assert np.allclose(line.get_ydata(), 100 * timeline.changed[:, 0] / 90)
    assert Path(tmp_path / "s.svg").read_text().lstrip().startswith("<?xml")
    assert Path(tmp_path / "s_timeline.svg").exists()


@pytest.mark.parametrize(("at", "number"), [("0.26", 3), ("0.24", 2), ("0", 0), ("1.9", 19), ("1.949", 19)])
def test_at_picks_the_nearest_scan(run_cli, recording, chain_file, tmp_path, at, number):
    result = run_cli("plot", recording, "--chain", chain_file, "--at", at, "-o", tmp_path / "a.png")
    assert result.exit_code == 0, result.output
    assert result.output.startswith(f"/scan: scan {number} at ")


@pytest.mark.parametrize("chain", [True, False])
def test_at_past_the_recording_is_refused_with_its_span(run_cli, recording, chain_file, tmp_path, chain):
    """20 scans 0.1 s apart: --at up to half a period past the last picks it; further is refused, naming the span."""
    source = recording
    if not chain:
        source = tmp_path / "out.mcap"
        assert run_cli("filter", recording, source, "--chain", chain_file, "-q").exit_code == 0
    args = ("--chain", chain_file) if chain else ()
    result = run_cli("plot", source, *args, "--at", "1.96", "-o", tmp_path / "a.png")
    assert result.exit_code == 2 and not (tmp_path / "a.png").exists()
    assert (
        result.stderr == "scanbatch: error: --at 1.96: topic /scan spans 0 .. 1.900 s after its first scan (20 scans)\n"
    )


def _pair_recording(tmp_path: Path, family: str = "mcap", detail: str = "cdr") -> Path:
    """/scan and a hand-made /scan_filtered: scan 1 dropped, scan 2 with two beams removed and one moved."""
    raw = [Scan([1.0, 2.0, 3.0, 4.0, 5.0], sec=100 + k, angle_min=-0.4, angle_increment=0.2) for k in range(4)]
    out = [
        Scan([1.0, 2.0, 3.0, 4.0, 5.0], sec=100, angle_min=-0.4, angle_increment=0.2),
        Scan([NAN, 2.0, 3.5, 4.0, 11.0], sec=102, angle_min=-0.4, angle_increment=0.2),
        Scan([2.0, 3.0, 4.0], sec=103, angle_min=-0.2, angle_increment=0.2),  # cut at both ends
    ]
    name = {"mcap": "in.mcap", "rosbag1": "in.bag", "rosbag2": "in"}[family]
    return write_recording(tmp_path / name, family, detail, raw, more_scans={"/scan_filtered": out})


@pytest.mark.parametrize(("family", "detail"), [("mcap", "cdr"), ("rosbag1", "lz4"), ("rosbag2", "sqlite3")])
def test_plot_without_a_chain_compares_with_the_filtered_topic(tmp_path, family, detail):
    source = _pair_recording(tmp_path, family, detail)
    result = run_plot(PlotRequest(str(source), str(tmp_path / "p.png"), index=2, timeline=True))
    trace = result.trace
    assert np.flatnonzero(trace.removed).tolist() == [0, 4] and np.flatnonzero(trace.moved).tolist() == [2]
    assert trace.names == ["the chain (/scan_filtered)"]
    fig = result.figures[0]
    assert "removed by the chain (/scan_filtered) (2)" in legend_labels(fig)
    timeline = result.timeline
    assert timeline.changed[:, 0].tolist() == [0, 0, 3, 2]
    assert timeline.dropped.tolist() == [False, True, False, False]
    assert np.asarray(by_gid(result.figures[1], "dropped:the chain (/scan_filtered)").get_offsets())[:, 0].tolist() == [
        1.0
    ]


def test_plot_without_a_chain_of_a_dropped_scan(run_cli, tmp_path):
    source = _pair_recording(tmp_path)
    result = run_cli("plot", source, "--index", "1", "-o", tmp_path / "p.png")
    assert result.exit_code == 0, result.output
    assert "the chain dropped it" in result.output
    assert "removed 5 points" in result.output


def test_plot_of_a_filter_output(run_cli, recording, chain_file, tmp_path):
    filtered = tmp_path / "out.mcap"
    assert run_cli("filter", recording, filtered, "--chain", chain_file, "-q").exit_code == 0
    by_chain = run_plot(PlotRequest(str(recording), str(tmp_path / "a.png"), chain=load_chain(chain_file), index=4))
    by_output = run_plot(PlotRequest(str(filtered), str(tmp_path / "b.png"), index=4))
    assert np.array_equal(by_output.trace.removed, by_chain.trace.removed)
    assert np.array_equal(by_output.trace.final.ranges, by_chain.trace.final.ranges, equal_nan=True)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--index", "20"], "--index 20: topic /scan has 20 scans (0..19)"),
        (["--topic", "/nope"], "topic /nope is not in the recording (LaserScan topics: /scan)"),
        (["--topic", "/chatter"], "topic /chatter holds std_msgs/msg/String"),
        (["--at", "1", "--index", "2"], "--at and --index exclude each other"),
    ],
)
def test_plot_mistakes_exit_2(run_cli, recording, chain_file, tmp_path, args, message):
    result = run_cli("plot", recording, "--chain", chain_file, *args, "-o", tmp_path / "a.png")
    assert result.exit_code == 2
    assert message in result.output
    assert not (tmp_path / "a.png").exists()


def test_plot_refuses_other_outputs_and_a_missing_filtered_topic(run_cli, recording, chain_file, tmp_path):
    result = run_cli("plot", recording, "--chain", chain_file, "-o", tmp_path / "a.jpg")
    assert result.exit_code == 2 and "write a .png or .svg file" in result.output
    result = run_cli("plot", recording, "-o", tmp_path / "a.png")
    assert result.exit_code == 2 and "topic /scan_filtered is not in the recording" in result.output


def test_missing_matplotlib_says_how_to_install_it(run_cli, recording, chain_file, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    result = run_cli("plot", recording, "--chain", chain_file, "-o", tmp_path / "a.png")
    assert result.exit_code == 2
    hint = "pip install 'scanbatch[plot]' (from a clone of scanbatch: pip install '.[plot]')"
    assert result.output.strip().endswith(hint)
    assert len(result.output.strip().splitlines()) == 1


FOOTPRINT_CHAIN = """scan_filter_chain:
- name: foot
  type: laser_filters/LaserScanFootprintFilter
  params: {inscribed_radius: 0.5}
"""


def test_plot_a_frame_aware_chain_with_the_recording_transforms(tmp_path):
    """The footprint is a square around base_link; the laser sits 0.2 m ahead of it (from /tf_static)."""
    ranges = [0.25, 0.4, 1.0, 0.6, 0.3]  # beams at -pi/2, -pi/4, 0, pi/4, pi/2
    scans = [Scan(ranges, angle_min=-math.pi / 2, angle_increment=math.pi / 4, sec=100 + k) for k in range(3)]
    laser = {"parent": "base_link", "child": "laser", "x": 0.2, "y": 0.0, "z": 0.0, "qx": 0.0, "qy": 0.0, "qz": 0.0}
    laser |= {"qw": 1.0, "stamp_sec": 100, "stamp_nsec": 0, "static": True}
    source = write_recording(tmp_path / "tf.mcap", "mcap", "cdr", scans, transforms=[laser])
    chain = tmp_path / "foot.yaml"
    chain.write_text(FOOTPRINT_CHAIN)
    result = run_plot(
        PlotRequest(str(source), str(tmp_path / "f.png"), chain=load_chain(chain), index=1, timeline=True)
    )
    # in base_link: (0.2, -0.25), (0.48, -0.28), (1.2, 0), (0.62, 0.42), (0.2, 0.3): |x|, |y| <= 0.5 inside
    assert np.flatnonzero(result.trace.removed).tolist() == [0, 1, 4]
    (foot,) = result.shapes
    assert foot.note == ""
    assert np.allclose(foot.x, [-0.7, 0.3, 0.3, -0.7, -0.7]) and np.allclose(foot.y, [-0.5, -0.5, 0.5, 0.5, -0.5])
    line = by_gid(result.figures[0], "shape:foot")
    assert np.allclose(line.get_xdata(), foot.x)
    assert result.timeline.changed[:, 0].tolist() == [3, 3, 3] and not result.timeline.dropped.any()


@pytest.mark.parametrize(("family", "name"), [("mcap", "in.mcap"), ("rosbag1", "in.bag")])
def test_the_lone_laserscan_topic_is_plotted_without_topic(run_cli, chain_file, tmp_path, family, name):
    """No --topic: the recording's only LaserScan topic, whatever its name; in a filter output, the raw one."""
    scans = scans_from_batch(simulate_scans(6, beams=90, fov=4.7, seed=2, rate=10.0))
    detail = "cdr" if family == "mcap" else "none"
    source = write_recording(tmp_path / name, family, detail, scans, topic="/laser_scanner/scan")
    result = run_cli("plot", source, "--chain", chain_file, "--index", "2", "-o", tmp_path / "a.png")
    assert result.exit_code == 0, result.output
    assert result.output.startswith("/laser_scanner/scan: scan 2 at 0.200 s")
    output = tmp_path / f"out{Path(name).suffix}"
    assert run_cli("filter", source, output, "--chain", chain_file, "-q").exit_code == 0
    result = run_cli("plot", output, "--index", "2", "-o", tmp_path / "b.png")
    assert result.exit_code == 0, result.output
    assert result.output.startswith("/laser_scanner/scan: scan 2 at 0.200 s")
    if family == "mcap":  # from a pipe (no summary to read): the topics met before the first scan decide
        result = subprocess.run(
            [sys.executable, "-m", "scanbatch", "plot", "-", "--index", "2", "-o", str(tmp_path / "c.png")],
            input=output.read_bytes(),
            capture_output=True,
        )
        assert result.returncode == 0, result.stderr
        assert result.stdout.startswith(b"/laser_scanner/scan: scan 2 at 0.200 s")


def test_several_laserscan_topics_without_scan_are_named(run_cli, chain_file, tmp_path):
    scans = scans_from_batch(simulate_scans(3, beams=90, fov=4.7, seed=2, rate=10.0))
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans, topic="/front", more_scans={"/rear": scans})
    result = run_cli("plot", source, "--chain", chain_file, "-o", tmp_path / "a.png")
    assert result.exit_code == 2
    assert result.stderr == (
        "scanbatch: error: the recording has several LaserScan topics (/front, /rear); choose one with --topic\n"
    )
    result = run_cli("plot", source, "--chain", chain_file, "--topic", "/rear", "-o", tmp_path / "a.png")
    assert result.exit_code == 0 and result.output.startswith("/rear: scan 0 ")


def test_figures_are_outputs_checked_as_output_is(run_cli, tmp_path):
    """-o goes through OUTPUT's checks: never through a symbolic link, never an input, an existing figure
    replaced only with --force, and written whole or not at all."""
    scans = [Scan([1.0, 2.0, 3.0], sec=100 + k) for k in range(3)]
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans)
    chain = tmp_path / "c.png"  # a chain file, oddly named: never to be written over
    chain.write_text("scan_filter_chain:\n- name: r\n  type: laser_filters/LaserScanRangeFilter\n")
    run_cli = functools.partial(run_cli, "plot", source, "--chain", chain)
    target = tmp_path / "elsewhere.png"
    target.write_bytes(b"keep me")
    link = tmp_path / "link.png"
    link.symlink_to(target)
    result = run_cli("-o", link)
    assert result.exit_code == 2 and "is a symbolic link" in result.stderr, result.stderr
    assert target.read_bytes() == b"keep me"
    result = run_cli("-o", target)
    assert result.exit_code == 2 and "exists; use --force" in result.stderr
    result = run_cli("-o", target, "-f")
    assert result.exit_code == 0, result.stderr
    assert target.read_bytes()[:4] == b"\x89PNG" and not list(tmp_path.glob(".*scanbatch-*"))
    result = run_cli("-o", source.with_suffix(".png"), "--timeline")
    assert result.exit_code == 0 and (tmp_path / "in_timeline.png").exists()
    (tmp_path / "in.png").unlink()
    result = run_cli("-o", source.with_suffix(".png"), "--timeline")  # the timeline's file is there
    assert result.exit_code == 2 and "in_timeline.png exists; use --force" in result.stderr
    result = run_cli("-o", chain, "-f")
    assert result.exit_code == 2 and "is the chain file" in result.stderr, result.stderr
    assert chain.read_text().startswith("scan_filter_chain:")
