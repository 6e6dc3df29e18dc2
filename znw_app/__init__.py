"""The znw-pin application: the ``znw`` command line and the comparison report.

It sits on top of both libraries (imports go only downward): :mod:`znw_pin` (arms, ZNW,
simulation, PD) ← :mod:`ocp` (time-optimal control) ← :mod:`znw_app`. Only the application selects
a matplotlib backend (:func:`znw_app.backend.use_headless_backend`).
"""

from __future__ import annotations

__all__: list[str] = []
