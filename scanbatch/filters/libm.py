"""The C library's float32 sinf/cosf/tanf, for the few angles a filter tabulates (exact C++ bits).

laser_filters calls ``sinf``/``cosf``/``tanf`` on float angles. glibc's versions are not correctly
rounded (about 1% of results differ by one ulp from the float32 rounding of the exact value, and
numpy's float32 ``np.cos`` differs more often), and a ulp moves a point across a filter threshold.
The filters only need them for a handful of angles per scan geometry, so they are called from the
platform's C math library itself; where it cannot be loaded, the double-precision result rounded
to float32 is used (equal to glibc's in about 99% of cases).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
from collections.abc import Callable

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
    function = _FUNCTIONS[name]
    values = np.array([function(float(v)) for v in bits.view(np.float32)], np.float32)
    return values[inverse].reshape(x.shape)


def sinf(x: np.ndarray) -> np.ndarray:
    """C ``sinf`` elementwise (meant for small tables: one call per distinct value)."""
    return _apply("sin", x)


def cosf(x: np.ndarray) -> np.ndarray:
    """C ``cosf`` elementwise (meant for small tables: one call per distinct value)."""
    return _apply("cos", x)


def tanf(x: float) -> np.float32:
    """C ``tanf`` of one float32 value."""
    return np.float32(_FUNCTIONS["tan"](float(np.float32(x))))
