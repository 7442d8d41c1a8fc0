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


def check_output(output: Path, inputs: Path, force: bool) -> None:
    """Refuse an OUTPUT that is the INPUT, that exists (without ``force``), or whose folder is missing."""
    if output.resolve() == inputs.resolve() or (
        inputs.exists() and output.exists() and os.path.samefile(output, inputs)
    ):
        raise ScanbatchError(f"{output}: OUTPUT is the INPUT; write the result to a new path")
    if inputs.is_dir() and inputs.resolve() in output.resolve().parents:
        raise ScanbatchError(f"{output}: OUTPUT lies inside the INPUT bag directory")
    if output.exists() and not force:
        raise ScanbatchError(f"{output} exists; use --force to replace it")
    if not output.parent.is_dir():
        raise ScanbatchError(f"{output.parent}: output directory does not exist")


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
