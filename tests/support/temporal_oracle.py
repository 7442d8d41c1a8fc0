"""Plain-Python transcriptions of the C++ temporal filters, scan by scan, beam by beam: the tests' oracle.

ros/filters (noetic-devel): RealtimeCircularBuffer, kth_smallest/median, MultiChannelMedianFilter<float>,
MultiChannelMeanFilter<float>, MultiChannelFilterChain<float>::update; laser_filters: LaserArrayFilter
and LaserMedianFilter::update. Values are Python floats holding float32 values; float arithmetic goes
through numpy float32 scalars, so it rounds as the C++ float code does.
"""

from __future__ import annotations

import numpy as np


class CircularBuffer:
    """RealtimeCircularBuffer over a boost::circular_buffer pre-filled with ``capacity`` defaults."""

    def __init__(self, capacity: int, default) -> None:
        self.cb = [default] * capacity
        self.capacity = capacity
        self.counter = 0

    def push_back(self, item) -> None:
        if self.capacity == 0:
            return
        if self.counter < len(self.cb):
            self.cb[self.counter] = item
        else:  # full: the front element is overwritten, the new one goes to the back
            self.cb.pop(0)
            self.cb.append(item)
        self.counter += 1

    def size(self) -> int:
        return min(self.counter, len(self.cb))

    def __getitem__(self, index: int):
        return self.cb[index]


def kth_smallest(a: list[float], n: int, k: int) -> float:
    """N. Wirth's selection as in ros/filters median.hpp (it permutes ``a``)."""
    lo, hi = 0, n - 1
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
                i += 1
                j -= 1
            if not i <= j:
                break
        if j < k:
            lo = i
        if k < i:
            hi = j
    return a[k]


def median(a: list[float], n: int) -> float:
    return kth_smallest(a, n, n // 2 if n & 1 else n // 2 - 1)


class MedianFilter:
    def __init__(self, channels: int, observations: int) -> None:
        self.channels = channels
        self.storage = CircularBuffer(observations, [0.0] * channels)

    def update(self, data_in: list[float]) -> tuple[bool, list[float] | None]:
        if len(data_in) != self.channels:
            return False, None
        self.storage.push_back(list(data_in))
        length = self.storage.size()
        out = []
        for i in range(self.channels):
            temp = [self.storage[row][i] for row in range(length)]
            out.append(median(temp, length))
        return True, out


class MeanFilter:
    def __init__(self, channels: int, observations: int) -> None:
        self.channels = channels
        self.storage = CircularBuffer(observations, [0.0] * channels)

    def update(self, data_in: list[float]) -> tuple[bool, list[float] | None]:
        if len(data_in) != self.channels:
            return False, None
        self.storage.push_back(list(data_in))
        length = self.storage.size()
        out = []
        for i in range(self.channels):
            total = np.float32(0)
            with np.errstate(invalid="ignore"):  # inf + -inf
                for row in range(length):
                    total = np.float32(total + np.float32(self.storage[row][i]))
            out.append(float(np.float32(total / np.float32(length))))
        return True, out


KINDS = {"MultiChannelMedianFilterFloat": MedianFilter, "MultiChannelMeanFilterFloat": MeanFilter}


class Chain:
    """MultiChannelFilterChain<float>: ``config`` is [(type name without prefix, number_of_observations)]."""

    def __init__(self, channels: int, config: list[tuple[str, int]]) -> None:
        self.filters = [KINDS[kind](channels, n) for kind, n in config]

    def update(self, data_in: list[float], data_out: list[float]) -> list[float]:
        """The new contents of data_out (unchanged where the chain fails, as the C++ leaves it)."""
        if not self.filters:
            return list(data_in)
        data = data_in
        for f in self.filters:
            ok, data = f.update(data)
            if not ok:
                return data_out
        return data


class ArrayFilter:
    """LaserArrayFilter (and LaserMedianFilter, whose chains share one config): ``None`` = no such chain.

    Where the C++ dereferences a missing chain (a crash), this passes the field through.
    """

    def __init__(self, range_config, intensity_config) -> None:
        self.range_config, self.intensity_config = range_config, intensity_config
        self.num_ranges = 1
        self.configure()

    def configure(self) -> None:
        make = lambda config: Chain(self.num_ranges, config) if config is not None else None  # noqa: E731
        self.range_chain, self.intensity_chain = make(self.range_config), make(self.intensity_config)

    def update(self, ranges: list[float], intensities: list[float]) -> tuple[list[float], list[float]]:
        if len(ranges) != self.num_ranges:
            self.num_ranges = len(ranges)
            self.configure()
        out_ranges, out_intensities = list(ranges), list(intensities)
        if self.range_chain is not None:
            out_ranges = self.range_chain.update(ranges, out_ranges)
        if self.intensity_chain is not None:
            out_intensities = self.intensity_chain.update(intensities, out_intensities)
        return out_ranges, out_intensities
