"""A tf2-style transform buffer filled from a recording's /tf and /tf_static, with vectorised lookups.

Semantics follow tf2's BufferCore: every frame has one parent; a static transform holds at all
times; a dynamic one is known between its oldest and newest sample and interpolated in between
(translation linearly, rotation by slerp); a lookup at a sample's exact stamp returns that sample;
a lookup walks the tree from both frames to their common ancestor. A lookup outside a dynamic
edge's samples, between frames that are not connected, or of a frame nobody published fails for
that time only. Leading slashes of frame ids are dropped, as ROS1's tf does.

Time 0 means "the latest", as in tf2 (BufferCore::getLatestCommonTime): a lookup at 0 is made at the
newest time every dynamic edge on the path has a sample for (the smallest of their newest stamps,
leaving out edges whose newest stamp is 0), or at 0 itself when the path is static. A scan stamped 0
asks for that. A live node looks it up when the scan arrives, so a lookup may be given ``as_of``: the
buffer ``version`` at that moment, and only the samples accepted by then count as the newest (the
lookup at the time found then uses every sample, which is the same when transforms arrive in order).

Rotation maths is scipy.spatial.transform's (quaternions in x, y, z, w order, normalised).
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from scanbatch.tf.messages import TransformRecord

MAX_DEPTH = 1000  # tf2's MAX_GRAPH_DEPTH: deeper chains mean a loop in the tree
_QUATERNION_TOLERANCE = 10e-3  # tf2 refuses quaternions whose squared norm is further than this from 1


class LookupResult(NamedTuple):
    """Transforms target <- source at m times: ``p_target = rotation.apply(p_source) + translation``."""

    translation: np.ndarray  # (m, 3) float64
    rotation: Rotation  # m rotations
    ok: np.ndarray  # (m,) bool: False where the lookup failed (its transform is the identity)
    error: str | None  # why (the first reason), None when every lookup succeeded


@dataclass
class _Edge:
    """A child frame's transforms into its parent: one value (static) or samples sorted by stamp."""

    parent: str
    static: bool
    pinned: bool = False  # given on the command line: the recording's transforms for it are ignored
    stamps: list[int] = field(default_factory=list)
    values: list[tuple[float, ...]] = field(default_factory=list)  # x, y, z, qx, qy, qz, qw
    versions: list[int] = field(default_factory=list)  # the buffer version that accepted each sample
    _arrays: tuple[np.ndarray, np.ndarray, Rotation] | None = None
    _arrivals: tuple[np.ndarray, np.ndarray] | None = None

    def arrays(self) -> tuple[np.ndarray, np.ndarray, Rotation]:
        """Stamps (k,) int64, translations (k, 3), rotations (k), rebuilt after a change."""
        if self._arrays is None:
            values = np.array(self.values, dtype=np.float64).reshape(-1, 7)
            self._arrays = (np.array(self.stamps, dtype=np.int64), values[:, :3], Rotation.from_quat(values[:, 3:]))
        return self._arrays

    def newest(self, as_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The newest stamp among the samples accepted by each buffer version of ``as_of``, and whether any was."""
        if self._arrivals is None:
            order = np.argsort(np.array(self.versions, dtype=np.int64), kind="stable")
            stamps = np.array(self.stamps, dtype=np.int64)[order]
            self._arrivals = (np.array(self.versions, dtype=np.int64)[order], np.maximum.accumulate(stamps))
        versions, newest = self._arrivals
        at = np.searchsorted(versions, as_of, side="right") - 1
        return newest[np.maximum(at, 0)], at >= 0

    def changed(self) -> None:
        self._arrays = self._arrivals = None


def _strip(frame: str) -> str:
    return frame.lstrip("/")


class TransformBuffer:
    """Every transform seen so far, by child frame. Fill with ``add``; query with ``lookup``/``waiting``."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}
        self._frames: set[str] = set()
        self.rejected: Counter[str] = Counter()  # transforms tf2 would refuse, by reason
        self.failures: Counter[str] = Counter()  # scans that failed a lookup, by reason (filled by the users)
        self.version = 0  # counts accepted transforms, so a waiting caller knows when to look again

    # -- filling -------------------------------------------------------------------------------

    def add(self, records: list[TransformRecord], static: bool) -> None:
        for record in records:
            self.set_transform(record, static)

    def set_transform(self, record: TransformRecord, static: bool, pinned: bool = False) -> bool:
        """Insert one transform as tf2's setTransform does; False (and counted) when tf2 would refuse it."""
        parent, child = _strip(record.parent), _strip(record.child)
        values = (*record.translation, *record.rotation)
        reason = None
        if not parent or not child:
            reason = "empty frame id"
        elif parent == child:
            reason = f"frame {child} as its own parent"
        elif not all(math.isfinite(v) for v in values):
            reason = f"non-finite values in {parent} -> {child}"
        elif abs(sum(q * q for q in record.rotation) - 1.0) >= _QUATERNION_TOLERANCE:
            reason = f"unnormalised quaternion in {parent} -> {child}"
        edge = self._edges.get(child)
        if reason is None and edge is not None and edge.pinned and not pinned:
            reason = f"{parent} -> {child} given by --static-transform"
        if reason is not None:
            self.rejected[reason] += 1
            return False
        if edge is None or pinned:
            edge = self._edges[child] = _Edge(parent, static or pinned, pinned)
        elif edge.parent != parent:
            # tf2 keeps a parent per sample; scanbatch keeps one parent per frame and starts over.
            self.rejected[f"{child} moved from parent {edge.parent} to {parent} (older samples dropped)"] += 1
            edge.parent, edge.stamps, edge.values, edge.versions = parent, [], [], []
        self._frames.update((parent, child))
        if edge.static:  # tf2's static cache keeps the last value it was given, whatever its stamp
            edge.stamps, edge.values, edge.versions = [record.stamp_ns], [values], [self.version + 1]
        else:
            at = bisect.bisect_left(edge.stamps, record.stamp_ns)
            if at < len(edge.stamps) and edge.stamps[at] == record.stamp_ns:
                self.rejected[f"repeated stamp for {child} (tf2's TF_REPEATED_DATA)"] += 1
                return False
            edge.stamps.insert(at, record.stamp_ns)
            edge.values.insert(at, values)
            edge.versions.insert(at, self.version + 1)
        edge.changed()
        self.version += 1
        return True

    def prune(self, before_ns: int) -> None:
        """Forget dynamic samples older than ``before_ns``, keeping the last one before it (for interpolation)."""
        for edge in self._edges.values():
            if edge.static or len(edge.stamps) < 3:
                continue
            keep_from = bisect.bisect_right(edge.stamps, before_ns) - 1
            if keep_from > 0:
                del edge.stamps[:keep_from], edge.values[:keep_from], edge.versions[:keep_from]
                edge.changed()

    # -- queries -------------------------------------------------------------------------------

    @property
    def frames(self) -> frozenset[str]:
        return frozenset(self._frames)

    def newest_ns(self) -> int | None:
        """The newest stamp of any dynamic transform (None without any)."""
        stamps = [e.stamps[-1] for e in self._edges.values() if not e.static and e.stamps]
        return max(stamps) if stamps else None

    def waiting(self, target: str, source: str, time_ns: int) -> bool:
        """Whether more transforms could still make target <- source answerable at ``time_ns``.

        True while the frames are not connected, or while a dynamic edge between them has no sample at
        or after ``time_ns`` yet; False once the lookup can be answered, or can never be (too old).
        At time 0 ("the latest") that is as soon as the frames are connected.
        """
        target, source = _strip(target), _strip(source)
        if not target or not source or target == source:
            return False
        path = self._path(target, source)
        if isinstance(path, str):
            return True
        return any(not e.static and e.stamps[-1] < time_ns for e in path[0] + path[1])

    def lookup(self, target: str, source: str, times_ns: np.ndarray, as_of: np.ndarray | None = None) -> LookupResult:
        """target <- source at each time of ``times_ns`` (int64 ns), as tf2's lookupTransform.

        A time of 0 is "the latest" (see the module docstring); ``as_of`` (one buffer version per time,
        optional) says which samples had arrived when each such lookup was made.
        """
        times = np.asarray(times_ns, dtype=np.int64).reshape(-1)
        m = len(times)
        target, source = _strip(target), _strip(source)
        path = self._path(target, source)
        if isinstance(path, str):
            ok = np.full(m, target == source and bool(target))
            return _identity(m, ok, None if ok.all() else path)
        up_source, up_target = path
        ok = np.ones(m, bool)
        errors: list[str] = []
        latest = times == 0
        if latest.any():
            times = self._latest(up_source + up_target, times, latest, as_of, ok, errors)
        t_s, r_s = self._compose(up_source, times, ok, errors)
        t_t, r_t = self._compose(up_target, times, ok, errors)
        inverse = r_t.inv()
        rotation = inverse * r_s
        translation = inverse.apply(t_s - t_t)
        if rotation.single:
            rotation = Rotation.from_quat(np.broadcast_to(rotation.as_quat(), (m, 4)))
        translation = np.broadcast_to(translation, (m, 3))
        if not ok.all():
            translation = np.where(ok[:, None], translation, 0.0)
            quat = np.where(ok[:, None], rotation.as_quat(), [0.0, 0.0, 0.0, 1.0])
            rotation = Rotation.from_quat(quat)
        return LookupResult(np.ascontiguousarray(translation), rotation, ok, errors[0] if errors else None)

    def _path(self, target: str, source: str) -> tuple[list[_Edge], list[_Edge]] | str:
        """The edges from source and from target up to their common ancestor, or why there is no path."""
        if not target or not source:
            return "empty frame id"
        if target == source:
            return "same frame"
        up_source = self._ancestors(source)
        up_target = self._ancestors(target)
        if isinstance(up_source, str) or isinstance(up_target, str):
            return up_source if isinstance(up_source, str) else str(up_target)
        for frame in (source, target):
            if frame not in self._frames:
                return f'frame "{frame}" does not exist in the transforms'
        target_frames = {f: k for k, (f, _) in enumerate(up_target)}
        for k, (frame, _) in enumerate(up_source):
            if frame in target_frames:
                return [e for _, e in up_source[:k] if e], [e for _, e in up_target[: target_frames[frame]] if e]
        return f'frames "{source}" and "{target}" are not connected'

    def _ancestors(self, frame: str) -> list[tuple[str, _Edge | None]] | str:
        """(frame, edge to its parent) from ``frame`` up to its root (whose edge is None)."""
        out: list[tuple[str, _Edge | None]] = []
        while True:
            edge = self._edges.get(frame)
            out.append((frame, edge))
            if edge is None:
                return out
            if len(out) > MAX_DEPTH:
                return f"a loop in the transform tree above {frame}"
            frame = edge.parent

    def _latest(
        self,
        edges: list[_Edge],
        times: np.ndarray,
        latest: np.ndarray,
        as_of: np.ndarray | None,
        ok: np.ndarray,
        errors: list[str],
    ) -> np.ndarray:
        """``times`` with each 0 (where ``latest``) replaced by tf2's latest common time of the path's edges."""
        rows = np.flatnonzero(latest)
        never = np.iinfo(np.int64).max
        common = np.full(len(rows), never)
        versions = None if as_of is None else np.asarray(as_of, dtype=np.int64).reshape(-1)[rows]
        for edge in edges:
            if edge.static:
                continue
            if versions is None:
                newest, known = np.full(len(rows), edge.stamps[-1]), np.ones(len(rows), bool)
            else:
                newest, known = edge.newest(versions)
            if not known.all():
                errors.append(f"no transform {edge.parent} -> {self._child(edge)} had arrived for the latest lookup")
                ok[rows[~known]] = False
            counted = known & (newest != 0)  # tf2 leaves out the edges whose newest stamp is 0
            common[counted] = np.minimum(common[counted], newest[counted])
        out = times.copy()
        out[rows] = np.where(common == never, 0, common)
        return out

    def _child(self, edge: _Edge) -> str:
        return next(c for c, e in self._edges.items() if e is edge)

    def _compose(
        self, edges: list[_Edge], times: np.ndarray, ok: np.ndarray, errors: list[str]
    ) -> tuple[np.ndarray, Rotation]:
        """The transform ancestor <- frame over a chain of edges (single when every edge is static)."""
        translation: np.ndarray = np.zeros(3)
        rotation = Rotation.identity()
        for edge in edges:
            t_e, r_e = self._edge_at(edge, times, ok, errors)
            translation = r_e.apply(translation) + t_e
            rotation = r_e * rotation
        return translation, rotation

    def _edge_at(
        self, edge: _Edge, times: np.ndarray, ok: np.ndarray, errors: list[str]
    ) -> tuple[np.ndarray, Rotation]:
        stamps, translations, rotations = edge.arrays()
        if edge.static:
            return translations[0], rotations[0]
        k = len(stamps)
        below = np.searchsorted(stamps, times, side="right") - 1  # stamps[below] <= t
        known = (below >= 0) & (times <= stamps[-1])
        if not known.all():
            child = self._child(edge)
            where = "after its newest" if times[~known][0] > stamps[-1] else "before its oldest"
            errors.append(f"no transform {edge.parent} -> {child} at the scan's time ({where} sample)")
            ok &= known
        i = np.clip(below, 0, k - 1)
        j = np.minimum(i + 1, k - 1)
        exact = stamps[i] == times
        span = (stamps[j] - stamps[i]).astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(exact | ~known, 0.0, (times - stamps[i]).astype(np.float64) / span)
        # tf2's TimeCache::interpolate: translation (1 - r) * a + r * b, rotation slerp(a, b, r)
        translation = (1.0 - ratio)[:, None] * translations[i] + ratio[:, None] * translations[j]
        start = rotations[i]
        step = (start.inv() * rotations[j]).as_rotvec()
        rotation = start * Rotation.from_rotvec(step * ratio[:, None])
        if exact.any():  # a lookup at a sample's stamp returns the sample itself
            translation[exact] = translations[i[exact]]
            quat = rotation.as_quat()
            quat[exact] = rotations[i[exact]].as_quat()
            rotation = Rotation.from_quat(quat)
        return translation, rotation


def _identity(m: int, ok: np.ndarray, error: str | None) -> LookupResult:
    return LookupResult(np.zeros((m, 3)), Rotation.from_quat(np.tile([0.0, 0.0, 0.0, 1.0], (m, 1))), ok, error)


def static_transform(
    parent: str, child: str, x: float, y: float, z: float, yaw: float, pitch: float, roll: float
) -> TransformRecord:
    """A TransformRecord from static_transform_publisher's ``x y z yaw pitch roll`` (radians, Z-Y-X)."""
    qx, qy, qz, qw = (float(v) for v in Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat())
    return TransformRecord(parent, child, 0, (x, y, z), (qx, qy, qz, qw))
