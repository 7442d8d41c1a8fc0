"""The scanbatch command line: parse, call the library, print. Exit codes are in scanbatch.errors."""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import click

from scanbatch import __version__
from scanbatch.chain.config import ChainConfig, load_chain
from scanbatch.errors import (
    EXIT_DAMAGED,
    EXIT_TOO_CHANGED,
    EXIT_USAGE,
    Interrupted,
    RefusedDamageError,
    ScanbatchError,
)
from scanbatch.flavour import FLAVOURS
from scanbatch.io import FAMILIES, MCAP, STDIO, Reader, Writer, detect_input, open_reader, open_writer
from scanbatch.io.atomic import atomic_output
from scanbatch.io.destination import Destination, check_output, check_stdout, input_guards, stdout_guard
from scanbatch.output_choice import ALL_COMPRESSIONS, OutputChoice, choose_output
from scanbatch.pipeline import FilterOptions, RunSummary, run_filter
from scanbatch.shell import (
    ScanbatchGroup,
    command_line,
    emit_json,
    fail,
    json_mode,
    pipe_closed,
    refuse_terminals,
    warn,
)


def handles_errors(command: Callable) -> Callable:
    """Turn every failure a user can cause into one line on stderr and a documented exit code."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except ScanbatchError as err:
            fail(str(err), err.exit_code)
        except (KeyboardInterrupt, Interrupted) as err:
            stop = err if isinstance(err, Interrupted) else Interrupted()
            fail(f"interrupted ({stop.name}); {stop.detail or 'nothing is left half-written'}", stop.exit_code)
        except BrokenPipeError:  # whoever read stdout stopped reading (`| head`)
            pipe_closed()
        except PermissionError as err:
            fail(f"{err.filename or 'a file'}: permission denied", EXIT_USAGE)
        except OSError as err:
            where = f"{err.filename}: " if err.filename else ""
            fail(f"{where}{err.strerror or err}", EXIT_DAMAGED)
        except Exception as err:
            if os.environ.get("SCANBATCH_DEBUG"):
                raise
            fail(f"internal error ({type(err).__name__}: {err}); SCANBATCH_DEBUG=1 shows where", EXIT_DAMAGED)

    return wrapper


@click.group(name="scanbatch", cls=ScanbatchGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="scanbatch")
def cli() -> None:
    """Clean the LaserScans in MCAP, ROS1 bag and ROS 2 bag recordings with laser_filters chains."""


def _parse_chains(
    values: tuple[str, ...], compat: str | None, nodes: tuple[str, ...] = ()
) -> dict[str | None, ChainConfig]:
    """``--chain FILE`` (all topics) and ``--chain TOPIC=FILE`` (one topic), each read for its ``--node``.

    ``--node TOPIC=NODE`` with a chain for all topics reads that file's NODE for TOPIC: one file may hold
    the chains of several nodes (a front and a rear laser's).
    """
    node_of: dict[str | None, str] = {}
    for value in nodes:
        topic, sep, node = value.rpartition("=")
        if (sep and not topic) or not node:
            raise ScanbatchError(f"--node {value!r}: write NODE or TOPIC=NODE, e.g. /scan_rear=rear_filter")
        node_of[topic or None] = node
    paths: dict[str | None, str] = {}
    for value in values:
        topic: str | None = None
        path = value
        if not Path(value).exists() and "=" in value:
            topic, path = value.split("=", 1)
        if topic in paths:
            what = f"topic {topic}" if topic else "all topics"
            raise ScanbatchError(f"--chain given twice for {what}")
        paths[topic] = path
    borrowed = False
    for topic in node_of:
        if topic is not None and topic not in paths:
            if None not in paths:
                raise ScanbatchError(f"--node {topic}={node_of[topic]}: no --chain for topic {topic}")
            paths[topic] = paths[None]
            borrowed = True
    chains = {}
    for topic, path in paths.items():
        try:
            chains[topic] = load_chain(path, compat, node_of.get(topic, node_of.get(None)))
        except ScanbatchError:
            if topic is not None or not borrowed or None in node_of:
                raise
            # FILE holds several nodes' chains and --node TOPIC=NODE took its nodes: it serves those topics only
    return chains


def _chain_warnings(chains: list[Any], strict: bool) -> None:
    """Say each warning of the chains once (or, with --strict, refuse the first)."""
    notes = list(dict.fromkeys(note for chain in chains for note in chain.warnings))
    if strict and notes:
        more = len(notes) - 1
        more = f"; {more} more warning{'s' if more > 1 else ''}" if more else ""
        raise ScanbatchError(f"{notes[0]} (refused: --strict{more})")
    for note in notes:
        warn(note)


_NODE_HELP = "The node whose chain to read, in a file with chains for several nodes."


def _parse_renames(values: tuple[str, ...]) -> dict[str, str]:
    renames = {}
    for value in values:
        source, sep, target = value.partition("=")
        if not sep or not source or not target:
            raise ScanbatchError(f"--output-topic {value!r}: write SRC=DST, e.g. /scan=/scan_clean")
        if target in renames.values():
            raise ScanbatchError(f"--output-topic {value!r}: two topics cannot both be filtered into {target}")
        renames[source] = target
    return renames


def _parse_tf_options(
    tf_topics: tuple[str, ...],
    tf_static_topics: tuple[str, ...],
    static_transforms: tuple[tuple, ...],
    tf_wait: float,
    cloud_topics: tuple[str, ...],
    cloud_frame: str | None,
) -> dict[str, Any]:
    """tf: the transform and point-cloud options of ``filter`` as FilterOptions fields."""
    records = []
    for parent, child, *numbers in static_transforms:
        from scanbatch.tf.buffer import static_transform  # loads scipy: only when transforms are given

        if not parent or not child or parent.lstrip("/") == child.lstrip("/"):
            raise ScanbatchError(f"--static-transform {parent!r} {child!r}: give two different frame names")
        if not all(math.isfinite(v) for v in numbers):
            raise ScanbatchError(f"--static-transform {parent} {child}: x y z yaw pitch roll must be finite numbers")
        records.append(static_transform(parent, child, *numbers))
    clouds: dict[str | None, str] = {}
    for value in cloud_topics:
        source, sep, target = value.rpartition("=")
        if (sep and not source) or not target:
            raise ScanbatchError(f"--cloud-topic {value!r}: write TOPIC or SCAN_TOPIC=TOPIC, e.g. /scan=/cloud")
        clouds[source or None] = target
    if clouds and not cloud_frame:
        raise ScanbatchError("--cloud-topic needs --cloud-frame FRAME, the frame the clouds are given in")
    if cloud_frame and not clouds:
        raise ScanbatchError("--cloud-frame needs --cloud-topic TOPIC, where the clouds go")
    return {
        "tf_topics": tf_topics or ("/tf",),
        "tf_static_topics": tf_static_topics or ("/tf_static",),
        "tf_required": tf_topics + tf_static_topics,
        "static_transforms": tuple(records),
        "tf_wait_ns": _wait_ns(tf_wait),
        "cloud_topics": clouds,
        "cloud_frame": cloud_frame or None,
    }


def _wait_ns(seconds: float) -> int:
    """--tf-wait in nanoseconds: ``inf`` (or any wait longer than a recording) waits until the end of the input."""
    if math.isnan(seconds):
        raise ScanbatchError("--tf-wait nan: give a number of seconds (inf waits until the end of the input)")
    return min(round(seconds * 1e9) if math.isfinite(seconds) else 1 << 62, 1 << 62)


def _stdout_open(what: str) -> None:
    """Refuse to start when standard output is closed (``>&-``) and ``what`` would go there."""
    if sys.stdout is None:
        raise ScanbatchError(f"standard output is closed; {what} would be lost (redirect it to a file or /dev/null)")


def _max_chunk_option(command: Callable) -> Callable:
    """``--max-chunk-size SIZE``: the most a chunk (or compressed message) may decompress to; larger is damage."""
    from scanbatch.io.inflate import DEFAULT_MAX_CHUNK, format_size, parse_size

    def parse(_ctx: click.Context, _param: click.Parameter, value: Any) -> int:
        try:
            return parse_size(value) if isinstance(value, str) else value
        except ScanbatchError as err:
            raise click.BadParameter(str(err).split(": ", 1)[1]) from None

    return click.option(
        "--max-chunk-size",
        "max_chunk",
        metavar="SIZE",
        default=format_size(DEFAULT_MAX_CHUNK),
        show_default=True,
        callback=parse,
        help="The most a chunk or compressed message may decompress to (memory); a larger one is damage.",
    )(command)


def _percent(ctx: click.Context, param: click.Parameter, value: str | None) -> float | None:
    """``--max-changed 20%`` (or ``20``): a percentage from 0 to 100."""
    if value is None:
        return None
    try:
        percent = float(value.strip().removesuffix("%"))
    except ValueError:
        percent = math.nan
    if not 0 <= percent <= 100:
        raise click.BadParameter(f"{value!r}: give a percentage from 0 to 100, e.g. 20%")
    return percent


@cli.command("filter")
@click.argument("input_path", metavar="INPUT")
@click.argument("paths", metavar="[INPUT...] OUTPUT", nargs=-1)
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
@click.option("--node", "nodes", multiple=True, metavar="[TOPIC=]NODE", help=f"{_NODE_HELP} Repeatable: one per topic.")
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
@_max_chunk_option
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
    callback=_percent,
    metavar="PCT",
    help="Exit 4 when the chain changed more than PCT % of a topic's beams (changed, cut or dropped).",
)
@click.option(
    "--report", "report_path", metavar="FILE", help="Also write the run as a page: .html or .md, with figures."
)
@click.option(
    "-j",
    "--jobs",
    type=click.IntRange(1),
    metavar="N",
    help="Several INPUTs: filter N recordings at once, in worker processes (default: one per core).",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    help="Several INPUTs: filter them on the Dask cluster of this scheduler (tcp://HOST:8786; scanbatch[dask]).",
)
@handles_errors
def filter_command(
    input_path: str,
    paths: tuple[str, ...],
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
    jobs: int | None,
    scheduler: str | None,
) -> None:
    """Filter the scans of INPUT and write OUTPUT: every original message plus the filtered scans.

    INPUT is an MCAP file, a ROS1 bag or a ROS 2 bag (directory, or a file in it), told by content.
    OUTPUT's extension picks its format: .mcap, .bag, or none for a ROS 2 bag directory. Either may
    be - for an MCAP stream on stdin/stdout, or a FIFO or device (read once, written in place).

    Several INPUTs (recordings, ROS 2 bag folders, folders searched for recordings, globs, s3:// URLs) go
    into the folder OUTPUT (OUTDIR), which mirrors their paths, on all cores (--jobs) or a Dask cluster
    (--scheduler); a rerun skips the recordings already done the same way.
    """
    from scanbatch.chain.chain import FilterChain, check_disabled
    from scanbatch.cli_fleet import is_fleet, run_fleet
    from scanbatch.report import over_limit, summary_dict, summary_text

    inputs, output_path = _inputs_and_output((input_path, *paths), output_option)
    if is_fleet(inputs, output_path):
        code = run_fleet(
            inputs,
            output_path,
            chains=chains,
            nodes=nodes,
            renames=_parse_renames(renames),
            cloud_topics=cloud_topics,
            as_json=as_json,
            quiet=quiet,
            report_path=report_path,
            flavour=compat,
            disable=disabled,
            topics=topics,
            replace=replace,
            format=fmt,
            storage=storage,
            compression=compression,
            batch_size=batch_size,
            max_chunk_size=max_chunk,
            tf_topics=tf_topics,
            tf_static_topics=tf_static_topics,
            static_transforms=static_transforms,
            tf_wait=tf_wait,
            cloud_frame=cloud_frame,
            force=force,
            strict=strict,
            max_changed=max_changed,
            jobs=jobs,
            scheduler=scheduler,
        )
        sys.exit(code)
    if scheduler:
        raise ScanbatchError(
            "--scheduler runs several recordings: give several INPUTs or a folder of them, and OUTDIR"
        )
    input_path = inputs[0]
    if as_json:
        json_mode(err=output_path == STDIO)
    refuse_terminals(input_path, output_path)
    options = FilterOptions(
        chains=_parse_chains(chains, compat, nodes),
        topics=topics,
        output_topics=_parse_renames(renames),
        replace=replace,
        disabled=disabled,
        compat=compat,
        batch_size=batch_size,
        **_parse_tf_options(tf_topics, tf_static_topics, static_transforms, tf_wait, cloud_topics, cloud_frame),
    )
    if replace and renames:
        raise ScanbatchError("--replace and --output-topic exclude each other")
    check_disabled(options.chains.values(), disabled)
    if output_path == STDIO or as_json:
        _stdout_open("the output recording" if output_path == STDIO else "the --json summary")
    # every parameter checked before any output exists
    _chain_warnings([FilterChain(c, disabled, compat) for c in options.chains.values()], strict)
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
        from scanbatch.report_page import check_report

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
            from scanbatch.report_page import write_report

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


def _inputs_and_output(paths: tuple[str, ...], option: str | None) -> tuple[tuple[str, ...], str]:
    """INPUT... and OUTPUT, given as the last argument or as -o OUTPUT (not both, not neither)."""
    if option is not None:
        if option in paths[1:]:
            raise ScanbatchError(f"OUTPUT given twice ({option} and -o {option}): give one")
        return paths, option
    if len(paths) == 1:
        raise ScanbatchError(
            "missing OUTPUT: give it after INPUT or as -o OUTPUT, - for stdout (see 'scanbatch filter --help')"
        )
    return paths[:-1], paths[-1]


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


@cli.command("info")
@click.argument("input_paths", metavar="INPUT...", nargs=-1, required=True)
@click.option("--full", is_flag=True, help="Read every message (default: the recording's summary where it has one).")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output (a list with several INPUTs).")
@_max_chunk_option
@handles_errors
def info_command(input_paths: tuple[str, ...], full: bool, as_json: bool, max_chunk: int) -> None:
    """Show each INPUT's format, compression, time span and topics; per scan topic its rate and first scan
    (frame, beams, angles, ranges, intensities), as a chain author needs them."""
    from scanbatch.info import info_dict, info_lines, inspect

    _stdout_open("the description")
    documents, code = [], 0
    for path in input_paths:
        try:
            info, lost = inspect(path, full, max_chunk)
        except ScanbatchError as err:  # one bad INPUT among several: say so, go on with the others
            if len(input_paths) == 1:
                raise
            documents.append({"path": path, "error": str(err), "exit_code": err.exit_code})
            if not as_json:
                click.echo(f"scanbatch: error: {err}", err=True)
            code = max(code, err.exit_code)
            continue
        code = max(code, EXIT_DAMAGED if lost else 0)
        documents.append(info_dict(info))
        if not as_json:
            click.echo("\n".join(info_lines(info)))
        for note in info.damage:  # on stderr either way (and in the JSON's "damage")
            warn(f"{info.path}: {note}")
    if as_json:
        click.echo(json.dumps(documents[0] if len(input_paths) == 1 else documents, indent=2))
    sys.exit(code)


@cli.command("filters")
@click.argument("name", required=False)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output (every detail).")
@handles_errors
def filters_command(name: str | None, as_json: bool) -> None:
    """List the filter types, or show NAME's (a type, or its start): parameters, defaults, differences from the C++."""
    from scanbatch.filters.catalog import catalog, catalog_text, find_entries, short_text

    _stdout_open("the list of filters")
    entries = catalog() if name is None else find_entries(catalog(), name)
    if as_json:
        click.echo(json.dumps(entries, indent=2))
    else:
        click.echo(short_text(entries) if name is None else catalog_text(entries))


@cli.command("check")
@click.argument("chain_path", metavar="CHAIN")
@click.option("--compat", type=click.Choice(FLAVOURS), help="Read the chain as this laser_filters release.")
@click.option("--node", metavar="NODE", help=_NODE_HELP)
@click.option("--strict", is_flag=True, help="A chain ROS reads otherwise than it seems to say is an error.")
@handles_errors
def check_command(chain_path: str, compat: str | None, node: str | None, strict: bool) -> None:
    """Validate a chain file without a recording; print every filter's parameters as it runs with them."""
    from scanbatch.chain.chain import FilterChain
    from scanbatch.chain.effective import parameters_text

    _stdout_open("the verdict")
    chain = FilterChain(load_chain(chain_path, compat, node))
    _chain_warnings([chain], strict)
    where = f", node {chain.config.node}" if chain.config.node else ""
    click.echo(f"{chain_path}: ok, {len(chain.stats)} filters, read as {chain.flavour}{where}")
    if chain.stats:
        click.echo(parameters_text(chain))


# -- plot (issue 5): one scan before/after the chain, and the run over time ---------------------------


@cli.command("plot")
@click.argument("input_path", metavar="INPUT")
@click.option("-t", "--topic", help="The LaserScan topic to plot (default: the recording's only one, else /scan).")
@click.option(
    "-c", "--chain", "chain_path", metavar="FILE", help="Run this chain (default: compare with TOPIC_filtered)."
)
@click.option("--node", metavar="NODE", help=_NODE_HELP)
@click.option("--filtered-topic", metavar="TOPIC", help="Without --chain: the filtered scans' topic.")
@click.option(
    "--at", type=click.FloatRange(0), metavar="SECONDS", help="The scan nearest this many seconds after the first."
)
@click.option("--index", type=click.IntRange(0), metavar="N", help="The N-th scan of the topic (0-based; default 0).")
@click.option("--timeline", is_flag=True, help="Also draw every scan of the run over time (FILE_timeline.png).")
@click.option("--compat", type=click.Choice(FLAVOURS), help="Behave as this laser_filters release.")
@click.option("--disable", "disabled", multiple=True, metavar="NAME", help="Skip the filter of this name. Repeatable.")
@click.option("-o", "--output", "output_path", required=True, metavar="FILE", help="The figure: .png or .svg.")
@handles_errors
def plot_command(
    input_path: str,
    topic: str | None,
    chain_path: str | None,
    node: str | None,
    filtered_topic: str | None,
    at: float | None,
    index: int | None,
    timeline: bool,
    compat: str | None,
    disabled: tuple[str, ...],
    output_path: str,
) -> None:
    """Draw one scan of INPUT in its laser's x/y plane: raw points, filtered points, and which filter removed what.

    With --chain the chain runs on that scan filter by filter; without, TOPIC is compared with the
    recording's TOPIC_filtered (a `scanbatch filter` output). Needs matplotlib (scanbatch[plot]).
    """
    from scanbatch.chain.chain import FilterChain, check_disabled
    from scanbatch.plot.command import PlotRequest, result_lines, run_plot

    if at is not None and index is not None:
        raise ScanbatchError("--at and --index exclude each other")
    _stdout_open("what the plot shows")
    if chain_path is None and (disabled or compat or node):
        raise ScanbatchError("--disable, --compat and --node need --chain")
    chain = load_chain(chain_path, compat, node) if chain_path else None
    if chain is not None:
        check_disabled([chain], disabled)
        _chain_warnings([FilterChain(chain, disabled, compat)], strict=False)
    request = PlotRequest(input_path, output_path, topic, chain, disabled, compat, filtered_topic, at, index, timeline)
    result = run_plot(request)
    click.echo("\n".join(result_lines(result)))
