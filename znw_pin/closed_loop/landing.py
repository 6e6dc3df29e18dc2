"""Landing and settling of a closed-loop run, under a stated criterion.

A sample is *at the target* when every joint is within ``position_tol`` (default 1e-3 rad or m) of
its target and slower than ``velocity_tol`` (default 1e-2 rad/s or m/s), on the true (plant)
state. Then:

* motion time: the first instant at the target;
* settling time: the instant after which the state stays at the target to the end of the run;
* landed: the run ends at the target, settled for at least ``hold`` (default 0.2 s).

Units: positions rad or m, velocities rad/s or m/s, times s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LandingCriterion", "Landing", "evaluate_landing"]


@dataclass(frozen=True)
class LandingCriterion:
    """The at-target test and the hold time of :mod:`~znw_pin.closed_loop.landing`."""

    position_tol: float = 1e-3
    velocity_tol: float = 1e-2
    hold: float = 0.2

    def describe(self) -> str:
        """One line, for the output."""
        return (f"at target: every |q - qf| <= {self.position_tol:g} rad (m) and |qdot| <= {self.velocity_tol:g} rad/s; "
                f"motion time = first instant at target, settling time = at target from then to the end, "
                f"landed = settled for >= {self.hold:g} s at the end")

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {"position_tol": self.position_tol, "velocity_tol": self.velocity_tol, "hold": self.hold,
                "text": self.describe()}


@dataclass(frozen=True)
class Landing:
    """Landing figures of one run (times s; nan when never)."""

    landed: bool
    motion_time: float
    settling_time: float
    final_error: float
    final_velocity: float


def evaluate_landing(t: np.ndarray, q: np.ndarray, v: np.ndarray, qf: np.ndarray, crit: LandingCriterion) -> Landing:
    """Landing of the sampled run t (K,), q, v (K, n) toward qf."""
    inside = np.all(np.abs(q - qf) <= crit.position_tol, axis=1) & np.all(np.abs(v) <= crit.velocity_tol, axis=1)
    motion = float(t[np.argmax(inside)]) if inside.any() else float("nan")
    if inside[-1]:
        outside = np.flatnonzero(~inside)
        settle = float(t[outside[-1] + 1]) if outside.size else float(t[0])
    else:
        settle = float("nan")
    landed = bool(inside[-1] and t[-1] - settle >= crit.hold - 1e-12)
    return Landing(landed, motion, settle, float(np.max(np.abs(q[-1] - qf))), float(np.max(np.abs(v[-1]))))
