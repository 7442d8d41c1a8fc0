"""The scanbatch command line: parse, call the library, print. Exit codes are in scanbatch.errors."""

from __future__ import annotations

import contextlib
import functools
import json
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import click

from scanbatch import __version__
from scanbatch.chain.config import FLAVOURS, ChainConfig, load_chain
from scanbatch.errors import EXIT_DAMAGED, EXIT_INTERRUPTED, EXIT_USAGE, Interrupted, RefusedDamageError, ScanbatchError
from scanbatch.io import FAMILIES, STDIO, Reader, Writer, detect_input, open_reader, open_writer, output_family
from scanbatch.io.atomic import atomic_output, check_output
from scanbatch.pipeline import FilterOptions, RunSummary, run_filter


def _fail(message: str, code: int) -> None:
    click.echo(f"scanbatch: error: {message}", err=True)
    sys.exit(code)


def handles_errors(command: Callable) -> Callable:
    """Turn every failure a user can cause into one line on stderr and a documented exit code."""

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except ScanbatchError as err:
            _fail(str(err), err.exit_code)
        except (KeyboardInterrupt, Interrupted):
            _fail("interrupted; nothing is left half-written", EXIT_INTERRUPTED)
        except PermissionError as err:
            _fail(f"{err.filename or 'a file'}: permission denied", EXIT_USAGE)
        except OSError as err:
            where = f"{err.filename}: " if err.filename else ""
            _fail(f"{where}{err.strerror or err}", EXIT_DAMAGED)
        except Exception as err:
            if os.environ.get("SCANBATCH_DEBUG"):
                raise
            _fail(f"internal error ({type(err).__name__}: {err}); SCANBATCH_DEBUG=1 shows where", EXIT_DAMAGED)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="scanbatch")
def cli() -> None:
    """Clean the LaserScans in MCAP, ROS1 bag and ROS 2 bag recordings with laser_filters chains."""


def _parse_chains(values: tuple[str, ...], compat: str | None) -> dict[str | None, ChainConfig]:
    """``--chain FILE`` (all topics) and ``--chain TOPIC=FILE`` (one topic)."""
    chains: dict[str | None, ChainConfig] = {}
    for value in values:
        topic: str | None = None
        path = value
        if not Path(value).exists() and "=" in value:
            topic, path = value.split("=", 1)
        if topic in chains:
            what = f"topic {topic}" if topic else "all topics"
            raise ScanbatchError(f"--chain given twice for {what}")
        chains[topic] = load_chain(path, compat)
    return chains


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
    import math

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
        "tf_wait_ns": round(tf_wait * 1e9),
        "cloud_topics": clouds,
        "cloud_frame": cloud_frame or None,
    }


@cli.command("filter")
@click.argument("input_path", metavar="INPUT")
@click.argument("output_path", metavar="OUTPUT")
@click.option(
    "--chain",
    "chains",
    multiple=True,
    required=True,
    metavar="[TOPIC=]FILE",
    help="laser_filters chain YAML, for every scan topic or (TOPIC=FILE) for one. Repeatable.",
)
@click.option(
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
    "--compat",
    type=click.Choice(FLAVOURS),
    help="Behave as this laser_filters release (default: the chain file's layout decides).",
)
@click.option("--disable", "disabled", multiple=True, metavar="NAME", help="Skip the filter of this name. Repeatable.")
@click.option("--batch-size", type=click.IntRange(1), default=256, show_default=True, help="Scans per batch.")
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
@click.option("--force", is_flag=True, help="Replace OUTPUT if it exists.")
@click.option("--strict", is_flag=True, help="Any damage in INPUT is an error (default: recover what can be read).")
@click.option(
    "--json", "as_json", is_flag=True, help="Print the summary as JSON (on stdout, or stderr when OUTPUT is -)."
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no summary.")
@click.option(
    "--report", "report_path", metavar="FILE", help="Also write the run as a page: .html or .md, with figures."
)
@handles_errors
def filter_command(
    input_path: str,
    output_path: str,
    chains: tuple[str, ...],
    topics: tuple[str, ...],
    renames: tuple[str, ...],
    replace: bool,
    fmt: str | None,
    storage: str | None,
    compat: str | None,
    disabled: tuple[str, ...],
    batch_size: int,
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
    report_path: str | None,
) -> None:
    """Filter the scans of INPUT and write OUTPUT: every original message plus the filtered scans.

    INPUT is an MCAP file, a ROS1 bag or a ROS 2 bag (directory, or a file in it), told by content.
    OUTPUT's extension picks its format: .mcap, .bag, or none for a ROS 2 bag directory. Either may
    be - for an MCAP stream on stdin/stdout.
    """
    from scanbatch.chain.chain import FilterChain, check_disabled
    from scanbatch.report import summary_dict, summary_text

    options = FilterOptions(
        chains=_parse_chains(chains, compat),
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
    for config in options.chains.values():
        FilterChain(config, disabled, compat)  # every parameter checked before any output exists
    family = output_family(output_path, fmt)
    if output_path != STDIO:
        check_output(Path(output_path), detect_input(input_path)[1], force)
    if report_path:  # plot: per-scan counts for the report's figures
        from scanbatch.report_page import check_report

        check_report(report_path)
        options.recorders = {}
    reader = open_reader(input_path, strict)
    try:
        with _progress(reader.info.message_count, quiet) as progress:
            summary = _filter_into(reader, output_path, family, storage, options, progress)
    finally:
        reader.close()
    if as_json:
        click.echo(json.dumps(summary_dict(summary), indent=2), err=output_path == STDIO)
    elif not quiet:
        click.echo(summary_text(summary), err=True)
    if report_path:
        from scanbatch.report_page import write_report

        write_report(report_path, summary, options, options.recorders or {})
    for note in summary.damage:
        click.echo(f"scanbatch: warning: {summary.input}: {note}", err=True)
    if summary.data_lost:
        click.echo(
            "scanbatch: error: part of the input could not be read; OUTPUT holds everything that could "
            "(--strict refuses damaged input instead)",
            err=True,
        )
        sys.exit(EXIT_DAMAGED)


def _filter_into(
    reader: Reader,
    output_path: str,
    family: str,
    storage: str | None,
    options: FilterOptions,
    progress: Callable[[int], None] | None,
) -> RunSummary:
    """Run the filter into OUTPUT through a temporary file beside it (or straight into stdout)."""
    if output_path == STDIO:
        return _write(reader, open_writer(None, family, reader.info, storage), options, output_path, family, progress)
    with atomic_output(Path(output_path)) as temporary:
        writer = open_writer(temporary, family, reader.info, storage)
        return _write(reader, writer, options, output_path, family, progress)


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
@click.argument("input_path", metavar="INPUT")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@handles_errors
def info_command(input_path: str, as_json: bool) -> None:
    """Show INPUT's format, time span and topics (for scan topics: beams per scan and rate)."""
    import dataclasses

    from scanbatch.info import inspect_recording

    reader = open_reader(input_path)
    try:
        info = inspect_recording(reader)
    finally:
        reader.close()
    if as_json:
        click.echo(json.dumps(dataclasses.asdict(info) | {"duration_s": info.duration_s}, indent=2))
        sys.exit(EXIT_DAMAGED if reader.damage.lost else 0)
    storage = f", storage {info.storage}" if info.storage else ""
    compression = f", {info.compression} compression" if info.compression else ""
    click.echo(f"{info.path}: {info.format}{storage}{compression}")
    if info.start_ns is not None:
        click.echo(
            f"  {info.messages} messages, {info.duration_s:.3f} s "
            f"({info.start_ns / 1e9:.3f} .. {info.end_ns / 1e9:.3f})"
        )
    for topic in info.topics:
        line = f"  {topic.topic}: {topic.type} [{topic.encoding}], {topic.messages} messages"
        if topic.beams:
            span = str(topic.beams[0]) if len(topic.beams) == 1 else f"{topic.beams[0]}..{topic.beams[-1]}"
            rate = f", {topic.rate_hz:.2f} Hz" if topic.rate_hz else ""
            line += f", {span} beams{rate}"
        click.echo(line)
    for note in info.damage:
        click.echo(f"scanbatch: warning: {info.path}: {note}", err=True)
    if reader.damage.lost:
        sys.exit(EXIT_DAMAGED)


@cli.command("filters")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@handles_errors
def filters_command(as_json: bool) -> None:
    """Document every filter type: purpose, parameters, defaults, and differences from the C++."""
    from scanbatch.catalog import catalog, catalog_text

    entries = catalog()
    click.echo(json.dumps(entries, indent=2) if as_json else catalog_text(entries))


@cli.command("check")
@click.argument("chain_path", metavar="CHAIN")
@click.option("--compat", type=click.Choice(FLAVOURS), help="Read the chain as this laser_filters release.")
@handles_errors
def check_command(chain_path: str, compat: str | None) -> None:
    """Validate a chain file without a recording."""
    from scanbatch.chain.chain import FilterChain

    chain = FilterChain(load_chain(chain_path, compat))
    click.echo(f"{chain_path}: ok, {len(chain.stats)} filters, read as {chain.flavour}")
    for stats in chain.stats:
        click.echo(f"  {stats.name}: {stats.type}{'' if stats.enabled else ' (disabled)'}")


# -- plot (issue 5): one scan before/after the chain, and the run over time ---------------------------


@cli.command("plot")
@click.argument("input_path", metavar="INPUT")
@click.option("--topic", default="/scan", show_default=True, help="The LaserScan topic to plot.")
@click.option("--chain", "chain_path", metavar="FILE", help="Run this chain (default: compare with TOPIC_filtered).")
@click.option("--filtered-topic", metavar="TOPIC", help="Without --chain: the filtered scans' topic.")
@click.option("--at", type=float, metavar="SECONDS", help="The scan nearest this many seconds after the first.")
@click.option("--index", type=click.IntRange(0), metavar="N", help="The N-th scan of the topic (0-based; default 0).")
@click.option("--timeline", is_flag=True, help="Also draw every scan of the run over time (FILE_timeline.png).")
@click.option("--compat", type=click.Choice(FLAVOURS), help="Behave as this laser_filters release.")
@click.option("--disable", "disabled", multiple=True, metavar="NAME", help="Skip the filter of this name. Repeatable.")
@click.option("-o", "--output", "output_path", required=True, metavar="FILE", help="The figure: .png or .svg.")
@handles_errors
def plot_command(
    input_path: str,
    topic: str,
    chain_path: str | None,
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
    from scanbatch.chain.chain import check_disabled
    from scanbatch.plot.command import PlotRequest, result_lines, run_plot

    if at is not None and index is not None:
        raise ScanbatchError("--at and --index exclude each other")
    if chain_path is None and (disabled or compat):
        raise ScanbatchError("--disable and --compat need --chain")
    chain = load_chain(chain_path, compat) if chain_path else None
    if chain is not None:
        check_disabled([chain], disabled)
    request = PlotRequest(input_path, output_path, topic, chain, disabled, compat, filtered_topic, at, index, timeline)
    result = run_plot(request)
    click.echo("\n".join(result_lines(result)))
