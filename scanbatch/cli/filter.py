"""``scanbatch filter``: filter the scans of INPUT into OUTPUT."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator

import click

from scanbatch.api.output_choice import ALL_COMPRESSIONS, OutputChoice, choose_output
from scanbatch.chain.config import FLAVOURS
from scanbatch.cli.options import (
    NODE_HELP,
    chain_warnings,
    max_chunk_option,
    parse_chains,
    parse_renames,
    parse_tf_options,
    percent,
    stdout_open,
)
from scanbatch.cli.shell import command_line, emit_json, handles_errors, json_mode, refuse_terminals, warn
from scanbatch.errors import EXIT_DAMAGED, EXIT_TOO_CHANGED, Interrupted, RefusedDamageError, ScanbatchError
from scanbatch.io import FAMILIES, MCAP, STDIO, Reader, Writer, detect_input, open_reader, open_writer
from scanbatch.io.atomic import atomic_output
from scanbatch.io.destination import Destination, check_output, check_stdout, input_guards, stdout_guard
from scanbatch.job import FilterOptions, RunSummary, run_filter


@click.command("filter")
@click.argument("input_path", metavar="INPUT")
@click.argument("output_path", metavar="OUTPUT", required=False)
@click.option("-o", "--output", "output_option", metavar="OUTPUT", help="OUTPUT, as an option (as mcap filter -o).")
@click.option(
    "-c",
    "--chain",
    "chains",
    multiple=True,
    required=True,
    metavar="[TOPIC=]FILE",
    help="laser_filters chain YAML, for every scan topic or (TOPIC=FILE) for one. Repeatable.",
)
@click.option("--node", "nodes", multiple=True, metavar="[TOPIC=]NODE", help=f"{NODE_HELP} Repeatable: one per topic.")
@click.option(
    "-t",
    "--topic",
    "topics",
    multiple=True,
    metavar="TOPIC",
    help="Filter only this LaserScan topic (default: all). Repeatable.",
)
@click.option(
    "--output-topic",
    "renames",
    multiple=True,
    metavar="SRC=DST",
    help="Write the filtered SRC to DST instead of SRC_filtered. Repeatable.",
)
@click.option("--replace", is_flag=True, help="Put the filtered scans on the original topic instead of the originals.")
@click.option("--format", "fmt", type=click.Choice(FAMILIES), help="Output format (default: by OUTPUT's extension).")
@click.option("--storage", type=click.Choice(["mcap", "sqlite3"]), help="ROS 2 bag storage (default mcap).")
@click.option(
    "--compression",
    type=click.Choice(ALL_COMPRESSIONS),
    help="Output compression: MCAP none/lz4/zstd, ROS1 none/bz2/lz4, ROS 2 none/zstd (default: like INPUT).",
)
@click.option(
    "--compat",
    type=click.Choice(FLAVOURS),
    help="Behave as this laser_filters release (default: the chain file's layout decides).",
)
@click.option("--disable", "disabled", multiple=True, metavar="NAME", help="Skip the filter of this name. Repeatable.")
@click.option("--batch-size", type=click.IntRange(1), default=256, show_default=True, help="Scans per batch.")
@max_chunk_option
@click.option(
    "--tf-topic",
    "tf_topics",
    multiple=True,
    metavar="TOPIC",
    help="Topic of the dynamic transforms (tf2_msgs/TFMessage; default /tf). Repeatable.",
)
@click.option(
    "--tf-static-topic",
    "tf_static_topics",
    multiple=True,
    metavar="TOPIC",
    help="Topic of the static transforms (default /tf_static). Repeatable.",
)
@click.option(
    "--static-transform",
    "static_transforms",
    multiple=True,
    type=click.Tuple([str, str, float, float, float, float, float, float]),
    metavar="PARENT CHILD X Y Z YAW PITCH ROLL",
    help="A transform the recording lacks (metres, radians, as static_transform_publisher). Repeatable.",
)
@click.option(
    "--tf-wait",
    type=click.FloatRange(0),
    metavar="SECONDS",
    default=1.0,
    show_default=True,
    help="Seconds of log time a scan waits for its transforms (laser_filters' waitForTransform timeout).",
)
@click.option(
    "--cloud-topic",
    "cloud_topics",
    multiple=True,
    metavar="[SCAN_TOPIC=]TOPIC",
    help="Also write the filtered scans as sensor_msgs/PointCloud2 on TOPIC (needs --cloud-frame).",
)
@click.option("--cloud-frame", metavar="FRAME", help="The frame of the --cloud-topic clouds.")
@click.option(
    "-f",
    "--force",
    is_flag=True,
    help="Replace OUTPUT (and the --report page) if it exists: a file, or a folder of one bag.",
)
@click.option(
    "--strict",
    is_flag=True,
    help="Any damage in INPUT, or a chain ROS reads otherwise than it seems to say, is an error.",
)
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print the summary, warnings and errors as one JSON document (on stdout, or stderr when OUTPUT is -).",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary (warnings and errors still).")
@click.option(
    "--max-changed",
    callback=percent,
    metavar="PCT",
    help="Exit 4 when the chain changed more than PCT % of a topic's beams (changed, cut or dropped).",
)
@click.option(
    "--report", "report_path", metavar="FILE", help="Also write the run as a page: .html or .md, with figures."
)
@handles_errors
def filter_command(
    input_path: str,
    output_path: str | None,
    output_option: str | None,
    chains: tuple[str, ...],
    nodes: tuple[str, ...],
    topics: tuple[str, ...],
    renames: tuple[str, ...],
    replace: bool,
    fmt: str | None,
    storage: str | None,
    compression: str | None,
    compat: str | None,
    disabled: tuple[str, ...],
    batch_size: int,
    max_chunk: int,
    tf_topics: tuple[str, ...],
    tf_static_topics: tuple[str, ...],
    static_transforms: tuple[tuple, ...],
    tf_wait: float,
    cloud_topics: tuple[str, ...],
    cloud_frame: str | None,
    force: bool,
    strict: bool,
    as_json: bool,
    quiet: bool,
    max_changed: float | None,
    report_path: str | None,
) -> None:
    """Filter the scans of INPUT and write OUTPUT: every original message plus the filtered scans.

    INPUT is an MCAP file, a ROS1 bag or a ROS 2 bag (directory, or a file in it), told by content.
    OUTPUT's extension picks its format: .mcap, .bag, or none for a ROS 2 bag directory. Either may
    be - for an MCAP stream on stdin/stdout, or a FIFO or device (read once, written in place).
    """
    from scanbatch.chain.chain import FilterChain, check_disabled
    from scanbatch.report.text import over_limit, summary_dict, summary_text

    output_path = _one_output(output_path, output_option)
    if as_json:
        json_mode(err=output_path == STDIO)
    refuse_terminals(input_path, output_path)
    options = FilterOptions(
        chains=parse_chains(chains, compat, nodes),
        topics=topics,
        output_topics=parse_renames(renames),
        replace=replace,
        disabled=disabled,
        compat=compat,
        batch_size=batch_size,
        **parse_tf_options(tf_topics, tf_static_topics, static_transforms, tf_wait, cloud_topics, cloud_frame),
    )
    if replace and renames:
        raise ScanbatchError("--replace and --output-topic exclude each other")
    check_disabled(options.chains.values(), disabled)
    if output_path == STDIO or as_json:
        stdout_open("the output recording" if output_path == STDIO else "the --json summary")
    # every parameter checked before any output exists
    chain_warnings([FilterChain(c, disabled, compat) for c in options.chains.values()], strict)
    guards = input_guards(
        input_path, detect_input(input_path)[1], [c.source for c in options.chains.values()], input_path == STDIO
    )
    destination = None if output_path == STDIO else check_output(output_path, guards, force)
    if destination is None:
        check_stdout(guards)
    stream = destination is not None and destination.stream
    choice = choose_output(output_path, fmt, storage, compression, stream=stream)
    if stream and choice.family != MCAP:
        raise ScanbatchError(f"{output_path}: a device or pipe takes only MCAP (--format mcap)")
    report = None
    if report_path:  # plot: per-scan counts for the report's figures
        from scanbatch.report.page import check_report

        check_report(report_path)
        report = check_output(
            report_path, [*guards, destination.guard() if destination else stdout_guard()], force, "--report"
        )
        options.recorders = {}
    try:
        summary = _run(input_path, destination, choice, strict, max_chunk, options, quiet or as_json)
        if not as_json and not quiet:
            click.echo(summary_text(summary), err=True)
        if report is not None:
            from scanbatch.report.page import write_report

            for note in write_report(report, summary, options, options.recorders or {}, command_line()):
                warn(f"--report {report_path}: {note}")
    except (KeyboardInterrupt, Interrupted):
        done = [d.label for d in (destination, report) if d is not None and d.complete]
        if done:  # the interrupt came after the rename: say what is whole
            click.echo(f"scanbatch: {' and '.join(done)} complete before the interrupt, and kept", err=True)
        raise
    for note in summary.damage:
        warn(f"{summary.input}: {note}")
    error, code = None, 0
    if summary.data_lost:
        error = (
            "part of the input could not be read; OUTPUT holds everything that could "
            "(--strict refuses damaged input instead)"
        )
        code = EXIT_DAMAGED
    elif max_changed is not None and (too_changed := over_limit(summary, max_changed)):
        error, code = "; ".join(too_changed) + " (OUTPUT is written)", EXIT_TOO_CHANGED
    if as_json:
        emit_json(summary_dict(summary), error, code)
    elif error:
        click.echo(f"scanbatch: error: {error}", err=True)
    sys.exit(code)


def _one_output(positional: str | None, option: str | None) -> str:
    """OUTPUT, given as the second argument or as -o OUTPUT (not both, not neither)."""
    if positional is not None and option is not None:
        raise ScanbatchError(f"OUTPUT given twice ({positional} and -o {option}): give one")
    if positional is None and option is None:
        raise ScanbatchError(
            "missing OUTPUT: give it after INPUT or as -o OUTPUT, - for stdout (see 'scanbatch filter --help')"
        )
    return positional if positional is not None else option


def _run(
    input_path: str,
    destination: Destination | None,
    choice: OutputChoice,
    strict: bool,
    max_chunk: int,
    options: FilterOptions,
    quiet: bool,
) -> RunSummary:
    reader = open_reader(input_path, strict, max_chunk)
    try:
        with _progress(reader.info.message_count, quiet) as progress:
            return _filter_into(reader, destination, choice, options, progress)
    finally:
        reader.close()


def _filter_into(
    reader: Reader,
    destination: Destination | None,
    choice: OutputChoice,
    options: FilterOptions,
    progress: Callable[[int], None] | None,
) -> RunSummary:
    """Run the filter into OUTPUT through a temporary beside it (or straight into stdout, a device or a pipe)."""
    output_path = STDIO if destination is None else destination.path
    if destination is None or destination.stream:
        stream = None if destination is None else destination.open_stream()
        writer = open_writer(None, choice.family, reader.info, choice.storage, stream, choice.compression)
        try:
            return _write(reader, writer, options, output_path, choice.family, progress)
        except (KeyboardInterrupt, Interrupted) as err:
            stop = err if isinstance(err, Interrupted) else Interrupted()
            sent = getattr(writer, "bytes_written", 0) / 1e6
            where = "on stdout" if destination is None else f"into {output_path}"
            raise Interrupted(
                stop.signum,
                f"the MCAP stream {where} stops short after {sent:.1f} MB: whoever reads it has an incomplete "
                "recording (no summary or index; `mcap recover` can read what arrived)",
            ) from None
    with atomic_output(destination) as temporary:
        writer = open_writer(temporary, choice.family, reader.info, choice.storage, compression=choice.compression)
        return _write(reader, writer, options, output_path, choice.family, progress)


def _write(
    reader: Reader,
    writer: Writer,
    options: FilterOptions,
    output_path: str,
    family: str,
    progress: Callable[[int], None] | None,
) -> RunSummary:
    try:
        summary = run_filter(reader, writer, options, output_path, family, progress)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    for note, messages in writer.lost:  # chunks the writer found damaged while copying them
        note = note.removeprefix(f"{reader.info.path}: ")  # printed after the input's path, as every note is
        if reader.damage.strict:
            raise RefusedDamageError(f"{reader.info.path}: {note} (refused: --strict)")
        summary.damage.append(note)
        summary.messages_written -= messages
        summary.data_lost = True
    return summary


@contextlib.contextmanager
def _progress(total: int | None, quiet: bool) -> Iterator[Callable[[int], None] | None]:
    if quiet or not total or not sys.stderr.isatty():
        yield None
        return
    with click.progressbar(length=total, label="filtering", file=sys.stderr) as bar:
        done = 0

        def update(count: int) -> None:
            nonlocal done
            bar.update(count - done)
            done = count

        yield update


