"""``scanbatch filter INPUT... OUTDIR``: the command line's side of a fleet (scanbatch.fleet does the work).

Which meaning a ``filter`` command line has: one INPUT that is one local recording and one local OUTPUT keep
today's (OUTPUT is the output recording); several INPUTs, a folder of recordings, a glob, or a URL (as INPUT or
OUTPUT) make it a fleet, whose OUTPUT is OUTDIR. A folder of recordings with an OUTPUT named as one recording file
(.mcap, .bag) is refused as before (exit 3, naming what the folder holds): one file cannot hold several.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from scanbatch.cli.options import parse_chains
from scanbatch.cli.shell import command_line, emit_json, json_mode, warn
from scanbatch.errors import ScanbatchError


def is_fleet(inputs: tuple[str, ...], output: str) -> bool:
    """Whether the command line names a fleet (see the module's docstring)."""
    from scanbatch.fleet.storage import GLOB_CHARS, is_url

    if len(inputs) != 1 or is_url(output):
        return True
    (source,) = inputs
    if is_url(source) or (GLOB_CHARS & set(source) and not Path(source).exists()):
        return True
    folder = Path(source)
    if Path(output).suffix.lower() in (".mcap", ".bag") and not Path(output).is_dir():
        return False  # one output file: a folder of several recordings is refused, as it always was
    return folder.is_dir() and not _one_bag(folder) and _holds_anything(folder)


def _one_bag(folder: Path) -> bool:
    """Whether a folder is one ROS 2 bag (with its metadata.yaml, or the storage files of one bag)."""
    from scanbatch.io import detect_input

    try:
        detect_input(str(folder))
    except ScanbatchError:
        return False
    return True


def _holds_anything(folder: Path) -> bool:
    """Whether a folder holds a folder or a recording (an empty one is refused as INPUT, as it always was)."""
    from scanbatch.fleet.discovery import RECORDING_SUFFIXES

    try:
        return any(p.is_dir() or p.name.endswith(RECORDING_SUFFIXES) for p in folder.iterdir())
    except OSError:
        return False


def run_fleet(
    inputs: tuple[str, ...],
    outdir: str,
    *,
    chains: tuple[str, ...],
    nodes: tuple[str, ...],
    renames: dict[str, str],
    clouds: dict[str | None, str],
    as_json: bool,
    quiet: bool,
    report_path: str | None,
    **options: Any,
) -> int:
    """Run the fleet as ``scanbatch filter`` says it: warnings and each recording's error on stderr as they come (or
    in the ``--json`` document), a progress bar over recordings and bytes on a terminal, the totals at the end.
    Returns the exit code: the worst of the recordings'."""
    from scanbatch.fleet.run import filter_recordings
    from scanbatch.fleet.summary import FAILED

    if "-" in inputs or outdir == "-":
        raise ScanbatchError("- (standard input or output) takes one recording: give files or folders for several")
    if as_json:
        json_mode(err=False)
        if sys.stdout is None:
            raise ScanbatchError("standard output is closed; the --json document would be lost")

    def said(result: Any) -> None:
        if result.error and not as_json and (result.status == FAILED or result.exit_code):
            error = result.error if result.error.startswith(result.input) else f"{result.input}: {result.error}"
            click.echo(f"scanbatch: error: {error}", err=True)

    chain_paths, node_of = parse_chains(chains, nodes)
    with _Progress(quiet or as_json) as progress:
        summary = filter_recordings(
            inputs,
            outdir,
            chain_paths,
            node=node_of or None,
            output_topics=renames,
            cloud_topic=clouds or None,
            report=report_path,
            progress=progress,
            on_warning=warn,
            on_result=said,
            command=command_line(),
            **options,
        )
    code = summary.exit_code
    if as_json:
        failed = summary.count(FAILED)
        error = f"{failed} of {len(summary.recordings)} recordings failed" if failed else None
        if error is None and code:
            error = "see the recordings' errors"
        emit_json(summary.as_dict(), error, code)
    elif not quiet:
        click.echo(f"scanbatch: {summary.text()}", err=True)
    return code


class _Progress:
    """A progress bar over the run's input bytes, with the recordings done, on a terminal only."""

    def __init__(self, quiet: bool) -> None:
        self.shown = not quiet and sys.stderr.isatty()
        self.bar: Any = None
        self.bytes = 0
        self.label = ""

    def __call__(self, done: int, total: int, done_bytes: int, total_bytes: int) -> None:
        if self.bar is None:
            self.bar = click.progressbar(
                length=max(total_bytes, 1), label="filtering", file=sys.stderr, item_show_func=lambda _: self.label
            )
            self.bar.__enter__()
        self.label = f"{done}/{total} recordings"
        self.bar.update(done_bytes - self.bytes)
        self.bytes = done_bytes

    def __enter__(self) -> _Progress | None:
        return self if self.shown else None

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
