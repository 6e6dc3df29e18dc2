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
* **Velocity limits** (``v_max``): the motion is sampled inside every interval (the dense output of
  the same integration, with its sensitivities); every sample above ``candidate`` × its limit is an
  inequality ``|v_i| ≤ v_max,i``, linearized like the terminal equations. The step is the minimum-norm
  one on the terminal equations and the active samples (those violated, then those the step would
  violate, added until none is), and a step is accepted when the squared terminal residual plus the
  squared excesses fall.
* **Stop.** When the terminal residual is at most ``tol`` (and no sample is above its limit), or after
  ``max_iterations`` steps.

The caller re-simulates the polished torques independently and checks the limits there.

**Time scaling** (:func:`time_scaled`). A motion ``q(t)`` on ``[0, t_f]`` run ``s`` times slower,
``q(t/s)``, has its velocities divided by ``s`` and needs the torques ``g(q) + (τ − g(q))/s²`` (the
gravity part stays, the inertial and velocity parts scale with ``1/s²``): within the bounds wherever
``|g(q)|`` is. A direct value whose replay passes a velocity limit between its nodes by a factor ``p``
is scaled by a little more than ``p`` (with ``g`` at each interval's midpoint, held per interval) and
then polished with the limits: on a random UR5-6 move of ``benchmarks/near_min_time.py`` (161
intervals, replay peak 1.0017 × a wrist's limit, 2.9e-4 rad/s from rest) the motion at 1.0018 × the
mesh value's t_f ends within 1e-12 of rest with a peak of 0.99990 × the limit, the torques moved by
3e-7 of a bound, in 1.5-1.8 s.

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from .exceptions import OcpError

__all__ = ["PolishResult", "IntervalFlow", "polish_direct", "terminal_sensitivities", "row_sensitivities",
           "time_scaled", "open_loop_gain"]

logger = logging.getLogger(__name__)

#: DOP853 tolerances of the polish's integrations (those of the independent re-simulation,
#: :func:`ocp.core.resimulation.dop853_flow`).
RTOL = 1e-11
ATOL = 1e-12


@dataclass
class PolishResult:
    """Outcome of :func:`polish_direct`.

    Attributes:
        converged: The terminal residual reached ``tol`` (and, with velocity limits, no sample is
            above its limit).
        tau: The polished torques, shape ``(N, n)``, N·m or N (the input where nothing was accepted).
        q, v: The polished motion's states at the mesh nodes, shape ``(N + 1, n)`` (the polish's own
            integration; the caller re-simulates independently).
        residual_before, residual_after: max |x(t_f) − x_f| of the replay before and after (rad or
            m, rad/s or m/s).
        peak_velocity_ratio: max |v_i|/v_max,i over the nodes and samples of the polished motion (nan
            without velocity limits).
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
    peak_velocity_ratio: float
    max_change: float
    iterations: int
    time_s: float
    message: str


class IntervalFlow:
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
            dq, dv, _ = pin.computeABADerivatives(model, data, y[:n], y[n:m], u)
            A[n:, :n] = dq
            A[n:, n:] = dv
            upper = np.triu(data.Minv)  # ∂q̈/∂τ = M⁻¹ (Pinocchio fills its upper triangle)
            B[n:, :] = upper + np.triu(upper, 1).T
            phi = y[m:m + m * m].reshape(m, m)
            z = y[m + m * m:].reshape(m, n)
            return np.concatenate([y[n:m], data.ddq, (A @ phi).ravel(), (A @ z + B).ravel()])

        return rhs

    def run(self, t: np.ndarray, tau: np.ndarray, samples: int = 0
            ) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray], list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
        """``(states at the nodes (N + 1, 2n), [Φ_k], [Z_k], per interval (v, ∂v/∂x_k, ∂v/∂u_k) at
        ``samples`` interior instants)``; raises OcpError when an interval fails."""
        n, m = self.n, 2 * self.n
        xs = [self.x0.copy()]
        phis, zs, dense = [], [], []
        eye = np.eye(m).ravel()
        zero = np.zeros(m * n)
        for k in range(tau.shape[0]):
            y0 = np.concatenate([xs[-1], eye, zero])
            sol = solve_ivp(self._rhs(tau[k]), (float(t[k]), float(t[k + 1])), y0, method="DOP853", rtol=RTOL,
                            atol=ATOL, dense_output=samples > 0)
            if not sol.success or not np.all(np.isfinite(sol.y[:, -1])):
                raise OcpError(f"direct polish: interval {k} failed ({sol.message})")
            y = sol.y[:, -1]
            xs.append(y[:m].copy())
            phis.append(y[m:m + m * m].reshape(m, m))
            zs.append(y[m + m * m:].reshape(m, n))
            if samples > 0:
                Y = sol.sol(np.linspace(float(t[k]), float(t[k + 1]), samples + 2)[1:-1]).T
                dense.append((Y[:, n:m].copy(), Y[:, m:m + m * m].reshape(-1, m, m)[:, n:, :].copy(),
                              Y[:, m + m * m:].reshape(-1, m, n)[:, n:, :].copy()))
        return np.array(xs), phis, zs, dense

    def intervals(self, t: np.ndarray, tau: np.ndarray, X: np.ndarray
                  ) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
        """Every interval on its own, from the node state ``X[k]`` (shape ``(N + 1, 2n)``; multiple
        shooting): per interval ``k`` the exact end state of ``tau[k]`` (shape ``(N, 2n)``), its
        state-transition matrix and its control sensitivity (lists of ``(2n, 2n)`` and ``(2n, n)``; an
        empty interval ends where it starts, with ``Φ = I`` and ``Z = 0``). Sets ``x0``."""
        n, m = self.n, 2 * self.n
        ends, phis, zs = [], [], []
        for k in range(tau.shape[0]):
            if not t[k + 1] > t[k]:
                ends.append(np.asarray(X[k], float).copy())
                phis.append(np.eye(m))
                zs.append(np.zeros((m, n)))
                continue
            self.x0 = np.asarray(X[k], float)
            xs, ph, z, _d = self.run(t[k:k + 2], tau[k:k + 1])
            ends.append(xs[-1])
            phis.append(ph[0])
            zs.append(z[0])
        return np.array(ends), phis, zs


def terminal_sensitivities(phis: list[np.ndarray], zs: list[np.ndarray]) -> np.ndarray:
    """``∂x(t_f)/∂u``, shape ``(2n, N·n)`` (column ``k·n + i``: torque ``i`` of interval ``k``), from the
    intervals' state-transition matrices ``phis`` and control sensitivities ``zs``."""
    m = zs[0].shape[0]
    # x(t_f) is the end of the last interval: its sensitivities to that interval's start and torque
    return row_sensitivities(phis, zs, np.full(m, len(zs) - 1), phis[-1], zs[-1])


def row_sensitivities(phis: list[np.ndarray], zs: list[np.ndarray], k: np.ndarray, c_x: np.ndarray,
                      c_u: np.ndarray) -> np.ndarray:
    """Gradients ``∂y_r/∂u``, shape ``(R, N·n)``, of outputs ``y_r`` inside interval ``k[r]`` whose
    sensitivities to that interval's start state and torque are ``c_x[r]`` (2n) and ``c_u[r]`` (n)."""
    m, n = zs[0].shape
    N = len(zs)
    R = len(k)
    J = np.zeros((R, N * n))
    back = np.zeros((R, m))
    live = np.zeros(R, bool)
    for j in range(N - 1, -1, -1):
        if live.any():
            J[live, j * n:(j + 1) * n] = back[live] @ zs[j]
            back[live] = back[live] @ phis[j]
        new = k == j
        if new.any():
            J[new, j * n:(j + 1) * n] = c_u[new]
            back[new] = c_x[new]
            live |= new
    return J


def open_loop_gain(model: pin.Model, t: np.ndarray, tau: np.ndarray, q: np.ndarray, v: np.ndarray) -> float:
    """How much the open-loop motion of the piecewise-constant torques ``tau`` (N, n) on the mesh ``t``
    (N + 1, s) amplifies a state error from start to end: the largest singular value of
    ``Φ_{N−1} ⋯ Φ_0``, each ``Φ_k`` the state-transition matrix of interval ``k`` integrated from the
    solution's own node state ``(q_k, v_k)`` (so it is defined even where the replay of the whole motion
    diverges). An error of the re-simulation's own tolerance grows to about this times it. Raises
    :class:`~ocp.exceptions.OcpError` when an interval fails."""
    n = model.nv
    t, tau, q, v = (np.asarray(a, float) for a in (t, tau, q, v))
    _ends, phis, _zs = IntervalFlow(model, np.zeros(2 * n)).intervals(t, tau, np.concatenate([q, v], axis=1))
    P = np.eye(2 * n)
    for phi in phis:
        P = phi @ P
    return float(np.linalg.norm(P, 2))


def time_scaled(model: pin.Model, t: np.ndarray, tau: np.ndarray, q: np.ndarray, scale: float,
                effort_limit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh ``t`` (s) and torques ``tau`` of a motion through the node positions ``q`` (N + 1, n),
    run ``scale`` times slower: ``scale·t`` and ``g + (τ − g)/scale²`` with the gravity torque ``g`` at
    each interval's midpoint configuration, clipped to ``effort_limit`` (see the module docstring)."""
    data = model.createData()
    mid = 0.5 * (q[:-1] + q[1:])
    g = np.array([pin.computeGeneralizedGravity(model, data, mid[k]) for k in range(len(mid))])
    lim = np.asarray(effort_limit, float)
    return scale * np.asarray(t, float), np.clip(g + (np.asarray(tau, float) - g) / scale ** 2, -lim, lim)


def polish_direct(model: pin.Model, t: np.ndarray, tau: np.ndarray, q0: np.ndarray, qf: np.ndarray,
                  effort_limit: np.ndarray, *, v_max: np.ndarray | None = None, tol: float = 1e-10,
                  max_iterations: int = 8, samples: int = 6, candidate: float = 0.97) -> PolishResult:
    """Polish the piecewise-constant torques ``tau`` (``tau[k]`` on ``[t[k], t[k+1])``) of a motion from
    rest at ``q0`` so that it ends at rest at ``qf`` (see the module docstring).

    Args:
        model: The arm's Pinocchio model.
        t: Mesh nodes, s, shape ``(N + 1,)``, from 0 to t_f.
        tau: Torques, shape ``(N, n)``, within ``effort_limit``.
        q0, qf: Start and target (rest), rad or m.
        effort_limit: Torque bounds, N·m or N, shape ``(n,)``.
        v_max: Velocity limits, rad/s or m/s (inf: none), kept at the nodes and at ``samples`` instants
            inside every interval; None: not imposed.
        tol: Terminal residual to reach (max-norm over positions and velocities).
        max_iterations: Gauss–Newton steps at most.
        samples: Interior instants per interval where the velocity limits are imposed.
        candidate: Samples above this fraction of their limit enter the linearization.
    """
    t_start = time.perf_counter()
    t = np.asarray(t, float)
    tau0 = np.asarray(tau, float)
    N, n = tau0.shape
    if t.shape != (N + 1,):
        raise OcpError(f"direct polish: {t.size} mesh nodes for {N} intervals")
    umax = np.asarray(effort_limit, float)
    bound = np.tile(umax, N)
    vlim = np.full(n, np.inf) if v_max is None else np.asarray(v_max, float)
    limited = bool(np.isfinite(vlim).any())
    ns = int(samples) if limited else 0
    xf = np.concatenate([np.asarray(qf, float), np.zeros(n)])
    flow = IntervalFlow(model, np.concatenate([np.asarray(q0, float), np.zeros(n)]))

    def evaluate(u: np.ndarray):
        xs, phis, zs, dense = flow.run(t, u, ns)
        e = xs[-1] - xf
        rows_k, rows_x, rows_u, g = [], [], [], []
        peak = float(np.max(np.abs(xs[:, n:]) / vlim)) if limited else math.nan
        for k, (v, dvx, dvu) in enumerate(dense):
            ratio = np.abs(v) / vlim
            peak = max(peak, float(np.max(ratio)))
            for s_, i in zip(*np.nonzero(ratio > candidate)):
                sg = float(np.sign(v[s_, i]))
                rows_k.append(k)
                rows_x.append(sg * dvx[s_, i])
                rows_u.append(sg * dvu[s_, i])
                g.append(abs(float(v[s_, i])) - float(vlim[i]))
        # the nodes: |v| at node k + 1 is the end of interval k
        for k in range(N):
            for i in np.flatnonzero(np.abs(xs[k + 1, n:]) / vlim > candidate):
                sg = float(np.sign(xs[k + 1, n + i]))
                rows_k.append(k)
                rows_x.append(sg * phis[k][n + i])
                rows_u.append(sg * zs[k][n + i])
                g.append(abs(float(xs[k + 1, n + i])) - float(vlim[i]))
        rows = (np.array(rows_k, int), np.array(rows_x).reshape(-1, 2 * n), np.array(rows_u).reshape(-1, n))
        return xs, phis, zs, e, rows, np.array(g), peak

    def merit(e: np.ndarray, g: np.ndarray) -> float:
        return float(np.sum(e ** 2) + np.sum(np.maximum(g, 0.0) ** 2))

    u = tau0.copy()
    xs, phis, zs, e, rows, g, peak = evaluate(u)
    res0 = res = float(np.max(np.abs(e)))
    it = 0
    why = ""

    def done() -> bool:
        return res <= tol and not bool(np.any(g > 0.0))

    while not done() and it < max_iterations:
        it += 1
        Je = terminal_sensitivities(phis, zs) * bound  # scaled torques
        Jg = row_sensitivities(phis, zs, *rows) * bound if g.size else np.zeros((0, N * n))
        free = np.abs(u.ravel()) < bound * (1.0 - 1e-7)
        act = g > 0.0
        flat = u.ravel()
        du = np.zeros(N * n)
        for _ in range(12):
            if not free.any():
                break
            A = np.vstack([Je[:, free], Jg[act][:, free]])
            d, *_ = np.linalg.lstsq(A, np.concatenate([-e, -g[act]]), rcond=None)
            du = np.zeros(N * n)
            du[free] = d * bound[free]
            over = np.abs(flat + du) > bound
            grow = ~act & (g + Jg @ (du / bound) > 0.0)
            if not over.any() and not grow.any():
                break
            free &= ~over
            act |= grow
        if not du.any():
            why = "every torque is at its bound"
            break
        step = (np.clip(flat + du, -bound, bound) - flat).reshape(N, n)
        m0 = merit(e, g)
        accepted = False
        for _half in range(7):
            try:
                trial = evaluate(u + step)
            except OcpError:
                step *= 0.5
                continue
            if merit(trial[3], trial[5]) < m0:
                u = u + step
                xs, phis, zs, e, rows, g, peak = trial
                res, accepted = float(np.max(np.abs(e))), True
                break
            step *= 0.5
        logger.debug("direct polish: step %d, residual %.2e, peak |v|/limit %.6f, max step %.2e of a bound", it, res,
                     peak, float(np.max(np.abs(step) / umax)))
        if not accepted:
            why = f"step {it} did not lower the residual (terminal {res:.2e}, peak |v|/limit {peak:.6f})"
            break
    converged = done()
    change = float(np.max(np.abs(u - tau0) / umax)) if N else 0.0
    msg = (f"terminal residual {res0:.1e} -> {res:.1e} in {it} Gauss-Newton step{'s' if it != 1 else ''}"
           + (f", peak |v|/limit {peak:.6f} on the nodes and {ns} samples per interval" if limited else "")
           + f", torques changed by at most {change:.1e} of a bound"
           + ("" if converged else f"; not converged: {why or 'step limit'}"))
    return PolishResult(converged, u, xs[:, :n].copy(), xs[:, n:].copy(), res0, res, peak, change, it,
                        time.perf_counter() - t_start, msg)
