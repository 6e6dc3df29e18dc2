"""PD/PID gains of the backup and baseline controllers.

* Thesis arms with a printed PD row (``cases.toml`` ``[case.thesis.pd]``; Table 6.2 for the 2R
  arm: kp = [25.6, 300] N·m/rad, kd = [27, 100] N·m·s/rad): those gains.
* Any other arm: per joint critically damped on the diagonal inertia at the target,
  kp_i = M_ii(qf)·ω², kd_i = 2·M_ii(qf)·ω, ω = :data:`DEFAULT_BANDWIDTH`.
* Where gravity acts at the target (|g(qf)| > 0), the thesis' PID (Sec. 6.3.2): model gravity
  compensation plus an integral term ki_i = kp_i·ω/5 (anti-windup: no integration while saturated).

Units: kp N·m/rad or N/m, kd N·m·s/rad or N·s/m, ki N·m/(rad·s) or N/(m·s), ω rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..arm import Arm
from ..cases import load_cases

__all__ = ["PidGains", "default_gains", "DEFAULT_BANDWIDTH"]

#: Closed-loop natural frequency of the default gains, rad/s (2 Hz).
DEFAULT_BANDWIDTH = 2.0 * np.pi * 2.0


@dataclass(frozen=True)
class PidGains:
    """Per-joint gains and where they come from."""

    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray
    gravity_compensation: bool
    source: str

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        return {"kp": self.kp.tolist(), "kd": self.kd.tolist(), "ki": self.ki.tolist(),
                "gravity_compensation": self.gravity_compensation, "source": self.source}


def default_gains(arm: Arm, qf: np.ndarray) -> PidGains:
    """The gains of the module docstring for ``arm`` at target ``qf`` (rad or m)."""
    data = arm.new_data()
    g = np.array(pin.computeGeneralizedGravity(arm.model, data, qf))
    gravity = bool(np.max(np.abs(g)) > 1e-9 * max(1.0, float(np.max(arm.effort_limit))))
    M = np.array(pin.crba(arm.model, data, qf))
    w = DEFAULT_BANDWIDTH
    kp = np.diag(M) * w * w
    kd = 2.0 * np.diag(M) * w
    source = f"critically damped at {w / (2 * np.pi):g} Hz on diag M(qf)"
    for case in load_cases():
        pd = case.thesis.get("pd") if isinstance(case.thesis, dict) else None
        if case.arm == arm.name and pd and "kp" in pd and len(pd["kp"]) == arm.n:
            kp, kd = np.asarray(pd["kp"], float), np.asarray(pd["kd"], float)
            source = f"thesis PD gains ({case.id})"
            break
    ki = kp * w / 5.0 if gravity else np.zeros(arm.n)
    return PidGains(kp, kd, ki, gravity, source + (" + PID (gravity)" if gravity else ""))
