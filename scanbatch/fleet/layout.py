"""Where each recording of a fleet goes: OUTDIR mirrors the recordings' paths below their common folder (the folder
each INPUT named, or a named recording's own folder), each under its own name; only ``--format`` changes the
extension. Refused before any work, in one line (exit 2): two recordings that would go to one output (or one
inside the other), an output that is, holds or lies inside an input, and an OUTDIR inside a folder searched for
inputs (the next run would find the outputs there as inputs).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from scanbatch.errors import ScanbatchError
from scanbatch.fleet.discovery import RECORDING_SUFFIXES, Discovery, Found
from scanbatch.fleet.storage import Store

_FAMILY_SUFFIX = {"mcap": ".mcap", "rosbag1": ".bag", "rosbag2": ""}


@dataclass(frozen=True)
class Planned:
    """One recording and its output: the path below OUTDIR (with / between parts), and in the output store."""

    found: Found
    relative: str
    output: str


def output_name(name: str, folder: bool, format: str | None) -> str:
    """The output's name: the input's own, but for ``--format`` (``a.mcap`` -> ``a.bag``, a bag folder ``run`` ->
    ``run.mcap``, ``a.bag`` -> the ROS 2 bag folder ``a``); a lone ``.db3`` file (a ROS 2 bag) gives a bag folder."""
    if format is None:
        return name.removesuffix(".db3") if not folder and name.endswith(".db3") else name
    stem = name if folder or not name.lower().endswith(RECORDING_SUFFIXES) else name.rsplit(".", 1)[0]
    return stem + _FAMILY_SUFFIX[format]


def plan(found: Discovery, out: Store, outdir: str, format: str | None) -> list[Planned]:
    """Each recording's output below ``outdir`` (a path in ``out``), checked (see the module's rules)."""
    store = found.store
    common = store.common([f.root for f in found.recordings])
    planned: dict[str, Planned] = {}
    for recording in found.recordings:
        inner = store.relative(recording.path, common)
        parts = inner.split("/")
        relative = "/".join([*parts[:-1], output_name(parts[-1], recording.folder, format)])
        if relative in planned:
            raise ScanbatchError(
                f"{store.url(planned[relative].found.path)} and {store.url(recording.path)} would both be written to "
                f"{out.url(out.join(outdir, relative))}; give them in separate runs (or to separate OUTDIRs)"
            )
        planned[relative] = Planned(recording, relative, out.join(outdir, *relative.split("/")))
    _refuse_nesting(planned, out, outdir)
    if out.protocol == store.protocol:
        _refuse_overlaps(found, list(planned.values()), out, outdir)
    return list(planned.values())


def _refuse_nesting(planned: dict[str, Planned], out: Store, outdir: str) -> None:
    """An output inside another (``a`` a ROS 2 bag folder from ``a.bag``, beside ``a/b.mcap``)."""
    for relative in planned:
        parts = relative.split("/")
        for depth in range(1, len(parts)):
            if (above := "/".join(parts[:depth])) in planned:
                raise ScanbatchError(
                    f"{out.url(planned[relative].output)} would lie inside the output {out.url(planned[above].output)} "
                    f"(of {planned[above].found.path}); give them in separate runs (or to separate OUTDIRs)"
                )


def _refuse_overlaps(found: Discovery, planned: list[Planned], out: Store, outdir: str) -> None:
    """No output is, holds or lies inside an input; OUTDIR is not inside a folder searched for inputs."""
    real = out.real(outdir)
    for folder in found.searched:
        folder_real = out.real(folder)
        if real == folder_real or _below(real, folder_real):
            raise ScanbatchError(
                f"OUTDIR {out.url(outdir)} lies inside the INPUT folder {out.url(folder)}: a later run would find "
                "the outputs as inputs; choose an OUTDIR outside it"
            )
    inputs = {out.real(p.found.path): p.found.path for p in planned}
    outputs = {out.real(p.output): p.output for p in planned}
    for place, output in outputs.items():
        for above in [place, *_ancestors(place)]:
            if above in inputs:
                what = "is" if above == place else "lies inside"
                source = out.url(inputs[above])
                raise ScanbatchError(f"{out.url(output)} {what} the INPUT {source}; choose another OUTDIR")
    for place, source in inputs.items():
        for above in _ancestors(place):
            if above in outputs:
                raise ScanbatchError(
                    f"{out.url(outputs[above])} would hold the INPUT {out.url(source)}; choose another OUTDIR"
                )


def _below(path: str, folder: str) -> bool:
    return path.startswith(folder.rstrip("/" + os.sep) + ("/" if "://" in folder else os.sep))


def _ancestors(path: str) -> list[str]:
    sep = "/" if "://" in path else os.sep
    parts = path.rstrip(sep).split(sep)
    return [sep.join(parts[:depth]) or sep for depth in range(len(parts) - 1, 0, -1)]
