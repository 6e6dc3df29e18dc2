"""Exceptions raised by :mod:`ocp`: every one is a :class:`znw_pin.exceptions.ZnwError`."""

from __future__ import annotations

from znw_pin.exceptions import ZnwError

__all__ = ["OcpError"]


class OcpError(ZnwError):
    """An error of the time-optimal layer: bad options of a solve, or an input it cannot handle."""
