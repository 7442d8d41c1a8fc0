"""Run the filters of a chain over batches, in order, counting what each one did."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from scanbatch.chain.config import ChainConfig
from scanbatch.chain.registry import build_filter
from scanbatch.errors import ScanbatchError
from scanbatch.filters.base import FilterContext, ScanFilter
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
    """A configured chain. Like laser_filters' FilterChain, a scan that one filter fails goes no further."""

    def __init__(self, config: ChainConfig, disabled: Collection[str] = (), flavour: str | None = None) -> None:
        self.config = config
        self.flavour = flavour or config.flavour
        self.stats = [FilterStats(s.name, s.type, s.enabled and s.name not in disabled) for s in config.filters]
        self.stages: list[tuple[ScanFilter, FilterStats]] = []
        for spec, stats in zip(config.filters, self.stats):
            filt = build_filter(spec, self.flavour)  # disabled filters are still validated
            if stats.enabled:
                self.stages.append((filt, stats))

    @property
    def stateful(self) -> bool:
        return any(f.stateful for f, _ in self.stages)

    def runs(self, batch: ScanBatch, context: FilterContext) -> list[ScanBatch]:
        """The scans that passed every filter, filtered, as consecutive runs in input order.

        A filter may return a list of batches instead of one (see ``ScanFilter.update``): consecutive runs
        of its input whose output beam counts differ (LaserScanAngularBoundsFilter when angle_min changes
        from scan to scan). Each run goes through the rest of the chain on its own, in order, so a stateful
        filter further down still sees every scan in time order. Empty runs are dropped.
        """
        pending = [batch]
        for filt, stats in self.stages:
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
                    stats.beams_changed += _beams_changed(before, piece)
                    if not piece.ok.all():
                        stats.scans_failed += int(np.count_nonzero(~piece.ok))
                        piece = piece.select(piece.ok)
                    passed.append(piece)
            pending = passed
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
        raise ScanbatchError(
            f"--disable {unknown[0]}: no filter of that name in the chain ({', '.join(sorted(names))})"
        )


def _beams_changed(before: ScanBatch, after: ScanBatch) -> int:
    """Beams of the surviving scans whose bits changed (range or intensity), or that were removed."""
    ok = after.ok
    if before.ranges.shape != after.ranges.shape:
        return int(np.count_nonzero(ok)) * abs(before.beams - after.beams)
    changed = _differs(before.ranges, after.ranges)
    if before.intensities.shape == after.intensities.shape and before.intensities.shape[1] == before.beams:
        changed |= _differs(before.intensities, after.intensities)
    return int(np.count_nonzero(changed[ok]))


def _differs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a is b:
        return np.zeros(a.shape, bool)
    return a.view(np.uint32) != b.view(np.uint32)
