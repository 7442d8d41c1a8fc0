"""What a filter job is asked to do: the chains, the topics, and how to write and look transforms up."""

from __future__ import annotations

from dataclasses import dataclass, field

from scanbatch.chain.config import ChainConfig
from scanbatch.chain.record import ChainRecorder
from scanbatch.tf.gate import DEFAULT_WAIT_NS

DEFAULT_BATCH_SIZE = 256


@dataclass
class FilterOptions:
    """What to filter and how. ``chains`` maps a topic to its chain; the key None is the default chain."""

    chains: dict[str | None, ChainConfig]
    topics: tuple[str, ...] = ()
    output_topics: dict[str, str] = field(default_factory=dict)
    replace: bool = False
    disabled: tuple[str, ...] = ()
    compat: str | None = None
    batch_size: int = DEFAULT_BATCH_SIZE
    # tf: frame-aware filters and clouds (see scanbatch/tf/); a chain that needs no transforms ignores these
    tf_topics: tuple[str, ...] = ("/tf",)
    tf_static_topics: tuple[str, ...] = ("/tf_static",)
    tf_required: tuple[str, ...] = ()  # TF topics the user named, which must exist
    static_transforms: tuple = ()  # scanbatch.tf.messages.TransformRecord from --static-transform
    tf_wait_ns: int = DEFAULT_WAIT_NS  # log time a scan waits for its transforms
    cloud_topics: dict[str | None, str] = field(default_factory=dict)  # scan topic (None: any) -> cloud topic
    cloud_frame: str | None = None
    recorders: dict[str, ChainRecorder] | None = None  # plot/report: given, filled with one per scan topic
