"""Header stamps moved by whole beams of time_increment, in ros::Time (Noetic) or rclcpp::Time (ROS 2) arithmetic."""

from __future__ import annotations

import numpy as np

from scanbatch.flavour import ROS1
from scanbatch.scan import NS

_INT32 = (-(2**31), 2**31 - 1)


def shift_stamps(
    sec: np.ndarray, nsec: np.ndarray, steps: np.ndarray, time_increment: np.ndarray, flavour: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(sec, nsec, bad)`` for each stamp after ``steps`` additions of a Duration built from time_increment.

    Noetic: ``start_time += ros::Duration(time_increment)``. ``Duration::fromSec(d)`` takes
    ``sec = floor(d)`` and ``nsec = boost::math::round((d - sec) * 1e9)`` (half away from zero), and the
    additions are exact in nanoseconds; a Duration or a Time out of the 32-bit range throws. ROS 2:
    ``rclcpp::Duration::from_seconds(d)`` truncates ``d * 1e9`` toward zero, and the stamp is always
    rebuilt from the nanosecond count (normalised). ``bad`` marks the scans where the C++ throws or casts
    out of range (non-finite time_increment, a stamp outside the message's range): the caller fails them.
    """
    d = time_increment.astype(np.float64)
    moved = steps > 0
    with np.errstate(invalid="ignore", over="ignore"):
        if flavour == ROS1:
            whole = np.floor(d)
            bad = moved & ~(np.isfinite(d) & (whole >= _INT32[0]) & (whole <= _INT32[1]))
            whole = np.where(bad, 0.0, whole)
            frac = (d - whole) * 1e9
            up = np.ceil(frac)
            rounded = np.where(frac < 0.5, 0.0, np.where(up - frac > 0.5, up - 1.0, up))  # frac >= 0 here
            step_ns = whole.astype(np.int64) * NS + rounded.astype(np.int64)
        else:
            scaled = d * 1e9
            bad = moved & ~(np.abs(scaled) < 2.0**63)
            step_ns = np.where(bad, 0.0, np.trunc(scaled)).astype(np.int64)
    steps = np.where(bad, 0, steps).astype(np.int64)
    start_ns = sec.astype(np.int64) * NS + nsec.astype(np.int64)
    # Guard the int64 arithmetic first: a shift this large is out of every stamp range anyway.
    huge = np.abs(steps.astype(np.float64) * step_ns.astype(np.float64)) > 2.0**62
    bad |= huge
    total = start_ns + np.where(huge, 0, steps * step_ns)
    out_sec, out_nsec = np.divmod(total, NS)
    if flavour == ROS1:
        bad |= moved & ((total < 0) | (out_sec > 2**32 - 1))
        keep = ~moved | bad  # a ros::Time that is never added to keeps its fields as they came
        out_sec = np.where(keep, sec, out_sec)
        out_nsec = np.where(keep, nsec, out_nsec)
    else:
        bad |= (out_sec < _INT32[0]) | (out_sec > _INT32[1]) | (sec < 0)  # rclcpp::Time(msg) throws on sec < 0
    return out_sec.astype(np.int64), out_nsec.astype(np.int64), bad
