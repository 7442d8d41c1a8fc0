"""Scans -> points in a target frame, as laser_geometry's transformLaserScanToPointCloud computes them.

laser_geometry (1.6.7, ROS1; the ROS 2 port is the same algorithm) projects only the beams with
``range_min <= r < range_max`` (NaN, +-inf, ``r >= range_max`` and ``r < range_min`` are dropped),
as float32 ``x = r * cos(angle_min + i * angle_increment)`` (double maths), ``y`` likewise, ``z = 0``.
It then looks the transform up at the scan's start (``stamp``) and end (``stamp + (n - 1) *
time_increment``) and moves beam i by the transform interpolated between them at ``i / (n - 1)``
(translation linearly, rotation by slerp) -- the "high fidelity" projection. The box and polygon
filters first wait for the transform at ``stamp + n * time_increment`` (one increment later).

A 1-beam scan gets the ratio ``0 * (1 / 0.0)`` (``0 / 0.0`` in the legacy path) = NaN, and tf's
``setInterpolate3`` turns the translation, so the point, into NaN: its projected beam is (NaN, NaN,
NaN) whatever the transforms. A scan stamped 0 looks its transforms up at time 0, which tf2 reads as
"the latest" (see scanbatch.tf.buffer); its end time is 0 too only when ``(n - 1) * time_increment``
is (as a ROS duration), else it is that many seconds after the epoch, looked up as such.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from scanbatch.flavour import ROS1
from scanbatch.scan import NS, ScanBatch
from scanbatch.tf.buffer import TransformBuffer


@dataclass
class Projection:
    """Every beam of a batch in the target frame."""

    x: np.ndarray  # (n, beams) float32; meaningless where not ``valid``
    y: np.ndarray
    z: np.ndarray | None  # None when not asked for (``project(need_z=False)``)
    valid: np.ndarray  # (n, beams) bool: the beams laser_geometry projects
    ok: np.ndarray  # (n,) bool: False where a transform lookup failed (the scan cannot be projected)
    errors: dict[str, int]  # why lookups failed: reason -> scans

    def heights(self) -> np.ndarray:
        """``z``, which the projection was asked for."""
        if self.z is None:
            raise ValueError("this projection has no z (made with need_z=False)")
        return self.z


def offset_ns(count: np.ndarray | int, time_increment: np.ndarray, in_float: bool, rounded: bool) -> np.ndarray:
    """``count * time_increment`` as a ROS duration in ns.

    ROS1 multiplies in float (``size_t * float``) and ``Duration::fromSec`` rounds to the nearest ns;
    ROS 2 converts with truncation (``rclcpp::Duration::from_seconds``, ``duration_cast``) and its
    laser_geometry multiplies in double.
    """
    count = np.asarray(count)
    if in_float:
        seconds = (count.astype(np.float32) * time_increment.astype(np.float32)).astype(np.float64)
    else:
        seconds = count.astype(np.float64) * time_increment.astype(np.float64)
    if not rounded:
        return np.trunc(seconds * 1e9).astype(np.int64)
    whole = np.floor(seconds)
    return whole.astype(np.int64) * NS + np.floor((seconds - whole) * 1e9 + 0.5).astype(np.int64)


def scan_end_ns(batch: ScanBatch, flavour: str) -> np.ndarray:
    """laser_geometry's end time: ``stamp + (n - 1) * time_increment`` (the stamp for an empty scan)."""
    count = max(batch.beams - 1, 0)
    return batch.stamps_ns + offset_ns(count, batch.time_increment, in_float=flavour == ROS1, rounded=flavour == ROS1)


def wait_ns(batch: ScanBatch, flavour: str) -> np.ndarray:
    """The box/polygon filters' waitForTransform time: ``stamp + n * time_increment`` (float product)."""
    return batch.stamps_ns + offset_ns(batch.beams, batch.time_increment, in_float=True, rounded=flavour == ROS1)


def unit_vectors(batch: ScanBatch) -> tuple[np.ndarray, np.ndarray]:
    """``cos``/``sin`` of ``angle_min + i * angle_increment`` in double, (n, beams) (broadcast views)."""
    i = np.arange(batch.beams, dtype=np.float64)
    keys = np.stack([batch.angle_min, batch.angle_increment], axis=1)
    if len(batch) and (keys == keys[0]).all():
        angles = np.float64(batch.angle_min[0]) + i * np.float64(batch.angle_increment[0])
        shape = (len(batch), batch.beams)
        return np.broadcast_to(np.cos(angles), shape), np.broadcast_to(np.sin(angles), shape)
    angles = batch.angle_min.astype(np.float64)[:, None] + i * batch.angle_increment.astype(np.float64)[:, None]
    return np.cos(angles), np.sin(angles)


def laser_points(batch: ScanBatch) -> tuple[np.ndarray, np.ndarray]:
    """Each beam as float32 (x, y) in the laser frame."""
    cos, sin = unit_vectors(batch)
    product = np.empty(batch.ranges.shape)
    with np.errstate(invalid="ignore", over="ignore"):
        x = np.multiply(batch.ranges, cos, out=product, dtype=np.float64).astype(np.float32)  # double, then float
        y = np.multiply(batch.ranges, sin, out=product, dtype=np.float64).astype(np.float32)
    return x, y


def projectable(batch: ScanBatch) -> np.ndarray:
    """(n, beams) bool: the beams laser_geometry projects, ``range_min <= r < range_max``."""
    return (batch.ranges < batch.range_max[:, None]) & (batch.ranges >= batch.range_min[:, None])


def project(
    batch: ScanBatch,
    target: str,
    buffer: TransformBuffer,
    flavour: str,
    legacy: bool = False,
    wait: bool = False,
    need_z: bool = True,
    as_of: np.ndarray | None = None,
) -> Projection:
    """Project every scan of ``batch`` into ``target`` with transforms from ``buffer``, vectorised.

    ``wait`` also requires the transform at the box/polygon filters' waitForTransform time. ``legacy``
    is the sensor_msgs/PointCloud path (footprint filter, Noetic): the interpolation ratio is
    ``i / (n - 1)`` instead of ``i * (1 / (n - 1))``. A 1-beam scan's beam is projected to NaN, as
    laser_geometry does (its ratio is NaN). ``as_of`` (per scan, optional) is the buffer version at
    which each scan's lookups at time 0 ("the latest") are made. Without ``need_z`` (2-D tests), z is None.
    """
    n, beams = batch.ranges.shape
    x, y = laser_points(batch)
    valid = projectable(batch)
    start, end = batch.stamps_ns, scan_end_ns(batch, flavour)
    times = [start, end] + ([wait_ns(batch, flavour)] if wait else [])
    t0, t1 = np.zeros((n, 3)), np.zeros((n, 3))
    q0, q1 = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    ok = np.ones(n, bool)
    errors: dict[str, int] = {}
    for frame, rows in batch.frame_groups():
        versions = None if as_of is None else np.tile(as_of[rows], len(times))
        found = buffer.lookup(target, frame, np.concatenate([t[rows] for t in times]), versions)
        m = len(rows)
        quat = found.rotation.as_quat()
        t0[rows], t1[rows] = found.translation[:m], found.translation[m : 2 * m]
        q0[rows], q1[rows] = quat[:m], quat[m : 2 * m]
        scan_ok = found.ok.reshape(len(times), m).all(axis=0)
        ok[rows] = scan_ok
        if found.error is not None:
            errors[found.error] = errors.get(found.error, 0) + int(np.count_nonzero(~scan_ok))
    if beams == 1:  # ratio NaN: setInterpolate3 gives a NaN translation, so a NaN point
        nan = np.full((n, 1), np.nan, np.float32)
        return Projection(nan, nan.copy(), nan.copy() if need_z else None, valid, ok, errors)
    moving = ok & ((t0 != t1).any(axis=1) | (q0 != q1).any(axis=1))
    px, py, pz = _move(x, y, t0, q0, t1, q1, moving, legacy, need_z)
    return Projection(px, py, pz, valid, ok, errors)


@np.errstate(invalid="ignore", over="ignore")  # beams that are not projected may be inf or NaN
def _move(
    x: np.ndarray,
    y: np.ndarray,
    t0: np.ndarray,
    q0: np.ndarray,
    t1: np.ndarray,
    q1: np.ndarray,
    moving: np.ndarray,
    legacy: bool,
    need_z: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Points (x, y, 0) moved by each scan's transform, interpolated per beam where start and end differ.

    As tf computes ``basis * p + origin`` in double and laser_geometry stores float32.
    """
    m0 = Rotation.from_quat(q0).as_matrix()
    still = ~moving
    axes = range(3 if need_z else 2)
    scratch = np.empty(x.shape)
    shared = bool(still.any()) and bool((q0[still] == q0[still][0]).all() and (t0[still] == t0[still][0]).all())
    # One matrix per scan where start == end (a single one when the batch shares it: static chains).
    if shared:
        m, t = m0[still][0], t0[still][0]
        out = [_affine(x, y, m[k, 0], m[k, 1], t[k], scratch) for k in axes]
    elif still.all():
        out = [_affine(x, y, m0[:, k, 0, None], m0[:, k, 1, None], t0[:, k, None], scratch) for k in axes]
    else:
        out = [np.empty(x.shape, np.float32) for _ in axes]
        if still.any():
            rows = np.flatnonzero(still)
            part = np.empty((len(rows), x.shape[1]))
            for k in axes:
                a, b, c = m0[rows, k, 0, None], m0[rows, k, 1, None], t0[rows, k, None]
                out[k][rows] = _affine(x[rows], y[rows], a, b, c, part)
    if moving.any():
        rows = np.flatnonzero(moving)
        xs, ys = x[rows].astype(np.float64), y[rows].astype(np.float64)
        moved = _interpolated(xs, ys, m0[rows], t0[rows], q0[rows], t1[rows], q1[rows], legacy)
        for k in axes:
            out[k][rows] = moved[k]
    return out[0], out[1], out[2] if need_z else None


def _affine(x: np.ndarray, y: np.ndarray, a, b, c, scratch: np.ndarray) -> np.ndarray:
    """float32(a * x + b * y + c) in double (one row of ``basis * (x, y, 0) + origin``)."""
    if np.ndim(a) == 0 and a == 0.0 and b == 0.0:  # e.g. z under a yaw-only rotation
        return np.full(x.shape, np.float32(c))
    out = np.multiply(x, a, dtype=np.float64)
    np.multiply(y, b, out=scratch, dtype=np.float64)
    out += scratch
    out += c
    return out.astype(np.float32)


def _interpolated(
    xs: np.ndarray,
    ys: np.ndarray,
    m0: np.ndarray,
    t0: np.ndarray,
    q0: np.ndarray,
    t1: np.ndarray,
    q1: np.ndarray,
    legacy: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Beam i moved by the transform interpolated at ratio r_i = i / (n - 1) between start and end.

    Translation ``(1 - r) * t0 + r * t1`` (tf's setInterpolate3); rotation ``slerp(q0, q1, r) = R0 *
    exp(r * w)`` with ``w`` the rotation vector of ``R0^-1 R1`` (scipy). The per-beam exponential is
    expanded with Rodrigues' formula ``exp(a K) = I + sin(a) K + (1 - cos(a)) K^2`` over the fixed unit
    axis K, so that no per-beam rotation object is built.
    """
    beams = xs.shape[1]
    idx = np.arange(beams, dtype=np.float64)
    ratio = idx / (beams - 1.0) if legacy else idx * (1.0 / (beams - 1.0))
    w = (Rotation.from_quat(q0).inv() * Rotation.from_quat(q1)).as_rotvec()  # (m, 3)
    theta = np.linalg.norm(w, axis=1)
    axis = np.divide(w, theta[:, None], out=np.zeros_like(w), where=theta[:, None] > 0)
    k = np.zeros((len(w), 3, 3))  # the cross-product matrix of the axis
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = axis[:, 2], -axis[:, 1], axis[:, 0]
    rk, rkk = m0 @ k, m0 @ k @ k  # R0 K and R0 K^2: R(a) p = R0 p + sin(a) R0 K p + (1 - cos(a)) R0 K^2 p
    angle = theta[:, None] * ratio[None, :]
    s = np.sin(angle)
    u = np.cos(angle, out=angle)
    np.subtract(1.0, u, out=u)
    out = []
    for j in range(3):
        along = s * rk[:, j, 0, None]
        along += u * rkk[:, j, 0, None]
        along += m0[:, j, 0, None]
        along *= xs
        other = s * rk[:, j, 1, None]
        other += u * rkk[:, j, 1, None]
        other += m0[:, j, 1, None]
        other *= ys
        along += other
        np.multiply((1.0 - ratio)[None, :], t0[:, j, None], out=other)  # tf's setInterpolate3, then basis * p + it
        other += ratio[None, :] * t1[:, j, None]
        along += other
        out.append(along.astype(np.float32))
    return out[0], out[1], out[2]
