"""The value ros/filters' median picks from each of many small windows, exactly, NaN and -0.0 included.

ros/filters' median filters call ``kth_smallest`` (N. Wirth's selection, N. Devillard's code) on each
beam's window in buffer order, with ``k = (L - 1) // 2`` (the lower median for even L). Without NaN it
returns the k-th smallest value, which a pruned min/max sorting network computes for every lane at
once. NaN compares false with everything, so with a NaN in the window the result depends on where the
values sit; and -0.0 == 0.0, so which zero comes back depends on it too. Those lanes run
``kth_smallest`` itself, in lockstep over all of them (``kth_smallest_lanes``); short windows look the
result up by the window's comparison pattern instead, in a fixed-size table filled the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np

from scanbatch.filters.kernels.pairs import blocks

_DENSE_TABLE_MAX = 1 << 22  # windows with (L+1)^L patterns up to this (L <= 7) look the result up in a table
_NETWORK_MAX = 32  # windows up to this length use a sorting network, longer ones np.partition
_LOCKSTEP_BLOCK = 1 << 17  # window values per block of kth_smallest_lanes (fastest near 16k lanes of 9)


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
        result = np.ascontiguousarray(np.partition(stacked, k, axis=-1)[..., k])  # reshape(-1) below: a view
        special = np.isnan(stacked).any(axis=-1)
    zero = result == 0
    if zero.any():
        special |= zero & _mixed_zeros(wires, zero)
    if special.any():
        lanes = np.flatnonzero(special)
        window = np.stack([w.reshape(-1)[lanes] for w in wires])  # (L, m): one row per window element
        result.reshape(-1)[lanes] = _special_lanes(window, k)
    return result


def _special_lanes(window: np.ndarray, k: int) -> np.ndarray:
    """What ``kth_smallest`` returns for each column of ``window`` (L, m), by table or in lockstep."""
    length, m = window.shape
    if (length + 1) ** length <= _DENSE_TABLE_MAX:
        return window[_pattern_choice(window, k), np.arange(m)]
    out = np.empty(m, window.dtype)
    nan = np.isnan(window).all(axis=0)  # no return beam after beam: common, and needs no selection
    if nan.any():
        out[nan] = window[_all_nan_choice(length, k), nan]
    rest = np.flatnonzero(~nan)
    for part in blocks(len(rest), length, _LOCKSTEP_BLOCK):
        lanes = rest[part]
        out[lanes] = kth_smallest_lanes(window[:, lanes], k)
    return out


@cache
def _all_nan_choice(length: int, k: int) -> int:
    return kth_smallest_index([float("nan")] * length, k)


def kth_smallest_lanes(window: np.ndarray, k: int) -> np.ndarray:
    """The value ``kth_smallest`` returns from every column of ``window`` (L, m), bit for bit."""
    return _lockstep(window, k, False)[0]


def kth_smallest_rows(window: np.ndarray, k: int) -> np.ndarray:
    """The row (0..L-1) of the element ``kth_smallest`` returns from every column of ``window`` (L, m)."""
    origin = _lockstep(window, k, True)[1]
    assert origin is not None
    return origin


def _lockstep(window: np.ndarray, k: int, track: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """``kth_smallest`` run on every column of ``window`` at once: the values, and (``track``) their rows.

    The C++ steps, each applied with numpy to every lane that takes it: the i and j scans, the swap
    and the narrowing of [lo, hi]. A lane leaves each loop when the C++ would, so the work is that of
    the C++ summed over the lanes, and the Python loops run at most about L times each (the C++'s
    bound for one window), never once per lane. Values are compared as float32, as the C++ compares
    floats, and moved, not recomputed, so the result is the C++'s bit for bit (-0.0, NaN payloads).
    """
    length, m = window.shape
    flat = np.ascontiguousarray(window.T).reshape(-1)  # lane-major: one lane's window is contiguous
    origin = np.tile(np.arange(length, dtype=np.intp), m) if track else None  # which row each value came from
    kp = np.arange(m, dtype=np.intp) * length + k  # positions are flat indices into lane-major order
    lo = kp - k
    hi = lo + (length - 1)
    active = np.flatnonzero(lo < hi)
    while active.size:  # while (l < m): one partition of every active lane
        kk = kp[active]
        x = flat[kk]
        lo_a, hi_a = lo[active], hi[active]
        i_out, j_out = lo_a.copy(), hi_a.copy()  # each lane's i and j when its do-while ends
        lane = np.arange(active.size)  # lanes (into active) still in the do-while
        i, j = lo_a.copy(), hi_a.copy()
        while lane.size:
            _scan(flat, i, x, +1)  # while (a[i] < x) i++
            _scan(flat, j, x, -1)  # while (x < a[j]) j--
            keep = i <= j  # if (i <= j) swap, i++, j--; then while (i <= j)
            if not keep.all():
                i_out[lane[~keep]], j_out[lane[~keep]] = i[~keep], j[~keep]
                lane, i, j, x = lane[keep], i[keep], j[keep], x[keep]
            flat[i], flat[j] = flat[j], flat[i]
            if origin is not None:
                origin[i], origin[j] = origin[j], origin[i]
            i += 1
            j -= 1
            keep = i <= j
            if not keep.all():
                i_out[lane[~keep]], j_out[lane[~keep]] = i[~keep], j[~keep]
                lane, i, j, x = lane[keep], i[keep], j[keep], x[keep]
        lo_a = np.where(j_out < kk, i_out, lo_a)  # if (j < k) l = i
        hi_a = np.where(kk < i_out, j_out, hi_a)  # if (k < i) m = j
        lo[active], hi[active] = lo_a, hi_a
        active = active[lo_a < hi_a]
    return flat[kp], None if origin is None else origin[kp]


def _scan(flat: np.ndarray, pos: np.ndarray, x: np.ndarray, step: int) -> None:
    """Move each ``pos`` by ``step`` while ``flat[pos] < x`` (step +1) or ``x < flat[pos]`` (step -1)."""
    go = flat[pos] < x if step > 0 else x < flat[pos]
    moving = np.flatnonzero(go)
    while moving.size:  # a lane moves at most L - 1 times: the C++ stops at x itself or a swapped value
        pos[moving] += step
        at = flat[pos[moving]]
        moving = moving[at < x[moving] if step > 0 else x[moving] < at]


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
    shape = result.shape
    for part in blocks(shape[0], int(np.prod(shape[1:]))):  # a block stays in the CPU cache through the network
        network_select([w[part] for w in wires], k, out=result[part], pool=pool)
    return result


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

    w: list[np.ndarray | None] = list(wires)  # None: a wire the selection no longer needs
    owned = [False] * len(w)
    for i, j, want_min, want_max in selection_network(len(wires), k):
        a, b = w[i], w[j]
        assert a is not None and b is not None  # the pruned network compares only wires it still needs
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
        kept, dropped = (a, b) if want_min else (b, a)
        target = kept if owned[keep] else dropped if owned[drop] else buffer()
        (np.minimum if want_min else np.maximum)(a, b, out=target)
        if owned[drop] and target is not dropped:
            spare.append(dropped)
        w[keep], w[drop] = target, None
        owned[keep], owned[drop] = True, False
    result = w[k]
    assert result is not None  # the network's output wire
    np.copyto(out, result)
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
    exactly when neither is NaN and a's digit is below b's, so the digits decide what the C++ does. The
    table has one entry per pattern, (L+1)^L of them (at most 2M bytes): it never grows, and a pattern
    met for the first time is resolved in lockstep with every other new one of the call.
    """
    length, m = window.shape
    base = length + 1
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
        new, first = np.unique(codes[missing], return_index=True)
        table[new] = kth_smallest_rows(window[:, np.flatnonzero(missing)[first]], k)
        chosen = table[codes]
    return chosen.astype(np.intp)


@cache
def _dense_table(length: int, k: int) -> np.ndarray:
    return np.full((length + 1) ** length, -1, np.int8)
