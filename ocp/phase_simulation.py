"""Independent re-simulation of a refined minimum-time control on ``pinocchio.aba``.

Each phase of a :class:`ocp.transcription.RefinedSolution` is integrated separately with SciPy
DOP853 (rtol 1e-11, atol 1e-12), so the integrator never steps across a switch. The dense output
serves both the terminal-error check (:func:`ocp.emtc.resimulate`) and the costate integration of
the Pontryagin check (:func:`ocp.pontryagin.check_pontryagin`), so the motion is simulated once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from .exceptions import OcpError
from .transcription import RefinedSolution

__all__ = ["PhaseMotion", "simulate_phases", "INTEGRATOR"]

#: Description of the integrator, as reported with terminal errors.
INTEGRATOR = "scipy DOP853 rtol=1e-11 on pinocchio.aba"


@dataclass(frozen=True)
class PhaseMotion:
    """The re-simulated motion, phase by phase.

    Attributes:
        bounds: Phase boundaries, s, shape (P+1,) (``bounds[-1]`` = t_f).
        dense: Per phase of positive duration, the dense output ``t -> (q, q̇)`` on
            ``[bounds[p], bounds[p+1]]``.
        end_state: (q, q̇) at t_f, rad or m and rad/s or m/s.
    """

    bounds: np.ndarray
    dense: dict[int, Any]
    end_state: np.ndarray

    def tau(self, ref: RefinedSolution, p: int, t: float) -> np.ndarray:
        """Control of phase ``p`` at time ``t``, N·m or N."""
        d = self.bounds[p + 1] - self.bounds[p]
        return ref.phase_control(p, float(np.clip((t - self.bounds[p]) / d, 0.0, 1.0)))


def simulate_phases(model: pin.Model, ref: RefinedSolution, q0: np.ndarray) -> PhaseMotion:
    """Integrate ``ref``'s phase-wise control from rest at ``q0``; raises OcpError if a phase fails."""
    data = model.createData()
    n = model.nv
    durations = np.asarray(ref.phase_durations, dtype=float)
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    x = np.concatenate([np.asarray(q0, float), np.zeros(n)])
    dense: dict[int, Any] = {}
    motion = PhaseMotion(bounds, dense, x)
    for p, dur in enumerate(durations):
        if dur <= 0.0:
            continue

        def rhs(t: float, y: np.ndarray, p: int = p) -> np.ndarray:
            return np.concatenate([y[n:], pin.aba(model, data, y[:n], y[n:], motion.tau(ref, p, t))])

        sol = solve_ivp(rhs, (bounds[p], bounds[p + 1]), x, method="DOP853", rtol=1e-11, atol=1e-12,
                        dense_output=True)
        if not sol.success:
            raise OcpError(f"re-simulation failed in phase {p}: {sol.message}")
        dense[p] = sol.sol
        x = sol.y[:, -1]
    return PhaseMotion(bounds, dense, x)
