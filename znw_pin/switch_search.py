"""Switching-position search on the fast engine (:mod:`znw_pin.fast_rollout`).

Unknowns: the switch fractions α_i ∈ (0, 1] of the joints that still have a switch ahead
(qsw_i = q_start,i + α_i·(qf_i − q_start,i)); equations: each joint comes to rest ``margin`` short of
its target, g_i(α) = s_i·(q_stop,i − qf_i) + margin = 0 (rad or m).

Route (measured, see ``benchmarks/znw_speed.py``): a rollout is one call into C (~0.05 ms on the
2R arm, ~1–3 ms on UR5/Panda), so a forward-difference Jacobian (m + 1 rollouts) is cheaper and
more robust than AD through the event-located integration. The iteration is a Levenberg–Marquardt
step (damping adapted by the ratio of actual to predicted decrease) on ‖g‖, with the α box
enforced by clipping; each joint's residual is monotone in its own α, which the Jacobian's
diagonal carries. When the LM iteration stalls, Gauss–Seidel sweeps of 1-D Brent solves (each
joint in turn, the others fixed) give a new start. A warm start (previous α and Jacobian) first
tries chord steps with the old Jacobian (one rollout per iteration).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from .compiled import CompiledDynamics
from .fast_rollout import FastMode, FastRollout, fast_rollout

__all__ = ["SearchProblem", "SearchResult", "search_switches"]

logger = logging.getLogger(__name__)

ALPHA_MIN = 1e-9


@dataclass
class SearchProblem:
    """One switching-position search (see module docstring). Units rad, rad/s, N·m (or m, m/s, N), s."""

    eng: CompiledDynamics
    q_start: np.ndarray
    v_start: np.ndarray
    qf: np.ndarray
    direction: np.ndarray
    effort_limit: np.ndarray
    velocity_limit: np.ndarray
    h: float
    t_max: float
    free: np.ndarray  # bool mask: joints whose switch is unknown
    fixed_switch: np.ndarray  # qsw of the other moving joints (already decelerating: any value behind them)
    modes0: list | None = None
    t0: float = 0.0
    margin: float = 1e-10

    def qsw(self, alpha: np.ndarray) -> np.ndarray:
        out = self.fixed_switch.copy()
        dq = self.qf - self.q_start
        out[self.free] = self.q_start[self.free] + np.clip(alpha, ALPHA_MIN, 1.0) * dq[self.free]
        return out

    def rollout(self, alpha: np.ndarray, h: float | None = None) -> FastRollout:
        return fast_rollout(self.eng, self.q_start, self.v_start, self.qf, self.direction, self.qsw(alpha),
                            self.effort_limit, self.velocity_limit, self.h if h is None else h, self.t_max,
                            modes0=self.modes0, t0=self.t0)


@dataclass
class SearchResult:
    alpha: np.ndarray
    rollout: FastRollout
    converged: bool
    residual_norm: float
    n_rollouts: int
    jacobian: np.ndarray | None
    how: str
    history: list = field(default_factory=list)


class _Counter:
    def __init__(self, prob: SearchProblem):
        self.prob = prob
        self.n = 0
        self.best: tuple[float, np.ndarray | None, FastRollout | None] = (np.inf, None, None)

    def __call__(self, alpha: np.ndarray) -> tuple[np.ndarray, FastRollout]:
        self.n += 1
        alpha = np.clip(np.asarray(alpha, float), ALPHA_MIN, 1.0)
        r = self.prob.rollout(alpha)
        res = r.residual[self.prob.free]
        dq = np.abs(self.prob.qf - self.prob.q_start)[self.prob.free]
        # a joint that never came to rest (timeout): it is beyond reach -> "too far" (positive)
        res = np.where(np.isfinite(res), res, dq + 1.0)
        g = res + self.prob.margin
        nrm = float(np.max(np.abs(g))) if g.size else 0.0
        if nrm < self.best[0]:
            self.best = (nrm, alpha.copy(), r)
        return g, r


def _jacobian(G: _Counter, alpha: np.ndarray, g: np.ndarray) -> np.ndarray:
    m = alpha.size
    J = np.zeros((m, m))
    scale = float(np.max(np.abs(g)))
    hstep = 1e-7 if scale < 1e-5 else 1e-6
    for j in range(m):
        e = np.zeros(m)
        step = hstep if alpha[j] + hstep <= 1.0 else -hstep
        e[j] = step
        gj, _ = G(alpha + e)
        J[:, j] = (gj - g) / step
    return J


def search_switches(prob: SearchProblem, alpha0: np.ndarray | None = None, jacobian0: np.ndarray | None = None,
                    max_iterations: int = 40) -> SearchResult:
    """Solve g(α) = 0 (converged when max|g| ≤ margin/2)."""
    m = int(prob.free.sum())
    tol = 0.5 * prob.margin
    G = _Counter(prob)
    if m == 0:
        _, r = G(np.zeros(0))
        return SearchResult(np.zeros(0), r, True, 0.0, G.n, None, "none")
    alpha = np.full(m, 0.5) if alpha0 is None else np.clip(np.asarray(alpha0, float), ALPHA_MIN, 1.0)
    g, r = G(alpha)
    hist = []
    # warm start: chord steps with the previous Jacobian
    if jacobian0 is not None and np.max(np.abs(g)) > tol:
        J = np.asarray(jacobian0, float)
        for _ in range(6):
            try:
                d = -np.linalg.solve(J, g)
            except np.linalg.LinAlgError:
                break
            a2 = np.clip(alpha + d, ALPHA_MIN, 1.0)
            g2, r2 = G(a2)
            if np.max(np.abs(g2)) >= 0.5 * np.max(np.abs(g)):
                if np.max(np.abs(g2)) < np.max(np.abs(g)):
                    alpha, g, r = a2, g2, r2
                break
            alpha, g, r = a2, g2, r2
            if np.max(np.abs(g)) <= tol:
                return SearchResult(alpha, r, True, float(np.max(np.abs(g))), G.n, J, "chord")
    if m == 1:
        return _brent_1d(G, prob, alpha, g, r, tol)
    alpha, g, r, J, ok = _lm(G, alpha, g, r, tol, max_iterations, hist)
    if ok:
        return SearchResult(alpha, r, True, float(np.max(np.abs(g))), G.n, J, "lm", hist)
    # Gauss–Seidel sweeps of 1-D Brent solves, then LM again
    a3 = alpha.copy()
    for _sweep in range(6):
        prev = a3.copy()
        for i in range(m):
            def gi(xv, i=i):
                a = a3.copy()
                a[i] = xv
                return G(a)[0][i]
            lo, hi = gi(ALPHA_MIN), gi(1.0)
            if lo < 0 < hi:
                a3[i] = brentq(gi, ALPHA_MIN, 1.0, xtol=1e-13)
        if np.max(np.abs(a3 - prev)) < 1e-10:
            break
    g3, r3 = G(a3)
    alpha, g, r, J, ok = _lm(G, a3, g3, r3, tol, max_iterations, hist)
    if not ok and G.best[1] is not None and G.best[0] < np.max(np.abs(g)):
        alpha, r = G.best[1], G.best[2]
        g = r.residual[prob.free] + prob.margin
    return SearchResult(alpha, r, ok, float(np.max(np.abs(g))), G.n, J, "gauss-seidel+lm", hist)


def _brent_1d(G, prob, alpha, g, r, tol) -> SearchResult:
    f = lambda xv: G(np.array([xv]))[0][0]  # noqa: E731
    lo, hi = f(ALPHA_MIN), f(1.0)
    if not (lo < 0 < hi):
        nrm, a, rr = G.best
        return SearchResult(a, rr, nrm <= tol, nrm, G.n, None, f"brentq (no bracket: g(0)={lo:.3g}, g(1)={hi:.3g})")
    a = brentq(f, ALPHA_MIN, 1.0, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    g1, r1 = G(np.array([a]))
    return SearchResult(np.array([a]), r1, bool(abs(g1[0]) <= tol), float(abs(g1[0])), G.n, None, "brentq")


def _lm(G, alpha, g, r, tol, max_iterations, hist):
    lam = 1e-6
    J = None
    for _it in range(max_iterations):
        nrm = float(np.max(np.abs(g)))
        hist.append(nrm)
        if nrm <= tol:
            return alpha, g, r, J, True
        J = _jacobian(G, alpha, g)
        improved = False
        for _k in range(12):
            A = J.T @ J
            A = A + lam * np.diag(np.maximum(np.diag(A), 1e-12))
            try:
                d = -np.linalg.solve(A, J.T @ g)
            except np.linalg.LinAlgError:
                d = -np.linalg.lstsq(J, g, rcond=None)[0]
            a2 = np.clip(alpha + d, ALPHA_MIN, 1.0)
            g2, r2 = G(a2)
            pred = np.sum(g**2) - np.sum((g + J @ (a2 - alpha)) ** 2)
            act = np.sum(g**2) - np.sum(g2**2)
            if act > 0:
                rho = act / pred if pred > 0 else 0.0
                alpha, g, r = a2, g2, r2
                lam = lam * 0.2 if rho > 0.5 else (lam if rho > 0.1 else lam * 2.0)
                lam = max(lam, 1e-12)
                improved = True
                break
            lam *= 8.0
        if not improved:
            return alpha, g, r, J, bool(np.max(np.abs(g)) <= tol)
    return alpha, g, r, J, bool(np.max(np.abs(g)) <= tol)


def start_modes(q_start, v_start, direction, switch_position, velocity_limit) -> list:
    """Modes of the law at a state (used by re-planning)."""
    out = []
    for i, si in enumerate(direction):
        if si == 0:
            out.append(FastMode.HELD)
        elif si * (q_start[i] - switch_position[i]) >= 0:
            out.append(FastMode.DECEL)
        elif np.isfinite(velocity_limit[i]) and si * v_start[i] >= velocity_limit[i]:
            out.append(FastMode.CRUISE)
        else:
            out.append(FastMode.ACCEL)
    return out
