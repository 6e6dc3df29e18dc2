"""The re-planning interface of the online ZNW controller: measured state → new ZNW plan.

A :class:`Replanner` maps (arm, q, q̇, qf, previous plan or None) to a :class:`znw_pin.ZnwResult`
whose switching positions the controller applies (times count from now). :func:`engine_replanner`
is the fast warm re-plan of the ZNW engine (:func:`znw_pin.replan.replan`, chord steps on the
previous Jacobian: ~1 ms on the 2R arm) with a cold :func:`znw_pin.solve_znw` from the moving state
(``v0``) when there is no previous plan or the warm one fails. Both solve the thesis' torque-bounded
problem (no velocity limits).

Units: positions rad or m, velocities rad/s or m/s.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..arm import Arm
from ..replan import replan
from ..result import ZnwResult
from ..solver import solve_znw

__all__ = ["Replanner", "engine_replanner"]

#: (arm, q, v, qf, previous plan or None) -> new plan.
Replanner = Callable[[Arm, np.ndarray, np.ndarray, np.ndarray, "ZnwResult | None"], ZnwResult]


def _cold(arm: Arm, q: np.ndarray, v: np.ndarray, qf: np.ndarray) -> ZnwResult:
    moving = np.any(np.abs(v) > 0)
    return solve_znw(arm, q, qf, v0=v if moving else None, velocity_limits=False, resimulate=False, trajectory=False)


def engine_replanner() -> Replanner:
    """The engine's warm re-plan (cold solve when there is no usable previous plan)."""

    def plan(arm: Arm, q: np.ndarray, v: np.ndarray, qf: np.ndarray, previous: ZnwResult | None) -> ZnwResult:
        if previous is not None:
            r = replan(arm, q, v, previous, qf)
            if r.status == "solved":
                return r
        return _cold(arm, q, v, qf)

    return plan
