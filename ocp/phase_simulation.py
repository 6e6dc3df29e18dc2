"""Independent re-simulation of a refined minimum-time control on ``pinocchio.aba``.

Each phase of a :class:`ocp.core.refine.RefinedSolution` is integrated separately with SciPy
DOP853 (rtol 1e-11, atol 1e-12), so the integrator never steps across a switch
(:func:`ocp.core.resimulation.integrate_phases`). The dense output serves both the terminal-error
check (:func:`ocp.emtc.resimulate`) and the costate integration of the Pontryagin check
(:func:`ocp.pontryagin.check_pontryagin`), so the motion is simulated once.

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from .core.refine import RefinedSolution
from .core.resimulation import PhaseMotion, dop853_flow, integrate_phases, phase_law

__all__ = ["PhaseMotion", "simulate_phases", "INTEGRATOR", "aba_acceleration", "interval_defects"]

#: Description of the integrator, as reported with terminal errors.
INTEGRATOR = "scipy DOP853 rtol=1e-11 on pinocchio.aba"


def aba_acceleration(model: pin.Model) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """``a = pinocchio.aba(model, data, q, v, tau)`` as a function of ``(q, v, tau)``, rad/s² or m/s²."""
    data = model.createData()

    def accel(q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return pin.aba(model, data, q, v, tau)

    return accel


def simulate_phases(model: pin.Model, ref: RefinedSolution, q0: np.ndarray) -> PhaseMotion:
    """Integrate ``ref``'s phase-wise control from rest at ``q0``; raises OcpError if a phase fails."""
    durations = np.asarray(ref.phase_durations, dtype=float)
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    x0 = np.concatenate([np.asarray(q0, float), np.zeros(model.nv)])
    flow = dop853_flow(aba_acceleration(model), phase_law(ref, bounds))
    return integrate_phases(flow, x0, bounds)


def interval_defects(model: pin.Model, ref: RefinedSolution) -> tuple[np.ndarray, np.ndarray]:
    """Local defects of a solution's own trajectory: every phase re-simulated independently from the
    solution's state at its start (``ref.q``, ``ref.v`` at the phase boundaries), its end compared with
    the solution's state there. Returns ``(dq, dv)``, shape ``(P, n)``: ``|q_sim - q|`` (rad or m) and
    ``|v_sim - v|`` (rad/s or m/s) at each phase's end. Small defects say the transcription's
    integrator resolves the arm's dynamics on its mesh, phase by phase (whatever the open-loop replay
    of the whole motion does: it adds up and amplifies them)."""
    durations = np.asarray(ref.phase_durations, dtype=float)
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    q, v = np.asarray(ref.q, float), np.asarray(ref.v, float)
    flow = dop853_flow(aba_acceleration(model), phase_law(ref, bounds))
    n = model.nv
    P = len(durations)
    dq, dv = np.zeros((P, n)), np.zeros((P, n))
    for p in range(P):
        if not durations[p] > 0.0:
            continue
        x, _dense = flow(p, float(bounds[p]), float(bounds[p + 1]), np.concatenate([q[p], v[p]]))
        dq[p], dv[p] = np.abs(x[:n] - q[p + 1]), np.abs(x[n:] - v[p + 1])
    return dq, dv
