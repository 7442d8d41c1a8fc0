"""``--report FILE`` for a fleet: one page (.html or .md) with a row per recording and the totals, written as any
output is (checked before the run, an existing one replaced only with ``--force``, renamed into place)."""

from __future__ import annotations

import html
import os
from pathlib import Path
from typing import Any

from scanbatch.errors import ScanbatchError
from scanbatch.fleet.summary import FleetSummary, RecordingResult
from scanbatch.version import __version__

_COLUMNS = ("input", "output", "status", "exit", "formats", "scans in", "out", "dropped", "changed", "s", "note")


def check_page(path: str, force: bool, inputs: list[str]) -> Any:
    """Where the page goes, checked before any work: .html or .md, not an input, an existing file only with
    ``force``."""
    from scanbatch.io import check_output

    if Path(path).suffix.lower() not in (".html", ".htm", ".md"):
        raise ScanbatchError(f"--report {path}: give a .html or .md file")
    real = os.path.realpath(path)
    for source in inputs:
        if "://" not in source and os.path.realpath(source) in (real, *map(str, Path(real).parents)):
            raise ScanbatchError(f"--report {path} is the INPUT {source}, or lies inside it; write it elsewhere")
    return check_output(path, [], force, "--report")


def write_page(destination: Any, summary: FleetSummary, command: str) -> None:
    from scanbatch.io import atomic_output

    markdown = Path(destination.path).suffix.lower() == ".md"
    text = _markdown(summary, command) if markdown else _html(summary, command)
    with atomic_output(destination) as temporary:
        temporary.write_text(text, encoding="utf-8")


def _cells(r: RecordingResult) -> list[str]:
    s = r.summary
    topics = s.topics if s is not None else []
    beams_in = sum(t.beams_in for t in topics)
    changed = sum(t.beams_changed + t.beams_dropped for t in topics)
    note = r.error or ("; ".join(r.warnings) if r.warnings else "")
    return [
        r.input,
        r.output,
        r.status,
        str(r.exit_code),
        f"{s.input_format} → {s.output_format}" if s is not None else "",
        f"{sum(t.scans_in for t in topics):,}" if s is not None else "",
        f"{sum(t.scans_out for t in topics):,}" if s is not None else "",
        f"{sum(t.scans_dropped for t in topics):,}" if s is not None else "",
        f"{100 * changed / beams_in:.2f}%" if beams_in else "",
        f"{r.seconds:.2f}" if r.seconds else "",
        note,
    ]


def _totals(summary: FleetSummary) -> list[tuple[str, str]]:
    t = summary.totals()
    counts = f"{t['filtered']:,} filtered, {t['skipped']:,} skipped (done before), {t['failed']:,} failed"
    rate = f"{t['input_mb_per_s']:,.1f} MB/s, {t['scans_per_s']:,.0f} scans/s"
    return [
        ("recordings", f"{t['recordings']:,}: {counts}, {t['data_lost']:,} with data lost"),
        ("scans", f"{t['scans_in']:,} in, {t['scans_out']:,} out, {t['scans_dropped']:,} dropped"),
        ("beams", f"{t['beams_in']:,} in; the chains changed {100 * t['changed_share']:.2f}%"),
        ("messages", f"{t['messages_in']:,} read, {t['messages_written']:,} written"),
        ("this run", f"{t['filtered_bytes'] / 1e6:,.1f} MB in {t['seconds']:.2f} s ({rate}) on {t['workers']}"),
        ("exit code", str(t["exit_code"])),
    ]


def _html(summary: FleetSummary, command: str) -> str:
    e = html.escape
    totals = "".join(f"<tr><th>{e(k)}</th><td>{e(v)}</td></tr>" for k, v in _totals(summary))
    head = "".join(f"<th>{e(c)}</th>" for c in _COLUMNS)
    rows = "".join(
        f'<tr class="{e(r.status)}">' + "".join(f"<td>{e(c)}</td>" for c in _cells(r)) + "</tr>"
        for r in summary.recordings
    )
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>scanbatch fleet run</title>
<style>
body {{ font-family: sans-serif; margin: 2em; }} table {{ border-collapse: collapse; }}
td, th {{ border: 1px solid #ccc; padding: 2px 6px; text-align: left; }} tr.failed {{ background: #fdd; }}
tr.skipped {{ color: #666; }}
</style></head><body>
<h1>scanbatch fleet run</h1>
<p>scanbatch {e(__version__)}: <code>{e(command)}</code></p>
<h2>Totals</h2><table>{totals}</table>
<h2>Recordings</h2><table><tr>{head}</tr>{rows}</table>
</body></html>
"""


def _markdown(summary: FleetSummary, command: str) -> str:
    def cell(text: str) -> str:
        return text.replace("|", "\\|").replace("\n", " ")

    lines = ["# scanbatch fleet run", "", f"scanbatch {__version__}: `{command}`", "", "## Totals", ""]
    lines += [f"- {k}: {cell(v)}" for k, v in _totals(summary)]
    lines += ["", "## Recordings", "", "| " + " | ".join(_COLUMNS) + " |", "|" + "---|" * len(_COLUMNS)]
    lines += ["| " + " | ".join(cell(c) for c in _cells(r)) + " |" for r in summary.recordings]
    return "\n".join(lines) + "\n"
