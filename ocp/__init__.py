"""The time-optimal layer of znw-pin, above :mod:`znw_pin`.

* :mod:`ocp.core` (façade :mod:`ocp.transcription`): the generic minimum-time OCP — direct
  multiple shooting with CasADi/IPOPT, switching-structure detection, switching-time refinement,
  multi-start.
* Arm level: :mod:`ocp.emtc` (exact minimum-time control of a :class:`znw_pin.Arm`),
  :mod:`ocp.seeded` (extremals seeded with printed switching instants), :mod:`ocp.pontryagin`
  (the minimum-principle check), :mod:`ocp.phase_simulation` (independent re-simulation),
  :mod:`ocp.plotting`.
* :mod:`ocp.near_min_time`: the near-minimum-time planner (bang-bang, few switches, no costate
  guess, no transcription), :func:`solve_multi`.

The library logger ``logging.getLogger("ocp")`` is silent unless the application configures logging.
"""

from __future__ import annotations

import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())

from .near_min_time import solve_multi  # noqa: E402

__all__ = ["solve_multi"]
