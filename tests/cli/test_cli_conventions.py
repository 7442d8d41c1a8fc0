"""The conventions of the neighbouring tools (issue 13 items 7-14, 16, 17): binary output refused at a terminal,
a closed pipe stops quietly, signals exit 128 + N, --json always parses, one-line usage errors, short options,
option checks, "did you mean", exit codes, and the chain's totals with --max-changed."""

from __future__ import annotations

import json
import os
import pty
import select
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from recordings import decode_scan, read_back, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans

CHAIN = """scan_filter_chain:
- name: range
  type: laser_filters/LaserScanRangeFilter
  params: {lower_threshold: 0.3, upper_threshold: 4.0, lower_replacement_value: .nan, upper_replacement_value: .inf}
- name: interpolation
  type: laser_filters/InterpolationFilter
"""


@pytest.fixture
def chain(tmp_path) -> Path:
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


@pytest.fixture(scope="module")
def big(tmp_path_factory) -> Path:
    """A recording whose output is far larger than a pipe's buffer."""
    folder = tmp_path_factory.mktemp("big")
    return write_recording(folder / "big.mcap", "mcap", "cdr", scans_from_batch(simulate_scans(1500, beams=720)))


def _scans(n: int = 40):
    return scans_from_batch(simulate_scans(n, beams=120, fov=5.0, seed=2))


def _scanbatch(*args, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "scanbatch", *map(str, args)], **kwargs)


# -- item 7: binary to a terminal ------------------------------------------------------------------------


def test_binary_output_to_a_terminal_is_refused_and_so_is_input_from_one(tmp_path, chain):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    leader, follower = pty.openpty()
    try:
        done = subprocess.run(
            [sys.executable, "-m", "scanbatch", "filter", source, "-", "-c", chain],
            stdout=follower,
            stderr=subprocess.PIPE,
            timeout=60,
        )
        assert done.returncode == 2
        assert done.stderr.decode().startswith("scanbatch: error: OUTPUT is - but stdout is a terminal")
        assert b"screw up your terminal" in done.stderr and done.stderr.count(b"\n") == 1
        assert not select.select([leader], [], [], 0.2)[0]  # not a byte went to the terminal
        typed = subprocess.run(
            [sys.executable, "-m", "scanbatch", "filter", "-", tmp_path / "out.mcap", "-c", chain],
            stdin=follower,
            capture_output=True,
            timeout=60,
        )
        assert typed.returncode == 2 and b"stdin is a terminal" in typed.stderr
        assert not (tmp_path / "out.mcap").exists()
    finally:
        os.close(leader)
        os.close(follower)


# -- item 8: a closed pipe ------------------------------------------------------------------------------


def test_a_closed_pipe_stops_quietly_with_141(big, chain):
    """`scanbatch filter big.mcap - | head -c 50000`: no message, 128 + SIGPIPE as the shell shows for `cat`."""
    process = _scanbatch("filter", big, "-", "-c", chain, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    head = process.stdout.read(50_000)
    process.stdout.close()
    stderr = process.stderr.read()
    process.wait(timeout=60)
    assert head.startswith(b"\x89MCAP0\r\n")
    assert process.returncode == 141 and stderr == b""
    shell = subprocess.run(
        ["bash", "-c", f'{sys.executable} -m scanbatch filter {big} - -c {chain} | head -c 1000 >/dev/null; '
         'echo "${PIPESTATUS[0]}"'],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert shell.stdout.strip() == "141" and shell.stderr == ""


# -- items 9, 10: signals -------------------------------------------------------------------------------


@pytest.mark.parametrize("signum,code,name", [(signal.SIGINT, 130, "SIGINT"), (signal.SIGTERM, 143, "SIGTERM")])
def test_an_interrupt_while_writing_to_stdout_says_the_stream_stops_short(signum, code, name, big, chain):
    process = _scanbatch("filter", big, "-", "-c", chain, "-q", stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    received = process.stdout.read(200_000)  # the run is under way, blocked on the full pipe
    process.send_signal(signum)
    received += process.stdout.read()  # drain, so the writer can stop
    stderr = process.stderr.read().decode()
    process.wait(timeout=60)
    assert received.startswith(b"\x89MCAP0\r\n")
    assert process.returncode == code, stderr
    assert stderr.startswith(f"scanbatch: error: interrupted ({name}); the MCAP stream on stdout stops short after")
    assert "nothing is left half-written" not in stderr and stderr.count("\n") == 1


# -- item 11: --json always parses ----------------------------------------------------------------------


def _bag_without_metadata(tmp_path: Path) -> Path:
    """A ROS 2 bag whose metadata.yaml is gone: read from its database, with a warning (exit 0)."""
    source = write_recording(tmp_path / "bag", "rosbag2", "sqlite3", _scans())
    (source / "metadata.yaml").unlink()
    return source


@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_json_with_output_on_stdout_is_the_only_thing_on_stderr(quiet, tmp_path, chain):
    source = _bag_without_metadata(tmp_path)
    done = subprocess.run(
        [sys.executable, "-m", "scanbatch", "filter", source, "-", "-c", chain, "--json", *quiet],
        capture_output=True,
        timeout=60,
    )
    assert done.returncode == 0
    document = json.loads(done.stderr)  # all of stderr is one document
    assert document["exit_code"] == 0 and document["error"] is None
    assert any("ros2 bag reindex" in w for w in document["warnings"])
    assert document["topics"][0]["scans_out"] == 40
    assert done.stdout.startswith(b"\x89MCAP0\r\n")


def test_json_says_lost_data_and_refusals_inside_the_document(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(80), chunk_size=20_000)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(source.read_bytes()[: source.stat().st_size * 2 // 3])
    lost = run_cli("filter", cut, tmp_path / "out.mcap", "-c", chain, "--json")
    document = json.loads(lost.stdout)
    assert lost.exit_code == 1 and document["exit_code"] == 1 and "could not be read" in document["error"]
    assert any("cut off" in w for w in document["warnings"]) and "warning" not in lost.stderr
    refused = run_cli("filter", source, tmp_path / "o.mcap", "-c", chain, "--json", "-t", "/nope")
    assert refused.exit_code == 2
    assert json.loads(refused.stdout) == {
        "warnings": [],
        "error": "topic /nope is not in the recording (LaserScan topics: /scan)",
        "exit_code": 2,
    }
    assert refused.stderr.startswith("scanbatch: error: topic /nope")  # and for people, on stderr


# -- item 12: usage errors ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args,words",
    [
        (["filter", "in.mcap", "-c", "c.yaml"], "missing OUTPUT"),
        (["filter"], "missing argument 'INPUT'"),
        (["filter", "a", "b", "--chian", "c"], "no such option '--chian'"),
        (["filter", "a", "b", "-c", "c", "--format", "bag"], "invalid value for '--format'"),
        (["filter", "a", "b", "-c"], "option '-c' requires an argument"),
        (["fliter"], "no such command 'fliter'"),
        (["info"], "missing argument 'INPUT...'"),
    ],
)
def test_usage_errors_are_one_line_with_where_to_look(args, words):
    done = subprocess.run([sys.executable, "-m", "scanbatch", *args], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith("scanbatch: error: ") and done.stderr.count("\n") == 1, done.stderr
    assert words in done.stderr and "--help'" in done.stderr


# -- items 13, 14: options -------------------------------------------------------------------------------


def test_short_options_and_output_as_an_option(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "none", _scans(), more_scans={"/rear": _scans(5)})
    output = tmp_path / "out.bag"
    result = run_cli("filter", source, "-o", output, "-c", chain, "-t", "/scan", "-q")
    assert result.exit_code == 0 and result.output == ""
    assert {m.topic for m in read_back(output)} >= {"/scan_filtered"} and "/rear_filtered" not in {
        m.topic for m in read_back(output)
    }
    assert run_cli("filter", source, "-o", output, "-c", chain, "-q").exit_code == 2  # exists
    assert run_cli("filter", source, "-o", output, "-c", chain, "-q", "-f").exit_code == 0
    twice = run_cli("filter", source, output, "-o", output, "-c", chain)
    assert twice.exit_code == 2 and "OUTPUT given twice" in twice.stderr


def test_plot_takes_the_same_short_options(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans(), topic="/front")
    result = run_cli("plot", source, "-t", "/front", "-c", chain, "-o", tmp_path / "p.png")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "p.png").read_bytes().startswith(b"\x89PNG")


def test_options_that_would_be_ignored_are_refused(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "none", _scans(), more_scans={"/rear": _scans(5)})
    cases = [
        (["-t", "/scan", "--output-topic", "/rear=/rr"], "--output-topic /rear=/rr: /rear is not filtered"),
        (["--storage", "sqlite3"], "--storage sqlite3 is for ROS 2 bag outputs"),
    ]
    for args, message in cases:
        result = run_cli("filter", source, tmp_path / "out.mcap", "-c", chain, *args)
        assert result.exit_code == 2 and message in result.stderr, result.stderr
    assert not (tmp_path / "out.mcap").exists()


def test_typos_in_topics_and_filter_names_get_a_suggestion(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.bag", "rosbag1", "none", _scans(), topic="/laser_scanner/scan")
    slash = run_cli("filter", source, tmp_path / "o.bag", "-c", chain, "--topic", "laser_scanner/scan")
    assert slash.exit_code == 2 and "did you mean /laser_scanner/scan?" in slash.stderr
    typo = run_cli("filter", source, tmp_path / "o.bag", "-c", chain, "--disable", "interpolaton")
    assert typo.exit_code == 2 and "did you mean 'interpolation'?" in typo.stderr


# -- item 16: exit codes --------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [["filter", "-c", "CHAIN", "-o", "OUT"], ["info"], ["plot", "-o", "OUT.png"]])
def test_not_a_recording_is_exit_3_for_every_command(command, tmp_path, chain, run_cli):
    junk = tmp_path / "junk.bag"
    junk.write_bytes(os.urandom(4096))
    header_only = tmp_path / "cut.bag"
    header_only.write_bytes(b"#ROSBAG V2.0\n\x05\x00")
    replace = {"CHAIN": str(chain), "OUT": str(tmp_path / "out.mcap"), "OUT.png": str(tmp_path / "p.png")}
    for bad in (junk, header_only):
        result = run_cli(command[0], bad, *[replace.get(a, a) for a in command[1:]])
        assert result.exit_code == 3, result.output
    bad_chain = tmp_path / "bad.yaml"
    bad_chain.write_text("scan_filter_chain: [{name: x, type: laser_filters/Nope}]\n")
    if command[0] == "filter":  # a bad chain stays 2, so a CI script tells bad data from bad configuration
        assert run_cli("filter", junk, tmp_path / "o.mcap", "-c", bad_chain).exit_code == 2


# -- item 17: totals and --max-changed -------------------------------------------------------------------


def test_totals_count_each_beam_once_as_the_whole_chain_changed_it(tmp_path, chain, run_cli):
    """range sets beams past 4 m to inf, interpolation fills them back in: per filter that is two changes, for
    the chain one. Checked against the output read back, beam by beam."""
    scans = _scans()
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans)
    output = tmp_path / "out.mcap"
    result = run_cli("filter", source, output, "-c", chain, "--json")
    topic = json.loads(result.stdout)["topics"][0]
    filtered = sorted((m for m in read_back(output) if m.topic == "/scan_filtered"), key=lambda m: m.log_time)
    changed = 0
    for scan, message in zip(scans, filtered, strict=True):
        out = decode_scan(message.data, "cdr")
        raw = np.array(scan.ranges, np.float32).view(np.uint32)
        changed += int(np.count_nonzero(raw != np.asarray(out.ranges, np.float32).view(np.uint32)))
    assert topic["beams_in"] == 40 * 120 and topic["beams_dropped"] == 0
    assert topic["beams_changed"] == changed > 0
    assert sum(f["beams_changed"] for f in topic["filters"]) > changed  # what the per-filter counts overstate
    assert topic["changed_share"] == pytest.approx(changed / (40 * 120), abs=1e-6)
    assert (
        f"4800 beams in; the chain changed {changed} ({100 * changed / 4800:.2f}%)"
        in run_cli("filter", source, tmp_path / "o2.mcap", "-c", chain).stderr
    )


def test_max_changed_is_a_ci_gate_with_exit_4(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    share = json.loads(run_cli("filter", source, tmp_path / "a.mcap", "-c", chain, "--json").stdout)["topics"][0]
    percent = 100 * share["changed_share"]
    over = run_cli("filter", source, tmp_path / "b.mcap", "-c", chain, "--max-changed", f"{percent / 2:.3f}%")
    assert over.exit_code == 4 and "more than --max-changed" in over.stderr and "(OUTPUT is written)" in over.stderr
    assert (tmp_path / "b.mcap").exists()
    under = run_cli("filter", source, tmp_path / "c.mcap", "-c", chain, "--max-changed", str((percent + 100) / 2), "-q")
    assert under.exit_code == 0
    for bad in ("120%", "-1", "lots"):
        refused = run_cli("filter", source, tmp_path / "d.mcap", "-c", chain, "--max-changed", bad)
        assert refused.exit_code == 2 and "percentage from 0 to 100" in refused.stderr
    cut = tmp_path / "cut.mcap"
    big = write_recording(tmp_path / "big.mcap", "mcap", "cdr", _scans(80), chunk_size=20_000)
    cut.write_bytes(big.read_bytes()[: big.stat().st_size * 2 // 3])
    worst = run_cli("filter", cut, tmp_path / "e.mcap", "-c", chain, "--max-changed", "0", "--json")
    assert worst.exit_code == 1 and json.loads(worst.stdout)["exit_code"] == 1  # data lost outranks the gate


def test_readme_exit_code_table_lists_every_code():
    from scanbatch import errors

    readme = (Path(__file__).parents[2] / "README.md").read_text()
    table = readme.split("## Exit codes")[1].split("\n\n")[1]
    codes = {int(line.split("|")[1]) for line in table.splitlines()[2:]}
    constants = {v for k, v in vars(errors).items() if k.startswith("EXIT_")}
    assert codes == constants
