"""The C library's float32 sinf/cosf/tanf, for the few angles a filter tabulates (exact C++ bits).

laser_filters calls ``sinf``/``cosf``/``tanf`` on float angles. glibc's versions are not correctly
rounded (about 1% of results differ by one ulp from the float32 rounding of the exact value, and
numpy's float32 ``np.cos`` differs more often), and a ulp moves a point across a filter threshold.
The filters only need them for a handful of angles per scan geometry, so they are called from the
platform's C math library itself; where it cannot be loaded, the double-precision result rounded
to float32 is used (equal to glibc's in about 99% of cases). Which results a libm gets right depends
on its version and platform (its error bound is not part of any interface), so no call is skipped
on a guess: a filter keeps its tables per angle_increment (``IncrementTables``) instead, and each
distinct angle costs one call the first time it is met.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
from collections import OrderedDict
from collections.abc import Callable, Hashable

import numpy as np

Function = Callable[[float], float]


def _load(library: str | None) -> dict[str, Function]:
    """sin/cos/tan as the C float functions of ``library``, or as rounded doubles where it has none."""
    functions: dict[str, Function] = {
        name: (lambda f: lambda x: float(np.float32(f(float(np.float32(x))))))(getattr(math, name))
        for name in ("sin", "cos", "tan")
    }
    if library is None:
        return functions
    try:
        loaded = ctypes.CDLL(library)
    except OSError:
        return functions
    for name in functions:
        function = getattr(loaded, name + "f", None)
        if function is not None:
            function.restype, function.argtypes = ctypes.c_float, [ctypes.c_float]
            functions[name] = function
    return functions


_FUNCTIONS = _load(ctypes.util.find_library("m") or ctypes.util.find_library("c"))


def _apply(name: str, x: np.ndarray) -> np.ndarray:
    """``name``f of every element of ``x`` (float32), one C call per distinct value (bit pattern)."""
    x = np.ascontiguousarray(x, np.float32)
    bits, inverse = np.unique(x.view(np.uint32).ravel(), return_inverse=True)
    values = np.fromiter(map(_FUNCTIONS[name], bits.view(np.float32).tolist()), np.float32, len(bits))
    return values[inverse].reshape(x.shape)


def sinf(x: np.ndarray) -> np.ndarray:
    """C ``sinf`` elementwise (meant for small tables: one call per distinct value)."""
    return _apply("sin", x)


def cosf(x: np.ndarray) -> np.ndarray:
    """C ``cosf`` elementwise (meant for small tables: one call per distinct value)."""
    return _apply("cos", x)


def tanf(x: float | np.floating) -> np.float32:
    """C ``tanf`` of one float32 value."""
    return np.float32(_FUNCTIONS["tan"](float(np.float32(x))))


class IncrementTables:
    """Rows a filter derives from a scan's angle_increment (e.g. cosf of each offset's angle), kept per increment.

    Keyed by the increment's float32 bits (and a tag, e.g. the table's width); the least recently used
    rows go once they hold more than ``max_values`` values. Scans nearly always share one increment;
    drivers that vary it (rplidar without angle compensation: one per point count) use a handful, so
    after the first batch no libm call is made.
    """

    def __init__(self, max_values: int = 1 << 20) -> None:
        self.max_values = max_values
        self._rows: OrderedDict[tuple[Hashable, int], np.ndarray] = OrderedDict()
        self._values = 0

    def __len__(self) -> int:
        return len(self._rows)

    def lookup(
        self, increment: np.ndarray, build: Callable[[np.ndarray], np.ndarray], tag: Hashable = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(table, inverse)``: a row per distinct increment, ``table[inverse]`` the scans' rows.

        ``build`` makes the rows of the increments given (a float32 array, one row each), in one call for
        all the new ones of a batch.
        """
        bits, inverse = np.unique(np.asarray(increment, np.float32).view(np.uint32), return_inverse=True)
        keys = [(tag, key) for key in bits.tolist()]
        missing = [key for key in keys if key not in self._rows]
        if missing:
            built = build(np.array([key for _, key in missing], np.uint32).view(np.float32))
            self._rows.update(zip(missing, built))
            self._values += built.size
        table = np.stack([self._rows[key] for key in keys])
        for key in keys:
            self._rows.move_to_end(key)
        while self._values > self.max_values and self._rows:
            self._values -= self._rows.popitem(last=False)[1].size
        return table, inverse.reshape(-1)
