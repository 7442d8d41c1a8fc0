"""What switching filters on and off costs (issue 16): a chain of three windowed filters against the same chain
without windows, on simulated 720-beam scans at 40 Hz in batches of 256.

  python bench/switching.py [--scans 20000] [--repeat 5]

The cost of switching is the chain's own work outside the filters' update() (evaluating windows and conditions,
cutting batches into runs, counting), per scan, minus the same for the chain without windows: the filters' own
work changes with how many scans they see, the switching's does not. Reported for windows that never switch a
filter off, for windows that switch every 10 s and every second, and with a ``when`` condition besides.
``bench/run.py`` includes the table.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import yaml

from scanbatch.chain.activity import Timeline
from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.filters.base import FilterContext
from scanbatch.scan import NS
from scanbatch.simulate import simulate_scans

RATE = 40.0
FILTERS = [
    {"name": "range", "type": "laser_filters/LaserScanRangeFilter", "params": {"lower_threshold": 0.1}},
    {"name": "intensity", "type": "laser_filters/LaserScanIntensityFilter", "params": {"lower_threshold": 5.0}},
    {"name": "sector", "type": "laser_filters/LaserScanSectorFilter", "params": {"angle_min": -0.5, "angle_max": 0.5}},
]


def _windows(seconds: float, every: float | None, phase: int) -> list[str] | None:
    """Windows on for ``every`` seconds, off for ``every`` (staggered per filter); [0, end) with ``every`` None."""
    if every is None:
        return ["0:"]
    start = phase * every / 3
    return [f"{t:.3f}:{t + every:.3f}" for t in np.arange(start, seconds + every, 2 * every)]


def _chain(seconds: float, every: float | None, windowed: bool, condition: bool) -> FilterChain:
    entries = []
    for k, entry in enumerate(FILTERS):
        entry = dict(entry)
        if windowed:
            entry["active"] = _windows(seconds, every, k)
        if condition and k == 0:
            entry["when"] = {"topic": "/docking/active", "equals": True}
        entries.append(entry)
    return FilterChain(parse_chain(yaml.safe_dump({"scan_filter_chain": entries}), "switching.yaml"))


class _Timed:
    """A filter whose update() time is added up (the chain's own work is the rest)."""

    def __init__(self, filt, clock: list[float]) -> None:
        self.filt, self.clock = filt, clock

    def __getattr__(self, name):
        return getattr(self.filt, name)

    def update(self, batch, context):
        started = time.perf_counter()
        out = self.filt.update(batch, context)
        self.clock[0] += time.perf_counter() - started
        return out


def _run(chain: FilterChain, batches, times, origin: int, timeline: Timeline | None) -> tuple[float, float]:
    """(seconds in the chain outside the filters, seconds in all) for one pass over the batches."""
    clock = [0.0]
    chain.stages = [(_Timed(filt, clock), stats) for filt, stats in chain.stages]  # type: ignore[misc]
    if chain.switched:
        chain.follow(origin, {c: timeline for c in chain.conditions()} if timeline else None)
    context = FilterContext()
    started = time.perf_counter()
    for batch, log_times in zip(batches, times, strict=True):
        chain.runs(batch, context, log_times if chain.switched else None)
    total = time.perf_counter() - started
    return total - clock[0], total


def switching_costs(scans: int = 20000, batch_size: int = 256, repeat: int = 5) -> dict:
    seconds = scans / RATE
    one = simulate_scans(batch_size, 720, rate=RATE)
    origin = 1_700_000_000 * NS
    batches, times = [], []
    for start in range(0, scans, batch_size):
        n = min(batch_size, scans - start)
        batches.append(one.select(slice(0, n)))
        times.append(origin + ((start + np.arange(n)) * (NS / RATE)).astype(np.int64))
    timeline = Timeline()
    for t in range(int(seconds) + 1):  # /docking/active toggles every 5 s, one message a second
        timeline.add(origin + t * NS, (t // 5) % 2 == 0)
    cases = {
        "no windows": (None, False, False),
        "windows, never off": (None, True, False),
        "windows, switching every 10 s": (10.0, True, False),
        "windows, switching every 1 s": (1.0, True, False),
        "windows every 10 s and a when condition": (10.0, True, True),
    }
    rows = {}
    for name, (every, windowed, condition) in cases.items():
        own, total = [], []
        for _ in range(repeat):
            chain = _chain(seconds, every, windowed, condition)
            o, t = _run(chain, batches, times, origin, timeline if condition else None)
            own.append(o / scans * 1e6)
            total.append(t / scans * 1e6)
        rows[name] = {"chain_us_per_scan": statistics.median(own), "total_us_per_scan": statistics.median(total)}
    base = rows["no windows"]["chain_us_per_scan"]
    for row in rows.values():
        row["switching_us_per_scan"] = row["chain_us_per_scan"] - base
    return {
        "scans": scans,
        "batch_size": batch_size,
        "beams": 720,
        "filters": [f["name"] for f in FILTERS],
        "rows": rows,
    }


def table(costs: dict) -> str:
    lines = [
        f"switching: {costs['scans']} scans of {costs['beams']} beams, batches of {costs['batch_size']}, "
        f"filters {', '.join(costs['filters'])}",
        "| chain | its own work µs/scan | switching µs/scan | with the filters µs/scan |",
        "|---|---:|---:|---:|",
    ]
    for name, row in costs["rows"].items():
        lines.append(
            f"| {name} | {row['chain_us_per_scan']:.3f} | {row['switching_us_per_scan']:+.3f} | "
            f"{row['total_us_per_scan']:.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scans", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    costs = switching_costs(args.scans, repeat=args.repeat)
    print(json.dumps(costs, indent=2) if args.json else table(costs))


if __name__ == "__main__":
    main()
