"""`make bench`'s conversion row: scanbatch filter of a ROS1 bag into a ROS 2 bag beside rosbags-convert of the
same bag into the same storage (sqlite3, rosbags-convert's default), as separate processes, median of --repeat.

scanbatch does more in that time: it also runs the chain and writes the filtered scans (a second copy of every
scan). So the row also times it with an empty chain (the conversion, and the scans written twice, unchanged), and
the two steps it replaces: rosbags-convert, then scanbatch filter of the ROS 2 bag that made.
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
    empty = work / "empty_chain.yaml"
    empty.write_text("scan_filter_chain: []\n")
    converted = work / "converted_rosbags"
    outputs = {
        "scanbatch": work / "converted_scanbatch",
        "scanbatch_empty_chain": work / "converted_scanbatch_empty",
        "rosbags_convert": converted,
        "then_scanbatch": work / "converted_then_filtered",
    }

    def scanbatch(source: Path, output: Path, chain: Path) -> list[str]:
        return [
            sys.executable, "-m", "scanbatch", "filter", str(source), str(output),
            "--chain", str(chain), "--storage", "sqlite3", "--quiet", "--force",
        ]  # fmt: skip

    commands = {
        "scanbatch": scanbatch(source, outputs["scanbatch"], chain),
        "scanbatch_empty_chain": scanbatch(source, outputs["scanbatch_empty_chain"], empty),
        "rosbags_convert": [sys.executable, "-m", "rosbags.convert", "--src", str(source), "--dst", str(converted)],
        "then_scanbatch": scanbatch(converted, outputs["then_scanbatch"], chain),  # on rosbags-convert's output
    }
    times: dict[str, list[float]] = {name: [] for name in commands}
    rss = dict.fromkeys(commands, 0)
    for _ in range(repeat):
        for path in outputs.values():
            _remove(path)
        for name, args in commands.items():
            seconds, peak = run(args)
            times[name].append(seconds)
            rss[name] = max(rss[name], peak)
    for path in [*outputs.values(), empty]:
        _remove(path)
    median = {name: statistics.median(values) for name, values in times.items()}
    two_steps = median["rosbags_convert"] + median["then_scanbatch"]
    return {
        "case": "ROS1 bag -> ROS 2 bag (sqlite3)",
        "input_mb": source.stat().st_size / 1e6,
        "seconds": median,
        "peak_rss_mb": {name: value / 1e6 for name, value in rss.items()},
        "rosbags_convert_to_scanbatch": median["rosbags_convert"] / median["scanbatch"],
        "rosbags_convert_to_scanbatch_empty_chain": median["rosbags_convert"] / median["scanbatch_empty_chain"],
        "two_steps_to_scanbatch": two_steps / median["scanbatch"],
    }


def conversion_table(row: dict) -> str:
    s = row["seconds"]
    rss = row["peak_rss_mb"]
    return "\n".join(
        [
            f"| {row['case']}, {row['input_mb']:.0f} MB | s | rosbags-convert / this | peak RSS MB |",
            "|---|---:|---:|---:|",
            f"| scanbatch filter (the chain, filtered scans written) | {s['scanbatch']:.2f} | "
            f"{row['rosbags_convert_to_scanbatch']:.2f}x | {rss['scanbatch']:.0f} |",
            f"| scanbatch filter, empty chain (scans written twice) | {s['scanbatch_empty_chain']:.2f} | "
            f"{row['rosbags_convert_to_scanbatch_empty_chain']:.2f}x | {rss['scanbatch_empty_chain']:.0f} |",
            f"| rosbags-convert | {s['rosbags_convert']:.2f} | 1.00x | {rss['rosbags_convert']:.0f} |",
            f"| rosbags-convert, then scanbatch filter | {s['rosbags_convert'] + s['then_scanbatch']:.2f} | "
            f"(one pass {row['two_steps_to_scanbatch']:.2f}x faster) | {rss['then_scanbatch']:.0f} |",
        ]
    )


def _remove(path: Path) -> None:
    import shutil

    shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink(missing_ok=True)
