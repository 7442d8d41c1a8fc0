"""Outputs never remove or change an input, whatever the layout: issue 12 items 1-4, 11, 13, 14 (and issue 11
item 10). Each test builds its hostile layout itself (symlinks, hard links, bind mounts, FIFOs, device nodes)."""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import signal
import socket
import sqlite3
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from recordings import read_back, scans_from_batch, write_recording

from scanbatch.simulate import simulate_scans

CHAIN = "scan_filter_chain:\n- {name: r, type: laser_filters/LaserScanRangeFilter, params: {upper_threshold: 4.0}}\n"
ROOT = os.geteuid() == 0


@pytest.fixture
def chain(tmp_path) -> Path:
    path = tmp_path / "chain.yaml"
    path.write_text(CHAIN)
    return path


def _scans(n: int = 5):
    return scans_from_batch(simulate_scans(n, beams=40, seed=3))


def _fingerprint(path: Path) -> dict[str, tuple]:
    """Every entry under ``path`` (not following links): kind, inode, and for files size, mtime and content."""
    out = {}
    for entry in [path, *sorted(path.rglob("*"))] if path.is_dir() and not path.is_symlink() else [path]:
        st = entry.lstat()
        key = str(entry.relative_to(path.parent))
        if stat.S_ISREG(st.st_mode):
            out[key] = ("file", st.st_ino, st.st_size, st.st_mtime_ns, hashlib.sha256(entry.read_bytes()).hexdigest())
        elif stat.S_ISLNK(st.st_mode):
            out[key] = ("link", st.st_ino, os.readlink(entry))
        else:
            out[key] = (stat.S_IFMT(st.st_mode), st.st_ino, st.st_rdev)
    return out


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if ".scanbatch-" in p.name]


def _cli(*args, **kwargs) -> subprocess.CompletedProcess:
    if "stdout" not in kwargs:
        kwargs["capture_output"] = True
    return subprocess.run([sys.executable, "-m", "scanbatch", *map(str, args)], timeout=120, **kwargs)


def _one_line_error(stderr: str) -> None:
    assert stderr.startswith("scanbatch: error:") and stderr.count("\n") == 1, stderr
    assert "Traceback" not in stderr and ".scanbatch-" not in stderr


# -- item 1: OUTPUT that is, holds, or lies inside an input, however spelled ---------------------------------


def test_force_never_deletes_an_input_inside_output(tmp_path, chain, run_cli):
    d = tmp_path / "d"
    d.mkdir()
    source = write_recording(d / "in.mcap", "mcap", "cdr", _scans())
    runs = tmp_path / "runs"
    runs.mkdir()
    bag = write_recording(runs / "bag1", "rosbag2", "mcap", _scans())
    other = write_recording(runs / "other.mcap", "mcap", "cdr", _scans())
    before = _fingerprint(tmp_path)
    for given, output in [(source, d), (bag, runs), (next(bag.glob("*.mcap")), runs), (source, tmp_path)]:
        result = run_cli("filter", given, output, "--chain", chain, "--force")
        assert result.exit_code == 2, result.output
        assert "holds the INPUT" in result.stderr, result.stderr
        _one_line_error(result.stderr)
    assert _fingerprint(tmp_path) == before
    assert other.exists() and source.exists()


def test_every_spelling_of_an_input_is_refused(tmp_path, chain, run_cli):
    """Symlinked folders, '..' through a symlink, hard links of the file or of a bag's file, and the input's own
    folder reached through a link: refused, with --force, before anything is written."""
    d = tmp_path / "d"
    (d / "sub").mkdir(parents=True)
    source = write_recording(d / "in.mcap", "mcap", "cdr", _scans())
    bag = write_recording(tmp_path / "bag", "rosbag2", "sqlite3", _scans())
    db3 = next(bag.glob("*.db3"))
    elsewhere = tmp_path / "x" / "deep"
    elsewhere.mkdir(parents=True)
    (tmp_path / "x" / "d").symlink_to(d)  # x/deep/../d is x/d through the link's parent
    (tmp_path / "ld").symlink_to(d)
    (tmp_path / "lbag").symlink_to(bag)
    (tmp_path / "hard.mcap").hardlink_to(source)
    (tmp_path / "hard.db3").hardlink_to(db3)
    (tmp_path / "deeplink").symlink_to(elsewhere)
    before = _fingerprint(tmp_path)
    cases = [
        (source, tmp_path / "ld" / "in.mcap", "is the INPUT"),
        (source, d / "sub" / ".." / "in.mcap", "is the INPUT"),
        (source, tmp_path / "deeplink" / ".." / "d" / "in.mcap", "is the INPUT"),
        (source, tmp_path / "hard.mcap", "is the INPUT"),
        (tmp_path / "ld" / "in.mcap", d, "holds the INPUT"),
        (source, tmp_path / "ld", "symbolic link"),
        (bag, tmp_path / "lbag" / "x.mcap", "lies inside the INPUT"),
        (bag, bag / ".." / "bag" / "y", "lies inside the INPUT"),
        (db3, tmp_path / "lbag", "is the INPUT bag"),
        (db3, bag / "z.mcap", "lies inside the INPUT bag"),
        (bag, tmp_path / "hard.db3", "is a file of the INPUT"),
        (db3, tmp_path / "hard.db3", "is a file of the INPUT bag"),
        (source, f"{tmp_path}/d/./sub/../in.mcap", "is the INPUT"),
    ]
    for given, output, message in cases:
        result = run_cli("filter", given, output, "--chain", chain, "--force", "--format", "mcap")
        assert result.exit_code == 2 and message in result.stderr, (given, output, result.stderr)
        _one_line_error(result.stderr)
    assert _fingerprint(tmp_path) == before


def test_chain_files_and_standard_streams_are_inputs_too(tmp_path, chain):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    before = _fingerprint(tmp_path)
    done = _cli("filter", source, chain, "--chain", chain, "--format", "mcap", "--force")
    assert done.returncode == 2 and b"is the chain file" in done.stderr, done.stderr
    with source.open("rb") as stdin:  # `filter - in.mcap --force < in.mcap`
        done = _cli("filter", "-", source, "--chain", chain, "--force", stdin=stdin)
    assert done.returncode == 2 and b"the file on standard input" in done.stderr, done.stderr
    with source.open("ab") as stdout:  # `filter in.mcap - >> in.mcap`
        done = _cli("filter", source, "-", "--chain", chain, stdout=stdout, stderr=subprocess.PIPE)
    assert done.returncode == 2 and b"standard output is the INPUT" in done.stderr, done.stderr
    _one_line_error(done.stderr.decode())
    assert _fingerprint(tmp_path) == before


def test_a_bind_mount_of_the_input_folder_is_the_input_folder(tmp_path, chain, run_cli):
    """Only device and inode tell a bind mount from another folder: the mounted view of the input's folder."""
    d = tmp_path / "d"
    d.mkdir()
    source = write_recording(d / "in.mcap", "mcap", "cdr", _scans())
    view = tmp_path / "view"
    view.mkdir()
    done = subprocess.run(["mount", "--bind", str(d), str(view)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot bind-mount here ({done.stderr.decode().strip()}); device/inode is still tested above")
    try:
        before = _fingerprint(d)
        for given, output, message in [(view / "in.mcap", d, "holds the INPUT"), (source, view, "holds the INPUT")]:
            result = run_cli("filter", given, output, "--chain", chain, "--force")
            assert result.exit_code == 2 and message in result.stderr, result.stderr
        result = run_cli("filter", source, view / "in.mcap", "--chain", chain, "--force")
        assert result.exit_code == 2 and "is the INPUT" in result.stderr, result.stderr
        assert _fingerprint(d) == before
    finally:
        subprocess.run(["umount", str(view)], check=False)


def test_force_replaces_only_a_file_or_a_folder_holding_one_bag(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    bag = write_recording(tmp_path / "oldbag", "rosbag2", "mcap", _scans(2))
    mixed = tmp_path / "mixed"
    write_recording(mixed, "rosbag2", "mcap", _scans(2))
    (mixed / "notes.txt").write_text("mine")
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    for name in ("a.mcap", "b.mcap"):
        shutil.copy(source, fleet / name)
    for folder, message in [(mixed, "it holds notes.txt"), (fleet, "2 recordings, not the numbered files")]:
        before = _fingerprint(folder)
        result = run_cli("filter", source, folder, "--chain", chain, "--force")
        assert result.exit_code == 2 and "not a ROS 2 bag" in result.stderr and message in result.stderr
        assert _fingerprint(folder) == before
    result = run_cli("filter", source, bag, "--chain", chain, "--force", "-q")
    assert result.exit_code == 0, result.output
    assert sum(m.topic == "/scan_filtered" for m in read_back(bag)) == 5


@pytest.mark.parametrize("output", [".", "..", "/", "sub/.."])
def test_output_that_names_a_folder_itself(tmp_path, chain, run_cli, output, monkeypatch):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    (tmp_path / "sub").mkdir()
    monkeypatch.chdir(tmp_path)
    before = _fingerprint(tmp_path)
    result = run_cli("filter", source, output, "--chain", chain, "--force")
    assert result.exit_code == 2 and "names a folder itself" in result.stderr, result.stderr
    _one_line_error(result.stderr)
    assert _fingerprint(tmp_path) == before


def test_an_unwritable_output_is_named_not_its_temporary(tmp_path, chain):
    """Issue 11 item 10: /proc takes no new files; the error names OUTPUT and is a usage error."""
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    done = _cli("filter", source, "/proc/x.bag", "--chain", chain)
    assert done.returncode == 2, done.stderr
    assert done.stderr.decode().startswith("scanbatch: error: /proc/x.bag: cannot create OUTPUT in /proc")
    _one_line_error(done.stderr.decode())


# -- item 2: devices and FIFOs are streams --------------------------------------------------------------------


def _char_device(tmp_path: Path, minor: int) -> Path:
    """A character device of our own (root: mknod in tmp), else the system's, which an unprivileged process
    cannot replace (/dev is not writable to it), so even a wrong build cannot damage it."""
    if ROOT:
        node = tmp_path / f"char{minor}"
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, minor))
        return node
    return Path({3: "/dev/null", 7: "/dev/full"}[minor])


def test_a_character_device_is_written_never_replaced(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    null, full = _char_device(tmp_path, 3), _char_device(tmp_path, 7)
    assert not ROOT or (null.parent == tmp_path and full.parent == tmp_path)  # root never aims at the real /dev
    (tmp_path / "stdout-like").symlink_to(null)
    before = {p: p.stat() for p in (null, full)}
    for args in ([null], [null, "--force"], [tmp_path / "stdout-like", "--force"], [null, "--format", "mcap"]):
        result = run_cli("filter", source, *args, "--chain", chain, "-q")
        assert result.exit_code == 0, (args, result.output)
    result = run_cli("filter", source, full, "--chain", chain, "--force", "-q")
    assert result.exit_code == 1 and "No space left on device" in result.stderr, result.stderr
    result = run_cli("filter", source, null, "--chain", chain, "--force", "--format", "rosbag2")
    assert result.exit_code == 2 and "takes only MCAP" in result.stderr
    for node, was in before.items():
        now = node.stat()
        assert stat.S_ISCHR(now.st_mode) and (now.st_ino, now.st_rdev) == (was.st_ino, was.st_rdev)
    assert not _leftovers(tmp_path)


def test_a_fifo_output_is_a_stream(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    fifo = tmp_path / "out.mcap"
    os.mkfifo(fifo)
    received = bytearray()

    def drain() -> None:
        with fifo.open("rb") as stream:
            received.extend(stream.read())

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    result = run_cli("filter", source, fifo, "--chain", chain, "-q")  # exists, yet no --force: nothing is replaced
    reader.join(timeout=60)
    assert result.exit_code == 0, result.output
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
    copy = tmp_path / "received.mcap"
    copy.write_bytes(bytes(received))
    messages = read_back(copy)
    assert sum(m.topic == "/scan_filtered" for m in messages) == 5
    assert sorted((m.topic, m.data) for m in read_back(source)) == sorted(
        (m.topic, m.data) for m in messages if m.topic != "/scan_filtered"
    )
    bag_fifo = tmp_path / "out.bag"
    os.mkfifo(bag_fifo)
    result = run_cli("filter", source, bag_fifo, "--chain", chain)
    assert result.exit_code == 2 and "takes only MCAP" in result.stderr


def test_block_devices_sockets_and_terminals_are_refused(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(tmp_path / "sock"))
    leader, follower = os.openpty()
    cases = [(tmp_path / "sock", "is a socket"), (Path(os.ttyname(follower)), "is a terminal")]
    if ROOT:
        os.mknod(tmp_path / "block", stat.S_IFBLK | 0o600, os.makedev(7, 200))  # a loop device number: never opened
        cases.append((tmp_path / "block", "is a block device"))
    try:
        for output, message in cases:
            result = run_cli("filter", source, output, "--chain", chain, "--force")
            assert result.exit_code == 2 and message in result.stderr, (output, result.stderr)
            _one_line_error(result.stderr)
        assert stat.S_ISSOCK((tmp_path / "sock").lstat().st_mode)
        if ROOT:
            assert stat.S_ISBLK((tmp_path / "block").lstat().st_mode)
    finally:
        server.close()
        os.close(leader)
        os.close(follower)


# -- item 3: --report is an output ----------------------------------------------------------------------------


def test_report_follows_the_output_rules(tmp_path, run_cli):
    page = tmp_path / "rec.html"  # an MCAP recording with a page's name: told by content
    source = write_recording(page, "mcap", "cdr", _scans())
    existing = tmp_path / "old.html"
    existing.write_text("keep")
    victim = tmp_path / "victim.txt"
    victim.write_text("never written through")
    (tmp_path / "link.md").symlink_to(victim)
    (tmp_path / "dangling.md").symlink_to(tmp_path / "nowhere")
    bag = write_recording(tmp_path / "oldbag", "rosbag2", "mcap", _scans(2))
    chain_md = tmp_path / "chain.md"
    chain_md.write_text(CHAIN)
    before = _fingerprint(tmp_path)
    cases = [
        ("out.mcap", existing, [], "exists; use --force"),
        ("out.mcap", page, ["--force"], "is the INPUT"),
        ("out.mcap", tmp_path / "link.md", ["--force"], "symbolic link"),
        ("out.mcap", tmp_path / "dangling.md", ["--force"], "symbolic link"),
        ("out.md", tmp_path / "out.md", ["--force", "--format", "mcap"], "is OUTPUT"),
        (bag.name, bag / "r.html", ["--force"], "lies inside OUTPUT"),
        ("out.mcap", chain_md, ["--force"], "is the chain file"),
    ]
    for output, report, extra, message in cases:
        result = run_cli("filter", source, tmp_path / output, "--chain", chain_md, "--report", report, *extra)
        assert result.exit_code == 2 and message in result.stderr, (report, result.stderr)
        assert result.stderr.startswith("scanbatch: error: --report "), result.stderr
        _one_line_error(result.stderr)
    assert _fingerprint(tmp_path) == before


def test_report_replaces_an_old_one_by_rename(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    report = tmp_path / "run.md"
    report.write_text("old")
    (tmp_path / "other.md").hardlink_to(report)  # a write in place would change this one too
    result = run_cli("filter", source, tmp_path / "out.mcap", "--chain", chain, "--report", report, "--force", "-q")
    assert result.exit_code == 0, result.output
    assert report.read_text().startswith("#") and (tmp_path / "other.md").read_text() == "old"
    assert not _leftovers(tmp_path)


# -- item 4: the final rename replaces nothing it did not check ----------------------------------------------


def test_a_symlink_output_is_never_replaced_nor_written_through(tmp_path, chain, run_cli):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    target = tmp_path / "target.mcap"
    target.write_bytes(b"theirs")
    (tmp_path / "to-file.mcap").symlink_to(target)
    (tmp_path / "dangling.mcap").symlink_to(tmp_path / "nothing-yet.mcap")
    (tmp_path / "to-dir").symlink_to(tmp_path / "nothing-dir")
    before = _fingerprint(tmp_path)
    for name in ("to-file.mcap", "dangling.mcap", "to-dir"):
        for force in ([], ["--force"]):
            result = run_cli("filter", source, tmp_path / name, "--chain", chain, *force)
            assert result.exit_code == 2 and "is a symbolic link" in result.stderr, result.stderr
    assert _fingerprint(tmp_path) == before
    assert not (tmp_path / "nothing-yet.mcap").exists()


@pytest.fixture(params=["renameat2", "portable", "portable-no-hard-links"])
def rename_kind(request, monkeypatch):
    """The native no-replace rename, and the portable fallbacks a system without renameat2 uses."""
    import scanbatch.io.paths.rename as rename

    if request.param != "renameat2":
        monkeypatch.setattr(rename, "_renameat2", None)
    if request.param == "portable-no-hard-links":

        def no_link(*args, **kwargs):
            raise PermissionError(1, "Operation not permitted")

        monkeypatch.setattr(rename.os, "link", no_link)
    return request.param


def _during_run(monkeypatch, action) -> None:
    """Run ``action`` while the filter runs (after the start checks, before the rename); None: no more."""
    import scanbatch.api.run as run
    from scanbatch.job import run_job as real

    def run_job(*args, **kwargs):
        action()
        return real(*args, **kwargs)

    monkeypatch.setattr(run, "run_job", real if action is None else run_job)


@pytest.mark.parametrize("suffix", [".mcap", ""])
@pytest.mark.parametrize("force", [False, True])
def test_an_output_that_appears_during_the_run_is_kept(
    tmp_path, chain, run_cli, monkeypatch, rename_kind, suffix, force
):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    output = tmp_path / f"out{suffix}"
    _during_run(monkeypatch, lambda: output.write_bytes(b"a second run's"))
    result = run_cli("filter", source, output, "--chain", chain, *(["--force"] if force else []))
    assert result.exit_code == 2 and "appeared while this run was writing it" in result.stderr, result.stderr
    _one_line_error(result.stderr)
    assert output.read_bytes() == b"a second run's" and not _leftovers(tmp_path)
    dangling = tmp_path / f"late{suffix}"
    _during_run(monkeypatch, lambda: dangling.symlink_to(tmp_path / "nowhere"))
    result = run_cli("filter", source, dangling, "--chain", chain)
    assert result.exit_code == 2 and "appeared" in result.stderr and os.readlink(dangling) == str(tmp_path / "nowhere")


@pytest.mark.parametrize("suffix", [".mcap", ""])
def test_force_retires_only_what_it_checked(tmp_path, chain, run_cli, monkeypatch, rename_kind, suffix):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    output = tmp_path / f"out{suffix}"
    write_recording(output, "mcap" if suffix else "rosbag2", "cdr" if suffix else "mcap", _scans(2))

    def swap() -> None:  # another process puts its own output there while this run works
        if output.is_dir():
            shutil.rmtree(output)
        else:
            output.unlink()
        output.write_bytes(b"a second run's")

    _during_run(monkeypatch, swap)
    result = run_cli("filter", source, output, "--chain", chain, "--force")
    assert result.exit_code == 2 and "changed while this run was writing it" in result.stderr, result.stderr
    assert output.read_bytes() == b"a second run's" and not _leftovers(tmp_path)
    _during_run(monkeypatch, None)
    output.unlink()
    write_recording(output, "mcap" if suffix else "rosbag2", "cdr" if suffix else "mcap", _scans(2))
    result = run_cli("filter", source, output, "--chain", chain, "--force", "-q")  # unchanged: replaced
    assert result.exit_code == 0, result.output
    assert sum(m.topic == "/scan_filtered" for m in read_back(output)) == 5 and not _leftovers(tmp_path)


def test_two_runs_into_one_output_leave_one_whole_result(tmp_path):
    """Two real runs to one OUTPUT, both past their start checks (the first held with SIGSTOP until the second's
    temporary exists): the one that finishes first puts its output in place, the other refuses to replace it."""
    scans = scans_from_batch(simulate_scans(1500, beams=720, seed=4))
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans)
    chain = tmp_path / "chain.yaml"
    chain.write_text(CHAIN)
    output = tmp_path / "out.mcap"

    def start() -> subprocess.Popen:
        command = [sys.executable, "-m", "scanbatch", "filter", source, output, "--chain", chain, "-q"]
        return subprocess.Popen(command, stderr=subprocess.PIPE)

    def wait_for_temporary(run: subprocess.Popen) -> None:
        deadline = time.monotonic() + 60
        while f".out.mcap.scanbatch-{run.pid}" not in _leftovers(tmp_path):
            assert run.poll() is None and time.monotonic() < deadline, "the run ended before writing"
            time.sleep(0.005)

    first = start()
    wait_for_temporary(first)
    first.send_signal(signal.SIGSTOP)
    second = start()
    try:
        wait_for_temporary(second)
    finally:
        first.send_signal(signal.SIGCONT)
    ends = sorted((run.wait(timeout=120), run.stderr.read().decode()) for run in (first, second))
    assert [code for code, _ in ends] == [0, 2], ends  # whichever finished first won; the other replaced nothing
    assert "appeared while this run was writing it" in ends[1][1]
    assert sum(m.topic == "/scan_filtered" for m in read_back(output)) == 1500
    assert not _leftovers(tmp_path)


# -- item 11: an input that can be read only once ------------------------------------------------------------


def _feed(fifo: Path, data: bytes) -> threading.Thread:
    def write() -> None:
        with fifo.open("wb") as stream:
            stream.write(data)

    thread = threading.Thread(target=write, daemon=True)
    thread.start()
    return thread


def test_a_fifo_or_process_substitution_input_is_read_once(tmp_path, chain):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    fifo = tmp_path / "in.fifo"
    os.mkfifo(fifo)
    _feed(fifo, source.read_bytes())
    done = _cli("filter", fifo, tmp_path / "a.mcap", "--chain", chain, "-q")
    assert done.returncode == 0, done.stderr
    done = subprocess.run(
        [
            "bash",
            "-c",
            f'"{sys.executable}" -m scanbatch filter <(cat "{source}") "{tmp_path}/b.mcap" --chain "{chain}"',
        ],
        capture_output=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    for name in ("a.mcap", "b.mcap"):
        messages = read_back(tmp_path / name)
        assert sum(m.topic == "/scan_filtered" for m in messages) == 5
        assert len(messages) == len(read_back(source)) + 5
    bag = write_recording(tmp_path / "in.bag", "rosbag1", "none", _scans())
    _feed(fifo, bag.read_bytes())
    done = _cli("filter", fifo, tmp_path / "c.mcap", "--chain", chain)
    assert done.returncode == 3 and b"a pipe or device must carry an MCAP stream" in done.stderr, done.stderr
    _one_line_error(done.stderr.decode())
    _feed(fifo, source.read_bytes())
    done = _cli("plot", fifo, "--timeline", "-o", tmp_path / "p.png")
    assert done.returncode == 2 and b"--timeline reads INPUT a second time" in done.stderr, done.stderr


# -- item 13: signals at the edges of the rename, and temporaries of runs that died ---------------------------

_HOOKED = """
import os, signal, sys
import scanbatch.io.paths.atomic as atomic
where = sys.argv.pop(1)
real_place, real_remove = atomic.place, atomic._Scratch.remove
def place(*args):
    if where == "during-rename":
        os.kill(os.getpid(), signal.SIGINT)
    real_place(*args)
def remove(self):
    if where == "during-cleanup":
        os.kill(os.getpid(), signal.SIGINT)
    real_remove(self)
atomic.place, atomic._Scratch.remove = place, remove
import scanbatch.api.run as run
if where == "after-rename":  # the output is in place; the summary is not printed yet
    real_run = run._run
    def whole_run(*args):
        summary = real_run(*args)
        os.kill(os.getpid(), signal.SIGINT)
        return summary
    run._run = whole_run
if where == "during-cleanup":  # a first Ctrl-C mid-run, a second one while the temporary is being removed
    def run_job(*args, **kwargs):
        raise KeyboardInterrupt
    run.run_job = run_job
sys.argv[0] = "scanbatch"
from scanbatch.console import main
main()
"""


@pytest.mark.parametrize("where", ["during-rename", "after-rename", "during-cleanup"])
@pytest.mark.parametrize("suffix", [".mcap", ""])
def test_sigint_at_the_rename_says_what_is_whole(tmp_path, chain, where, suffix):
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", _scans())
    output = tmp_path / f"out{suffix}"
    args = [sys.executable, "-c", _HOOKED, where, "filter", source, output, "--chain", chain, "-q"]
    done = subprocess.run([*map(str, args)], capture_output=True, timeout=120)
    stderr = done.stderr.decode()
    assert done.returncode == 130, stderr
    assert stderr.endswith("scanbatch: error: interrupted (SIGINT); nothing is left half-written\n"), stderr
    assert not _leftovers(tmp_path)
    if where == "during-cleanup":
        assert not output.exists() and "complete" not in stderr
    else:  # the rename happened: the output is whole and the words say so
        assert f"scanbatch: {output} complete before the interrupt, and kept\n" in stderr, stderr
        assert sum(m.topic == "/scan_filtered" for m in read_back(output)) == 5


def test_temporaries_of_dead_runs_are_removed_and_of_live_ones_kept(tmp_path, chain):
    scans = scans_from_batch(simulate_scans(1500, beams=720, seed=4))
    source = write_recording(tmp_path / "in.mcap", "mcap", "cdr", scans)
    out = tmp_path / "out"
    out.mkdir()
    killed = subprocess.Popen(
        [sys.executable, "-m", "scanbatch", "filter", source, out / "a.mcap", "--chain", chain, "-q"],
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while not _leftovers(out) and time.monotonic() < deadline and killed.poll() is None:
        time.sleep(0.01)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    assert _leftovers(out) == [f".a.mcap.scanbatch-{killed.pid}"]
    dead_pid = subprocess.Popen(["true"])
    dead_pid.wait()
    sleeper = subprocess.Popen(["sleep", "60"])
    try:
        live = out / f".b.mcap.scanbatch-{sleeper.pid}"  # a live process: kept
        live.mkdir()
        (live / "b.mcap").write_bytes(b"being written")
        locked = out / f".c.mcap.scanbatch-{dead_pid.pid}"  # a dead process id, but its lock is held: kept
        locked.mkdir()
        import fcntl

        lock = os.open(locked, os.O_RDONLY)
        fcntl.flock(lock, fcntl.LOCK_EX)
        stale = out / f".d.scanbatch-{dead_pid.pid}"  # a ROS 2 bag temporary of a dead run: removed
        (stale / "d").mkdir(parents=True)
        (stale / "d" / "d.mcap").write_bytes(b"half")
        done = _cli("filter", tmp_path / "in.mcap", out / "e.mcap", "--chain", chain, "-q")
        assert done.returncode == 0, done.stderr
        assert sorted(_leftovers(out)) == sorted([live.name, locked.name])
        assert (live / "b.mcap").read_bytes() == b"being written"
        os.close(lock)
    finally:
        sleeper.kill()
        sleeper.wait()


# -- item 14: a sqlite3 input with a write-ahead log is read without writing beside it ------------------------

_RECORDER = """
import os, sqlite3, sys
db = sqlite3.connect(sys.argv[1])
db.execute("PRAGMA journal_mode=WAL")
db.execute("PRAGMA wal_autocheckpoint=0")
row = db.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id DESC LIMIT 1").fetchone()
db.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)", (row[0], row[1] + 1, row[2]))
db.commit()
os._exit(0)  # killed before it checkpointed: -wal and -shm stay beside the database
"""


@pytest.mark.parametrize("shm", [True, False])
def test_a_write_ahead_log_beside_the_input_is_left_alone(tmp_path, chain, run_cli, shm):
    bag = write_recording(tmp_path / "in", "rosbag2", "sqlite3", _scans(10))
    db = next(bag.glob("*.db3"))
    subprocess.run([sys.executable, "-c", _RECORDER, str(db)], check=True)
    assert Path(f"{db}-wal").stat().st_size > 0 and Path(f"{db}-shm").exists()
    if not shm:
        Path(f"{db}-shm").unlink()
    shutil.copy(db, tmp_path / "copy.db3")  # the rows a reader that folds the log in sees
    shutil.copy(f"{db}-wal", tmp_path / "copy.db3-wal")
    with contextlib.closing(sqlite3.connect(tmp_path / "copy.db3")) as probe:
        rows = probe.execute("SELECT COUNT(*) FROM messages").fetchone()[0]
    before = _fingerprint(bag)
    time.sleep(0.01)  # a write now would show in the mtimes
    for output, extra in [("a", ["--storage", "sqlite3"]), ("b.mcap", []), ("c", ["--storage", "mcap"])]:
        result = run_cli("filter", bag, tmp_path / output, "--chain", chain, "-q", *extra)
        assert result.exit_code == 0, result.output
        assert _fingerprint(bag) == before, output
    assert run_cli("info", bag).exit_code == 0
    assert _fingerprint(bag) == before
    originals = [m for m in read_back(tmp_path / "a") if m.topic != "/scan_filtered"]
    assert len(originals) == rows  # the log's row was read, through sqlite, without touching the log
