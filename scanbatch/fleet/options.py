"""What every recording of a fleet is filtered with: ``scanbatch filter``'s options as plain, picklable data.

The chains travel as their YAML text (read once where the run starts), so that workers on other machines need
access to the recordings only, not to the chain files; ``job_key`` is what a rerun compares to know that a
recording done before was done with the same chains and options.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

from scanbatch.version import __version__


@dataclass(frozen=True)
class ChainText:
    """One topic's chain (topic None: every other scan topic): its file's name, its text, the node asked for."""

    topic: str | None
    source: str
    text: str
    node: str | None = None


@dataclass(frozen=True)
class RecordingOptions:
    """``scanbatch filter``'s options for one recording (README, "Commands"), as they reach a worker."""

    chains: tuple[ChainText, ...]
    flavour: str | None = None  # --compat
    disable: tuple[str, ...] = ()
    active: tuple[tuple[str, tuple[str, ...]], ...] = ()  # --active: filter name -> its FROM:TO windows
    replay_params: bool = False
    topics: tuple[str, ...] = ()
    output_topics: tuple[tuple[str, str], ...] = ()
    replace: bool = False
    format: str | None = None
    storage: str | None = None
    compression: str | None = None
    batch_size: int = 256
    max_chunk_size: int = 32 << 20
    tf_topics: tuple[str, ...] = ()
    tf_static_topics: tuple[str, ...] = ()
    static_transforms: tuple[tuple[str, str, float, float, float, float, float, float], ...] = ()
    tf_wait: float = 1.0
    cloud_topics: tuple[tuple[str | None, str], ...] = ()
    cloud_frame: str | None = None
    start: str | float | None = None  # --start/--end, the topic patterns, --encoding (issue 17's cut)
    end: str | float | None = None
    include_topics: tuple[str, ...] = ()
    exclude_topics: tuple[str, ...] = ()
    encoding: str | None = None
    skip_unconvertible: bool = False
    strict: bool = False
    max_changed: float | None = None  # decides the exit code only: not part of the job_key

    def job_key(self) -> str:
        """A digest of everything that makes the output what it is: the chains' text and node, every option but
        --max-changed (which decides only the exit code), and scanbatch's version."""
        fields = asdict(self)
        fields.pop("max_changed")
        fields["chains"] = [[c.topic, c.text, c.node] for c in self.chains]  # the text, not where it was read
        fields["version"] = __version__
        text = json.dumps(fields, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:32]
