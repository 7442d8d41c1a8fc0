"""scanbatch: run laser_filters chains over the LaserScans inside robot recordings.

    import scanbatch

    with scanbatch.open("run.mcap") as rec:
        chain = scanbatch.load_chain("chain.yaml")
        for batch in rec.scans("/scan"):
            out = chain.apply(batch)

    summary = scanbatch.filter_recording("in.mcap", "out.mcap", chain="chain.yaml")
    fleet = scanbatch.filter_recordings(["data/"], "clean/", chain="chain.yaml", jobs=4)

The names load on first use, so ``import scanbatch`` (and the command line) stays cheap.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from scanbatch.version import __version__

__all__ = [
    "Chain",
    "ChainResult",
    "ChainWarning",
    "DamagedInputError",
    "FilterStats",
    "Interrupted",
    "OutputError",
    "Recording",
    "RefusedDamageError",
    "RunSummary",
    "ScanBatch",
    "ScanbatchError",
    "TopicInfo",
    "TopicSummary",
    "TransformBuffer",
    "UnreadableInputError",
    "__version__",
    "filter_recording",
    "filter_recordings",
    "load_chain",
    "open",
    "static_transforms",
]

# name -> (module, attribute)
_LAZY = {
    "Chain": ("scanbatch.api.chain", "Chain"),
    "ChainResult": ("scanbatch.api.chain", "ChainResult"),
    "ChainWarning": ("scanbatch.filters.notes", "ChainWarning"),
    "DamagedInputError": ("scanbatch.errors", "DamagedInputError"),
    "FilterStats": ("scanbatch.chain.chain", "FilterStats"),
    "Interrupted": ("scanbatch.errors", "Interrupted"),
    "OutputError": ("scanbatch.errors", "OutputError"),
    "Recording": ("scanbatch.api.recording", "Recording"),
    "RefusedDamageError": ("scanbatch.errors", "RefusedDamageError"),
    "RunSummary": ("scanbatch.job.summary", "RunSummary"),
    "ScanBatch": ("scanbatch.scan", "ScanBatch"),
    "ScanbatchError": ("scanbatch.errors", "ScanbatchError"),
    "TopicInfo": ("scanbatch.api.recording", "TopicInfo"),
    "TopicSummary": ("scanbatch.job.summary", "TopicSummary"),
    "TransformBuffer": ("scanbatch.tf.buffer", "TransformBuffer"),
    "UnreadableInputError": ("scanbatch.errors", "UnreadableInputError"),
    "filter_recording": ("scanbatch.api.run", "filter_recording"),
    "filter_recordings": ("scanbatch.fleet.run", "filter_recordings"),
    "load_chain": ("scanbatch.api.chain", "load_chain"),
    "open": ("scanbatch.api.recording", "open_recording"),
    "static_transforms": ("scanbatch.api.chain", "static_transforms"),
}

if TYPE_CHECKING:
    from scanbatch.api.chain import Chain, ChainResult, load_chain, static_transforms
    from scanbatch.api.recording import Recording, TopicInfo
    from scanbatch.api.recording import open_recording as open
    from scanbatch.api.run import filter_recording
    from scanbatch.chain.chain import FilterStats
    from scanbatch.errors import (
        DamagedInputError,
        Interrupted,
        OutputError,
        RefusedDamageError,
        ScanbatchError,
        UnreadableInputError,
    )
    from scanbatch.filters.notes import ChainWarning
    from scanbatch.fleet.run import filter_recordings
    from scanbatch.job.summary import RunSummary, TopicSummary
    from scanbatch.scan import ScanBatch
    from scanbatch.tf.buffer import TransformBuffer


def __getattr__(name: str) -> Any:
    """Load a public name on first use (and keep it, so the next use costs nothing)."""
    try:
        module, attribute = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'scanbatch' has no attribute {name!r}") from None
    value = getattr(import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
