"""Errors of the application layer; each is a :class:`znw_pin.exceptions.ZnwError`, which the
command line prints as one line (exit status 2)."""

from __future__ import annotations

from znw_pin.exceptions import ZnwError

__all__ = ["ArgumentError", "ReportError"]


class ArgumentError(ZnwError):
    """A command-line value that cannot be used; the message names the option and the fix."""


class ReportError(ZnwError):
    """A report that cannot be written as asked (unknown case, output folder not writable...)."""
