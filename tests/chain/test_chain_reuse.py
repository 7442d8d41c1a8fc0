"""One FilterChain built per chain, reused: ``fresh()`` gives a chain of the same checked filters without their
history (one per topic), ``tf_frames()`` what it needs transforms for; filters of one's own through
``register``; an unknown release refused."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pytest
from angular_oracle import batch_of, scan

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.errors import ScanbatchError
from scanbatch.filters import registry
from scanbatch.filters.base import FilterContext, ScanFilter
from scanbatch.filters.catalog import catalog
from scanbatch.filters.notes import ChainWarning
from scanbatch.scan import ScanBatch

CHAIN = """scan_filter_chain:
- name: median
  type: laser_filters/LaserMedianFilter
  params:
    internal_filter:
    - {name: m, type: filters/MultiChannelMedianFilterFloat, params: {number_of_observations: 3}}
- name: shadows
  type: laser_filters/ScanShadowsFilter
  params: {min_angle: -5.0, max_angle: 180.0, neighbors: 1, window: 1}
- name: spare
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 100.0}
"""


def scans(values: list[float]) -> ScanBatch:
    return batch_of([scan([v, v + 1, v + 2, v + 3]) for v in values])


def test_a_fresh_chain_has_no_history_and_the_first_keeps_its_own():
    chain = FilterChain(parse_chain(CHAIN, "chain.yaml"), disabled=["spare"])
    first = chain.update(scans([1.0, 5.0]), FilterContext())
    twin = chain.fresh()
    assert [f is g for f, g in zip(twin.filters, chain.filters)] == [False, False, False]
    assert [s.scans for s in twin.stats] == [0, 0, 0] and [s.enabled for s in twin.stats] == [True, True, False]
    assert [s.name for _, s in twin.stages] == ["median", "shadows"] and twin.recorder is None
    later = scans([9.0])
    kept = chain.update(later, FilterContext()).ranges  # the median of 1, 5, 9
    anew = twin.update(later, FilterContext()).ranges  # its window holds only this scan
    built = FilterChain(parse_chain(CHAIN, "chain.yaml"), disabled=["spare"]).update(later, FilterContext()).ranges
    assert kept.tolist() == [[5.0, 6.0, 7.0, 8.0]] and anew.tolist() == built.tolist() == [[9.0, 10.0, 11.0, 12.0]]
    assert chain.update(scans([2.0]), FilterContext()).ranges.tolist() == [[5.0, 6.0, 7.0, 8.0]]  # 5, 9, 2
    assert twin.update(scans([2.0]), FilterContext()).ranges.tolist() == [[2.0, 3.0, 4.0, 5.0]]  # 9, 2: the lower
    assert first.ranges.tolist() == [[1.0, 2.0, 3.0, 4.0], [1.0, 2.0, 3.0, 4.0]]  # the lower median of 1, 5
    assert [s.scans for s in chain.stats] == [4, 4, 0] and [s.scans for s in twin.stats] == [2, 2, 0]


def test_a_fresh_chain_keeps_the_warnings_without_saying_them_again():
    chain = FilterChain(parse_chain(CHAIN, "chain.yaml"))
    assert len(chain.warnings) == 1 and "min_angle -5.0 is taken as 0.0" in chain.warnings[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", ChainWarning)  # a parameter checked again would warn here
        twin = chain.fresh()
    assert twin.warnings == chain.warnings and twin.warnings is not chain.warnings
    assert twin.filters[1].min_tan == chain.filters[1].min_tan  # the clamped angle, as checked once


def test_a_filter_of_ones_own_is_registered_listed_and_run(monkeypatch):
    monkeypatch.setattr(registry, "_ADDED", {})
    monkeypatch.setattr(registry, "_REGISTRY", {})

    @dataclass(frozen=True, kw_only=True)
    class NoParams:
        pass

    @registry.register
    class Negate(ScanFilter):
        """Negate every range (a filter of one's own)."""

        type_names = ("my_filters/Negate",)
        Params = NoParams

        def update(self, batch: ScanBatch, context: FilterContext) -> ScanBatch:
            return batch.replace(ranges=-batch.ranges)

    assert registry.registered()["my_filters/Negate"] is Negate
    assert "laser_filters/LaserScanRangeFilter" in registry.registered()  # the built-in ones beside it
    assert [e["purpose"] for e in catalog() if e["type"] == "my_filters/Negate"] == [
        "Negate every range (a filter of one's own)."
    ]
    chain = FilterChain(parse_chain("- {name: n, type: my_filters/Negate}\n", "mine.yaml"))
    assert np.array_equal(chain.update(scans([1.0]), FilterContext()).ranges, [[-1.0, -2.0, -3.0, -4.0]])


def test_an_unknown_release_is_refused():
    with pytest.raises(ScanbatchError, match="unknown laser_filters release 'ros3'"):
        FilterChain(parse_chain("- {name: n, type: laser_filters/InterpolationFilter}\n", "c.yaml"), flavour="ros3")
    with pytest.raises(ScanbatchError, match="unknown laser_filters release 'noetic'"):
        parse_chain("- {name: n, type: laser_filters/InterpolationFilter}\n", "c.yaml", flavour="noetic")


def test_the_frames_a_chain_needs_transforms_for():
    text = """scan_filter_chain:
- {name: box, type: laser_filters/LaserScanBoxFilter, params: {box_frame: base_link, min_x: 0.0, max_x: 1.0,
   min_y: 0.0, max_y: 1.0, min_z: 0.0, max_z: 1.0}}
- {name: foot, type: laser_filters/LaserScanFootprintFilter, params: {inscribed_radius: 0.3}}
- {name: box2, type: laser_filters/LaserScanBoxFilter, params: {box_frame: map, min_x: 0.0, max_x: 1.0,
   min_y: 0.0, max_y: 1.0, min_z: 0.0, max_z: 1.0}}
- {name: fill, type: laser_filters/InterpolationFilter}
"""
    assert FilterChain(parse_chain(text, "tf.yaml")).tf_frames() == ("base_link", "map")
    assert FilterChain(parse_chain(text, "tf.yaml"), disabled=["box", "box2"]).tf_frames() == ("base_link",)
    assert FilterChain(parse_chain(text, "tf.yaml"), disabled=["box", "foot", "box2"]).tf_frames() == ()
