"""What every arm-level time-optimal answer is verified against: the re-simulation tolerances and
the velocity limits of the arm (shared by :mod:`ocp.emtc`, :mod:`ocp.seeded` and
:mod:`ocp.near_min_time`)."""

from __future__ import annotations

import numpy as np

from znw_pin import Arm

__all__ = ["VERIFY_POSITION_TOL", "VERIFY_VELOCITY_TOL", "VERIFY_POSITION_EXCESS_TOL", "velocity_limit"]

#: An answer is verified when its independent re-simulation ends within these of rest at the
#: target: rad or m, and rad/s or m/s.
VERIFY_POSITION_TOL = 1e-6
VERIFY_VELOCITY_TOL = 1e-6

#: ... and when that re-simulation passes no position limit by more than this, rad or m.
VERIFY_POSITION_EXCESS_TOL = 1e-6


def velocity_limit(arm: Arm) -> np.ndarray:
    """The velocity limits of the arm's joints, rad/s or m/s (:attr:`znw_pin.Arm.velocity_limit`: the
    URDF's, or the ``load_arm(velocity_limit=...)`` override; inf where there is none)."""
    v = np.asarray(arm.velocity_limit, dtype=float).reshape(-1)[: arm.n]
    return np.where(np.isfinite(v) & (v > 0), v, np.inf)
