"""Stamps moved by n x time_increment, in ros::Time and rclcpp::Time arithmetic."""

from __future__ import annotations

import math

import numpy as np
import pytest
from angular_oracle import NS, f32, rclcpp_duration_ns, ros_duration_ns

from scanbatch.filters.kernels.stamps import shift_stamps


def oracle(sec: int, nsec: int, steps: int, d: float, flavour: str) -> tuple[int, int] | None:
    """The C++ loop: ``steps`` additions of one Duration; None where it throws or casts out of range."""
    if flavour == "ros1" and steps == 0:
        return sec, nsec
    t = sec * NS + nsec
    try:
        step = ros_duration_ns(d) if flavour == "ros1" else rclcpp_duration_ns(d)
    except (OverflowError, ValueError):
        return (sec, nsec) if steps == 0 else None
    for _ in range(steps):
        t += step
        if flavour == "ros1" and not 0 <= t < 2**32 * NS:
            return None
    s, n = divmod(t, NS)
    if flavour == "ros2" and not -(2**31) <= s < 2**31:
        return None
    return s, n


INCREMENTS = [0.0, 1e-4, 2.5e-5, 1.736e-5, 6.9444446e-05, 2.0**-30, 3 * 2.0**-31, 0.5, 1.0, 1.25, -1e-4, -1.5,
              1e-9, 4.9e-10, 5e-10, 3e9, -3e9, math.nan, math.inf, -math.inf]  # fmt: skip


@pytest.mark.parametrize("flavour", ["ros1", "ros2"])
def test_matches_the_cpp_loop(flavour):
    rng = np.random.default_rng(1)
    incs = [f32(x) for x in INCREMENTS] + [f32(x) for x in rng.uniform(-2e-3, 2e-3, 40)]
    latest = 2**32 - 2 if flavour == "ros1" else 2**31 - 2  # the largest stamps the messages hold
    rows = []
    for d in incs:
        for steps in (0, 1, 3, 700):
            for sec, nsec in ((100, 0), (0, 5), (1_700_000_000, 999_999_999), (latest, 10)):
                rows.append((sec, nsec, steps, d))
    sec, nsec, steps, d = (np.array(c) for c in zip(*rows))
    got_sec, got_nsec, bad = shift_stamps(sec, nsec, steps, d.astype(np.float32), flavour)
    for j, row in enumerate(rows):
        want = oracle(*row, flavour)
        if want is None:
            assert bad[j], row
        else:
            assert not bad[j] and (int(got_sec[j]), int(got_nsec[j])) == want, row


def test_rounding_against_truncation():
    """1e-4f is 9.99999974737875e-05 s: Noetic rounds each Duration to 100000 ns, ROS 2 truncates to 99999."""
    args = np.array([100]), np.array([0]), np.array([34]), np.array([1e-4], np.float32)
    assert [int(v[0]) for v in shift_stamps(*args, "ros1")[:2]] == [100, 3_400_000]  # angbounds_negative_increment
    assert [int(v[0]) for v in shift_stamps(*args, "ros2")[:2]] == [100, 3_399_966]


def test_unnormalised_stamps():
    args = np.array([5]), np.array([1_500_000_000]), np.array([0]), np.array([0.1], np.float32)
    assert [int(v[0]) for v in shift_stamps(*args, "ros1")[:2]] == [5, 1_500_000_000]  # never added to: as given
    assert [int(v[0]) for v in shift_stamps(*args, "ros2")[:2]] == [6, 500_000_000]  # rclcpp::Time normalises
