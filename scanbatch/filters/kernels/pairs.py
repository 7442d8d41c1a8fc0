"""Beam pairs (i, i + y) of many scans at once, on flattened blocks of scans (the neighbour filters' loop).

Working on a block of whole scans as one flat array lets every numpy call run over one long contiguous
run (about twice as fast as row by row) and keeps the temporaries in cache. A pair that crosses from one
scan into the next is computed too and then discarded (``wrapped``).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

BLOCK = 32768  # values per block: a block's float32 temporaries stay in L2


def blocks(rows: int, width: int, size: int = BLOCK) -> Iterator[slice]:
    """Slices of whole rows, about ``size`` values (rows of ``width``) each, covering ``rows`` rows.

    The one cache-blocking helper of the filters. A loop over its blocks is not a per-scan or per-beam
    loop: every iteration runs numpy over ~``size`` values at once, and the loop only exists so that a
    chain of numpy steps works on a block small enough to stay in the CPU cache between steps (a pass
    over the whole batch per step would stream it through main memory each time). Its Python overhead
    is one iteration per ~32k values.
    """
    step = max(1, size // max(width, 1))
    for first in range(0, rows, step):
        yield slice(first, min(first + step, rows))


def pair(y: int, size: int) -> tuple[slice, slice]:
    """Slices (here, there) of a flat array of ``size`` values with there = here + y (y != 0)."""
    return (slice(0, size - y), slice(y, size)) if y > 0 else (slice(-y, size), slice(0, size + y))


def wrapped(y: int, rows: int, beams: int) -> np.ndarray:
    """Indices into an array over ``here`` of ``pair(y, rows * beams)`` of the pairs that cross into another scan."""
    # y > 0: here = k, and the last y beams of every scan but the last pair with the next scan;
    # y < 0: here = k + y (k >= -y), and the first -y beams of every scan but the first pair with the previous one.
    first = np.arange(rows - 1)[:, None] * beams + (beams - y) if y > 0 else np.arange(1, rows)[:, None] * beams + y
    return (first + np.arange(abs(y))).ravel()


def per_beam(table: np.ndarray, column: int, beams: int) -> np.ndarray | np.float32:
    """Column ``column`` of a per-scan table (rows, k): a scalar when all scans agree, else one value per beam."""
    values = table[:, column]
    if np.all(values.view(np.uint32) == values[:1].view(np.uint32)):
        return values[0]
    return np.repeat(values, beams)


def window_reduce(values: np.ndarray, before: int, after: int, ufunc: np.ufunc, identity: object) -> np.ndarray:
    """out[:, j] = ufunc.reduce(values[:, j - before : j + after + 1]), the window clipped to each scan.

    ``ufunc`` must be idempotent (minimum, maximum, logical_or): windows are built by doubling, so a wide
    window costs log2(width) passes, each over one flat padded array.
    """
    rows, beams = values.shape
    width = before + after + 1
    if width == 1 or rows == 0:
        return values.copy()
    stride = before + beams + after
    padded = np.full((rows, stride), identity, values.dtype)
    padded[:, before : before + beams] = values
    run = padded.reshape(-1)  # run[i] = reduce(x[i : i + span])
    span = 1
    while 2 * span <= width:
        run = ufunc(run[:-span], run[span:])
        span *= 2
    out = np.empty(rows * stride, values.dtype)
    count = rows * stride - width + 1  # windows that start at a real beam's window start
    if span == width:
        out[:count] = run[:count]
    else:
        ufunc(run[:count], run[width - span : width - span + count], out=out[:count])
    return out.reshape(rows, stride)[:, :beams]
