"""The neighbour filters' helpers: pairs across scan boundaries, windowed reductions, C float functions."""

from __future__ import annotations

import ctypes
import ctypes.util

import numpy as np
import pytest

from scanbatch.filters.kernels import libm
from scanbatch.filters.kernels.pairs import blocks, pair, per_beam, window_reduce, wrapped


def test_wrapped_names_exactly_the_pairs_that_cross_scans():
    for rows in (1, 2, 3):
        for beams in (1, 2, 5):
            for y in [k for k in range(1 - beams, beams) if k]:
                here, there = pair(y, rows * beams)
                k, j = np.arange(rows * beams)[here], np.arange(rows * beams)[there]
                np.testing.assert_array_equal(
                    np.sort(wrapped(y, rows, beams)), np.flatnonzero(k // beams != j // beams)
                )


def test_blocks_cover_every_scan_once():
    for n, beams in ((0, 10), (1, 10), (100, 720), (7, 40000)):
        covered = [i for s in blocks(n, beams) for i in range(s.start, s.stop)]
        assert covered == list(range(n))


@pytest.mark.parametrize("seed", range(4))
def test_window_reduce_is_a_clipped_window(seed):
    rng = np.random.default_rng(seed)
    for _ in range(60):
        rows, beams, before, after = rng.integers(1, 4), rng.integers(1, 12), rng.integers(0, 14), rng.integers(0, 14)
        x = rng.normal(size=(rows, beams)).astype(np.float32)
        got = window_reduce(x, before, after, np.minimum, np.inf)
        want = [[x[r, max(0, j - before) : j + after + 1].min() for j in range(beams)] for r in range(rows)]
        np.testing.assert_array_equal(got, np.float32(want))
        m = x > 0.5
        got = window_reduce(m, before, after, np.logical_or, False)
        want = [[m[r, max(0, j - before) : j + after + 1].any() for j in range(beams)] for r in range(rows)]
        np.testing.assert_array_equal(got, want)


def test_per_beam_is_a_scalar_when_scans_agree():
    table = np.float32([[1, 2], [1, 3]])
    assert per_beam(table, 0, 4) == np.float32(1) and np.ndim(per_beam(table, 0, 4)) == 0
    np.testing.assert_array_equal(per_beam(table, 1, 3), np.float32([2, 2, 2, 3, 3, 3]))
    assert np.ndim(per_beam(np.float32([[0.0], [-0.0]]), 0, 2)) == 1  # compared by bits


def test_libm_is_the_c_library_and_the_fallback_rounds_the_double():
    c = ctypes.CDLL(ctypes.util.find_library("m"))
    x = np.float32(np.random.default_rng(0).uniform(-4, 4, 2000))
    for name in ("sinf", "cosf", "tanf"):
        f = getattr(c, name)
        f.restype, f.argtypes = ctypes.c_float, [ctypes.c_float]
        want = np.float32([f(float(v)) for v in x])
        got = getattr(libm, name)(x) if name != "tanf" else np.float32([libm.tanf(v) for v in x])
        np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))
    fallback = libm._load(None)  # no C library: float32(double result)
    rounded = np.float32([fallback["cos"](float(v)) for v in x])
    np.testing.assert_array_equal(rounded, np.cos(x.astype(np.float64)).astype(np.float32))
    assert np.mean(rounded == np.float32([c.cosf(float(v)) for v in x])) > 0.95


def test_increment_tables_build_each_increment_once_and_keep_the_latest():
    built = []

    def build(increments):
        built.append(increments.view(np.uint32).tolist())
        return np.stack([increments, 2 * increments], axis=1)

    tables = libm.IncrementTables(max_values=8)  # four rows of two
    table, inverse = tables.lookup(np.float32([0.5, 0.25, 0.5, -0.0, 0.0]), build)
    np.testing.assert_array_equal(table[inverse][:, 1], np.float32([1, 0.5, 1, -0.0, 0]))
    assert np.signbit(table[inverse][3, 0]) and not np.signbit(table[inverse][4, 0])  # keyed by bits
    assert len(built) == 1 and len(tables) == 4  # one build for all the new increments; at capacity
    tables.lookup(np.float32([0.25, 0.0]), build)
    assert len(built) == 1  # all known: nothing built
    tables.lookup(np.float32([7.0]), build)  # evicts the least recently used one, 0.5
    assert built[-1] == np.float32([7.0]).view(np.uint32).tolist() and len(tables) == 4
    tables.lookup(np.float32([0.25, 0.0, 7.0, -0.0]), build)
    assert len(built) == 2
    tables.lookup(np.float32([0.5]), build)
    assert len(built) == 3 and len(tables) == 4
    table, _ = tables.lookup(np.float32([0.25]), lambda inc: np.stack([inc, inc, inc], axis=1), tag=3)
    assert table.shape == (1, 3) and len(tables) == 3  # another tag is another key; two old rows made room


def test_many_new_increments_at_once_are_all_returned():
    tables = libm.IncrementTables(max_values=2)
    incs = np.float32([1, 2, 3, 4, 5, 1])
    table, inverse = tables.lookup(incs, lambda inc: inc[:, None] * np.float32(10))
    np.testing.assert_array_equal(table[inverse][:, 0], incs * np.float32(10))
    assert len(tables) == 2
