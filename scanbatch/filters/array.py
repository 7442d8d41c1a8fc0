"""LaserArrayFilter and LaserMedianFilter: filter each beam over time with ros/filters channel chains.

Both run one MultiChannelFilterChain<float> over the ranges and one over the intensities, one channel
per beam, so each beam's value is filtered over the last scans (a temporal median or mean). As in the
C++: a change in beam count re-configures the chains and drops their history; a scan whose
intensities are not one per beam leaves them unchanged and does not enter the intensity history (the
channel filter's update returns false, which is ignored); ranges and the rest pass through.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.kernels.channel import WindowChain, WindowSpec, chain_param
from scanbatch.filters.params import REQUIRED, param
from scanbatch.flavour import ROS1, Flavour
from scanbatch.scan import ScanBatch

_CHAIN_DOC = (
    "a chain of filters/MultiChannelMedianFilterFloat or filters/MultiChannelMeanFilterFloat (also "
    "laser_filters/... or no prefix), each with number_of_observations (and `unused`, which the laser_filters "
    "examples carry: accepted and ignored); a ROS1 list or a ROS 2 {filter1: ..., filter2: ...} mapping"
)
_TEMPORAL_DIFFERENCES = (
    "Nested chains may be ROS1 lists or ROS 2 filterN mappings in either flavour. Channel types are accepted "
    "with the filters/, laser_filters/ or no prefix (the laser_filters examples write laser_filters/..., which "
    "ros/filters' loader itself would not find); the Double/Int plugins of ros/filters, which cannot load into "
    "a float chain, are refused. `unused` (in the examples) is accepted and ignored, as in the C++. "
    "number_of_observations must be an integer >= 1 (the C++ misbehaves for 0 and negative values). "
    "A beam-count change re-configures and drops the history in both flavours, as Noetic does (ROS 2's "
    "configure() can only run once: re-declaring the chain parameters throws)."
)


class _TemporalChains(ScanFilter):
    """Shared machinery: a range chain and an intensity chain (either may be absent), reset on resize."""

    stateful = True

    def __init__(self, params: Any, flavour: Flavour) -> None:
        super().__init__(params, flavour)
        ranges, intensities = self.chain_specs()
        self.range_chain = WindowChain(ranges) if ranges is not None else None
        self.intensity_chain = WindowChain(intensities) if intensities is not None else None
        self._beams: int | None = None  # the channel count the chains are configured for

    def chain_specs(self) -> tuple[tuple[WindowSpec, ...] | None, tuple[WindowSpec, ...] | None]:
        raise NotImplementedError

    def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
        chains = [c for c in (self.range_chain, self.intensity_chain) if c is not None]
        if batch.beams != self._beams:
            for chain in chains:
                chain.reset()
            self._beams = batch.beams
        changes = {}
        if self.range_chain is not None:
            changes["ranges"] = self.range_chain.update(batch.ranges)
        if self.intensity_chain is not None and batch.intensities.shape[1] == batch.beams:
            changes["intensities"] = self.intensity_chain.update(batch.intensities)
        return batch.replace(**changes)


@dataclass(frozen=True, kw_only=True)
class ArrayParams:
    range_filter_chain: tuple | None = param(None, f"the chain for the ranges: {_CHAIN_DOC}", convert=chain_param)
    intensity_filter_chain: tuple | None = param(None, "the chain for the intensities, likewise", convert=chain_param)


class LaserArrayFilter(_TemporalChains):
    """Filter every beam's range and intensity over the last scans with ros/filters channel chains."""

    type_names = ("laser_filters/LaserArrayFilter",)
    Params = ArrayParams
    differences = (
        "With only one of range_filter_chain/intensity_filter_chain, Noetic configures and then crashes on the "
        "first scan (it dereferences the missing chain); scanbatch runs the chain it has and passes the other "
        "field through, as ROS 2 does (a missing chain is an empty one there). With neither, a ROS1 chain is "
        "refused (Noetic's configure() fails) and a ROS 2 one passes scans through. " + _TEMPORAL_DIFFERENCES
    )

    def __init__(self, params: ArrayParams, flavour: Flavour) -> None:
        if flavour == ROS1 and params.range_filter_chain is None and params.intensity_filter_chain is None:
            raise ValueError("needs range_filter_chain or intensity_filter_chain (or both)")
        super().__init__(params, flavour)

    def chain_specs(self) -> tuple[tuple[WindowSpec, ...] | None, tuple[WindowSpec, ...] | None]:
        return self.params.range_filter_chain, self.params.intensity_filter_chain


@dataclass(frozen=True, kw_only=True)
class MedianParams:
    internal_filter: tuple = param(
        REQUIRED,
        f"the chain run (two instances) over ranges and intensities: {_CHAIN_DOC}",
        convert=chain_param,
    )


class LaserMedianFilter(_TemporalChains):
    """Deprecated form of LaserArrayFilter: one chain (internal_filter) run over both ranges and intensities."""

    type_names = ("laser_filters/LaserMedianFilter",)
    Params = MedianParams
    differences = (
        "Noetic semantics in both flavours: ROS 2's LaserMedianFilter reads internal_filter from the node's "
        "root instead of the filter's params and configures that chain twice (the second throws), so it cannot "
        "work there. " + _TEMPORAL_DIFFERENCES
    )

    def chain_specs(self) -> tuple[tuple[WindowSpec, ...] | None, tuple[WindowSpec, ...] | None]:
        return self.params.internal_filter, self.params.internal_filter
