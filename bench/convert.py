"""`make bench`'s conversion row: scanbatch filter of a ROS1 bag into a ROS 2 bag beside rosbags-convert of the
same bag into the same storage (sqlite3, rosbags-convert's default), as separate processes, median of --repeat.

scanbatch does more in that time: it also runs the chain and writes the filtered scans.
"""

from __future__ import annotations

import statistics
import sys
from collections.abc import Callable
from pathlib import Path


def bench_conversion(
    source: Path, work: Path, chain: Path, repeat: int, run: Callable[[list[str]], tuple[float, int]]
) -> dict:
    """Seconds and peak RSS of both tools converting ``source`` (a ROS1 bag) into a ROS 2 bag in sqlite3."""
    outputs = {"scanbatch": work / "converted_scanbatch", "rosbags_convert": work / "converted_rosbags"}
    commands = {
        "scanbatch": [
            sys.executable, "-m", "scanbatch", "filter", str(source), str(outputs["scanbatch"]),
            "--chain", str(chain), "--storage", "sqlite3", "--quiet", "--force",
        ],
        "rosbags_convert": [
            sys.executable, "-m", "rosbags.convert", "--src", str(source), "--dst", str(outputs["rosbags_convert"]),
        ],
    }  # fmt: skip
    times: dict[str, list[float]] = {name: [] for name in commands}
    rss = dict.fromkeys(commands, 0)
    for _ in range(repeat):
        for name, args in commands.items():
            _remove(outputs[name])
            seconds, peak = run(args)
            times[name].append(seconds)
            rss[name] = max(rss[name], peak)
    for path in outputs.values():
        _remove(path)
    median = {name: statistics.median(values) for name, values in times.items()}
    return {
        "case": "ROS1 bag -> ROS 2 bag (sqlite3)",
        "input_mb": source.stat().st_size / 1e6,
        "seconds": median,
        "peak_rss_mb": {name: value / 1e6 for name, value in rss.items()},
        "rosbags_convert_to_scanbatch": median["rosbags_convert"] / median["scanbatch"],
    }


def conversion_table(row: dict) -> str:
    s = row["seconds"]
    return "\n".join(
        [
            "| conversion | input MB | scanbatch filter s | rosbags-convert s | rosbags-convert / scanbatch "
            "| peak RSS MB |",
            "|---|---:|---:|---:|---:|---:|",
            f"| {row['case']} | {row['input_mb']:.0f} | {s['scanbatch']:.2f} | {s['rosbags_convert']:.2f} | "
            f"{row['rosbags_convert_to_scanbatch']:.1f}x | {row['peak_rss_mb']['scanbatch']:.0f} "
            f"(rosbags-convert {row['peak_rss_mb']['rosbags_convert']:.0f}) |",
        ]
    )


def _remove(path: Path) -> None:
    import shutil

    shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink(missing_ok=True)
