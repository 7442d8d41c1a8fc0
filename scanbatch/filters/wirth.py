"""The value ros/filters' median picks from each of many small windows, exactly, NaN and -0.0 included.

ros/filters' median filters call ``kth_smallest`` (N. Wirth's selection, N. Devillard's code) on each
beam's window in buffer order, with ``k = (L - 1) // 2`` (the lower median for even L). Without NaN it
returns the k-th smallest value, which a pruned min/max sorting network computes for every lane at
once. NaN compares false with everything, so with a NaN in the window the result depends on where the
values sit; and -0.0 == 0.0, so which zero comes back depends on it too. For those lanes the result is
a function of the window's comparison pattern alone: each lane's pattern gets a code, each code is run
once through a transcription of ``kth_smallest`` (cached), and the lane takes the element it names.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np

_DENSE_TABLE_MAX = 1 << 22  # patterns (L+1)^L up to this get a lookup array, larger ones a dict
_NETWORK_MAX = 32  # windows up to this length use a sorting network, longer ones np.partition
_BLOCK = 1 << 15  # elements per block of the network: its working set stays in the CPU cache


def kth_smallest_index(values: Sequence[float], k: int) -> int:
    """Which element of ``values`` ros/filters' ``kth_smallest(a, n, k)`` returns (a transcription).

    Python compares floats as the C++ compares floats (NaN compares false), so this is exact.
    """
    a = list(values)
    origin = list(range(len(a)))
    lo, hi = 0, len(a) - 1
    while lo < hi:
        x = a[k]
        i, j = lo, hi
        while True:
            while a[i] < x:
                i += 1
            while x < a[j]:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                origin[i], origin[j] = origin[j], origin[i]
                i += 1
                j -= 1
            if i > j:
                break
        if j < k:
            lo = i
        if k < i:
            hi = j
    return origin[k]


def median_rank(length: int) -> int:
    """The k ros/filters' ``median(a, n)`` macro passes: n/2 for odd n, n/2 - 1 for even n."""
    return (length - 1) // 2


def select(wires: Sequence[np.ndarray], k: int) -> np.ndarray:
    """For every lane, the value ``kth_smallest`` returns from the window (wires[0][lane], wires[1][lane], ...).

    ``wires`` are the window's elements in buffer order, arrays of one shape and dtype; the result is a
    new array of that shape.
    """
    length = len(wires)
    if length == 1:
        return wires[0].copy()
    if length <= _NETWORK_MAX:
        result = order_statistic(wires, k)
        special = np.isnan(result)  # min/max propagate NaN: a NaN anywhere in a window shows here
    else:
        stacked = np.stack(wires, axis=-1)
        result = np.partition(stacked, k, axis=-1)[..., k]
        special = np.isnan(stacked).any(axis=-1)
    zero = result == 0
    if zero.any():
        special |= zero & _mixed_zeros(wires, zero)
    if special.any():
        lanes = np.flatnonzero(special)
        window = np.stack([w.reshape(-1)[lanes] for w in wires])  # (L, m): one row per window element
        chosen = np.full(len(lanes), kth_smallest_index([float("nan")] * length, k), np.intp)
        mixed = ~np.isnan(window).all(axis=0)  # all-NaN windows (no return, scan after scan) need no pattern
        if mixed.any():
            chosen[mixed] = _pattern_choice(window[:, mixed], k)
        result.reshape(-1)[lanes] = window[chosen, np.arange(len(lanes))]
    return result


def _mixed_zeros(wires: Sequence[np.ndarray], where: np.ndarray) -> np.ndarray:
    """Lanes (of ``where``) whose window holds both -0.0 and +0.0."""
    lanes = np.flatnonzero(where)
    negative = np.zeros(len(lanes), bool)
    positive = np.zeros(len(lanes), bool)
    for w in wires:
        v = w.reshape(-1)[lanes]
        z = v == 0
        sign = np.signbit(v)
        negative |= z & sign
        positive |= z & ~sign
    mixed = np.zeros(where.shape, bool)
    mixed.reshape(-1)[lanes] = negative & positive
    return mixed


def order_statistic(wires: Sequence[np.ndarray], k: int) -> np.ndarray:
    """Each lane's k-th smallest (meaningless where a NaN is), as a new array; block by block."""
    result = np.empty(wires[0].shape, wires[0].dtype)
    pool: list[np.ndarray] = []
    for part in blocks(result.shape):  # a block's arrays stay in the CPU cache through the whole network
        network_select([w[part] for w in wires], k, out=result[part], pool=pool)
    return result


def blocks(shape: tuple[int, ...], size: int = _BLOCK) -> list[tuple[slice, ...]]:
    """Index tuples cutting an array of ``shape`` along its first axis into blocks of about ``size`` elements."""
    if len(shape) < 2:
        return [(slice(None),)]
    rows = max(1, size // max(1, int(np.prod(shape[1:]))))
    return [(slice(start, start + rows),) for start in range(0, shape[0], rows)] or [(slice(None),)]


def network_select(
    wires: Sequence[np.ndarray], k: int, out: np.ndarray, pool: list[np.ndarray] | None = None
) -> np.ndarray:
    """Write the k-th smallest of each lane's window to ``out``, by the pruned sorting network.

    Meaningless for lanes with a NaN. Works in place in scratch buffers (a fresh temporary per step
    costs more than the step); ``pool`` keeps them (flat arrays) for the next call.
    """
    pool = [] if pool is None else pool
    shape, size = wires[0].shape, wires[0].size
    taken: list[np.ndarray] = []
    spare: list[np.ndarray] = []

    def buffer() -> np.ndarray:
        if spare:
            return spare.pop()
        base = pool.pop() if pool and pool[-1].size >= size else np.empty(size, wires[0].dtype)
        taken.append(base)
        return base[:size].reshape(shape)

    w: list[np.ndarray | None] = list(wires)
    owned = [False] * len(w)
    for i, j, want_min, want_max in selection_network(len(wires), k):
        a, b = w[i], w[j]
        if want_min and want_max:
            low = np.minimum(a, b, out=buffer())
            high_out = b if owned[j] else a if owned[i] else buffer()
            np.maximum(a, b, out=high_out)
            if owned[i] and high_out is not a:
                spare.append(a)
            w[i], w[j] = low, high_out
            owned[i] = owned[j] = True
            continue
        keep, drop = (i, j) if want_min else (j, i)
        target = w[keep] if owned[keep] else w[drop] if owned[drop] else buffer()
        (np.minimum if want_min else np.maximum)(a, b, out=target)
        if owned[drop] and target is not w[drop]:
            spare.append(w[drop])
        w[keep], w[drop] = target, None
        owned[keep], owned[drop] = True, False
    np.copyto(out, w[k])
    pool.extend(taken)
    return out


@cache
def sorting_network(n: int) -> tuple[tuple[int, int], ...]:
    """Batcher's odd-even merge sort for n wires: comparators (i, j), i < j, min to i and max to j."""
    pairs = []
    p = 1
    while p < n:
        step = p
        while step >= 1:
            for j in range(step % p, n - step, 2 * step):
                for i in range(min(step, n - j - step)):
                    if (i + j) // (2 * p) == (i + j + step) // (2 * p):
                        pairs.append((i + j, i + j + step))
            step //= 2
        p *= 2
    return tuple(pairs)


@cache
def selection_network(n: int, k: int) -> tuple[tuple[int, int, bool, bool], ...]:
    """The sorting network pruned to the comparisons output k depends on.

    Each step ``(i, j, want_min, want_max)`` puts min(w_i, w_j) on wire i and/or max on wire j.
    """
    needed = {k}
    kept = []
    for i, j in reversed(sorting_network(n)):
        want_min, want_max = i in needed, j in needed
        if want_min or want_max:
            kept.append((i, j, want_min, want_max))
            needed |= {i, j}
    return tuple(reversed(kept))


def _pattern_choice(window: np.ndarray, k: int) -> np.ndarray:
    """Index (0..L-1) of the element ``kth_smallest`` returns, for each column of ``window`` (L, m).

    A window's comparison pattern gives each element a digit: the count of elements strictly below
    it, or L for NaN (NaN compares false, so it counts nothing and nothing counts it). ``a < b`` holds
    exactly when neither is NaN and a's digit is below b's, so the digits decide what the C++ does.
    """
    length, m = window.shape
    base = length + 1
    if base**length <= _DENSE_TABLE_MAX:
        codes = np.zeros(m, np.int32)
        for i in range(length):
            weight = np.int32(base**i)
            codes += np.isnan(window[i]) * np.int32(length * weight)
            for j in range(length):
                if j != i:
                    codes += (window[j] < window[i]) * weight
        table = _dense_table(length, k)
        chosen = table[codes]
        missing = chosen < 0
        if missing.any():
            for code in np.unique(codes[missing]).tolist():
                table[code] = kth_smallest_index(_pattern_values(code, length), k)
            chosen = table[codes]
        return chosen.astype(np.intp)
    digits = np.empty((m, length), np.int16)
    for i in range(length):
        below = np.zeros(m, np.int16)
        for j in range(length):
            if j != i:
                below += window[j] < window[i]
        digits[:, i] = np.where(np.isnan(window[i]), length, below)
    rows, inverse = np.unique(digits, axis=0, return_inverse=True)
    cache = _sparse_table(length, k)
    picks = np.empty(len(rows), np.intp)
    for r, row in enumerate(rows.tolist()):
        key = tuple(row)
        if key not in cache:
            cache[key] = kth_smallest_index([v if v < length else float("nan") for v in row], k)
        picks[r] = cache[key]
    return picks[inverse.reshape(-1)]


def _pattern_values(code: int, length: int) -> list[float]:
    """A window with the comparison pattern ``code`` (base L+1 digits; digit L is NaN)."""
    values = []
    for _ in range(length):
        code, digit = divmod(code, length + 1)
        values.append(float("nan") if digit == length else float(digit))
    return values


@cache
def _dense_table(length: int, k: int) -> np.ndarray:
    return np.full((length + 1) ** length, -1, np.int8)


@cache
def _sparse_table(length: int, k: int) -> dict[tuple[int, ...], int]:
    return {}
