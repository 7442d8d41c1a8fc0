"""Scans and transforms for the tf tests: batches from plain dicts, the same transforms in scanbatch and the oracle."""

from __future__ import annotations

import math

import numpy as np
from tf_reference import NS, RefBuffer, f32

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.filters.base import ScanFilter
from scanbatch.scan import ScanBatch
from scanbatch.tf.buffer import TransformBuffer
from scanbatch.tf.messages import TransformRecord


def make_batch(rows: list[dict]) -> ScanBatch:
    beams = len(rows[0]["ranges"])
    batch = ScanBatch.empty(len(rows), beams, len(rows[0].get("intensities", [])))
    for i, row in enumerate(rows):
        batch.ranges[i] = row["ranges"]
        for name in ("angle_min", "angle_increment", "time_increment", "range_min", "range_max"):
            getattr(batch, name)[i] = row[name]
        batch.angle_max[i] = row["angle_min"] + row["angle_increment"] * (beams - 1)
        batch.stamp_sec[i], batch.stamp_nsec[i] = row["sec"], row["nsec"]
        batch.frame_id[i] = row["frame_id"]
    return batch


def random_scan(rng, beams, sec=100, nsec=0, frame="laser", time_increment=1e-4, clockwise=False):
    ranges = rng.uniform(0.0, 12.0, beams).astype(np.float32)
    specials = rng.integers(0, max(beams, 1), size=max(1, beams // 8) if beams else 0)
    ranges[specials] = rng.choice(np.array([np.nan, np.inf, -np.inf, 10.0, 0.1, 0.0], np.float32), len(specials))
    inc = f32((-1 if clockwise else 1) * 2 * math.pi / max(beams, 1))
    return {
        "ranges": [float(r) for r in ranges],
        "angle_min": f32(math.pi if clockwise else -math.pi),
        "angle_increment": inc,
        "time_increment": f32(time_increment),
        "range_min": f32(0.1),
        "range_max": f32(10.0),
        "sec": sec,
        "nsec": nsec,
        "frame_id": frame,
    }


def moving_rows(rng) -> list[dict]:
    """Six scans inside the moving odom samples of ``buffers(moving=True)`` and one past them (fails in odom)."""
    rows = [random_scan(rng, 240, nsec=k * 25_000_000, time_increment=1 / 40 / 240) for k in range(6)]
    return [*rows, random_scan(rng, 240, sec=101)]


def beams_at_zero(ranges: list[float]) -> dict:
    """A laser-frame scan whose beams all point along x (angle 0): beam i lies at (ranges[i], 0, 0)."""
    return {
        "ranges": ranges,
        "angle_min": 0.0,
        "angle_increment": 0.0,
        "time_increment": 0.0,
        "range_min": 0.05,
        "range_max": 10.0,
        "sec": 1,
        "nsec": 0,
        "frame_id": "laser",
    }


def buffers(moving: bool):
    """The same transforms in a TransformBuffer and in the reference: laser on a base that drives in odom."""
    buf, ref = TransformBuffer(), RefBuffer()
    statics = [("base_link", "laser", (0.2, -0.1, 0.3), (0.0, 0.0, 0.24740395925452294, 0.9689124217106447))]
    for parent, child, xyz, q in statics:
        buf.set_transform(TransformRecord(parent, child, 0, xyz, q), static=True)
        ref.add(parent, child, 0, xyz, q, static=True)
    for k in range(-5, 30):
        t = 100 * NS + k * 20_000_000
        xyz = (0.5 * k * 0.02, 0.1 * math.sin(k), 0.0) if moving else (1.0, 2.0, 0.0)
        a = 0.3 * k * 0.02 if moving else 0.4
        q = (0.0, 0.01 * moving, math.sin(a / 2), math.cos(a / 2))
        n = math.sqrt(sum(v * v for v in q))
        q = tuple(v / n for v in q)
        buf.set_transform(TransformRecord("odom", "base_link", t, xyz, q), static=False)
        ref.add("odom", "base_link", t, xyz, q)
    return buf, ref


def scan_row(batch: ScanBatch, i: int) -> dict:
    return {
        "ranges": [float(r) for r in batch.ranges[i]],
        **{
            n: float(getattr(batch, n)[i])
            for n in ("angle_min", "angle_increment", "time_increment", "range_min", "range_max")
        },
        "sec": int(batch.stamp_sec[i]),
        "nsec": int(batch.stamp_nsec[i]),
        "frame_id": str(batch.frame_id[i]),
    }


def build(yaml_text: str) -> ScanFilter:
    """The single filter of a chain given as YAML text."""
    chain = FilterChain(parse_chain(yaml_text, "test.yaml"))
    return chain.stages[0][0]
