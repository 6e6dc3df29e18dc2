"""Shooting polish of a direct solution: its piecewise-constant torques moved so that the exact motion
ends at rest at the target (:func:`polish_direct`).

A direct solution's torques, replayed open loop on the arm, end near the target but not on it: the
transcription's RK4 steps differ from the exact flow (on the velocity-limited UR5-6 reference move of
``benchmarks/emtc_speed.py``, 1.9e-7 rad and 8.7e-6 rad/s off, against the 1e-6 the verification
accepts). This module moves the torques that are not at a bound, as little as possible, until that
replay ends at rest at the target, on the same mesh and at the same t_f:

* **Sensitivities.** Interval ``k`` (torque ``u_k`` held on ``[t_k, t_{k+1}]``) is integrated with SciPy
  DOP853 together with its state-transition matrix ``Φ_k`` (``Φ' = A Φ``) and its control sensitivity
  ``Z_k`` (``Z' = A Z + B``, ``Z(t_k) = 0``), ``A = ∂f/∂x`` and ``B = ∂f/∂u`` from
  ``pinocchio.computeABADerivatives``. Then ``∂x(t_f)/∂u_k = Φ_{N−1} ⋯ Φ_{k+1} Z_k``, exact to
  integration accuracy.
* **Step.** Gauss–Newton with the minimum-norm step (torques scaled by their bounds) on the ``2n``
  terminal equations over the free torques; a torque the step would push past its bound is fixed
  there and the step solved again. A step is accepted when the terminal residual falls (else halved,
  up to 6 times).
* **Stop.** When the terminal residual is at most ``tol``, or after ``max_iterations`` steps.

The velocity limits are not constraints of the polish: the caller re-simulates the polished torques
independently and checks the limits there (the steps change the torques by about 1e-7 of a bound on
the measured moves, which leaves the velocity peaks as they were).

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from .exceptions import OcpError

__all__ = ["PolishResult", "polish_direct", "terminal_sensitivities"]

logger = logging.getLogger(__name__)

#: DOP853 tolerances of the polish's integrations (those of the independent re-simulation,
#: :func:`ocp.core.resimulation.dop853_flow`).
RTOL = 1e-11
ATOL = 1e-12


@dataclass
class PolishResult:
    """Outcome of :func:`polish_direct`.

    Attributes:
        converged: The terminal residual reached ``tol``.
        tau: The polished torques, shape ``(N, n)``, N·m or N (the input where nothing was accepted).
        q, v: The polished motion's states at the mesh nodes, shape ``(N + 1, n)`` (the polish's own
            integration; the caller re-simulates independently).
        residual_before, residual_after: max |x(t_f) − x_f| of the replay before and after (rad or
            m, rad/s or m/s).
        max_change: max |Δτ_i| / τ_max,i over the mesh.
        iterations: Gauss–Newton steps taken.
        time_s: Wall time, s.
        message: What happened, in one line.
    """

    converged: bool
    tau: np.ndarray
    q: np.ndarray
    v: np.ndarray
    residual_before: float
    residual_after: float
    max_change: float
    iterations: int
    time_s: float
    message: str


class _Flow:
    """Exact motion of piecewise-constant torques on ``pinocchio``, with per-interval sensitivities."""

    def __init__(self, model: pin.Model, x0: np.ndarray):
        self.model, self.data = model, model.createData()
        self.n = model.nv
        self.x0 = np.asarray(x0, float)

    def _rhs(self, u: np.ndarray):
        n, m = self.n, 2 * self.n
        model, data = self.model, self.data
        A = np.zeros((m, m))
        A[:n, n:] = np.eye(n)
        B = np.zeros((m, n))

        def rhs(_t: float, y: np.ndarray) -> np.ndarray:
            pin.computeABADerivatives(model, data, y[:n], y[n:m], u)
            A[n:, :n] = data.ddq_dq
            A[n:, n:] = data.ddq_dv
            upper = np.triu(data.Minv)  # ∂q̈/∂τ = M⁻¹ (Pinocchio fills its upper triangle)
            B[n:, :] = upper + np.triu(upper, 1).T
            phi = y[m:m + m * m].reshape(m, m)
            z = y[m + m * m:].reshape(m, n)
            return np.concatenate([y[n:m], data.ddq, (A @ phi).ravel(), (A @ z + B).ravel()])

        return rhs

    def run(self, t: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
        """``(states at the nodes (N + 1, 2n), [Φ_k], [Z_k])``; raises OcpError when an interval fails."""
        n, m = self.n, 2 * self.n
        xs = [self.x0.copy()]
        phis, zs = [], []
        eye = np.eye(m).ravel()
        zero = np.zeros(m * n)
        for k in range(tau.shape[0]):
            y0 = np.concatenate([xs[-1], eye, zero])
            sol = solve_ivp(self._rhs(tau[k]), (float(t[k]), float(t[k + 1])), y0, method="DOP853", rtol=RTOL,
                            atol=ATOL)
            if not sol.success or not np.all(np.isfinite(sol.y[:, -1])):
                raise OcpError(f"direct polish: interval {k} failed ({sol.message})")
            y = sol.y[:, -1]
            xs.append(y[:m].copy())
            phis.append(y[m:m + m * m].reshape(m, m))
            zs.append(y[m + m * m:].reshape(m, n))
        return np.array(xs), phis, zs


def terminal_sensitivities(phis: list[np.ndarray], zs: list[np.ndarray]) -> np.ndarray:
    """``∂x(t_f)/∂u``, shape ``(2n, N·n)`` (column ``k·n + i``: torque ``i`` of interval ``k``), from the
    intervals' state-transition matrices ``phis`` and control sensitivities ``zs``."""
    m, n = zs[0].shape
    N = len(zs)
    J = np.empty((m, N * n))
    back = np.eye(m)  # Φ(t_f, t_{k+1})
    for k in range(N - 1, -1, -1):
        J[:, k * n:(k + 1) * n] = back @ zs[k]
        back = back @ phis[k]
    return J


def polish_direct(model: pin.Model, t: np.ndarray, tau: np.ndarray, q0: np.ndarray, qf: np.ndarray,
                  effort_limit: np.ndarray, *, tol: float = 1e-10, max_iterations: int = 6) -> PolishResult:
    """Polish the piecewise-constant torques ``tau`` (``tau[k]`` on ``[t[k], t[k+1])``) of a motion from
    rest at ``q0`` so that it ends at rest at ``qf`` (see the module docstring).

    Args:
        model: The arm's Pinocchio model.
        t: Mesh nodes, s, shape ``(N + 1,)``, from 0 to t_f.
        tau: Torques, shape ``(N, n)``, within ``effort_limit``.
        q0, qf: Start and target (rest), rad or m.
        effort_limit: Torque bounds, N·m or N, shape ``(n,)``.
        tol: Terminal residual to reach (max-norm over positions and velocities).
        max_iterations: Gauss–Newton steps at most.
    """
    t_start = time.perf_counter()
    t = np.asarray(t, float)
    tau0 = np.asarray(tau, float)
    N, n = tau0.shape
    if t.shape != (N + 1,):
        raise OcpError(f"direct polish: {t.size} mesh nodes for {N} intervals")
    umax = np.asarray(effort_limit, float)
    bound = np.tile(umax, N)
    xf = np.concatenate([np.asarray(qf, float), np.zeros(n)])
    flow = _Flow(model, np.concatenate([np.asarray(q0, float), np.zeros(n)]))
    u = tau0.copy()
    xs, phis, zs = flow.run(t, u)
    res0 = res = float(np.max(np.abs(xs[-1] - xf)))
    it = 0
    why = ""
    while res > tol and it < max_iterations:
        it += 1
        e = xs[-1] - xf
        J = terminal_sensitivities(phis, zs) * bound  # scaled torques
        free = np.abs(u.ravel()) < bound * (1.0 - 1e-7)
        flat = u.ravel()
        du = np.zeros(N * n)
        for _ in range(4):
            if not free.any():
                break
            d, *_ = np.linalg.lstsq(J[:, free], -e, rcond=None)
            du = np.zeros(N * n)
            du[free] = d * bound[free]
            over = np.abs(flat + du) > bound
            if not over.any():
                break
            free &= ~over
        if not du.any():
            why = "every torque is at its bound"
            break
        step = (np.clip(flat + du, -bound, bound) - flat).reshape(N, n)
        accepted = False
        for _half in range(7):
            trial = u + step
            try:
                xt, pt, zt = flow.run(t, trial)
            except OcpError:
                step *= 0.5
                continue
            rt = float(np.max(np.abs(xt[-1] - xf)))
            if rt < res:
                u, xs, phis, zs, res, accepted = trial, xt, pt, zt, rt, True
                break
            step *= 0.5
        logger.debug("direct polish: step %d, residual %.2e, max step %.2e of a bound", it, res,
                     float(np.max(np.abs(step) / umax)))
        if not accepted:
            why = f"step {it} did not lower the terminal residual {res:.2e}"
            break
    converged = res <= tol
    change = float(np.max(np.abs(u - tau0) / umax)) if N else 0.0
    msg = (f"terminal residual {res0:.1e} -> {res:.1e} in {it} Gauss-Newton step{'s' if it != 1 else ''}, torques "
           f"changed by at most {change:.1e} of a bound" + ("" if converged else f"; not converged: {why or 'step limit'}"))
    return PolishResult(converged, u, xs[:, :n].copy(), xs[:, n:].copy(), res0, res, change, it,
                        time.perf_counter() - t_start, msg)
