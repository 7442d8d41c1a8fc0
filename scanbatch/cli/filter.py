"""``scanbatch filter``: filter the scans of INPUT into OUTPUT."""

from __future__ import annotations

import sys
from typing import Any

import click

from scanbatch.api.output_choice import ALL_COMPRESSIONS
from scanbatch.cli import COMMANDS
from scanbatch.cli.options import (
    NODE_HELP,
    max_chunk_option,
    parse_chains,
    parse_cloud_topics,
    parse_renames,
    percent,
    stdout_open,
)
from scanbatch.cli.shell import command_line, emit_json, handles_errors, json_mode, refuse_terminals, warn
from scanbatch.errors import EXIT_DAMAGED, EXIT_TOO_CHANGED, ScanbatchError
from scanbatch.flavour import FLAVOURS
from scanbatch.io import FAMILIES, STDIO

START_HELP = (
    "Keep only the messages logged at or after T. T is seconds after the recording's first message (12.5; "
    "with units: 90s, 1m30s, 250ms), or an absolute time: Unix time in seconds (1700000012.5: any plain number "
    "from 1000000000 on) or ISO 8601 with a time zone (2023-11-14T22:13:32Z). Never nanoseconds."
)


@click.command("filter", short_help=COMMANDS["filter"][2])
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
    "--encoding",
    type=click.Choice(["ros1", "cdr"]),
    help="MCAP OUTPUT's message encoding (cdr: ROS 2); messages in the other one are converted (default: as in "
    "INPUT). A ROS1 bag holds ros1 messages and a ROS 2 bag cdr: converted as needed without this option.",
)
@click.option(
    "--skip-unconvertible",
    is_flag=True,
    help="Leave out (and name in the summary) the topics whose type cannot be converted to OUTPUT's encoding, "
    "instead of refusing the run.",
)
@click.option("--start", metavar="T", help=START_HELP)
@click.option("--end", metavar="T", help="Keep only the messages logged before T (T as for --start).")
@click.option(
    "--include-topic-regex",
    "include_topics",
    multiple=True,
    metavar="RE",
    help="Copy only the original topics whose whole name matches RE (a Python regular expression, as mcap "
    "filter's). Repeatable. Filtered scans are written all the same.",
)
@click.option(
    "--exclude-topic-regex",
    "exclude_topics",
    multiple=True,
    metavar="RE",
    help="Leave out the original topics whose whole name matches RE. Repeatable; not with --include-topic-regex.",
)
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
@click.option(
    "--active",
    "active",
    multiple=True,
    metavar="NAME=FROM:TO",
    help="Run filter NAME only FROM..TO seconds after the first message (instead of its windows). Repeatable.",
)
@click.option(
    "--replay-params",
    is_flag=True,
    help="Apply the parameter changes recorded for the node (--node; dynamic_reconfigure, /parameter_events).",
)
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
    encoding: str | None,
    skip_unconvertible: bool,
    start: str | None,
    end: str | None,
    include_topics: tuple[str, ...],
    exclude_topics: tuple[str, ...],
    compression: str | None,
    compat: str | None,
    disabled: tuple[str, ...],
    active: tuple[str, ...],
    replay_params: bool,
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
    from scanbatch.api.run import filter_recording
    from scanbatch.chain.switches import split_active_options
    from scanbatch.cli.fleet import is_fleet, run_fleet
    from scanbatch.report.text import over_limit, summary_dict, summary_text

    inputs, output_path = _inputs_and_output((input_path, *paths), output_option)
    each: dict[str, Any] = dict(  # what every recording is filtered with, in filter_recording's words
        flavour=compat,
        disable=disabled,
        active=split_active_options(active),
        replay_params=replay_params,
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
        start=start,
        end=end,
        include_topics=include_topics,
        exclude_topics=exclude_topics,
        encoding=encoding,
        skip_unconvertible=skip_unconvertible,
        force=force,
        strict=strict,
    )
    if is_fleet(inputs, output_path):
        sys.exit(
            run_fleet(
                inputs,
                output_path,
                chains=chains,
                nodes=nodes,
                renames=parse_renames(renames),
                clouds=parse_cloud_topics(cloud_topics),
                as_json=as_json,
                quiet=quiet,
                report_path=report_path,
                max_changed=max_changed,
                jobs=jobs,
                scheduler=scheduler,
                **each,
            )
        )
    if scheduler or jobs is not None:
        given = "--scheduler" if scheduler else "--jobs"
        raise ScanbatchError(f"{given} runs several recordings: give several INPUTs or a folder of them, and OUTDIR")
    input_path = inputs[0]
    if as_json:
        json_mode(err=output_path == STDIO)
    refuse_terminals(input_path, output_path)
    chain_paths, node_of = parse_chains(chains, nodes)
    if output_path == STDIO or as_json:
        stdout_open("the output recording" if output_path == STDIO else "the --json summary")
    with _Progress(quiet or as_json) as progress:
        summary = filter_recording(
            input_path,
            output_path,
            chain_paths,
            node=node_of,
            output_topics=parse_renames(renames),
            cloud_topic=parse_cloud_topics(cloud_topics),
            report=report_path,
            progress=progress,
            on_warning=warn,
            command=command_line(),
            **each,
        )
    if not as_json and not quiet:
        click.echo(summary_text(summary), err=True)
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


class _Progress:
    """A progress bar on stderr, when it is a terminal and the recording tells how many messages it holds."""

    def __init__(self, quiet: bool) -> None:
        self.shown = not quiet and sys.stderr.isatty()
        self.bar: Any = None
        self.done = 0

    def __call__(self, done: int, total: int | None) -> None:
        if not self.shown or not total:
            return
        if self.bar is None:
            self.bar = click.progressbar(length=total, label="filtering", file=sys.stderr)
            self.bar.__enter__()
        self.bar.update(done - self.done)
        self.done = done

    def __enter__(self) -> _Progress | None:
        return self if self.shown else None

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
