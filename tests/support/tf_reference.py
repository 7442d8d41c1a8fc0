"""Plain-Python transcriptions of tf2 and laser_geometry, beam by beam: the oracle for the tf tests.

Nothing here uses numpy vectorisation or scipy: quaternions are tf2's (x, y, z, w) formulas, the
projection is laser_geometry's loop, the filters' tests are the C++ loops.
"""

from __future__ import annotations

import itertools
import math
import struct

NS = 1_000_000_000


def f32(v: float) -> float:
    """Round a double to float32 (as a C++ float assignment)."""
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


# -- tf2 LinearMath -----------------------------------------------------------------------------


def ieee_div(a: float, b: float) -> float:
    """a / b as C++ doubles divide: +-inf, or NaN for 0 / 0, where Python raises."""
    if b != 0.0:
        return a / b
    if a == 0.0 or math.isnan(a):
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


def q_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by + ay * bw + az * bx - ax * bz,
        aw * bz + az * bw + ax * by - ay * bx,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def q_inv(q):
    x, y, z, w = q
    n = x * x + y * y + z * z + w * w
    return (-x / n, -y / n, -z / n, w / n)


def q_normalized(q):
    n = math.sqrt(sum(v * v for v in q))
    return tuple(v / n for v in q)


def matrix(q):
    """tf2 Matrix3x3::setRotation."""
    x, y, z, w = q
    d = x * x + y * y + z * z + w * w
    s = 2.0 / d
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    return (
        (1.0 - (yy + zz), xy - wz, xz + wy),
        (xy + wz, 1.0 - (xx + zz), yz - wx),
        (xz - wy, yz + wx, 1.0 - (xx + yy)),
    )


def rotate(q, v):
    m = matrix(q)
    return tuple(m[k][0] * v[0] + m[k][1] * v[1] + m[k][2] * v[2] for k in range(3))


def slerp(q1, q2, t):
    """tf2 Quaternion::slerp (shortest path)."""
    dot = sum(a * b for a, b in zip(q1, q2))
    s = math.sqrt(sum(a * a for a in q1) * sum(b * b for b in q2))
    half = math.acos(max(-1.0, min(1.0, abs(dot) / s)))
    if half == 0.0:
        return q1
    d = 1.0 / math.sin(half)
    s0 = math.sin((1.0 - t) * half)
    s1 = math.sin(t * half)
    sign = -1.0 if dot < 0 else 1.0
    return tuple((a * s0 + sign * b * s1) * d for a, b in zip(q1, q2))


def lerp(v0, v1, t):
    s = 1.0 - t
    return tuple(s * a + t * b for a, b in zip(v0, v1))


def compose(a, b):
    """(t, q) of a o b: p -> a(b(p))."""
    ta, qa = a
    tb, qb = b
    r = rotate(qa, tb)
    return (tuple(r[k] + ta[k] for k in range(3)), q_mul(qa, qb))


def inverse(a):
    t, q = a
    qi = q_inv(q)
    r = rotate(qi, t)
    return (tuple(-v for v in r), qi)


IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


# -- a tf2 buffer -------------------------------------------------------------------------------


class RefBuffer:
    """child -> (parent, static, [(stamp_ns, t, q)]); lookups as tf2's BufferCore."""

    def __init__(self):
        self.edges = {}

    def add(self, parent, child, stamp_ns, t, q, static=False):
        entry = self.edges.setdefault(child, (parent, static, []))
        if static:
            self.edges[child] = (parent, True, [(stamp_ns, tuple(t), tuple(q))])
        else:
            entry[2].append((stamp_ns, tuple(t), tuple(q)))
            entry[2].sort(key=lambda s: s[0])

    def edge_at(self, child, time_ns):
        _, static, samples = self.edges[child]
        if static:
            return samples[0][1], samples[0][2]
        if time_ns == 0:  # TimeCache::findClosest: time 0 is the newest sample
            return samples[-1][1], samples[-1][2]
        for stamp, t, q in samples:
            if stamp == time_ns:
                return t, q
        for (s0, t0, q0), (s1, t1, q1) in itertools.pairwise(samples):
            if s0 < time_ns < s1:
                r = (time_ns - s0) / (s1 - s0)
                return lerp(t0, t1, r), slerp(q0, q1, r)
        return None

    def ancestors(self, frame):
        out = [frame]
        while frame in self.edges:
            frame = self.edges[frame][0]
            out.append(frame)
        return out

    def to(self, ancestor, frame, time_ns):
        """(t, q) of ancestor <- frame, composing each edge on the way up, or None."""
        acc = IDENTITY
        while frame != ancestor:
            step = self.edge_at(frame, time_ns)
            if step is None:
                return None
            acc = compose(step, acc)
            frame = self.edges[frame][0]
        return acc

    def latest_common_time(self, common, source, target):
        """BufferCore::getLatestCommonTime: the smallest newest stamp of the path's edges (0 ones left out), or 0."""
        newest = []
        for frame in (source, target):
            while frame != common:
                parent, static, samples = self.edges[frame]
                if not static and samples[-1][0] != 0:
                    newest.append(samples[-1][0])
                frame = parent
        return min(newest, default=0)

    def lookup(self, target, source, time_ns):
        """(t, q) with p_target = q p_source + t, or None (tf2 evaluates only the edges up to the common frame)."""
        if target == source:
            return IDENTITY
        up_target = self.ancestors(target)
        common = next((f for f in self.ancestors(source) if f in up_target), None)
        if common is None:
            return None
        if time_ns == 0:  # ros::Time(0): "the latest"
            time_ns = self.latest_common_time(common, source, target)
        from_source, from_target = self.to(common, source, time_ns), self.to(common, target, time_ns)
        if from_source is None or from_target is None:
            return None
        return compose(inverse(from_target), from_source)


# -- laser_geometry -----------------------------------------------------------------------------


def duration_ns(seconds: float) -> int:
    """ros::Duration::fromSec."""
    sec = math.floor(seconds)
    return sec * NS + math.floor((seconds - sec) * 1e9 + 0.5)


def project_scan(scan: dict, target: str, buffer: RefBuffer, legacy: bool = False):
    """{beam: (x, y, z)} of laser_geometry's transformLaserScanToPointCloud, or None if a lookup fails."""
    n = len(scan["ranges"])
    stamp = scan["sec"] * NS + scan["nsec"]
    end = stamp + (duration_ns(f32((n - 1) * scan["time_increment"])) if n else 0)
    start_tf = buffer.lookup(target, scan["frame_id"], stamp)
    end_tf = buffer.lookup(target, scan["frame_id"], end)
    if start_tf is None or end_tf is None:
        return None
    out = {}
    for i, r in enumerate(scan["ranges"]):
        if not (r < scan["range_max"] and r >= scan["range_min"]):
            continue
        angle = scan["angle_min"] + i * scan["angle_increment"]
        x, y = f32(r * math.cos(angle)), f32(r * math.sin(angle))
        ratio = ieee_div(i, n - 1.0) if legacy else i * ieee_div(1.0, n - 1.0)  # NaN for a 1-beam scan
        v = lerp(start_tf[0], end_tf[0], ratio)
        q = slerp(start_tf[1], end_tf[1], ratio)
        p = rotate(q, (x, y, 0.0))
        out[i] = (f32(p[0] + v[0]), f32(p[1] + v[1]), f32(p[2] + v[2]))
    return out


def wait_ok(scan: dict, target: str, buffer: RefBuffer) -> bool:
    """The box/polygon filters' waitForTransform at stamp + n * time_increment."""
    n = len(scan["ranges"])
    stamp = scan["sec"] * NS + scan["nsec"]
    return buffer.lookup(target, scan["frame_id"], stamp + duration_ns(f32(n * scan["time_increment"]))) is not None


def in_polygon(x: float, y: float, polygon: list[tuple[float, float]]) -> bool:
    """laser_filters' inPolygon with float vertices (their differences in float, the rest double)."""
    c = False
    j = len(polygon) - 1
    for i in range(len(polygon)):
        xi, yi = polygon[i]
        xj, yj = polygon[j]
        if (yi > y) != (yj > y) and x < f32(xj - xi) * (y - yi) / f32(yj - yi) + xi:
            c = not c
        j = i
    return c
