"""The time-optimal layer of znw-pin, above :mod:`znw_pin`.

* :mod:`ocp.core` (façade :mod:`ocp.transcription`): the generic minimum-time OCP — direct
  multiple shooting with CasADi/IPOPT, switching-structure detection, switching-time refinement,
  multi-start.
* Arm level: :mod:`ocp.emtc` (exact minimum-time control of a :class:`znw_pin.Arm`),
  :mod:`ocp.seeded` (extremals seeded with printed switching instants), :mod:`ocp.pontryagin`
  (the minimum-principle check; :mod:`ocp.pontryagin_boundary`: that of the velocity-limited problem,
  with the limits' multipliers, on motions with boundary arcs), :mod:`ocp.phase_simulation` (independent re-simulation),
  :mod:`ocp.plotting`.
* :mod:`ocp.near_min_time`: the near-minimum-time planner (bang-bang, few switches, no costate
  guess, no transcription), :func:`solve_multi`.
* :mod:`ocp.fast_path`, :mod:`ocp.bang_refine`, :mod:`ocp.global_audit`: the EMTC fast path, its
  switching-time refinement by exact sensitivities, and the coarse multi-start that audits it;
  :mod:`ocp.velocity_emtc`, :mod:`ocp.boundary_refine`, :mod:`ocp.direct_polish`: the velocity-limited
  path (boundary arcs; a direct value's torques polished into a verified motion).
* :mod:`ocp.slew_emtc`: EMTC with slew-rate-limited actuators (τ a state, τ̇ the control),
  :func:`solve_slew_emtc`, and the ZNW/EMTC comparison :func:`slew_comparison`.

The library logger ``logging.getLogger("ocp")`` is silent unless the application configures logging.
"""

from __future__ import annotations

import logging

logging.getLogger(__name__).addHandler(logging.NullHandler())

from .near_min_time import solve_multi  # noqa: E402
from .slew_emtc import SlewEmtcResult, SlewEmtcStatus, slew_comparison, solve_slew_emtc  # noqa: E402

__all__ = ["solve_multi", "SlewEmtcResult", "SlewEmtcStatus", "slew_comparison", "solve_slew_emtc"]
