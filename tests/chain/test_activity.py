"""Which scans each filter sees (windows, conditions) and with which parameters (recorded changes), against an
independent computation scan by scan, for every batch size."""

from __future__ import annotations

from decimal import Decimal

import numpy as np
import pytest
import yaml
from temporal_oracle import ArrayFilter

from scanbatch.chain.activity import Activity, ParamCall, ParamQueue, Timeline
from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext
from scanbatch.filters.registry import build_filter
from scanbatch.scan import NS, ScanBatch

ORIGIN = 1_700_000_000 * NS
PERIOD = NS // 10  # 10 Hz
N = 120


def scans(n: int = N, beams: int = 16, seed: int = 1) -> tuple[ScanBatch, np.ndarray]:
    """n scans of ``beams`` beams (ranges 0..2 m, some NaN) and their log times: 50 ms after the first message,
    then every 100 ms (so that a window's bound can fall exactly on a scan)."""
    rng = np.random.default_rng(seed)
    batch = ScanBatch.empty(n, beams, beams)
    batch.ranges[:] = rng.uniform(0.0, 2.0, (n, beams)).astype(np.float32)
    batch.ranges[rng.random((n, beams)) < 0.05] = np.nan
    batch.intensities[:] = rng.uniform(0, 100, (n, beams)).astype(np.float32)
    batch.angle_min[:], batch.angle_max[:] = -np.float32(0.75), np.float32(0.75)
    batch.angle_increment[:] = np.float32(0.1)
    batch.range_min[:], batch.range_max[:] = 0.05, 10.0
    batch.frame_id[:] = "laser"
    return batch, ORIGIN + NS // 20 + PERIOD * np.arange(n, dtype=np.int64)


def run(chain: FilterChain, batch: ScanBatch, times: np.ndarray, size: int) -> dict[int, ScanBatch]:
    """Each output scan by its input row, filtered ``size`` scans at a time."""
    out = {}
    for start in range(0, len(batch), size):
        part = batch.select(slice(start, start + size))
        part.index = np.arange(len(part), dtype=np.int64)
        for piece in chain.runs(part, FilterContext(), times[start : start + size]):
            for k, row in enumerate(piece.index.tolist()):
                out[start + row] = piece.select(slice(k, k + 1))
    return out


def chain_of(entries: list[dict]) -> FilterChain:
    return FilterChain(parse_chain(yaml.safe_dump({"scan_filter_chain": entries}, sort_keys=False), "chain.yaml"))


def inside(windows: list[tuple[float, float | None]], t: int) -> bool:
    """Plain: is log time t inside a window [from, to) given in seconds after the first message (ORIGIN)?"""
    ns = lambda seconds: ORIGIN + int(Decimal(str(seconds)) * NS)  # noqa: E731
    return any(ns(lo) <= t and (hi is None or t < ns(hi)) for lo, hi in windows)


def latest(messages: list[tuple[int, bool]], t: int) -> bool:
    """Plain: the value of the latest message at or before t (a later one in the list wins a tie); False before."""
    value = False
    for time, v in messages:
        if time <= t:
            value = v
    return value


def range_filter(ranges: np.ndarray, threshold: float) -> np.ndarray:
    """LaserScanRangeFilter with lower_replacement_value -1 (and the default upper bound), plainly."""
    out = ranges.copy()
    out[ranges <= np.float32(threshold)] = -1.0
    return out


RANGE = {"name": "cut", "type": "laser_filters/LaserScanRangeFilter"}
MEDIAN = {
    "name": "median",
    "type": "laser_filters/LaserArrayFilter",
    "params": {
        "range_filter_chain": [
            {"name": "m", "type": "filters/MultiChannelMedianFilterFloat", "params": {"number_of_observations": 3}}
        ]
    },
}


@pytest.mark.parametrize("size", [1, 7, 1000])
def test_windows_at_batch_edges_and_a_stateful_filter_inside_a_window(size: int) -> None:
    cut_windows = [(1.05, 2.05), (4.0, 5.55), (9.0, None)]  # 1.05 s and 2.05 s fall exactly on scans
    median_windows = [(2.0, 6.0), (8.0, 10.0)]
    chain = chain_of(
        [
            {
                **RANGE,
                "active": [f"{lo}:{'' if hi is None else hi}" for lo, hi in cut_windows],
                "params": {"lower_threshold": 0.5, "lower_replacement_value": -1.0},
            },
            {**MEDIAN, "active": [{"from": lo, "to": hi} for lo, hi in median_windows]},
        ]
    )
    chain.follow(ORIGIN)
    batch, times = scans()
    got = run(chain, batch, times, size)
    median = ArrayFilter([("MultiChannelMedianFilterFloat", 3)], None)  # sees only the scans of its windows
    cut_seen = median_seen = 0
    for i in range(N):
        ranges = batch.ranges[i]
        if inside(cut_windows, int(times[i])):
            ranges = range_filter(ranges, 0.5)
            cut_seen += 1
        if inside(median_windows, int(times[i])):
            ranges = np.array(median.update(ranges.tolist(), [])[0], np.float32)
            median_seen += 1
        assert got[i].ranges[0].view(np.uint32).tolist() == ranges.view(np.uint32).tolist(), i
    assert inside(cut_windows, ORIGIN + 1_050_000_000) and not inside(cut_windows, ORIGIN + 2_050_000_000)
    cut, med = chain.stats
    assert (cut.scans, cut.scans_inactive) == (cut_seen, N - cut_seen)
    assert (med.scans, med.scans_inactive) == (median_seen, N - median_seen)
    assert 0 < cut_seen < N and 0 < median_seen < N


@pytest.mark.parametrize("size", [1, 7, 1000])
def test_a_condition_and_windows_together(size: int) -> None:
    messages = [
        (ORIGIN, False),
        (ORIGIN + 2_050_000_000, True),
        (ORIGIN + 2_050_000_000, False),
        (ORIGIN + 2_050_000_000, True),
        (ORIGIN + 7_000_000_001, False),
        (ORIGIN + 9_500_000_000, True),
    ]
    windows = [(0.0, 10.0)]
    chain = chain_of(
        [
            {
                **RANGE,
                "active": ["0:10"],
                "when": {"topic": "/dock", "equals": True},
                "params": {"lower_threshold": 0.5, "lower_replacement_value": -1.0},
            }
        ]
    )
    timeline = Timeline()
    for time, value in messages:
        timeline.add(time, value)
    chain.follow(ORIGIN, {chain.conditions()[0]: timeline})
    batch, times = scans()
    got = run(chain, batch, times, size)
    seen = 0
    for i in range(N):
        on = inside(windows, int(times[i])) and latest(messages, int(times[i]))
        seen += on
        expected = range_filter(batch.ranges[i], 0.5) if on else batch.ranges[i]
        assert got[i].ranges[0].view(np.uint32).tolist() == expected.view(np.uint32).tolist(), i
    assert chain.stats[0].scans == seen and chain.stats[0].scans_inactive == N - seen
    assert latest(messages, ORIGIN + 2_050_000_000)  # the last of three messages at one time decides


def test_before_the_first_message_the_condition_is_false() -> None:
    timeline = Timeline()
    assert timeline.at(np.array([0, 10**18], np.int64)).tolist() == [False, False]
    timeline.add(100, True)
    timeline.add(50, False)  # out of log-time order: still in its place
    timeline.add(200, True)  # no change: not kept
    timeline.add(300, False)
    assert timeline.at(np.array([49, 50, 99, 100, 250, 300, 301], np.int64)).tolist() == [
        False,
        False,
        False,
        True,
        True,
        False,
        False,
    ]
    assert timeline.messages == 4
    assert timeline.spans(1000) == [(100, 300)]


@pytest.mark.parametrize("size", [1, 7, 1000])
def test_a_filter_that_changes_beam_counts_inside_a_window(size: int) -> None:
    bounds = {
        "name": "bounds",
        "type": "laser_filters/LaserScanAngularBoundsFilter",
        "active": ["3:6"],
        "params": {"lower_angle": -0.3, "upper_angle": 0.3},
    }
    chain = chain_of([bounds, {**RANGE, "params": {"lower_threshold": 0.5, "lower_replacement_value": -1.0}}])
    chain.follow(ORIGIN)
    batch, times = scans()
    got = run(chain, batch, times, size)
    alone = build_filter(chain.config.filters[0], "ros1")
    for i in range(N):
        one = batch.select(slice(i, i + 1))
        if inside([(3.0, 6.0)], int(times[i])):
            one = alone.update(one, FilterContext())
        assert got[i].beams == one.beams
        assert got[i].ranges[0].view(np.uint32).tolist() == range_filter(one.ranges[0], 0.5).view(np.uint32).tolist()
    assert {g.beams for g in got.values()} == {16, 6}


@pytest.mark.parametrize("size", [1, 7, 1000])
def test_recorded_parameter_changes_apply_from_their_log_time_on(size: int) -> None:
    calls = [
        (ORIGIN + 1_050_000_000, 0.8),
        (ORIGIN + 3_333_000_000, 1.2),
        (ORIGIN + 5_000_000_000, 0.2),
        (ORIGIN + 5_100_000_000, 1.5),
        (ORIGIN + 11_500_000_000, 0.9),
        (ORIGIN + 20 * NS, 0.4),
    ]
    chain = chain_of(
        [{**RANGE, "active": ["0:4.5", "5.2:"], "params": {"lower_threshold": 0.5, "lower_replacement_value": -1.0}}]
    )
    queue = ParamQueue()
    for time, value in calls:
        queue.add(ParamCall(time, {"lower_threshold": value}, {"lower_threshold": value}))
    chain.follow(ORIGIN, queues={"cut": queue})
    batch, times = scans()
    got = run(chain, batch, times, size)
    for i in range(N):
        t = int(times[i])
        threshold = 0.5
        for time, value in calls:
            if time <= t:
                threshold = value
        on = inside([(0.0, 4.5), (5.2, None)], t)
        expected = range_filter(batch.ranges[i], threshold) if on else batch.ranges[i]
        assert got[i].ranges[0].view(np.uint32).tolist() == expected.view(np.uint32).tolist(), i
    chain.activity.finish()  # the change after the last scan is still listed
    changes = chain.stats[0].parameter_changes
    assert [(c.time_ns, c.parameter, c.value, c.applied) for c in changes] == [
        (time, "lower_threshold", value, True) for time, value in calls
    ]


def test_changes_refused_by_the_filter_are_listed_with_why() -> None:
    chain = chain_of([{**RANGE, "params": {"lower_threshold": 0.5}}])
    queue = ParamQueue()
    queue.add(
        ParamCall(ORIGIN, {"lower_threshold": "high", "invert": True}, {"lower_threshold": "high", "invert": True})
    )
    chain.follow(ORIGIN, queues={"cut": queue})
    chain.activity.finish()
    refused = {c.parameter: c.why for c in chain.stats[0].parameter_changes if not c.applied}
    assert refused["invert"] == "the ros1 LaserScanRangeFilter has no parameter invert"
    assert "is not of the parameter's type" in refused["lower_threshold"]
    assert chain.filters[0].params.lower_threshold == 0.5


def test_a_switched_chain_needs_follow_and_reads_the_batch_s_log_times() -> None:
    cut = {"lower_threshold": 0.5, "lower_replacement_value": -1.0}
    chain = chain_of([{**RANGE, "active": ["1:2"], "params": cut}])
    batch, times = scans(30)
    with pytest.raises(ScanbatchError, match="follow"):
        chain.runs(batch, FilterContext())
    chain.follow(ORIGIN)
    batch.log_times_ns[:] = times  # without log_times, runs() goes by the batch's own
    out = chain.update(batch, FilterContext())
    for i, t in enumerate(times):
        want = range_filter(batch.ranges[i], 0.5) if inside([(1.0, 2.0)], int(t)) else batch.ranges[i]
        assert out.ranges[i].tobytes() == want.tobytes()
    assert chain.stats[0].scans == 10 and chain.stats[0].scans_inactive == 20
    plain = chain_of([RANGE])  # a chain without windows costs nothing and needs nothing
    assert plain.activity is None and not plain.switched
    assert len(plain.update(batch, FilterContext())) == 30


def test_the_recorder_marks_inactive_scans() -> None:
    chain = chain_of([{**RANGE, "active": ["1:2"], "params": {"lower_threshold": 0.5}}, MEDIAN])
    recorder = chain.record()
    chain.follow(ORIGIN)
    batch, times = scans(40)
    run(chain, batch, times, 7)
    expected = [not inside([(1.0, 2.0)], int(t)) for t in times]
    assert recorder.inactive[:, 0].tolist() == expected
    assert not recorder.inactive[:, 1].any()
    assert (recorder.changed[np.array(expected), 0] == 0).all()


def test_fresh_chains_follow_on_their_own() -> None:
    chain = chain_of([{**RANGE, "active": ["1:2"]}])
    chain.follow(ORIGIN)
    twin = chain.fresh()
    assert twin.activity is None
    twin.follow(ORIGIN + NS)
    assert chain.activity.origin_ns == ORIGIN and twin.activity.origin_ns == ORIGIN + NS


def test_activity_masks_in_one_vectorised_step() -> None:
    chain = chain_of([{**RANGE, "active": ["1:3", "2:4", "6:7", "7:8"]}])  # overlapping and touching: merged
    activity: Activity = chain.follow(0)
    assert activity.stages[0].edges.tolist() == [NS, 4 * NS, 6 * NS, 8 * NS]
    t = np.array([0, NS - 1, NS, 4 * NS - 1, 4 * NS, 7 * NS, 8 * NS], np.int64)
    (on,) = activity.masks(t)
    assert on.tolist() == [False, False, True, True, False, True, False]
    assert activity.segments(0, on) == [(0, 2, False), (2, 4, True), (4, 5, False), (5, 6, True), (6, 7, False)]
    assert activity.masks(np.array([2 * NS, 3 * NS], np.int64)) == [None]  # on throughout: the fast path
