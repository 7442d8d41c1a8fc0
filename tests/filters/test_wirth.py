"""The vectorised kth_smallest: sorting networks, and the exact C++ result with NaN, -0.0 and infinities."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from temporal_oracle import kth_smallest

from scanbatch.filters.kernels import wirth
from scanbatch.filters.kernels.wirth import (
    kth_smallest_index,
    kth_smallest_lanes,
    kth_smallest_rows,
    order_statistic,
    select,
    selection_network,
    sorting_network,
)

VALUES = np.array([np.nan, 0.0, -0.0, 1.0, 2.0, np.inf, -np.inf, 3.0, 5.0, -2.5], np.float32)


@pytest.mark.parametrize("n", range(1, 13))
def test_networks_by_the_zero_one_principle(n):
    for bits in itertools.product((0, 1), repeat=n):
        wires = list(bits)
        for i, j in sorting_network(n):
            wires[i], wires[j] = min(wires[i], wires[j]), max(wires[i], wires[j])
        assert wires == sorted(bits)
        for k in range(n):
            w = list(bits)
            for i, j, want_min, want_max in selection_network(n, k):
                low, high = min(w[i], w[j]), max(w[i], w[j])
                w[i], w[j] = (low if want_min else w[i]), (high if want_max else w[j])
            assert w[k] == sorted(bits)[k]


def test_index_transcription_agrees_with_the_value_transcription():
    rng = np.random.default_rng(0)
    for _ in range(3000):
        n = int(rng.integers(1, 10))
        k = int(rng.integers(0, n))
        values = [float(v) for v in rng.choice(VALUES, n)]
        want = kth_smallest(list(values), n, k)
        got = values[kth_smallest_index(values, k)]
        assert got == want or (np.isnan(got) and np.isnan(want))


@pytest.mark.parametrize("length", [2, 3, 4, 5, 6, 7, 8, 11, 16, 17, 33, 40])
def test_select_is_the_cpp_choice_bit_for_bit(length):
    rng = np.random.default_rng(length)
    data = rng.choice(VALUES, size=(length, 400))
    data[:, :40] = np.nan  # all-NaN windows
    data[:, 40:80] = rng.choice(np.array([0.0, -0.0], np.float32), size=(length, 40))  # only zeros
    before = data.copy()
    k = (length - 1) // 2
    got = select([data[j] for j in range(length)], k)
    assert np.array_equal(data.view(np.int32), before.view(np.int32))  # inputs untouched
    for lane in range(data.shape[1]):
        column = [float(v) for v in data[:, lane]]
        want = data[kth_smallest_index(column, k), lane]
        assert np.float32(want).view(np.int32) == got[lane].view(np.int32), (column, want, got[lane])


def test_select_without_nan_is_the_order_statistic():
    rng = np.random.default_rng(1)
    data = rng.normal(size=(5, 3, 7)).astype(np.float32)
    for k in range(5):
        assert np.array_equal(select(list(data), k), np.sort(data, axis=0)[k])
        assert np.array_equal(order_statistic(list(data), k), np.sort(data, axis=0)[k])
    big = rng.normal(size=(3, 700, 100)).astype(np.float32)  # several blocks
    assert np.array_equal(order_statistic(list(big), 1), np.median(big, axis=0))


def _payload_nans(rng: np.random.Generator, shape: tuple[int, ...], share: float) -> np.ndarray:
    """Values from VALUES with a share of NaNs that all differ in payload: the bits tell which NaN came back."""
    data = rng.choice(VALUES, size=shape)
    nan = rng.random(shape) < share
    data[nan] = (np.uint32(0x7FC00000) + rng.integers(1, 1 << 20, nan.sum()).astype(np.uint32)).view(np.float32)
    return data


@pytest.mark.parametrize("length", [1, 2, 3, 5, 8, 9, 12, 15, 20, 33])
def test_lockstep_is_the_transcription_for_every_k(length):
    rng = np.random.default_rng(100 + length)
    data = _payload_nans(rng, (length, 600), 0.3)
    data[:, :30] = _payload_nans(rng, (length, 30), 1.0)  # all-NaN windows
    before = data.copy()
    for k in range(length):
        values, rows = kth_smallest_lanes(data, k), kth_smallest_rows(data, k)
        assert np.array_equal(data.view(np.uint32), before.view(np.uint32))  # inputs untouched
        want = np.array([kth_smallest_index([float(v) for v in data[:, lane]], k) for lane in range(600)])
        np.testing.assert_array_equal(rows, want)
        np.testing.assert_array_equal(values.view(np.uint32), data[want, np.arange(600)].view(np.uint32))


@pytest.mark.parametrize(("length", "share"), [(7, 0.1), (9, 0.1), (15, 0.3), (40, 0.1)])
def test_select_resolves_nan_windows_without_a_python_call_per_pattern(length, share, monkeypatch):
    """Windows that used to go through the Python transcription once per distinct pattern (and a growing cache)."""
    rng = np.random.default_rng(length)
    data = rng.uniform(0.1, 10, size=(length, 8000)).astype(np.float32)
    data[rng.random(data.shape) < share] = np.nan
    data[:, :50] = np.nan
    k = (length - 1) // 2
    want = np.array([kth_smallest_index([float(v) for v in data[:, lane]], k) for lane in range(data.shape[1])])
    calls = []
    monkeypatch.setattr(wirth, "kth_smallest_index", lambda *a: calls.append(a) or kth_smallest_index(*a))
    wirth._all_nan_choice.cache_clear()
    wirth._dense_table.cache_clear()
    got = select(list(data), k)
    assert len(calls) <= 1  # the all-NaN window's choice, once
    np.testing.assert_array_equal(got.view(np.uint32), data[want, np.arange(data.shape[1])].view(np.uint32))
    if length <= 7:  # short windows: one table of fixed size, (L+1)^L bytes
        assert (
            wirth._dense_table.cache_info().currsize == 1
            and wirth._dense_table(length, k).size == (length + 1) ** length
        )
    else:  # longer ones: no table, no cache
        assert wirth._dense_table.cache_info().currsize == 0


def test_the_pattern_table_fills_in_lockstep_and_stays_the_same_size():
    wirth._dense_table.cache_clear()
    rng = np.random.default_rng(5)
    for _ in range(3):
        data = _payload_nans(rng, (6, 5000), 0.25)
        got = select(list(data), 2)
        want = np.array([kth_smallest_index([float(v) for v in data[:, lane]], 2) for lane in range(5000)])
        np.testing.assert_array_equal(got.view(np.uint32), data[want, np.arange(5000)].view(np.uint32))
    table = wirth._dense_table(6, 2)
    assert table.size == 7**6 and table.dtype == np.int8
