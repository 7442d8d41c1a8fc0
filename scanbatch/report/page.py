"""``scanbatch filter --report FILE.html|.md``: the run summary as one self-contained page.

Per scan topic: the per-filter statistics table, the timeline (per filter the share of beams it
changed in each scan, and the dropped scans) and the scan the chain changed most, traced filter by
filter. Figures are embedded as base64 PNG, so the page is a single file to attach to a CI run.
"""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass, field
from pathlib import Path

from scanbatch.chain.chain_set import ChainSet
from scanbatch.chain.config import ChainConfig
from scanbatch.chain.record import ChainRecorder
from scanbatch.errors import ScanbatchError
from scanbatch.io import Destination
from scanbatch.job import JobResult, RunSummary, TopicSummary
from scanbatch.report.files import write_file
from scanbatch.report.text import totals_line
from scanbatch.version import __version__

FORMATS = {".html": "html", ".htm": "html", ".md": "md"}


def check_report(path: str) -> None:
    """Refuse a report path of an unknown kind or in a missing folder before the run."""
    if Path(path).suffix.lower() not in FORMATS:
        raise ScanbatchError(f"--report {path}: write a .html or .md file")
    if not Path(path).parent.is_dir():
        raise ScanbatchError(f"--report {path}: no such directory {Path(path).parent}")


@dataclass
class Figure:
    title: str
    png: bytes
    caption: str


@dataclass
class Row:
    name: str
    type: str
    enabled: bool
    scans: int
    beams_changed: int
    per_scan: float
    max_in_scan: int
    scans_failed: int


@dataclass
class TopicSection:
    summary: TopicSummary
    rows: list[Row]
    figures: list[Figure]
    parameters: list[tuple[str, str, str]] = field(default_factory=list)  # (filter, parameter, value)


@dataclass
class RunFacts:
    """What identifies the run: scanbatch's version, the command line, the input and what it spans."""

    version: str
    command: str
    input: str  # path, format, size, time span
    notes: list[str] = field(default_factory=list)  # what the page leaves out, and why


def build_sections(result: JobResult, chains: ChainSet, figures: bool = True) -> list[TopicSection]:
    """The table rows, effective parameters and (with ``figures``) figures of every filtered topic."""
    return [_section(topic, chains, result.records.get(topic.topic), figures) for topic in result.summary.topics]


def write_report(destination: Destination, result: JobResult, chains: ChainSet, command: str) -> list[str]:
    """Write the page as OUTPUT is written: into a temporary renamed into place (or into a device or FIFO).
    Return what it had to leave out (figures without matplotlib), for the CLI to say."""
    from scanbatch.plot import INSTALL_HINT, have_matplotlib

    summary = result.summary
    facts = RunFacts(__version__, command, _input_identity(summary))
    figures = have_matplotlib()
    if not figures:
        facts.notes.append(f"figures left out: matplotlib is not installed ({INSTALL_HINT})")
    sections = build_sections(result, chains, figures)
    kind = FORMATS[Path(destination.path).suffix.lower()]
    render = render_html if kind == "html" else render_markdown
    text = render(summary, sections, facts)
    write_file(destination, text.encode("utf-8"))
    return facts.notes


def _input_identity(summary: RunSummary) -> str:
    """INPUT's path, format, size and time span (from its summary: no second pass over it)."""
    from scanbatch.info import summary_of

    if summary.input == "-":
        return f"standard input ({summary.input_format})"
    try:
        info = summary_of(summary.input)
    except ScanbatchError:
        info = None
    if info is None:
        return f"{summary.input} ({summary.input_format}; not indexed, so its time span is not shown)"
    span = ""
    if info.start_ns is not None and info.end_ns is not None:
        span = f", {info.duration_s:.3f} s from {info.start_ns / 1e9:.3f} to {info.end_ns / 1e9:.3f}"
    return f"{summary.input} ({info.format}, {info.compression}, {info.size_bytes:,} bytes{span})"


def _section(topic: TopicSummary, chains: ChainSet, recorder: ChainRecorder | None, figures: bool) -> TopicSection:
    changed = recorder.changed if recorder is not None and len(recorder) else None
    rows = []
    stage = -1
    for f in topic.filters:
        stage += f.enabled  # the recorder's column: the filter's place among the enabled ones
        peak = int(changed[:, stage].max()) if changed is not None and f.enabled else 0
        per_scan = f.beams_changed / f.scans if f.scans else 0.0
        rows.append(Row(f.name, f.type, f.enabled, f.scans, f.beams_changed, per_scan, peak, f.scans_failed))
    drawn = _figures(topic, chains, recorder) if figures and recorder is not None and len(recorder) else []
    config = chains.config(topic.topic)
    return TopicSection(topic, rows, drawn, effective_parameters(config, chains.flavour or config.flavour))


def effective_parameters(config: ChainConfig, flavour: str) -> list[tuple[str, str, str]]:
    """Every filter's parameters as the run used them: given ones and the flavour's defaults."""
    from scanbatch.filters.params import parameters
    from scanbatch.filters.registry import build_filter

    rows = []
    for spec in config.filters:
        params = build_filter(spec, flavour).params
        for f in parameters(type(params)):
            if flavour in f.metadata["flavours"]:
                given = "" if f.name in spec.params else " (default)"
                rows.append((spec.name, f.name, f"{_yaml_value(getattr(params, f.name))}{given}"))
    return rows


def _yaml_value(value: object) -> str:
    """A parameter value as a chain file would write it (.nan, .inf, true)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float) and not math.isfinite(value):
        return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")
    return str(value)


def _figures(topic: TopicSummary, chains: ChainSet, recorder: ChainRecorder) -> list[Figure]:
    from scanbatch.filters.base import FilterContext
    from scanbatch.plot.figures import png_bytes, scan_figure, timeline_figure
    from scanbatch.plot.shapes import chain_shapes
    from scanbatch.plot.timeline import Timeline
    from scanbatch.plot.trace import trace_chain

    timeline = Timeline.from_recorder(topic.topic, recorder)
    worst = recorder.worst_position
    mark = float(timeline.x[worst]) if worst >= 0 else None
    figures = [
        Figure(
            "Timeline",
            png_bytes(timeline_figure(timeline, f"{topic.topic} through {Path(topic.chain).name}", mark)),
            "Per filter, the share of each scan's beams it changed or removed; below, the scans a filter "
            "failed (no output message). The dotted line marks the scan drawn below.",
        )
    ]
    if recorder.worst is None or worst < 0:
        return figures
    chain = chains.replica(topic.topic)  # a chain without history: the scan is replayed on its own
    notes = []
    if chain.stateful:
        notes.append("stateful chain: this scan is replayed on its own, without the scans before it")
    context = recorder.context if recorder.context is not None else FilterContext()  # the run's transforms
    trace = trace_chain(chain, recorder.worst, context)
    if trace.failed_by != -1 and recorder.failed_by[worst] == -1:
        notes.append(
            "replayed without the transforms of its time (the run's were pruned): it failed here, not in the run"
        )
    scan = recorder.worst
    frame = str(scan.frame_id[0])
    stamp = int(scan.stamps_ns[0])
    title = (
        f"{topic.topic}, scan {worst} at {timeline.x[worst]:.3f} s "
        f"(stamp {int(scan.stamp_sec[0])}.{int(scan.stamp_nsec[0]):09d}): the scan the chain changed most\n"
        f"{Path(topic.chain).name}: {int(trace.final_points.sum())} of {int(trace.raw_points.sum())} points kept"
    )
    fig = scan_figure(trace, title, chain_shapes(chain, frame, stamp, context.tf), notes)
    figures.append(
        Figure(
            "The scan the chain changed most",
            png_bytes(fig),
            "Raw points in grey, the output's in black; each removed point is marked in the colour of the "
            "filter that removed it, each changed one circled in the colour of the first filter that changed it.",
        )
    )
    return figures


# -- rendering ----------------------------------------------------------------------------------------

_HEADERS = ("filter", "type", "scans", "beams changed", "per scan", "max in a scan", "scans failed")
_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.7em; }
td.n { text-align: right; font-variant-numeric: tabular-nums; }
th { background: #f3f3f3; }
tr.disabled td { color: #999; }
figure { margin: 1.5em 0; } img { max-width: 100%; } figcaption { color: #555; font-size: 0.9em; }
.damage { color: #7a1f1f; }
"""


def _cells(row: Row) -> list[str]:
    kind = row.type.split("/")[-1] + ("" if row.enabled else " (disabled)")
    return [
        row.name,
        kind,
        str(row.scans),
        str(row.beams_changed),
        f"{row.per_scan:.1f}",
        str(row.max_in_scan),
        str(row.scans_failed),
    ]


def _topic_line(t: TopicSummary) -> str:
    extra = f", {t.scans_undecodable} undecodable (copied unfiltered)" if t.scans_undecodable else ""
    return f"{t.scans_in} scans in, {t.scans_out} out, {t.scans_dropped} dropped by the chain{extra}"


def _run_line(summary: RunSummary) -> str:
    return (
        f"{summary.input} ({summary.input_format}) → {summary.output} ({summary.output_format}): "
        f"{summary.messages_in} messages read, {summary.messages_written} written in {summary.seconds:.2f} s"
    )


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _facts_lines(facts: RunFacts) -> list[tuple[str, str]]:
    return [("scanbatch", facts.version), ("command", facts.command), ("input", facts.input)]


def render_html(summary: RunSummary, sections: list[TopicSection], facts: RunFacts) -> str:
    e = html.escape
    parts = [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>scanbatch report: {e(Path(summary.input).name)}</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>scanbatch filter report</h1>",
        "<table>" + "".join(f"<tr><th>{k}</th><td><code>{e(v)}</code></td></tr>" for k, v in _facts_lines(facts)),
        "</table>",
        f"<p>{e(_run_line(summary))}</p>",
    ]
    parts += [f"<p class='damage'>{e(note)}</p>" for note in facts.notes]
    if not sections:
        parts.append("<p>No LaserScan topic was filtered.</p>")
    for section in sections:
        t = section.summary
        parts.append(f"<h2>{e(t.topic)} → {e(t.output_topic)}</h2>")
        parts.append(f"<p>chain {e(t.chain)}: {e(_topic_line(t))}</p>")
        parts.append(f"<p>{e(totals_line(t))}</p>")
        parts.append("<table><tr>" + "".join(f"<th>{h}</th>" for h in _HEADERS) + "</tr>")
        for row in section.rows:
            cells = _cells(row)
            tds = [f"<td>{e(c)}</td>" for c in cells[:2]] + [f'<td class="n">{c}</td>' for c in cells[2:]]
            css = "" if row.enabled else ' class="disabled"'
            parts.append(f"<tr{css}>" + "".join(tds) + "</tr>")
        parts.append("</table>")
        parts.append("<h3>Effective parameters</h3><table><tr><th>filter</th><th>parameter</th><th>value</th></tr>")
        parts += [f"<tr><td>{e(f)}</td><td>{e(p)}</td><td>{e(v)}</td></tr>" for f, p, v in section.parameters]
        parts.append("</table>")
        for fig in section.figures:
            parts.append(
                f'<figure><img src="{_data_uri(fig.png)}" alt="{e(fig.title)}">'
                f"<figcaption>{e(fig.title)}. {e(fig.caption)}</figcaption></figure>"
            )
    if summary.damage:
        parts.append("<h2>Damage in the input</h2><ul class='damage'>")
        parts += [f"<li>{e(note)}</li>" for note in summary.damage]
        parts.append("</ul>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def render_markdown(summary: RunSummary, sections: list[TopicSection], facts: RunFacts) -> str:
    def md(text: str) -> str:
        return text.replace("|", "\\|")

    lines = ["# scanbatch filter report", ""]
    lines += [f"- {key}: `{value}`" for key, value in _facts_lines(facts)]
    lines += ["", _run_line(summary), ""]
    lines += [f"**{note}**\n" for note in facts.notes]
    if not sections:
        lines += ["No LaserScan topic was filtered.", ""]
    for section in sections:
        t = section.summary
        lines += [f"## {t.topic} → {t.output_topic}", "", f"chain {t.chain}: {_topic_line(t)}", ""]
        lines += [totals_line(t), ""]
        lines.append("| " + " | ".join(_HEADERS) + " |")
        lines.append("|" + "|".join(["---"] * 2 + ["---:"] * (len(_HEADERS) - 2)) + "|")
        lines += ["| " + " | ".join(md(c) for c in _cells(row)) + " |" for row in section.rows]
        lines += ["", "### Effective parameters", "", "| filter | parameter | value |", "|---|---|---|"]
        lines += [f"| {md(f)} | {md(p)} | {md(v)} |" for f, p, v in section.parameters]
        lines.append("")
        for fig in section.figures:
            lines += [f"### {fig.title}", "", f"![{fig.title}]({_data_uri(fig.png)})", "", fig.caption, ""]
    if summary.damage:
        lines += ["## Damage in the input", ""] + [f"- {note}" for note in summary.damage] + [""]
    return "\n".join(lines)
