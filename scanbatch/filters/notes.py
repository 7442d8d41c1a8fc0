"""Chain warnings: where ROS reads a chain file otherwise than it seems to say (ignored filters, clamped values).

``warn`` raises one wherever it is found (loading the layout, checking a parameter, inside a nested chain);
``collected`` gathers them around the code that loads or builds a chain, which keeps them as a list
(``ChainConfig.warnings``, ``FilterChain.warnings``) for the CLI to print, put in ``--json`` or refuse
(``--strict``). Outside ``collected`` they go to Python's ``warnings``.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from contextvars import ContextVar

_SINK: ContextVar[list[str] | None] = ContextVar("chain_warnings", default=None)


class ChainWarning(UserWarning):
    """A chain file that ROS reads otherwise than it seems to say."""


def warn(message: str) -> None:
    sink = _SINK.get()
    if sink is None:
        warnings.warn(message, ChainWarning, stacklevel=2)
    else:
        sink.append(message)


@contextlib.contextmanager
def collected() -> Iterator[list[str]]:
    """The warnings raised inside the block, in order (each once)."""
    notes: list[str] = []
    token = _SINK.set(notes)
    try:
        yield notes
    finally:
        _SINK.reset(token)
        notes[:] = list(dict.fromkeys(notes))
