"""The output-path rules as a property (issue 12): whatever the layout of inputs, outputs, symlinks, ``..`` and hard
links, and whatever OUTPUT and ``--report`` are asked for, no input is ever removed or changed. A refused run
changes nothing at all; a run that succeeds changes only the entries OUTPUT and the report name."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import stat
import tempfile
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from recordings import scans_from_batch, write_recording

from scanbatch.cli import cli
from scanbatch.simulate import simulate_scans

CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"
DEPTH = 6  # the layout's root lies this deep in the snapshot, so that '..' never leaves what is watched
FOLDERS = ["", "a", "c", "a/sub", "a/bag", "c/oldbag", "c/notes", "l1", "l2", "l3", "c/l1", "c/l2", "a/sub/l3"]
FOLDERS += ["..", "a/sub/..", "c/../a", "l1/..", "c/l1/../bag", "a/./sub", "nowhere"]
NAMES = ["a", "c", "sub", "bag", "..", ".", "in.mcap", "in2.mcap", "bag.db3", "metadata.yaml", "old.mcap", "oldbag"]
NAMES += ["notes", "notes.txt", "new.mcap", "newbag", "hard.mcap", "hard.db3", "null", "chain.yaml", "l1", "l2", "l3"]
INPUTS = ["a/in.mcap", "a/bag", "a/bag/bag.db3", "a/sub/../in.mcap", "c/../a/bag", "a/./bag/", "c/hard.mcap"]
INPUTS += ["a/sub/in2.mcap", "l1/in.mcap", "l1/bag", "l1", "l2", "c/l1/in.mcap", "c/l2/bag.db3", "a/sub/l3/../in.mcap"]
LINK_TARGETS = ["a", "a/in.mcap", "a/bag", "a/bag/bag.db3", "c", "c/old.mcap", "c/oldbag", "nowhere", "..", "a/sub"]
HARD_LINKS = {"c/hard.mcap": "a/in.mcap", "c/hard.db3": "a/bag/bag.db3", "a/sub/in2.mcap": "a/in.mcap"}


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """The recordings every layout copies: an MCAP file, a sqlite3 ROS 2 bag, a bag to be replaced."""
    folder = tmp_path_factory.mktemp("template")
    scans = scans_from_batch(simulate_scans(4, beams=30, seed=5))
    write_recording(folder / "in.mcap", "mcap", "cdr", scans)
    write_recording(folder / "bag", "rosbag2", "sqlite3", scans)
    write_recording(folder / "oldbag", "rosbag2", "mcap", scans[:1])
    return folder


def _build(root: Path, template: Path, links, hard: set[str]) -> None:
    (root / "a" / "sub").mkdir(parents=True)
    (root / "c" / "notes").mkdir(parents=True)
    shutil.copy(template / "in.mcap", root / "a" / "in.mcap")
    shutil.copytree(template / "bag", root / "a" / "bag")
    shutil.copytree(template / "oldbag", root / "c" / "oldbag")
    (root / "c" / "old.mcap").write_bytes(b"an old output")
    (root / "c" / "notes" / "notes.txt").write_text("not a bag")
    (root / "chain.yaml").write_text(CHAIN)
    for name in sorted(hard):
        (root / name).hardlink_to(root / HARD_LINKS[name])
    for where, name, target, absolute in links:
        link = root / where / name
        link.symlink_to(root / target if absolute else os.path.relpath(root / target, link.parent))
    if os.geteuid() == 0:  # a character device of our own (the null device's numbers), never the system's
        os.mknod(root / "c" / "null", stat.S_IFCHR | 0o666, os.makedev(1, 3))


def _snapshot(base: Path) -> dict[str, tuple]:
    """Every entry under ``base``, links not followed: kind and inode, and for files size, mtime and content
    (folders' own times change when a temporary comes and goes beside an output: not compared)."""
    out: dict[str, tuple] = {}
    for folder, dirs, files in os.walk(base):
        for name in dirs + files:
            path = Path(folder, name)
            st_ = path.lstat()
            key = str(path.relative_to(base))
            if stat.S_ISREG(st_.st_mode):
                digest = hashlib.sha256(path.read_bytes()).hexdigest()
                out[key] = ("file", st_.st_ino, st_.st_size, st_.st_mtime_ns, digest)
            elif stat.S_ISLNK(st_.st_mode):
                out[key] = ("link", st_.st_ino, os.readlink(path))
            else:
                out[key] = (stat.S_IFMT(st_.st_mode), st_.st_ino, st_.st_rdev)
    return out


def _named(path: str) -> Path:
    """The entry a path names: its folder resolved as the system does (symlinks, then '..'), and its last name."""
    return Path(os.path.realpath(os.path.dirname(path) or ".")) / os.path.basename(path)


def _input_keys(given: str, base: Path, before: dict[str, tuple]) -> set[str]:
    """Every entry of the recording ``given`` stands for (a storage file stands for its whole bag), under all its
    names (hard links)."""
    real = Path(os.path.realpath(given))
    if real.is_file() and (real.parent / "metadata.yaml").exists():
        real = real.parent
    members = [real, *real.rglob("*")] if real.is_dir() else [real]
    inodes = {p.lstat().st_ino for p in members}
    keys = {str(p.relative_to(base)) for p in members}
    return keys | {key for key, entry in before.items() if entry[0] == "file" and entry[1] in inodes}


layouts = st.fixed_dictionaries(
    {
        "links": st.lists(
            st.tuples(
                st.sampled_from(["", "c", "a/sub"]),
                st.sampled_from(["l1", "l2", "l3"]),
                st.sampled_from(LINK_TARGETS),
                st.booleans(),
            ),
            max_size=3,
            unique_by=lambda link: (link[0], link[1]),
        ),
        "hard": st.sets(st.sampled_from(sorted(HARD_LINKS))),
        "input": st.sampled_from(INPUTS),
        "output": st.tuples(st.sampled_from(FOLDERS), st.sampled_from(NAMES)),
        "report": st.none() | st.tuples(st.sampled_from(FOLDERS), st.sampled_from(["run.md", "in.mcap", "l1"])),
        "force": st.booleans(),
        "format": st.sampled_from([None, "mcap"]),
    }
)


EXAMPLES = int(os.environ.get("SCANBATCH_PATH_EXAMPLES", "60"))  # e.g. 5000 for a longer search


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=layouts)
def test_no_output_path_ever_removes_or_changes_an_input(template, tmp_path, monkeypatch, case):
    import scanbatch.report.page as report_page

    monkeypatch.setattr(report_page, "build_sections", lambda *args: [])  # figures are not the path rules
    with tempfile.TemporaryDirectory(dir=tmp_path) as scratch:
        base = Path(os.path.realpath(scratch))
        root = base.joinpath(*[f"w{i}" for i in range(DEPTH)])
        _build(root, template, case["links"], case["hard"])
        given_input = str(root / case["input"])
        recordings = {root / name for name in ("a/in.mcap", "a/bag", "a/bag/bag.db3", *case["hard"])}
        assume(Path(os.path.realpath(given_input)) in recordings)  # a spelling this layout has, of a recording
        output = os.path.join(root, *filter(None, case["output"]))  # as typed: no '..' is collapsed
        args = ["filter", given_input, output, "--chain", str(root / "chain.yaml"), "-q"]
        report = None
        if case["report"] is not None:
            report = os.path.join(root, *filter(None, case["report"]))
            args += ["--report", report]
        args += ["--force"] * case["force"] + (["--format", case["format"]] if case["format"] else [])
        before = _snapshot(base)
        inputs = _input_keys(given_input, base, before)
        result = CliRunner().invoke(cli, args, catch_exceptions=False)
        after = _snapshot(base)

        assert result.exit_code in (0, 2), (args, result.output)
        why = re.sub(r"/\S*", "P", result.stderr.removeprefix("scanbatch: error: "))[:40] if result.exit_code else "ok"
        event(f"exit {result.exit_code}: {why}")
        assert all(before[key] == after.get(key) for key in inputs), (args, result.output)  # every input intact
        assert not [key for key in after if ".scanbatch-" in key]
        if result.exit_code == 2:
            assert result.stderr.startswith("scanbatch: error:") and result.stderr.count("\n") == 1
            assert after == before, (args, result.stderr)
            return
        written = [str(_named(path).relative_to(base)) for path in (output, report) if path]
        changed = {key for key in before.keys() | after.keys() if before.get(key) != after.get(key)}
        stray = [key for key in changed if not any(key == w or key.startswith(f"{w}/") for w in written)]
        assert not stray, (args, stray)
        for key in written:  # what was replaced was a plain file or a folder (a bag), never a link or a device
            assert key in after and before.get(key, ("file",))[0] in ("file", stat.S_IFDIR, stat.S_IFCHR), (args, key)
