"""Run the filters of a chain over batches, in order, counting what each one did."""

from __future__ import annotations

import copy
import difflib
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from scanbatch.chain.config import ChainConfig
from scanbatch.chain.record import ChainRecorder
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.notes import collected
from scanbatch.filters.registry import build_filter
from scanbatch.flavour import flavour_of
from scanbatch.scan import ScanBatch


@dataclass
class FilterStats:
    """What one filter did over a run."""

    name: str
    type: str
    enabled: bool = True
    scans: int = 0  # scans the filter was given
    beams_changed: int = 0  # beams whose range or intensity it changed, or that it removed
    scans_failed: int = 0  # scans for which it failed (update() returned false): no output for them


class FilterChain:
    """A configured chain. Like laser_filters' FilterChain, a scan that one filter fails goes no further.

    Building one reads and checks every filter's parameters and gathers the chain's warnings; ``fresh()``
    gives another chain of the same filters without doing that again (one per topic, or for a replay).
    """

    def __init__(self, config: ChainConfig, disabled: Collection[str] = (), flavour: str | None = None) -> None:
        self.config = config
        self.flavour = flavour_of(flavour) if flavour else config.flavour
        with collected() as notes:
            filters = [build_filter(spec, self.flavour) for spec in config.filters]  # disabled ones too
        self.warnings = list(dict.fromkeys([*config.warnings, *notes]))  # where ROS reads the file otherwise
        self._assemble(filters, [s.enabled and s.name not in disabled for s in config.filters])

    def _assemble(self, filters: list[ScanFilter], enabled: list[bool]) -> None:
        self.filters = filters
        self.stats = [FilterStats(s.name, s.type, on) for s, on in zip(self.config.filters, enabled)]
        self.stages: list[tuple[ScanFilter, FilterStats]] = [
            (filt, stats) for filt, stats in zip(filters, self.stats) if stats.enabled
        ]
        self.recorder: ChainRecorder | None = None  # per-scan counts (plots, reports); off by default

    def fresh(self) -> FilterChain:
        """This chain with no history, no counts and no recorder: its filters built anew from the parameters
        already checked (a stateful filter keeps its history on the instance, so each topic needs its own)."""
        twin = copy.copy(self)
        twin.warnings = list(self.warnings)
        twin._assemble([type(f)(f.params, f.flavour) for f in self.filters], [s.enabled for s in self.stats])
        return twin

    def record(self) -> ChainRecorder:
        """Start counting what each filter does to each scan (see ChainRecorder)."""
        self.recorder = ChainRecorder([stats.name for _, stats in self.stages])
        return self.recorder

    def widest(self, beams: int, n_intensities: int) -> int:
        """The most beams (or intensities) a scan of this size has at any stage of the chain (memory per scan)."""
        widest = max(beams, n_intensities)
        for filt, _ in self.stages:
            beams = filt.output_beams(beams)
            widest = max(widest, beams)
        return widest

    @property
    def stateful(self) -> bool:
        return any(f.stateful for f, _ in self.stages)

    def tf_frames(self) -> tuple[str, ...]:
        """The frames the enabled filters look the scans' transforms up into, each once; () needs no tf."""
        return tuple(dict.fromkeys(frame for filt, _ in self.stages for frame in filt.tf_frames()))

    def runs(self, batch: ScanBatch, context: FilterContext) -> list[ScanBatch]:
        """The scans that passed every filter, filtered, as consecutive runs in input order.

        A filter may return a list of batches instead of one (see ``ScanFilter.update``): consecutive runs
        of its input whose output beam counts differ (LaserScanAngularBoundsFilter when angle_min changes
        from scan to scan). Each run goes through the rest of the chain on its own, in order, so a stateful
        filter further down still sees every scan in time order. Empty runs are dropped.
        """
        pending = [batch]
        if self.recorder is not None:
            self.recorder.begin(batch, context)
        for stage, (filt, stats) in enumerate(self.stages):
            passed = []
            for part in pending:
                if not len(part):
                    continue
                out = filt.update(part, context)
                stats.scans += len(part)
                pieces = out if isinstance(out, list) else [out]
                if sum(len(p) for p in pieces) != len(part):
                    raise RuntimeError(f"{type(filt).__name__} returned runs that do not cover its input")
                start = 0
                for piece in pieces:
                    before = part if len(pieces) == 1 else part.select(slice(start, start + len(piece)))
                    start += len(piece)
                    if self.recorder is None:
                        stats.beams_changed += _beams_changed(before, piece)
                    else:
                        per_scan = changed_per_scan(before, piece)
                        stats.beams_changed += int(per_scan.sum())
                        self.recorder.stage(stage, piece, per_scan)
                    if not piece.ok.all():
                        stats.scans_failed += int(np.count_nonzero(~piece.ok))
                        piece = piece.select(piece.ok)
                    passed.append(piece)
            pending = passed
        if self.recorder is not None:
            self.recorder.end()
        return [part for part in pending if len(part)]

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        """The scans that passed every filter, filtered, as one batch (see ``runs`` for a chain whose runs may
        differ in beam count: joining those is impossible, and this raises ValueError)."""
        parts = self.runs(batch, context)
        if not parts:
            return batch.select(np.zeros(len(batch), bool))
        if len(parts) == 1:
            return parts[0]
        if len({(p.ranges.shape[1], p.intensities.shape[1]) for p in parts}) > 1:
            raise ValueError("the chain's output runs differ in beam count; use FilterChain.runs()")
        return ScanBatch.concatenate(parts)


def check_disabled(configs: Collection[ChainConfig], disabled: Collection[str]) -> None:
    """Refuse a ``--disable NAME`` that names no filter of any chain."""
    names = {spec.name for config in configs for spec in config.filters}
    if unknown := sorted(set(disabled) - names):
        close = difflib.get_close_matches(unknown[0], sorted(names), n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ScanbatchError(
            f"--disable {unknown[0]}: no filter of that name in the chain{hint} ({', '.join(map(repr, sorted(names)))})"
        )


def _beams_changed(before: ScanBatch, after: ScanBatch) -> int:
    """Beams of the surviving scans whose bits changed (range or intensity), or that were removed."""
    ok = after.ok
    changed = _changed(before, after)
    if changed is None:
        return int(np.count_nonzero(ok)) * abs(before.beams - after.beams)
    return int(np.count_nonzero(changed if ok.all() else changed[ok]))


def changed_per_scan(before: ScanBatch, after: ScanBatch) -> np.ndarray:
    """``_beams_changed`` scan by scan (int64; 0 for the scans ``after`` failed)."""
    changed = _changed(before, after)
    if changed is None:
        return np.where(after.ok, abs(before.beams - after.beams), 0).astype(np.int64)
    return np.where(after.ok, np.count_nonzero(changed, axis=1), 0).astype(np.int64)


def chain_changed(raw: ScanBatch, out: ScanBatch) -> int:
    """Beams the whole chain changed in the scans it output: ``out``'s scans against their raw scans (rows
    ``out.index`` of ``raw``), bit by bit in range or intensity, plus the beams it cut away. A beam a later
    filter set back to its raw bits counts as unchanged; a beam set to inf and filled in again counts once.

    Cut scans (the angular bounds filter) are compared beam by beam at the same angle."""
    if not len(out):
        return 0
    whole = len(out) == len(raw) and bool(np.all(out.index == np.arange(len(raw))))  # the usual case: no copy
    before = raw if whole else raw.select(out.index)
    if before.beams == out.beams:
        changed = _changed(before, out)
        return int(np.count_nonzero(changed)) if changed is not None else 0
    increment = before.angle_increment.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = (out.angle_min.astype(np.float64) - before.angle_min.astype(np.float64)) / increment
    shift = np.where(np.isfinite(shift), np.round(shift), 0).astype(np.int64)
    source = shift[:, None] + np.arange(out.beams)  # out's beam j is raw beam shift + j
    inside = (source >= 0) & (source < before.beams)
    rows = np.arange(len(out))[:, None]
    kept = np.where(inside, source, 0)
    differs = _differs(before.ranges[rows, kept], out.ranges)
    same_intensities = before.intensities.shape[1] == before.beams and out.intensities.shape[1] == out.beams
    if same_intensities:
        differs |= _differs(before.intensities[rows, kept], out.intensities)
    kept_count = np.count_nonzero(inside, axis=1)
    return int(np.count_nonzero(differs & inside) + np.sum(before.beams - kept_count))


def _changed(before: ScanBatch, after: ScanBatch) -> np.ndarray | None:
    """(scans, beams): the beams whose range or intensity bits changed; None when the beam count changed."""
    if before.ranges.shape != after.ranges.shape:
        return None
    changed = _differs(before.ranges, after.ranges)
    same_shape = before.intensities.shape == after.intensities.shape
    if same_shape and before.intensities.shape[1] == before.beams and before.intensities is not after.intensities:
        changed |= _differs(before.intensities, after.intensities)
    return changed


def _differs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a is b:
        return np.zeros(a.shape, bool)
    return a.view(np.uint32) != b.view(np.uint32)
