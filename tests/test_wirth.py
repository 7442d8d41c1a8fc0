"""The vectorised kth_smallest: sorting networks, and the exact C++ result with NaN, -0.0 and infinities."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from temporal_oracle import kth_smallest

from scanbatch.filters.wirth import kth_smallest_index, order_statistic, select, selection_network, sorting_network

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
