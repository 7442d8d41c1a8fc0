"""One scan through a chain filter by filter: which filter changed, removed or cut each beam.

No plotting here (no matplotlib): a ``ScanTrace`` is plain arrays, which the figures draw and the
tests check. A beam is a *point* where laser_geometry would project it: finite and
``range_min <= r < range_max`` of its scan.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from scanbatch.chain.chain import FilterChain, changed_per_scan
from scanbatch.filters.base import FilterContext
from scanbatch.scan import ScanBatch

NONE = -1


@dataclass
class ScanTrace:
    """What the chain did to one scan, beam by beam, in the raw scan's beam order.

    ``removed_by[i]``: the stage that made raw beam i stop being a point for good (it was a point in
    the raw scan and is none in the output, or the beam was cut away), else NONE. ``changed_by[i]``:
    the first stage that changed the beam's range or intensity bits, else NONE. ``filled_by[i]``: the
    last stage that made beam i a point when it was none (InterpolationFilter filling a gap), else
    NONE. ``failed_by``: the
    stage that failed the scan (laser_filters' update() returned false: no output), else NONE.
    ``counts[k]``: beams stage k changed, as the run summary counts them.
    """

    raw: ScanBatch  # one scan
    final: ScanBatch | None  # the output scan; None when a filter failed it
    names: list[str]  # stage names, in chain order (the legend)
    types: list[str]  # their laser_filters types (short)
    removed_by: np.ndarray
    changed_by: np.ndarray
    final_beam: np.ndarray  # raw beam i -> its beam in ``final`` (NONE where cut or failed)
    filled_by: np.ndarray
    failed_by: int = NONE
    counts: list[int] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    inactive: list[str] = field(default_factory=list)  # the filters switched off for this scan (they passed it on)

    @property
    def raw_points(self) -> np.ndarray:
        return is_point(self.raw)[0]

    @property
    def final_points(self) -> np.ndarray:
        """Raw beam i is a point of the output scan."""
        out = np.zeros(self.raw.beams, bool)
        if self.final is None:
            return out
        mapped = self.final_beam >= 0
        out[mapped] = is_point(self.final)[0][self.final_beam[mapped]]
        return out

    @property
    def removed(self) -> np.ndarray:
        """Raw points that are no point of the output (all of them when the scan failed)."""
        return self.raw_points & ~self.final_points

    @property
    def moved(self) -> np.ndarray:
        """Points of the output whose raw beam the chain changed (moved, filled in, or intensity only)."""
        return self.final_points & (self.changed_by != NONE)


def is_point(scan: ScanBatch) -> np.ndarray:
    """(scans, beams): the beams laser_geometry projects (finite, range_min <= r < range_max)."""
    r = scan.ranges
    with np.errstate(invalid="ignore"):
        return np.isfinite(r) & (r >= scan.range_min[:, None]) & (r < scan.range_max[:, None])


def xy(scan: ScanBatch) -> tuple[np.ndarray, np.ndarray]:
    """Every beam of a 1-scan batch in its laser's x/y plane: r cos θ, r sin θ, θ = angle_min + i * increment."""
    theta = np.float64(scan.angle_min[0]) + np.arange(scan.beams) * np.float64(scan.angle_increment[0])
    r = scan.ranges[0].astype(np.float64)
    with np.errstate(invalid="ignore"):
        return r * np.cos(theta), r * np.sin(theta)


def trace_chain(chain: FilterChain, scan: ScanBatch, context: FilterContext | None = None) -> ScanTrace:
    """Run ``scan`` (one scan) through the chain's enabled filters one at a time and attribute every beam.

    The filters' own state moves on as in a run (a stateful chain should have seen the scans before). A filter
    switched off for the scan (a chain that follows a recording) passes it on unchanged.
    """
    context = context or FilterContext()
    masks = None if chain.activity is None else chain.activity.masks(scan.log_times_ns)
    names = [stats.name for _, stats in chain.stages]
    types = [stats.type.split("/")[-1] for _, stats in chain.stages]
    trace = _empty(scan, names, types)
    current, origin = scan, np.arange(scan.beams)
    for stage, (filt, _) in enumerate(chain.stages):
        if masks is not None and (on := masks[stage]) is not None and not on[0]:
            trace.inactive.append(names[stage])
            trace.counts.append(0)
            continue
        out = filt.update(current, context)
        if isinstance(out, list):
            out = next(p for p in out if len(p))
        trace.counts.append(int(changed_per_scan(current, out.replace(ok=np.ones(1, bool)))[0]))
        if not out.ok[0]:
            trace.failed_by = stage
            trace.removed_by[trace.raw_points & (trace.removed_by == NONE)] = stage
            return trace
        origin = _step(trace, stage, current, out, origin)
        current = out
    trace.final = current
    trace.final_beam[origin[origin >= 0]] = np.flatnonzero(origin >= 0)
    _settle(trace)
    return trace


def trace_pair(raw: ScanBatch, filtered: ScanBatch | None, name: str, kind: str = "chain") -> ScanTrace:
    """A raw scan and its filtered counterpart from a recording, as if one filter ``name`` made the difference.

    Beams are matched by angle when the counts differ; ``counts[0]`` is the raw beams cut or changed.
    """
    trace = _empty(raw, [name], [kind])
    if filtered is None:
        trace.failed_by = 0
        trace.removed_by[trace.raw_points] = 0
        trace.counts.append(0)
        return trace
    origin = _step(trace, 0, raw, filtered, np.arange(raw.beams))
    trace.counts.append(int(np.count_nonzero(trace.changed_by == 0)))  # beams cut, or changed where kept
    trace.final = filtered
    trace.final_beam[origin[origin >= 0]] = np.flatnonzero(origin >= 0)
    _settle(trace)
    return trace


def _empty(scan: ScanBatch, names: list[str], types: list[str]) -> ScanTrace:
    none = np.full(scan.beams, NONE, np.int64)
    return ScanTrace(scan, None, names, types, none.copy(), none.copy(), none.copy(), none.copy())


def _step(trace: ScanTrace, stage: int, before: ScanBatch, after: ScanBatch, origin: np.ndarray) -> np.ndarray:
    """Attribute what one filter did; return the raw beam of each of its output beams (NONE: no raw beam)."""
    kept = _beam_map(before, after)  # after's beam j came from before's beam kept[j]
    cut = np.ones(before.beams, bool)
    cut[kept[kept >= 0]] = False
    cut &= origin >= 0
    _first(trace.changed_by, origin[cut], stage)
    trace.removed_by[origin[cut & is_point(before)[0]]] = stage  # a cut point is removed; a cut non-point was
    has = kept >= 0
    src = kept[has]
    after_origin = np.full(after.beams, NONE, np.int64)
    after_origin[has] = origin[src]
    changed = _bits(before.ranges[0, src]) != _bits(after.ranges[0, has])
    if before.intensities.shape[1] == before.beams and after.intensities.shape[1] == after.beams:
        changed |= _bits(before.intensities[0, src]) != _bits(after.intensities[0, has])
    raw_changed = after_origin[has][changed]
    _first(trace.changed_by, raw_changed[raw_changed >= 0], stage)
    was, now = is_point(before)[0, src], is_point(after)[0, has]
    raw_lost = after_origin[has][was & ~now]
    trace.removed_by[raw_lost[raw_lost >= 0]] = stage
    raw_gained = after_origin[has][~was & now]
    trace.filled_by[raw_gained[raw_gained >= 0]] = stage
    return after_origin


def _beam_map(before: ScanBatch, after: ScanBatch) -> np.ndarray:
    """For each beam of ``after``, its beam in ``before``: the same index, or by angle when the count changed."""
    if before.beams == after.beams:
        return np.arange(after.beams)
    increment = float(before.angle_increment[0])
    shift = (float(after.angle_min[0]) - float(before.angle_min[0])) / increment if increment else 0.0
    offset = round(shift) if np.isfinite(shift) else 0
    kept = np.arange(after.beams) + offset
    kept[(kept < 0) | (kept >= before.beams)] = NONE
    return kept


def _settle(trace: ScanTrace) -> None:
    """Forget removals undone later (a beam made a point again by a later filter)."""
    trace.removed_by[~trace.removed] = NONE


def _first(into: np.ndarray, beams: np.ndarray, stage: int) -> None:
    fresh = beams[into[beams] == NONE]
    into[fresh] = stage


def _bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float32).view(np.uint32)
