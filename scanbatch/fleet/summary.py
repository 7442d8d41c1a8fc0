"""What a fleet run did: a result per recording (filtered, skipped as done before, or failed) and the totals."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from scanbatch.errors import EXIT_DAMAGED, EXIT_TOO_CHANGED, EXIT_UNREADABLE, EXIT_USAGE
from scanbatch.fleet import adapter

FILTERED, SKIPPED, FAILED = "filtered", "skipped", "failed"

# The worst exit code of several recordings: a refusal (2) over an unreadable input (3) over lost data (1) over
# --max-changed (4) over success, as one recording's codes rank (README, "Exit codes").
_RANK = {0: 0, EXIT_TOO_CHANGED: 1, EXIT_DAMAGED: 2, EXIT_UNREADABLE: 3, EXIT_USAGE: 4}


def worst(codes: Iterable[int]) -> int:
    return max(codes, key=lambda code: _RANK.get(code, len(_RANK)), default=0)


@dataclass
class RecordingResult:
    """One recording of the fleet. ``summary`` is its RunSummary (as ``scanbatch.filter_recording`` returns it)
    when it has an output: filtered now, or skipped because an earlier run made it from the same input with the
    same chains, options and scanbatch version."""

    input: str
    output: str
    status: str  # filtered | skipped | failed
    exit_code: int = 0
    error: str | None = None
    warnings: list[str] = field(default_factory=list)
    summary: Any = None  # RunSummary
    input_bytes: int = 0
    seconds: float = 0.0  # in its worker
    worker: str = ""
    peak_rss: int = 0  # bytes: its worker process's peak so far

    def as_dict(self) -> dict[str, Any]:
        """``scanbatch filter --json``'s fields for one recording, and how it went."""
        data = adapter.summary_dict(self.summary) if self.summary is not None else {}
        return (
            {"input": self.input, "output": self.output}
            | data
            | {
                "status": self.status,
                "exit_code": self.exit_code,
                "error": self.error,
                "warnings": self.warnings,
                "input_bytes": self.input_bytes,
                "worker": self.worker or None,
                "peak_rss_mb": round(self.peak_rss / 1e6, 1) if self.peak_rss else None,
            }
        )


@dataclass
class FleetSummary:
    """Every recording of the run, in the order the INPUTs named them, and the run as a whole."""

    recordings: list[RecordingResult]
    seconds: float = 0.0  # the whole run, wall time
    workers: str = ""  # where it ran: "2 local worker processes", "4 Dask workers at tcp://..."
    warnings: list[str] = field(default_factory=list)  # the run's own (chains, INPUT folders, retried workers)

    @property
    def exit_code(self) -> int:
        return worst(r.exit_code for r in self.recordings)

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.recordings)

    def totals(self) -> dict[str, Any]:
        """Sums over every recording with an output (filtered now or before); throughput over this run's."""
        total: dict[str, Any] = {
            "recordings": len(self.recordings),
            FILTERED: self.count(FILTERED),
            SKIPPED: self.count(SKIPPED),
            FAILED: self.count(FAILED),
            "data_lost": sum(bool(r.summary is not None and r.summary.data_lost) for r in self.recordings),
        }
        keys = ("scans_in", "scans_out", "scans_dropped", "beams_in", "beams_changed", "beams_dropped")
        sums = dict.fromkeys(("messages_in", "messages_written", *keys), 0)
        for r in self.recordings:
            if r.summary is None:
                continue
            sums["messages_in"] += r.summary.messages_in
            sums["messages_written"] += r.summary.messages_written
            for topic in r.summary.topics:
                for key in keys:
                    sums[key] += getattr(topic, key)
        total |= sums
        total["changed_share"] = (
            round((sums["beams_changed"] + sums["beams_dropped"]) / sums["beams_in"], 6) if sums["beams_in"] else 0.0
        )
        run = [r for r in self.recordings if r.status == FILTERED]
        run_bytes = sum(r.input_bytes for r in run)
        run_scans = sum(t.scans_in for r in run for t in r.summary.topics)
        peaks: dict[str, int] = {}
        for r in self.recordings:
            if r.worker:
                peaks[r.worker] = max(peaks.get(r.worker, 0), r.peak_rss)
        total |= {
            "input_bytes": sum(r.input_bytes for r in self.recordings),
            "seconds": round(self.seconds, 3),
            "filtered_bytes": run_bytes,
            "input_mb_per_s": round(run_bytes / 1e6 / self.seconds, 2) if self.seconds > 0 else 0.0,
            "scans_per_s": round(run_scans / self.seconds, 1) if self.seconds > 0 else 0.0,
            "workers": self.workers,
            "worker_peak_rss_mb": {w: round(v / 1e6, 1) for w, v in sorted(peaks.items())},
            "exit_code": self.exit_code,
        }
        return total

    def as_dict(self) -> dict[str, Any]:
        return {"recordings": [r.as_dict() for r in self.recordings], "totals": self.totals()}

    def text(self) -> str:
        """The run in a line (or two): what became of the recordings, the scans, the time."""
        t = self.totals()
        parts = [f"{t[FILTERED]} filtered"]
        if t[SKIPPED]:
            parts.append(f"{t[SKIPPED]} skipped (done before)")
        if t[FAILED]:
            parts.append(f"{t[FAILED]} failed")
        if t["data_lost"]:
            parts.append(f"{t['data_lost']} with data lost")
        line = (
            f"{t['recordings']} recording{'s' if t['recordings'] != 1 else ''}: {', '.join(parts)}; "
            f"{t['scans_in']:,} scans in, {t['scans_out']:,} out, {t['scans_dropped']:,} dropped; the chains changed "
            f"{100 * t['changed_share']:.2f}% of {t['beams_in']:,} beams"
        )
        rate = (
            f"{t['filtered_bytes'] / 1e6:,.1f} MB filtered in {self.seconds:.2f} s ({t['input_mb_per_s']:,.1f} MB/s, "
            f"{t['scans_per_s']:,.0f} scans/s) on {self.workers}"
        )
        return f"{line}\n  {rate}" if self.workers else line
