"""Plain-Python transcriptions of the C++ angular filters (one beam at a time), the oracle for the numpy versions.

Python floats are doubles, so ``angle += increment`` here is the C++ ``double += float`` exactly; float
fields go through np.float32. The copying filter's output buffer starts zero-filled (a fresh node).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.filters.base import FilterContext
from scanbatch.scan import ScanBatch

NS = 10**9


def f32(x: float) -> float:
    return float(np.float32(x))


@dataclass
class Out:
    """One filtered scan; ``failed`` when the C++ would throw (no output)."""

    ranges: list[float] = field(default_factory=list)
    intensities: list[float] = field(default_factory=list)
    angle_min: float = 0.0
    angle_max: float = 0.0
    sec: int = 0
    nsec: int = 0
    failed: bool = False


def ros_duration_ns(d: float) -> int:
    """ros::Duration(d) in nanoseconds (roscpp_core fromSec); raises where it throws."""
    sec = math.floor(d)  # raises for NaN and inf
    if not -(2**31) <= sec <= 2**31 - 1:
        raise OverflowError("Duration is out of dual 32-bit range")
    x = (d - sec) * 1e9
    if -0.5 < x < 0.5:
        r = 0
    else:
        c = math.ceil(x)
        r = c - 1 if c - x > 0.5 else c
    return sec * NS + int(r)


def rclcpp_duration_ns(d: float) -> int:
    """rclcpp::Duration::from_seconds(d): static_cast<int64_t>(d * 1e9), truncation toward zero."""
    scaled = d * 1e9
    if not abs(scaled) < 2.0**63:
        raise OverflowError("undefined cast")
    return int(scaled)


def bounds(scan, lower: float, upper: float, flavour: str = "ros1") -> Out:
    """LaserScanAngularBoundsFilter::update (noetic-devel, or ros2 without the clockwise branch)."""
    r, inten = scan["ranges"], scan["intensities"]
    n, k = len(r), len(inten)
    out_r = [0.0] * n
    out_i = [0.0] * k
    inc = f32(scan["angle_increment"])
    start = current = f32(scan["angle_min"])
    t = scan["sec"] * NS + scan["nsec"]
    moved = False
    count = 0
    try:
        step = None
        counter_clockwise = inc > 0 or flavour == "ros2"
        for i in range(n):
            if start < lower if counter_clockwise else start > upper:
                start += inc
                current += inc
                if step is None:
                    d = f32(scan["time_increment"])
                    step = ros_duration_ns(d) if flavour == "ros1" else rclcpp_duration_ns(d)
                t += step
                moved = True
                if flavour == "ros1" and not 0 <= t < 2**32 * NS:
                    raise OverflowError("Time is out of dual 32-bit range")
            else:
                out_r[count] = r[i]
                if k > i:
                    out_i[count] = inten[i]
                count += 1
                if current + inc > upper if counter_clockwise else current + inc < lower:
                    break
                current += inc
    except (OverflowError, ValueError):
        return Out(failed=True)
    if flavour == "ros1" and not moved:
        sec, nsec = scan["sec"], scan["nsec"]
    else:
        sec, nsec = divmod(t, NS)
        if flavour == "ros2" and not -(2**31) <= sec < 2**31:
            return Out(failed=True)
    return Out(out_r[:count], out_i[:count] if k >= count else out_i, f32(start), f32(current), sec, nsec)


def in_place(scan, lower: float, upper: float, value: float | None = None) -> Out:
    """LaserScanAngularBoundsFilterInPlace::update; ``value`` replaces range_max + 1 (an extension)."""
    r, inten = list(scan["ranges"]), list(scan["intensities"])
    angle = f32(scan["angle_min"])
    for i in range(len(r)):
        if lower < angle < upper:
            r[i] = f32(f32(scan["range_max"]) + 1.0) if value is None else f32(value)
            if i < len(inten):
                inten[i] = 0.0
        angle += f32(scan["angle_increment"])
    return Out(r, inten, f32(scan["angle_min"]), f32(scan["angle_max"]), scan["sec"], scan["nsec"])


def sector(scan, angle_min, angle_max, range_min, range_max, clear_inside=True, invert=False) -> Out:
    """LaserScanSectorFilter::update (noetic-devel)."""
    r, inten = list(scan["ranges"]), list(scan["intensities"])
    clear_inside = False if invert else clear_inside
    delta = angle_max - angle_min
    if angle_max < angle_min:
        delta += math.pi * 2
    current = f32(scan["angle_min"])
    for i in range(len(r)):
        current = current if i == 0 else current + f32(scan["angle_increment"])
        d = current - angle_min
        if angle_max < angle_min and d < 0:
            d += math.pi * 2
        if clear_inside != (d > 0 and d < delta and r[i] > range_min and r[i] < range_max):
            continue
        r[i] = f32(f32(scan["range_max"]) + 1.0)
        if i < len(inten):
            inten[i] = 0.0
    return Out(r, inten, f32(scan["angle_min"]), f32(scan["angle_max"]), scan["sec"], scan["nsec"])


def scan(ranges, intensities=(), angle_min=-1.0, angle_increment=0.5, time_increment=0.0, sec=100, nsec=0, **more):
    """A scan as a dict of plain values (float fields rounded to float32)."""
    out = {
        "ranges": [f32(v) for v in ranges],
        "intensities": [f32(v) for v in intensities],
        "angle_min": f32(angle_min),
        "angle_max": f32(more.pop("angle_max", angle_min + angle_increment * max(len(ranges) - 1, 0))),
        "angle_increment": f32(angle_increment),
        "time_increment": f32(time_increment),
        "scan_time": f32(more.pop("scan_time", 0.1)),
        "range_min": f32(more.pop("range_min", 0.05)),
        "range_max": f32(more.pop("range_max", 10.0)),
        "sec": sec,
        "nsec": nsec,
    }
    assert not more, more
    return out


def batch_of(scans: list[dict]) -> ScanBatch:
    """One ScanBatch of scans that share beam and intensities counts."""
    beams, k = len(scans[0]["ranges"]), len(scans[0]["intensities"])
    batch = ScanBatch.empty(len(scans), beams, k)
    for j, s in enumerate(scans):
        batch.ranges[j] = s["ranges"]
        batch.intensities[j] = s["intensities"]
        for name in ("angle_min", "angle_max", "angle_increment", "time_increment", "scan_time"):
            getattr(batch, name)[j] = s[name]
        batch.range_min[j], batch.range_max[j] = s["range_min"], s["range_max"]
        batch.stamp_sec[j], batch.stamp_nsec[j] = s["sec"], s["nsec"]
    batch.frame_id[:] = "laser"
    return batch


def bits(values) -> list[int]:
    """float32 bit patterns, to compare NaN, -0.0 and every ulp exactly."""
    return np.asarray(values, np.float32).view(np.uint32).tolist()


def assert_same(got: ScanBatch, j: int, want: Out, where: str = "") -> None:
    """Scan j of ``got`` is bit-identical to the oracle's output."""
    assert bits(got.ranges[j]) == bits(want.ranges), f"{where} ranges {got.ranges[j]} != {want.ranges}"
    assert bits(got.intensities[j]) == bits(want.intensities), f"{where} intensities"
    assert bits([got.angle_min[j], got.angle_max[j]]) == bits([want.angle_min, want.angle_max]), (
        f"{where} angles {got.angle_min[j]!r}, {got.angle_max[j]!r} != {want.angle_min!r}, {want.angle_max!r}"
    )
    assert (int(got.stamp_sec[j]), int(got.stamp_nsec[j])) == (want.sec, want.nsec), f"{where} stamp"


def check_parity_bits(case: dict) -> None:
    """Run a parity vector's chain on each input alone and compare every output bit (and the stamp)."""
    chain = FilterChain(parse_chain(case["chain_yaml"], "chain.yaml"))
    for given, expected in zip(case["inputs"], case["outputs"], strict=True):
        h = given["header"]
        s = {**given, "sec": h["stamp_sec"], "nsec": h["stamp_nsec"]}
        for name in ("ranges", "intensities"):
            s[name] = [f32(float(v)) for v in s[name]]
        runs = chain.runs(batch_of([s]), FilterContext())
        assert len(runs) == int(expected["ok"])
        if runs:
            want = expected["scan"]
            out = Out(
                [float(v) for v in want["ranges"]],
                [float(v) for v in want["intensities"]],
                float(want["angle_min"]),
                float(want["angle_max"]),
                want["header"]["stamp_sec"],
                want["header"]["stamp_nsec"],
            )
            assert_same(runs[0], 0, out, case["name"])
