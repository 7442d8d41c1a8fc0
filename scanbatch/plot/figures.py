"""The figures, drawn with matplotlib's object API (no pyplot, no display): a scan before/after, a timeline.

Every data artist carries a ``gid`` (``raw``, ``filtered``, ``removed:NAME``, ``changed:NAME``,
``shape:NAME``, ``share:NAME``, ``dropped:NAME``) so tests and callers can find what was drawn.
Filter colours follow the chain's order and are the same in both figures.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from scanbatch.plot.shapes import Shape
from scanbatch.plot.timeline import Timeline
from scanbatch.plot.trace import NONE, ScanTrace, is_point, xy

RAW = "#b4b4b4"
FILTERED = "#1a1a1a"
# matplotlib's tab10 without its grey (kept for the raw points), then tab20's light shades
PALETTE = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#bcbd22",
    "#17becf",
    "#aec7e8",
    "#ffbb78",
    "#98df8a",
    "#ff9896",
    "#c5b0d5",
    "#c49c94",
    "#f7b6d2",
    "#dbdb8d",
    "#9edae5",
)
MAX_TIMELINE_POINTS = 4000  # longer runs are drawn as the maximum per bin, so spikes stay visible


def colour(stage: int) -> str:
    """The colour of the chain's stage-th enabled filter."""
    return PALETTE[stage % len(PALETTE)]


def scan_figure(trace: ScanTrace, title: str, shapes: Sequence[Shape] = (), notes: Sequence[str] = ()) -> Figure:
    """The scan in its laser's x/y plane: raw points, the output's points, and what each filter did."""
    fig = Figure(figsize=(10, 8), layout="constrained")
    ax = fig.add_subplot()
    x, y = xy(trace.raw)
    raw = trace.raw_points
    ax.scatter(x[raw], y[raw], s=7, c=RAW, linewidths=0, label=f"raw ({raw.sum()} points)", gid="raw", zorder=1)
    if trace.final is not None:
        fx, fy = xy(trace.final)
        out = is_point(trace.final)[0]
        ax.scatter(
            fx[out],
            fy[out],
            s=5,
            c=FILTERED,
            linewidths=0,
            label=f"filtered ({out.sum()} points)",
            gid="filtered",
            zorder=2,
        )
    removed, moved = trace.removed, trace.moved
    for stage, name in enumerate(trace.names):
        hit = removed & (trace.removed_by == stage)
        if hit.any():
            ax.scatter(
                x[hit],
                y[hit],
                s=26,
                marker="x",
                c=colour(stage),
                linewidths=1.1,
                label=f"removed by {name} ({hit.sum()})",
                gid=f"removed:{name}",
                zorder=3,
            )
        for filler in dict.fromkeys(trace.filled_by[moved & (trace.changed_by == stage)].tolist()):
            changed = moved & (trace.changed_by == stage) & (trace.filled_by == filler)
            beams = trace.final_beam[changed]
            assert trace.final is not None  # (moved points are points of the output)
            fx, fy = xy(trace.final)
            filled = "" if filler in (NONE, stage) else f", filled in by {trace.names[filler]}"
            ax.scatter(
                fx[beams],
                fy[beams],
                s=30,
                marker="o",
                facecolors="none",
                edgecolors=colour(stage),
                linewidths=1.0,
                label=f"changed by {name}{filled} ({changed.sum()})",
                gid=f"changed:{name}" + (f":filled:{trace.names[filler]}" if filled else ""),
                zorder=4,
            )
    for shape in shapes:
        ax.plot(
            shape.x,
            shape.y,
            ls="--",
            lw=1.4,
            color=colour(shape.stage),
            label=f"{shape.name}: {shape.kind} ({shape.frame})",
            gid=f"shape:{shape.name}",
            zorder=5,
        )
    # frame_id holds the recording's bytes (see codec.frame_bytes); bytes that are not UTF-8 show as U+FFFD
    frame = str(trace.raw.frame_id[0]).encode("utf-8", "surrogateescape").decode("utf-8", "replace") or "laser"
    ax.plot([0], [0], marker="*", ms=12, color="black", ls="none", label=f"laser ({frame})", gid="origin", zorder=6)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"x (m) in {frame}")
    ax.set_ylabel(f"y (m) in {frame}")
    ax.grid(True, color="#e6e6e6", lw=0.6)
    ax.set_axisbelow(True)
    ax.set_title(title, fontsize="medium", loc="left")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", markerscale=1.4, frameon=False)
    all_notes = [*notes, *(s.note for s in shapes if s.note)]
    if trace.failed_by != NONE:
        name = trace.names[trace.failed_by]
        all_notes.insert(0, f"{name} failed this scan: no output message (every raw point is marked with its filter)")
    if all_notes:
        ax.text(
            0.01, 0.01, "\n".join(all_notes), transform=ax.transAxes, fontsize="small", va="bottom", color="#7a1f1f"
        )
    return fig


def timeline_figure(timeline: Timeline, title: str, mark_x: float | None = None) -> Figure:
    """Per filter the share of beams it changed in each scan over time, and the scans each filter dropped."""
    fig = Figure(figsize=(11, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    x = timeline.x
    share = timeline.share
    binned = len(timeline) > MAX_TIMELINE_POINTS
    bx, bshare = _binned_max(x, share) if binned else (x, share)
    for stage, name in enumerate(timeline.names):
        total = int(timeline.changed[:, stage].sum())
        top.plot(
            bx,
            bshare[:, stage],
            lw=1.1,
            color=colour(stage),
            label=f"{name} ({total} beams in all)",
            gid=f"share:{name}",
            drawstyle="steps-mid" if len(bx) < 200 else "default",
        )
    peak = float(share.max()) if share.size else 0.0
    top.set_ylim(0, max(5.0, 1.1 * peak))
    what = "max per bin" if binned else "per scan"
    top.set_ylabel(f"beams changed (% of scan, {what})")
    top.grid(True, color="#e6e6e6", lw=0.6)
    if timeline.names:
        top.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    dropped = timeline.dropped
    rows = [stage for stage in range(len(timeline.names)) if (timeline.failed_by == stage).any()]
    for row, stage in enumerate(rows):
        hit = timeline.failed_by == stage
        name = timeline.names[stage]
        bottom.scatter(
            x[hit],
            np.full(hit.sum(), row),
            marker="|",
            s=120,
            c=colour(stage),
            label=f"{name} ({hit.sum()})",
            gid=f"dropped:{name}",
        )
    if rows:
        bottom.set_yticks(range(len(rows)), [timeline.names[s] for s in rows], fontsize="small")
        bottom.set_ylim(-0.7, len(rows) - 0.3)
    else:
        bottom.set_yticks([])
        bottom.text(0.5, 0.5, "no scan dropped", transform=bottom.transAxes, ha="center", va="center", color="#555")
    bottom.set_ylabel("dropped")
    bottom.grid(True, axis="x", color="#e6e6e6", lw=0.6)
    bottom.set_xlabel("time since the first scan (s, header stamps)" if timeline.by_stamp else "scan number")
    if mark_x is not None:
        for ax in (top, bottom):
            ax.axvline(mark_x, color="#444", lw=0.8, ls=":", gid="mark")
    span = f" over {x[-1]:.1f} s" if timeline.by_stamp else ""
    top.set_title(f"{title}: {len(timeline)} scans{span}, {int(dropped.sum())} dropped", fontsize="medium", loc="left")
    return fig


def _binned_max(
    x: np.ndarray, values: np.ndarray, bins: int = MAX_TIMELINE_POINTS // 2
) -> tuple[np.ndarray, np.ndarray]:
    """The maximum of ``values`` (n, k) over ``bins`` equal runs of consecutive scans, at each run's mean x."""
    edges = np.linspace(0, len(x), bins + 1).astype(np.int64)
    starts = edges[:-1][np.diff(edges) > 0]
    peak = np.maximum.reduceat(values, starts, axis=0)
    counts = np.diff(np.append(starts, len(x)))
    centre = np.add.reduceat(x, starts) / counts
    return centre, peak


def png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def figure_bytes(fig: Figure, kind: str) -> bytes:
    """A figure as a PNG or SVG file's bytes (``kind``: png or svg)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format=kind, dpi=130)
    return buffer.getvalue()
