"""A small deterministic lidar simulator: a room with walls, pillars and a reflector, seen by a noisy laser.

Realistic enough to exercise every filter: range noise, dropouts (NaN), out-of-range returns (inf),
mixed pixels at depth edges (the shadows filter's prey), isolated speckles, and intensities that fall
with distance and incidence, with one retro-reflective marker.
"""

from __future__ import annotations

import math

import numpy as np

from scanbatch.scan import ScanBatch

ROOM = (-5.0, 5.0, -4.0, 4.0)  # x min, x max, y min, y max (m)
PILLARS = ((2.0, 1.0, 0.25), (-1.5, -2.0, 0.35), (3.0, -2.5, 0.15), (-3.0, 2.2, 0.2))  # x, y, radius
REFLECTOR = (4.99, -1.0, 4.99, 0.0)  # a retro-reflective strip on the east wall: x0, y0, x1, y1


def pose_at(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The laser's x, y, yaw at times t: a slow figure-eight through the room."""
    x = 1.2 * np.sin(0.2 * t)
    y = 0.8 * np.sin(0.4 * t)
    yaw = 0.3 * np.sin(0.1 * t)
    return x, y, yaw


def simulate_scans(
    n: int,
    beams: int = 720,
    fov: float = 2 * math.pi,
    rate: float = 40.0,
    start: float = 1_700_000_000.0,
    frame_id: str = "laser",
    seed: int = 0,
) -> ScanBatch:
    """n consecutive scans at ``rate`` Hz with ``beams`` beams spread over ``fov`` radians."""
    rng = np.random.default_rng(seed)
    batch = ScanBatch.empty(n, beams, beams)
    increment = np.float32(fov / beams if fov >= 2 * math.pi else fov / (beams - 1))
    angle_min = np.float32(-fov / 2)
    batch.angle_min[:] = angle_min
    batch.angle_increment[:] = increment
    batch.angle_max[:] = np.float32(angle_min + increment * (beams - 1))
    batch.scan_time[:] = np.float32(1.0 / rate)
    batch.time_increment[:] = np.float32(1.0 / rate / beams)
    batch.range_min[:] = np.float32(0.05)
    batch.range_max[:] = np.float32(12.0)
    batch.frame_id[:] = frame_id
    batch.seq[:] = np.arange(n, dtype=np.uint32)
    times = np.arange(n) / rate
    stamps = np.round((start + times) * 1e9).astype(np.int64)
    batch.stamp_sec[:] = stamps // 1_000_000_000
    batch.stamp_nsec[:] = stamps % 1_000_000_000

    x, y, yaw = pose_at(times)
    angles = yaw[:, None] + angle_min + increment * np.arange(beams)[None, :]
    dx, dy = np.cos(angles), np.sin(angles)
    ox, oy = x[:, None], y[:, None]
    depth, incidence, reflective = _cast(ox, oy, dx, dy)

    ranges = depth + rng.normal(0.0, 0.01, depth.shape)
    ranges = _mixed_pixels(ranges, rng)
    speckle = rng.random(depth.shape) < 0.003
    ranges = np.where(speckle, rng.uniform(0.1, 1.5, depth.shape), ranges)
    ranges = np.where(ranges > 12.0, np.inf, ranges)
    dropout = rng.random(depth.shape) < 0.005
    ranges = np.where(dropout, np.nan, ranges)
    intensity = 12000.0 * np.abs(np.cos(incidence)) / (1.0 + 0.15 * depth) + rng.normal(0, 150.0, depth.shape)
    intensity = np.where(reflective, 60000.0, np.clip(intensity, 0, None))
    batch.ranges[:] = ranges
    batch.intensities[:] = intensity
    return batch


def _cast(ox, oy, dx, dy):
    """Distance to the nearest wall or pillar along each ray, the incidence angle, and reflector hits."""
    x0, x1, y0, y1 = ROOM
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(dx > 0, (x1 - ox) / dx, (x0 - ox) / dx)
        ty = np.where(dy > 0, (y1 - oy) / dy, (y0 - oy) / dy)
    depth = np.minimum(np.where(tx > 0, tx, np.inf), np.where(ty > 0, ty, np.inf))
    incidence = np.where(tx < ty, np.arccos(np.clip(np.abs(dx), 0, 1)), np.arccos(np.clip(np.abs(dy), 0, 1)))
    for cx, cy, radius in PILLARS:
        fx, fy = ox - cx, oy - cy
        b = fx * dx + fy * dy
        c = fx * fx + fy * fy - radius * radius
        disc = b * b - c
        hit_t = -b - np.sqrt(np.where(disc > 0, disc, np.nan))
        closer = (disc > 0) & (hit_t > 0) & (hit_t < depth)
        px, py = ox + hit_t * dx - cx, oy + hit_t * dy - cy
        cos_inc = np.abs(px * dx + py * dy) / radius
        depth = np.where(closer, hit_t, depth)
        incidence = np.where(closer, np.arccos(np.clip(cos_inc, 0, 1)), incidence)
    hx, hy = ox + depth * dx, oy + depth * dy
    rx0, ry0, _, ry1 = REFLECTOR
    reflective = (hx >= rx0) & (hy >= ry0) & (hy <= ry1)
    return depth, incidence, reflective


def _mixed_pixels(ranges: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """At depth edges, some beams return a range between the foreground and the background."""
    left, right = ranges[:, :-1], ranges[:, 1:]
    edge = np.abs(left - right) > 0.5
    mixed = edge & (rng.random(edge.shape) < 0.6)
    between = left + (right - left) * rng.uniform(0.2, 0.8, edge.shape)
    out = ranges.copy()
    out[:, 1:] = np.where(mixed, between, right)
    return out
