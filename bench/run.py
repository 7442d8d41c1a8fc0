"""`make bench`: scanbatch against the copy floor and the naive script, per format, plus per-filter cost.

  python bench/run.py [--scans 20000] [--repeat 5] [--formats mcap,rosbag1,rosbag2] [--out bench/out]

For each format it times, as separate processes in the same run (median of --repeat runs):
scanbatch filter, the copy floor (bench/baselines.py copy) and the naive script (bench/baselines.py
naive), and reports scans/s, MB/s of input, peak RSS, and the ratios. On the MCAP it times reading every
scan through the Python API against rosbags' AnyReader and against decompressing the chunks only
(bench/readers.py); on a tiny file, the start-up of ``--help``, ``check`` and ``filter``. Then it times each
filter's update() on batches of 256 scans beside the C++ timings of tests/data/parity/TIMINGS.md. The table
is printed and written to OUT/results.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

CHAIN = HERE / "chain.yaml"
TIMINGS = HERE.parent / "tests" / "data" / "parity" / "TIMINGS.md"
OUTPUT_NAMES = {"mcap": "out.mcap", "rosbag1": "out.bag", "rosbag2": "out_ros2"}

# TIMINGS.md rows and the filter (type, params) that reproduces each row's configuration.
MEDIAN3 = [{"name": "m", "type": "filters/MultiChannelMedianFilterFloat", "params": {"number_of_observations": 3}}]
MEDIAN5 = [{"name": "m", "type": "filters/MultiChannelMedianFilterFloat", "params": {"number_of_observations": 5}}]
SPECKLE = {"max_range": 2.0, "max_range_difference": 0.1, "filter_window": 2}
FILTER_ROWS = {
    "LaserScanRangeFilter": ("LaserScanRangeFilter", {"lower_threshold": 0.1, "upper_threshold": 10.0}),
    "LaserScanIntensityFilter": ("LaserScanIntensityFilter", {"lower_threshold": 500, "upper_threshold": 50000}),
    "LaserScanAngularBoundsFilter": ("LaserScanAngularBoundsFilter", {"lower_angle": -1.0, "upper_angle": 1.0}),
    "LaserScanAngularBoundsFilterInPlace": (
        "LaserScanAngularBoundsFilterInPlace",
        {"lower_angle": -1.0, "upper_angle": 1.0},
    ),
    "LaserScanSectorFilter": (
        "LaserScanSectorFilter",
        {"angle_min": -0.5, "angle_max": 0.5, "range_min": 0.1, "range_max": 3.0},
    ),
    "LaserScanSpeckleFilter (Distance, window 2)": ("LaserScanSpeckleFilter", {"filter_type": 0, **SPECKLE}),
    "LaserScanSpeckleFilter (RadiusOutlier via reconfigure, window 2)": (
        "LaserScanSpeckleFilter",
        {"filter_type": 1, **SPECKLE},
    ),
    "ScanShadowsFilter (window 1, neighbors 1)": (
        "ScanShadowsFilter",
        {"min_angle": 10, "max_angle": 170, "window": 1, "neighbors": 1},
    ),
    "ScanShadowsFilter (window 3, neighbors 5)": (
        "ScanShadowsFilter",
        {"min_angle": 10, "max_angle": 170, "window": 3, "neighbors": 5},
    ),
    "InterpolationFilter": ("InterpolationFilter", {}),
    "LaserScanMaskFilter (10 idx)": (
        "LaserScanMaskFilter",
        {"masks": {"laser": [1, 5, 9, 40, 41, 42, 100, 200, 300, 400]}},
    ),
    "LaserArrayFilter (median 3, ranges+intensities)": (
        "LaserArrayFilter",
        {"range_filter_chain": MEDIAN3, "intensity_filter_chain": MEDIAN3},
    ),
    "LaserMedianFilter (median 5)": ("LaserMedianFilter", {"internal_filter": MEDIAN5}),
    "ScanBlobFilter": ("ScanBlobFilter", {"max_radius": 0.25, "min_points": 6}),
    "LaserScanBoxFilter (static tf)": (
        "LaserScanBoxFilter",
        {
            "box_frame": "base_link",
            "min_x": -0.5,
            "max_x": 0.5,
            "min_y": -0.5,
            "max_y": 0.5,
            "min_z": -1.0,
            "max_z": 1.0,
        },
    ),
    "LaserScanPolygonFilter (static tf, 4 pts)": (
        "LaserScanPolygonFilter",
        {"polygon_frame": "base_link", "polygon": [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]},
    ),
    "StaticLaserScanPolygonFilter (static tf, 4 pts)": (
        "StaticLaserScanPolygonFilter",
        {"polygon_frame": "base_link", "polygon": [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]},
    ),
    "LaserScanFootprintFilter (static tf)": ("LaserScanFootprintFilter", {"inscribed_radius": 0.4}),
}


def _run(args: list[str]) -> tuple[float, int]:
    """Wall seconds and peak RSS (bytes) of one child process."""
    started = time.perf_counter()
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - started
    stderr = process.stderr.read().decode() if process.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"benchmark step failed: {' '.join(args)}\n{stderr}")
    return seconds, usage.ru_maxrss * 1024


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*")) if path.is_dir() else path.stat().st_size


def _remove(path: Path) -> None:
    import shutil

    shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink(missing_ok=True)


def bench_format(fmt: str, source: Path, work: Path, chain: Path, repeat: int, scans: int) -> dict:
    out = work / OUTPUT_NAMES[fmt]
    commands = {
        "scanbatch": [
            sys.executable,
            "-m",
            "scanbatch",
            "filter",
            str(source),
            str(out),
            "--chain",
            str(chain),
            "--quiet",
            "--force",
            *(["--storage", "sqlite3"] if fmt == "rosbag2" else []),  # as the copy floor writes it
        ],
        "copy_floor": [sys.executable, str(HERE / "baselines.py"), "copy", fmt, str(source), str(out)],
        "naive": [sys.executable, str(HERE / "baselines.py"), "naive", fmt, str(source), str(out), str(chain)],
    }
    times: dict[str, list[float]] = {name: [] for name in commands}
    rss: dict[str, int] = dict.fromkeys(commands, 0)
    for k in range(repeat):
        for name, args in commands.items():
            if name == "naive" and k >= max(1, repeat // 3):
                continue  # the naive script is slow and steady: fewer runs of it
            _remove(out)
            seconds, peak = _run(args)
            times[name].append(seconds)
            rss[name] = max(rss[name], peak)
    _remove(out)
    median = {name: statistics.median(values) for name, values in times.items()}
    size = _size(source)
    return {
        "format": fmt,
        "input_mb": size / 1e6,
        "scans": 2 * scans,
        "seconds": median,
        "runs": {name: len(values) for name, values in times.items()},
        "scans_per_s": 2 * scans / median["scanbatch"],
        "input_mb_per_s": size / 1e6 / median["scanbatch"],
        "peak_rss_mb": {name: value / 1e6 for name, value in rss.items()},
        "ratio_to_copy_floor": median["scanbatch"] / median["copy_floor"],
        "naive_to_scanbatch": median["naive"] / median["scanbatch"],
        "naive_to_copy_floor": median["naive"] / median["copy_floor"],
    }


def _seconds(args: list[str]) -> float:
    return _run(args)[0]


def _scanbatch_command() -> list[str]:
    """The console script beside this Python (as users run it), else ``python -m scanbatch``."""
    script = Path(sys.executable).with_name("scanbatch")
    return [str(script)] if script.exists() else [sys.executable, "-m", "scanbatch"]


def bench_startup(tiny: Path, work: Path, chain: Path, repeat: int) -> dict:
    """Whole-process seconds (median of ``repeat`` runs) of commands that do almost nothing: start-up cost."""
    scanbatch = _scanbatch_command()
    commands = {
        "python -c pass": [sys.executable, "-c", "pass"],
        "scanbatch --help": [*scanbatch, "--help"],
        "scanbatch check": [*scanbatch, "check", str(chain)],
        "scanbatch filter (tiny file)": [*scanbatch, "filter", str(tiny), str(work / "tiny.mcap"), "-qfc", str(chain)],
    }
    medians = {name: statistics.median(_seconds(args) for _ in range(repeat)) for name, args in commands.items()}
    _remove(work / "tiny.mcap")
    return {"runs": repeat, "seconds": medians, "tiny_input_bytes": tiny.stat().st_size}


def bench_api_read(source: Path, repeat: int) -> dict:
    """Every scan of the MCAP read three ways, each in its own process, timed once its imports are done
    (bench/readers.py): scanbatch's API as batches, rosbags' AnyReader + deserialize, decompressing only."""
    readers = HERE / "readers.py"
    runs: dict[str, list[float]] = {"scanbatch": [], "rosbags": [], "decompress": []}
    for k in range(repeat):
        for name in runs:
            if name == "rosbags" and k >= max(1, repeat // 2):
                continue  # slow and steady
            done = subprocess.run([sys.executable, str(readers), name, str(source)], check=True, capture_output=True)
            runs[name].append(json.loads(done.stdout)["seconds"])
    median = {name: statistics.median(values) for name, values in runs.items()}
    return {
        "seconds": median,
        "runs": {name: len(values) for name, values in runs.items()},
        "rosbags_to_scanbatch": median["rosbags"] / median["scanbatch"],
        "scanbatch_to_decompress": median["scanbatch"] / median["decompress"],
    }


def cpp_timings() -> dict[str, tuple[float, float]]:
    if not TIMINGS.exists():
        return {}
    rows = {}
    for line in TIMINGS.read_text().splitlines():
        if m := re.match(r"\|\s*([^|]+?)\s*\|\s*([\d.]+)\s*\|\s*([\d.]+)\s*\|", line):
            rows[m.group(1)] = (float(m.group(2)), float(m.group(3)))
    return rows


def filter_costs(batch_size: int = 256, rounds: int = 20) -> list[dict]:
    """µs per scan of each filter's update() on batches of simulated scans, beside the C++ timings."""
    import math

    import yaml

    from scanbatch.chain.chain import FilterChain
    from scanbatch.chain.config import parse_chain
    from scanbatch.errors import ScanbatchError
    from scanbatch.simulate import simulate_scans

    batches = {720: simulate_scans(batch_size, 720), 1081: simulate_scans(batch_size, 1081, fov=math.radians(270))}
    cpp = cpp_timings()
    rows = []
    for row, spec in FILTER_ROWS.items():
        result = {"filter": row, "cpp_us": dict(zip((720, 1081), cpp.get(row, (None, None)), strict=True))}
        for beams, batch in batches.items():
            kind, params = spec
            text = yaml.safe_dump(
                {"scan_filter_chain": [{"name": "f", "type": f"laser_filters/{kind}", "params": params}]}
            )
            try:
                ((filt, _),) = FilterChain(parse_chain(text, row)).stages
            except ScanbatchError:
                result[beams] = None  # filter not available in this build
                continue
            context = _static_tf_context()
            filt.update(batch, context)
            best = math.inf
            for _ in range(3):
                started = time.perf_counter()
                for _ in range(rounds):
                    filt.update(batch, context)
                best = min(best, (time.perf_counter() - started) / rounds / batch_size * 1e6)
            result[beams] = best
        rows.append(result)
    return rows


def _static_tf_context():
    """base_link -> laser as a static transform, as the C++ timings injected one into each filter's listener."""
    from scanbatch.filters.base import FilterContext
    from scanbatch.tf.buffer import TransformBuffer, static_transform

    buffer = TransformBuffer()
    buffer.add([static_transform("base_link", "laser", 0.2, 0.0, 0.3, 0.0, 0.0, 0.0)], static=True)
    return FilterContext(tf=buffer)


def _extra_table(startup: dict | None, api: dict | None) -> str:
    lines = []
    if api:
        s = api["seconds"]
        lines += [
            "",
            "| read every scan of the MCAP | s | |",
            "|---|---:|---|",
            f"| scanbatch API (Recording.batches) | {s['scanbatch']:.2f} | |",
            f"| rosbags AnyReader + deserialize | {s['rosbags']:.2f} | {api['rosbags_to_scanbatch']:.1f}x the API's |",
            f"| decompressing the chunks only | {s['decompress']:.2f} | "
            f"API {api['scanbatch_to_decompress']:.2f}x this |",
        ]
    if startup:
        lines += ["", f"| start-up (median of {startup['runs']}, whole processes) | s |", "|---|---:|"]
        lines += [f"| {name} | {value:.3f} |" for name, value in startup["seconds"].items()]
    return "\n".join(lines)


def _table(results: list[dict], costs: list[dict]) -> str:
    columns = [
        "format",
        "input MB",
        "scans/s",
        "MB/s",
        "scanbatch s",
        "copy floor s",
        "naive s",
        "vs copy floor",
        "naive / scanbatch",
        "peak RSS MB",
    ]
    lines = ["| " + " | ".join(columns) + " |", "|---" + "|---:" * (len(columns) - 1) + "|"]
    for r in results:
        s = r["seconds"]
        lines.append(
            f"| {r['format']} | {r['input_mb']:.0f} | {r['scans_per_s']:,.0f} | {r['input_mb_per_s']:.0f} | "
            f"{s['scanbatch']:.2f} | {s['copy_floor']:.2f} | {s['naive']:.2f} | {r['ratio_to_copy_floor']:.2f}x | "
            f"{r['naive_to_scanbatch']:.1f}x | {r['peak_rss_mb']['scanbatch']:.0f} |"
        )
    lines += ["", "| filter | 720 beams µs/scan | C++ | 1081 beams µs/scan | C++ |", "|---|---:|---:|---:|---:|"]
    for c in costs:
        cell = lambda v: "n/a" if v is None else f"{v:.2f}"  # noqa: E731
        lines.append(
            f"| {c['filter']} | {cell(c[720])} | {cell(c['cpp_us'][720])} | {cell(c[1081])} | "
            f"{cell(c['cpp_us'][1081])} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scans", type=int, default=20000, help="scans per lidar (two lidars)")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--formats", default="mcap,rosbag1,rosbag2")
    parser.add_argument("--chain", type=Path, default=CHAIN)
    parser.add_argument("--out", type=Path, default=HERE / "out", help="recordings and results.json")
    parser.add_argument(
        "--scratch",
        type=Path,
        help="where outputs are written (default --out; e.g. /dev/shm to take a noisy disk out of the ratios)",
    )
    parser.add_argument("--skip-formats", action="store_true", help="no format runs (nor the API's reading)")
    parser.add_argument("--skip-startup", action="store_true", help="no start-up timings")
    args = parser.parse_args()
    formats = args.formats.split(",")
    results = []
    api = startup = None
    if not args.skip_formats:
        started = time.perf_counter()
        # In a child process: the forked children's peak RSS would otherwise include this process's.
        listing = subprocess.run(
            [
                sys.executable,
                str(HERE / "generate.py"),
                "--scans",
                str(args.scans),
                "--formats",
                args.formats,
                "--out",
                str(args.out / "data"),
            ],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        sources = dict(line.split("\t") for line in listing.splitlines())
        sources = {fmt: Path(path) for fmt, path in sources.items()}
        print(f"recordings ready in {time.perf_counter() - started:.0f} s", file=sys.stderr)
        for fmt in formats:
            scratch = args.scratch or args.out
            results.append(bench_format(fmt, sources[fmt], scratch, args.chain, args.repeat, args.scans))
            print(json.dumps(results[-1]), file=sys.stderr)
        if "mcap" in sources:
            api = bench_api_read(sources["mcap"], args.repeat)
            print(json.dumps(api), file=sys.stderr)
    if not args.skip_startup:
        generate = [sys.executable, str(HERE / "generate.py"), "--scans", "20", "--formats", "mcap"]
        tiny = (
            subprocess.run(
                [*generate, "--out", str(args.out / "data")],
                check=True,
                capture_output=True,
                text=True,
            )
            .stdout.split("\t")[1]
            .strip()
        )
        startup = bench_startup(Path(tiny), args.scratch or args.out, args.chain, max(7, args.repeat))
        print(json.dumps(startup), file=sys.stderr)
    costs = filter_costs()
    machine = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "processor": _cpu_name(),
        "system": platform.platform(),
    }
    report = {
        "machine": machine,
        "scans_per_lidar": args.scans,
        "scratch": str(args.scratch or args.out),
        "repeat": args.repeat,
        "chain": args.chain.read_text(),
        "formats": results,
        "api_read": api,
        "startup": startup,
        "filters": costs,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(report, indent=2))
    print(f"machine: {machine}")
    print(_table(results, costs))
    print(_extra_table(startup, api))


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


if __name__ == "__main__":
    main()
