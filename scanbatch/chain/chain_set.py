"""The chains of a run: one per scan topic, or one for every topic (the key None), built and checked once."""

from __future__ import annotations

from collections.abc import Collection, Iterator, Mapping

from scanbatch.chain.chain import FilterChain, check_disabled
from scanbatch.chain.config import ChainConfig
from scanbatch.errors import ScanbatchError


class ChainSet:
    """Topic -> chain. ``chains[None]`` (when given) serves every topic without a chain of its own.

    Each chain is built once, here (its filters, their parameters checked, its warnings collected); ``take``
    hands a topic its chain for a run. Topics that share the default chain each get their own instance, as two
    laser_filters nodes would be, so a stateful filter never mixes the scans of two lasers.
    """

    def __init__(
        self, configs: Mapping[str | None, ChainConfig], disabled: Collection[str] = (), flavour: str | None = None
    ) -> None:
        if not configs:
            raise ScanbatchError("no chain given")
        check_disabled(list(configs.values()), disabled)
        self.configs = dict(configs)
        self.disabled = tuple(disabled)
        self.flavour = flavour  # None: each chain file's layout decides
        self._built = {key: FilterChain(config, self.disabled, flavour) for key, config in self.configs.items()}
        self._taken: set[str | None] = set()

    @property
    def topics(self) -> tuple[str, ...]:
        """The topics with a chain of their own."""
        return tuple(t for t in self.configs if t is not None)

    @property
    def has_default(self) -> bool:
        return None in self.configs

    def key(self, topic: str) -> str | None:
        """The key of ``topic``'s chain: the topic, or None for the default chain."""
        if topic in self.configs:
            return topic
        if None in self.configs:
            return None
        raise ScanbatchError(f"no chain for topic {topic}: give --chain FILE or --chain {topic}=FILE")

    def config(self, topic: str) -> ChainConfig:
        return self.configs[self.key(topic)]

    def take(self, topic: str) -> FilterChain:
        """``topic``'s chain for a run: the one built here the first time its key is taken, a new one after."""
        key = self.key(topic)
        if key in self._taken:
            return self.replica(topic)
        self._taken.add(key)
        return self._built[key]

    def replica(self, topic: str) -> FilterChain:
        """A new chain like ``topic``'s, with no history (to replay a scan on its own)."""
        return FilterChain(self.config(topic), self.disabled, self.flavour)

    def __iter__(self) -> Iterator[FilterChain]:
        """The chains as built (one per key)."""
        return iter(self._built.values())

    @property
    def warnings(self) -> list[str]:
        """Where ROS reads the chain files otherwise than they seem to say, each once."""
        return list(dict.fromkeys(note for chain in self for note in chain.warnings))

    @property
    def needs_transforms(self) -> bool:
        """Whether a filter of any chain looks frames up (then the run reads the recording's transforms)."""
        return any(chain.tf_frames() for chain in self)

    @property
    def sources(self) -> list[str]:
        """The chain files (or the names given to YAML texts)."""
        return [config.source for config in self.configs.values()]
