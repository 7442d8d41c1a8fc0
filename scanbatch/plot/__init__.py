"""See what a chain did: one scan before/after (figures.scan_figure), a run over time (figures.timeline_figure).

matplotlib is an optional extra (``pip install 'scanbatch[plot]'``); everything but the figures works
without it, and ``require_matplotlib`` turns its absence into one clear line and exit code 2.
"""

from __future__ import annotations

from scanbatch.errors import ScanbatchError

INSTALL_HINT = "pip install 'scanbatch[plot]' (from a clone of scanbatch: pip install '.[plot]')"


def have_matplotlib() -> bool:
    """Whether matplotlib can be imported (the Agg backend is then selected)."""
    try:
        require_matplotlib()
    except ScanbatchError:
        return False
    return True


def require_matplotlib() -> None:
    """Fail with how to install matplotlib when it is missing; select the Agg backend (no display)."""
    try:
        import matplotlib
    except ImportError:
        raise ScanbatchError(f"plots need matplotlib, which is not installed: {INSTALL_HINT}") from None
    matplotlib.use("Agg", force=True)
