"""`make bench`, the fleet rows: many recordings in one `scanbatch filter INPUT... OUTDIR` run.

  python bench/fleet.py [--scans 1000] [--recordings 16] [--tiny 100] [--repeat 3] [--out bench/out]

- 16 recordings of 2,000 scans each (two lidars, --scans per lidar; MCAP, ROS1 bags and ROS 2 bags mixed):
  the fleet with ``--jobs 1``, ``--jobs 2`` and on a Dask cluster of 2 local single-threaded workers (``dask
  scheduler`` and ``dask worker`` started here on 127.0.0.1), each timed as a whole process (median of
  --repeat), with the peak RSS of the workers (each recording's ``peak_rss_mb`` in ``--json``).
- 100 tiny recordings (20 scans each): one fleet run against a shell loop of one ``scanbatch filter IN OUT``
  per file, and the marginal cost of a recording in a fleet run ((T(100) - T(1)) / 99 with ``--jobs 1``).

The table is printed and written to OUT/fleet.json.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from generate import generate  # noqa: E402

CHAIN = HERE / "chain.yaml"
FORMATS = ("mcap", "rosbag1", "rosbag2")


def _scanbatch() -> list[str]:
    script = Path(sys.executable).with_name("scanbatch")
    return [str(script)] if script.exists() else [sys.executable, "-m", "scanbatch"]


def _timed(args: list[str]) -> tuple[float, str]:
    started = time.perf_counter()
    done = subprocess.run(args, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"benchmark step failed: {' '.join(args)}\n{done.stderr}")
    return seconds, done.stdout


def _fresh(path: Path) -> Path:
    shutil.rmtree(path, ignore_errors=True)
    return path


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def fleet_data(out: Path, scans: int, count: int) -> Path:
    """``count`` recordings, the formats in turn, in two folders (copies of one recording per format)."""
    sources = generate(out / "data", scans, list(FORMATS))
    folder = out / "fleet" / f"{count}x{2 * scans}"
    if (folder / ".done").exists():
        return folder
    _fresh(folder)
    for k in range(count):
        fmt = FORMATS[k % len(FORMATS)]
        source = sources[fmt]
        target = folder / f"site{k % 2}" / (f"rec{k:02d}{source.suffix}" if source.is_file() else f"rec{k:02d}")
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(source, target) if source.is_dir() else shutil.copy(source, target)
    (folder / ".done").touch()
    return folder


def tiny_data(out: Path, count: int) -> Path:
    source = generate(out / "data", 10, ["mcap"])["mcap"]  # 20 scans: two lidars
    folder = out / "fleet" / f"{count}tiny"
    if not (folder / ".done").exists():
        _fresh(folder).mkdir(parents=True)
        for k in range(count):
            shutil.copy(source, folder / f"tiny{k:03d}.mcap")
        (folder / ".done").touch()
    return folder


def run_fleet(inputs: list[Path] | Path, outdir: Path, *options: str) -> tuple[float, dict]:
    names = [str(p) for p in (inputs if isinstance(inputs, list) else [inputs])]
    command = [*_scanbatch(), "filter", *names, str(_fresh(outdir)), "-c", str(CHAIN), "--json", *options]
    seconds, stdout = _timed(command)
    return seconds, json.loads(stdout)


def median_run(repeat: int, inputs: Path, outdir: Path, *options: str) -> dict:
    runs = [run_fleet(inputs, outdir, *options) for _ in range(repeat)]
    seconds = statistics.median(s for s, _ in runs)
    rss = max((r["peak_rss_mb"] or 0) for _, doc in runs for r in doc["recordings"])
    return {"seconds": seconds, "runs": repeat, "worker_peak_rss_mb": rss}


class Cluster:
    """A Dask scheduler and two single-threaded workers on 127.0.0.1, as processes."""

    def __init__(self, folder: Path) -> None:
        dask = str(Path(sys.executable).with_name("dask"))
        address_file = _fresh(folder) / "scheduler.json"
        folder.mkdir(parents=True)
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
        common = ["--no-dashboard"]
        self.processes = [
            subprocess.Popen(
                [dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--scheduler-file", address_file, *common],
                **quiet,
            )
        ]
        deadline = time.monotonic() + 60
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        for k in range(2):
            worker = [dask, "worker", "--scheduler-file", address_file, "--nthreads", "1", "--name", f"w{k}", *common]
            self.processes.append(subprocess.Popen(worker, **quiet))
        self.address = json.loads(address_file.read_text())["address"]
        from distributed import Client

        with Client(self.address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)

    def close(self) -> None:
        for group in (self.processes[1:], self.processes[:1]):
            for process in group:
                process.terminate()
            for process in group:
                try:
                    process.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()


def bench_fleet(out: Path, scratch: Path, scans: int, count: int, repeat: int, dask: bool) -> dict:
    data = fleet_data(out, scans, count)
    size = _size(data)
    result: dict = {"recordings": count, "scans_each": 2 * scans, "input_mb": size / 1e6}
    run_fleet(data, scratch / "warm", "-j", "2")  # the page cache warm for every row alike
    for jobs in ("1", "2"):
        result[f"jobs{jobs}"] = median_run(repeat, data, scratch / f"out_j{jobs}", "-j", jobs)
    if dask:
        cluster = Cluster(scratch / "dask")
        try:
            run_fleet(data, scratch / "warm", "--scheduler", cluster.address)  # the workers import scanbatch once
            result["dask2"] = median_run(repeat, data, scratch / "out_dask", "--scheduler", cluster.address)
        finally:
            cluster.close()
    for name in ("jobs1", "jobs2", "dask2"):
        if name in result:
            row = result[name]
            row["recordings_per_s"] = count / row["seconds"]
            row["scans_per_s"] = count * 2 * scans / row["seconds"]
            row["input_mb_per_s"] = size / 1e6 / row["seconds"]
    result["jobs2_speedup"] = result["jobs1"]["seconds"] / result["jobs2"]["seconds"]
    if "dask2" in result:
        result["dask2_to_jobs2"] = result["dask2"]["seconds"] / result["jobs2"]["seconds"]
    for name in ("warm", "out_j1", "out_j2", "out_dask", "dask"):
        _fresh(scratch / name)
    return result


def bench_tiny(out: Path, scratch: Path, count: int, repeat: int) -> dict:
    data = tiny_data(out, count)
    files = sorted(data.glob("*.mcap"))
    fleet = statistics.median(run_fleet(data, scratch / "tiny_fleet", "-j", "2")[0] for _ in range(repeat))
    one = statistics.median(run_fleet([files[0]], scratch / "tiny_one", "-j", "1")[0] for _ in range(repeat))
    many = statistics.median(run_fleet(data, scratch / "tiny_fleet", "-j", "1")[0] for _ in range(repeat))
    loop_out = _fresh(scratch / "tiny_loop")
    loop_out.mkdir(parents=True)
    script = 'for f in "$@"; do "$SCANBATCH" filter "$f" "$OUT/$(basename "$f")" -qc "$CHAIN" || exit 1; done'
    env = {**os.environ, "SCANBATCH": _scanbatch()[0], "OUT": str(loop_out), "CHAIN": str(CHAIN)}
    if len(_scanbatch()) > 1:
        raise SystemExit("the shell loop needs the scanbatch console script beside this Python")
    started = time.perf_counter()
    subprocess.run(["sh", "-c", script, "loop", *map(str, files)], check=True, env=env)
    loop = time.perf_counter() - started
    for name in ("tiny_fleet", "tiny_one", "tiny_loop"):
        _fresh(scratch / name)
    return {
        "recordings": count,
        "fleet_jobs2_seconds": fleet,
        "fleet_jobs1_seconds": many,
        "one_recording_fleet_seconds": one,
        "shell_loop_seconds": loop,
        "fleet_to_loop": fleet / loop,
        "marginal_ms_per_recording": 1000 * (many - one) / (count - 1),
    }


def table(fleet: dict, tiny: dict) -> str:
    lines = [
        f"fleet: {fleet['recordings']} recordings x {fleet['scans_each']} scans, {fleet['input_mb']:.0f} MB, "
        "mixed formats",
        "| run | s | recordings/s | scans/s | MB/s | worker peak RSS MB |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, label in (("jobs1", "--jobs 1"), ("jobs2", "--jobs 2"), ("dask2", "Dask, 2 local workers")):
        if name in fleet:
            r = fleet[name]
            lines.append(
                f"| {label} | {r['seconds']:.2f} | {r['recordings_per_s']:.1f} | {r['scans_per_s']:,.0f} | "
                f"{r['input_mb_per_s']:.1f} | {r['worker_peak_rss_mb']:.0f} |"
            )
    lines.append(f"--jobs 2 / --jobs 1 throughput: {fleet['jobs2_speedup']:.2f}x")
    if "dask2_to_jobs2" in fleet:
        lines.append(f"Dask (2 workers) / --jobs 2 time: {fleet['dask2_to_jobs2']:.2f}x")
    lines += [
        f"tiny: {tiny['recordings']} recordings of 20 scans",
        f"  one fleet run (--jobs 2): {tiny['fleet_jobs2_seconds']:.2f} s; a shell loop of single runs: "
        f"{tiny['shell_loop_seconds']:.2f} s ({tiny['fleet_to_loop']:.3f} of it)",
        f"  marginal cost of a recording in a fleet run (--jobs 1): {tiny['marginal_ms_per_recording']:.1f} ms",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scans", type=int, default=1000, help="scans per lidar of each recording (two lidars)")
    parser.add_argument("--recordings", type=int, default=16)
    parser.add_argument("--tiny", type=int, default=100, help="tiny recordings for the per-recording overhead")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", type=Path, default=HERE / "out")
    parser.add_argument("--scratch", type=Path, help="where outputs are written (default --out)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask row")
    args = parser.parse_args()
    scratch = args.scratch or args.out
    fleet = bench_fleet(args.out, scratch, args.scans, args.recordings, args.repeat, not args.no_dask)
    print(json.dumps(fleet), file=sys.stderr)
    tiny = bench_tiny(args.out, scratch, args.tiny, args.repeat)
    print(json.dumps(tiny), file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fleet.json").write_text(json.dumps({"cpus": os.cpu_count(), "fleet": fleet, "tiny": tiny}, indent=2))
    print(table(fleet, tiny))


if __name__ == "__main__":
    main()
