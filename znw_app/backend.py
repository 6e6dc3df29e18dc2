"""The matplotlib backend of the application (the libraries never select one)."""

from __future__ import annotations

import matplotlib

__all__ = ["use_headless_backend"]


def use_headless_backend() -> None:
    """Draw to files with the Agg backend (the command line and the report write PNGs only)."""
    matplotlib.use("Agg")
