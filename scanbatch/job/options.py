"""What a filter job is asked to do: the chains, the topics, where the filtered scans go, the transforms."""

from __future__ import annotations

from dataclasses import dataclass, field

from scanbatch.chain.chain_set import ChainSet
from scanbatch.io import Connection
from scanbatch.job.tf_stage import TfOptions

DEFAULT_BATCH_SIZE = 256


@dataclass
class FilterOptions:
    """The job's inputs. ``chains`` gives each scan topic its chain (see ChainSet); ``record`` asks for the
    per-scan counts of each filter (JobResult.records: a report's figures), which cost a little memory per scan."""

    chains: ChainSet
    topics: tuple[str, ...] = ()  # --topic: filter only these (default: every scan topic a chain serves)
    output_topics: dict[str, str] = field(default_factory=dict)  # scan topic -> its filtered topic
    replace: bool = False  # filtered scans take the place of the originals on their own topic
    batch_size: int = DEFAULT_BATCH_SIZE
    record: bool = False
    tf: TfOptions = field(default_factory=TfOptions)

    def selects(self, connection: Connection) -> bool:
        """--topic topics and topics with a chain of their own; without --topic, with a default chain: all scans."""
        if not connection.is_laserscan:
            return False
        if not self.topics and self.chains.has_default:
            return True
        return connection.topic in self.chains.topics or connection.topic in self.topics

    def output_topic(self, topic: str) -> str:
        return topic if self.replace else self.output_topics.get(topic, f"{topic}_filtered")

    @property
    def named_topics(self) -> list[str]:
        """Every topic the user named (--topic, --chain TOPIC=, --output-topic), each once."""
        return list(dict.fromkeys([*self.topics, *self.chains.topics, *self.output_topics]))
