"""Helpers for the temporal filter tests: random scan sequences, running a chain in batches, comparing bits."""

from __future__ import annotations

import numpy as np

from scanbatch.chain.chain import FilterChain
from scanbatch.chain.config import parse_chain
from scanbatch.filters.base import FilterContext
from scanbatch.scan import ScanBatch

# Values that make ties, NaN patterns, infinities and both zeros common.
POOL = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 1.0, 1.5, 2.0, 2.0, 3.25, 0.5, -1.0], np.float32)


def random_sequence(
    rng: np.random.Generator, counts: list[tuple[int, int, int]]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Scans as (ranges, intensities): ``counts`` lists runs of (scans, beams, intensities)."""
    scans = []
    for n, beams, k in counts:
        for _ in range(n):
            pick = rng.random(beams) < 0.6
            ranges = np.where(pick, rng.choice(POOL, beams), rng.uniform(0.1, 5, beams)).astype(np.float32)
            intensities = np.where(rng.random(k) < 0.5, rng.choice(POOL, k), rng.uniform(0, 3000, k))
            scans.append((ranges, intensities.astype(np.float32)))
    return scans


def run_chain(chain_yaml: str, scans: list[tuple[np.ndarray, np.ndarray]], batch_size: int) -> list[tuple]:
    """Outputs (ranges, intensities) of a chain over ``scans``, batched as the pipeline batches them."""
    chain = FilterChain(parse_chain(chain_yaml, "chain.yaml"))
    out = []
    run: list[tuple[np.ndarray, np.ndarray]] = []

    def flush() -> None:
        if not run:
            return
        batch = ScanBatch.empty(len(run), len(run[0][0]), len(run[0][1]))
        batch.ranges[:] = [r for r, _ in run]
        batch.intensities[:] = [i for _, i in run]
        result = chain.update(batch, FilterContext())
        out.extend(zip(result.ranges, result.intensities))
        run.clear()

    for ranges, intensities in scans:
        if run and (len(run[0][0]), len(run[0][1])) != (len(ranges), len(intensities)):
            flush()
        run.append((ranges, intensities))
        if len(run) >= batch_size:
            flush()
    flush()
    return out


def same(a, b) -> bool:
    """Equal float32 arrays, bit for bit (any NaN equals any NaN)."""
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    if a.shape != b.shape:
        return False
    nan = np.isnan(a)
    return bool(np.array_equal(nan, np.isnan(b)) and np.array_equal(a[~nan].view(np.int32), b[~nan].view(np.int32)))


def oracle_run(oracle, scans: list[tuple[np.ndarray, np.ndarray]]) -> list[tuple[list[float], list[float]]]:
    return [oracle.update([float(v) for v in r], [float(v) for v in i]) for r, i in scans]


def mismatches(got: list[tuple], want: list[tuple]) -> list[str]:
    problems = []
    if len(got) != len(want):
        return [f"{len(got)} outputs, want {len(want)}"]
    for t, ((gr, gi), (wr, wi)) in enumerate(zip(got, want)):
        if not same(gr, wr):
            problems.append(f"scan {t}: ranges {np.asarray(gr).tolist()} != {wr}")
        if not same(gi, wi):
            problems.append(f"scan {t}: intensities {np.asarray(gi).tolist()} != {wi}")
    return problems
