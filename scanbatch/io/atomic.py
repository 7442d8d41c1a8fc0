"""Outputs that appear only when complete: written under a temporary name beside OUTPUT, then renamed."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from scanbatch.errors import ScanbatchError


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def check_output(output: Path, recording: Path, force: bool) -> None:
    """Refuse an OUTPUT that is (or lies inside) the input recording, that exists (without ``force``), that is a
    folder other than a ROS 2 bag, or whose folder is missing. ``recording`` is what the input path stands for
    (the bag directory of a .db3 inside one)."""
    if not output.resolve().name:
        raise ScanbatchError(f"{output}: OUTPUT needs a file or folder name")
    same = output.resolve() == recording.resolve() or (
        recording.exists() and output.exists() and os.path.samefile(output, recording)
    )
    if same:
        raise ScanbatchError(f"{output}: OUTPUT is the INPUT; write the result to a new path")
    if recording.is_dir() and recording.resolve() in output.resolve().parents:
        raise ScanbatchError(f"{output}: OUTPUT lies inside the INPUT bag directory")
    if output.exists() and not force:
        raise ScanbatchError(f"{output} exists; use --force to replace it")
    if output.is_dir() and not _looks_like_a_bag(output):
        raise ScanbatchError(f"{output} is a folder that is not a ROS 2 bag; scanbatch will not replace it")
    if not output.parent.is_dir():
        raise ScanbatchError(f"{output.parent}: output directory does not exist")


def _looks_like_a_bag(folder: Path) -> bool:
    return (folder / "metadata.yaml").exists() or any(p.suffix in (".db3", ".mcap") for p in folder.iterdir())


@contextlib.contextmanager
def atomic_output(output: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``output``; on success it replaces ``output``, else it is removed.

    The temporary path keeps OUTPUT's own name inside a hidden folder beside it, so writers that name
    their files after the output (rosbag2 names its storage file after the bag directory) write the
    names the final output will have.
    """
    folder = output.with_name(f".{output.name}.scanbatch-{os.getpid()}")
    _remove(folder)
    folder.mkdir()
    temporary = folder / output.name
    try:
        yield temporary
        if output.exists() or output.is_symlink():  # --force: retire the old one only once the new one is whole
            retired = folder / f"{output.name}.old"
            os.replace(output, retired)
        os.replace(temporary, output)
    finally:
        _remove(folder)
