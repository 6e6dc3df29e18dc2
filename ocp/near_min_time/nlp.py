"""The small NLP of one switching structure: minimize t_f over the switching instants.

Unknowns ``z`` (:meth:`BangBangPlan.to_vector`): the switching instants of every joint and t_f, s.
Constraints: rest at the target at t_f (2n equations: ``q(t_f) − q_f`` and ``v(t_f)·t_s/2``, with
``t_s`` the plan's initial t_f), the order ``0 ≤ t_i1 ≤ … ≤ t_f`` (linear), and, where the arm has
them, velocity and position limits on the fixed-step grid (``v_max,i − max|v_i| ≥ 0``, ...).
A cruise arc of joint ``i`` (:class:`~ocp.near_min_time.plan.BangBangPlan`) adds one equation, the
entry where the velocity reaches its limit (``(v_i(t_entry) − σ v_max,i)·t_s/2 = 0``, σ the sign of
the arc before), and one inequality, its torque within the bound on the step grid
(``1 − max|τ_i|/τ_max,i ≥ 0``; the torque of the locked joint comes from the engine's RNEA).

Solver: SLSQP (SciPy) on forward-difference derivatives of the compiled rollout
(:class:`ocp.near_min_time.shooting.Shooter`: one call into C per rollout), then Gauss–Newton
polishing of the terminal equations (minimum-norm steps). A structure whose terminal equations
cannot be met (SLSQP fails and the polish does not bring them below tolerance) is reported as
infeasible, never clipped.

Units: times s, positions rad or m, velocities rad/s or m/s.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .plan import BangBangPlan
from .shooting import PhaseRollout, Shooter

__all__ = ["StructureProblem", "NlpOutcome", "solve_structure"]

logger = logging.getLogger(__name__)


@dataclass
class StructureProblem:
    """The data of the NLP (see module docstring). Arrays shape (n,)."""

    shooter: Shooter
    q0: np.ndarray
    qf: np.ndarray
    u_max: np.ndarray
    v_max: np.ndarray  # inf where none
    q_lower: np.ndarray
    q_upper: np.ndarray
    t_scale: float
    #: Joints whose velocity limit is imposed (None: every finite one).
    v_active: np.ndarray | None = None
    #: Fraction of the torque bound kept free on locked arcs (after a re-simulation found more between steps).
    torque_backoff: float = 0.0
    #: Impose the torque bound on locked arcs (False: the relaxed problem whose excess shows where to split).
    locked_torque: bool = True

    def rollout(self, plan: BangBangPlan) -> PhaseRollout:
        """Shoot ``plan`` from rest at q0."""
        bounds, tau, w = plan.phases_masked(self.u_max)
        return self.shooter.rollout(np.concatenate([self.q0, np.zeros(len(self.q0))]), bounds, tau, w)

    def terminal(self, r: PhaseRollout, plan: BangBangPlan | None = None) -> np.ndarray:
        """The 2n terminal equations (position rad or m, velocity scaled by t_s/2), then one per
        cruise arc of ``plan`` (entry velocity at the limit, scaled by t_s/2)."""
        n = len(self.q0)
        x = r.end_state
        out = [x[:n] - self.qf, x[n:] * (0.5 * self.t_scale)]
        if plan is not None and plan.has_cruise:
            vs = [(i, r.x[self._step_at(r, a), n + i]) for i, _k, a, _b, _sg in plan.cruise_arcs()]
            out.append(np.array([(v - np.sign(v) * self.v_max[i]) * (0.5 * self.t_scale) for i, v in vs]))
        return np.concatenate(out)

    @staticmethod
    def _step_at(r: PhaseRollout, t: float) -> int:
        """Index into r.x of the phase boundary nearest to ``t``."""
        j = int(np.argmin(np.abs(r.bounds - t)))
        return int(r.first_step[j])

    def cruise_torque(self, r: PhaseRollout, plan: BangBangPlan) -> np.ndarray:
        """Per cruise arc or hold, max |τ_i|/τ_max,i of the locked joint on the step grid (0 if empty)."""
        out = []
        for i, a, b in plan.locked_arcs():
            j0, j1 = int(np.argmin(np.abs(r.bounds - a))), int(np.argmin(np.abs(r.bounds - b)))
            k0, k1 = int(r.first_step[j0]), int(r.first_step[j1])
            seg = np.concatenate([r.tau_steps[k0:k1, i], r.tau_start[j0:j1, i], [0.0]])
            out.append(float(np.max(np.abs(seg))) / self.u_max[i])
        return np.array(out)

    def path(self, r: PhaseRollout, plan: BangBangPlan | None = None) -> np.ndarray:
        """Path-limit margins (≥ 0 when feasible) on the step grid: velocity, upper, lower position,
        then the cruise-torque margins of ``plan``."""
        n = len(self.q0)
        out = []
        vm = np.isfinite(self.v_max) if self.v_active is None else self.v_active
        if vm.any():
            out.append((self.v_max - np.max(np.abs(r.x[:, n:]), axis=0))[vm])
        hi = np.isfinite(self.q_upper)
        if hi.any():
            out.append((self.q_upper - np.max(r.x[:, :n], axis=0))[hi])
        lo = np.isfinite(self.q_lower)
        if lo.any():
            out.append((np.min(r.x[:, :n], axis=0) - self.q_lower)[lo])
        if plan is not None and plan.has_cruise and self.locked_torque:
            out.append(1.0 - self.torque_backoff - self.cruise_torque(r, plan))
        return np.concatenate(out) if out else np.zeros(0)


@dataclass
class NlpOutcome:
    """Result of :func:`solve_structure`.

    Attributes:
        plan: The optimized plan (or the last iterate).
        feasible: Terminal equations met to ``tol`` and path margins ≥ −tol.
        residual: max |terminal equation|.
        path_margin: min path margin (inf without limits).
        n_rollouts: Rollouts spent.
        message: SLSQP's message.
        multipliers: Least-squares multipliers ν of the terminal equations at the optimum
            (∇t_f + Jᵀν = 0 on the switches off their order bounds; None if not computed).
    """

    plan: BangBangPlan
    feasible: bool
    residual: float
    path_margin: float
    n_rollouts: int
    message: str


class _Evaluator:
    def __init__(self, prob: StructureProblem, plan: BangBangPlan):
        self.prob = prob
        self.plan = plan
        self.n_rollouts = 0
        self._key: bytes | None = None
        self._val: tuple[np.ndarray, np.ndarray] | None = None
        self._jkey: bytes | None = None
        self._jac: tuple[np.ndarray, np.ndarray] | None = None
        self.delta = 1e-7 * max(prob.t_scale, 1e-3)

    def values(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = z.tobytes()
        if key != self._key:
            finite = bool(np.all(np.isfinite(z)))
            pl = self.plan.with_vector(z) if finite else None
            r = self.prob.rollout(pl) if finite else None
            self.n_rollouts += int(finite)
            if r is None or not r.ok:
                g = np.full(2 * len(self.prob.q0) + len(self.plan.cruise_arcs()), 1e3)
                p = np.full(self._path_size(), -1e3)
            else:
                g, p = self.prob.terminal(r, pl), self.prob.path(r, pl)
            self._key, self._val = key, (g, p)
        return self._val

    def _path_size(self) -> int:
        pr = self.prob
        vm = np.isfinite(pr.v_max) if pr.v_active is None else pr.v_active
        return int(np.sum(vm) + np.isfinite(pr.q_upper).sum() + np.isfinite(pr.q_lower).sum()
                   + (len(self.plan.locked_arcs()) if pr.locked_torque else 0))

    def jac(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = z.tobytes()
        if key != self._jkey:
            g0, p0 = self.values(z)
            m = z.size
            Jg = np.zeros((g0.size, m))
            Jp = np.zeros((p0.size, m))
            sizes = self.plan.sizes
            # the neighbours of each switch in its joint's sequence, for a one-sided step that keeps the order
            lo = np.zeros(m)
            hi = np.full(m, np.inf)
            k = 0
            for size in sizes:
                for j in range(size):
                    lo[k + j] = z[k + j - 1] if j > 0 else 0.0
                    hi[k + j] = z[k + j + 1] if j < size - 1 else z[-1]
                k += size
            lo[-1] = max([z[k - 1] for k in np.cumsum(sizes) if k > 0] + [0.0])
            for j in range(m):
                d = self.delta
                if z[j] + d > hi[j] and z[j] - d >= lo[j]:
                    d = -d
                zp = z.copy()
                zp[j] += d
                g1, p1 = self.values(zp)
                Jg[:, j] = (g1 - g0) / d
                Jp[:, j] = (p1 - p0) / d
            self.values(z)
            self._jkey, self._jac = key, (Jg, Jp)
        return self._jac


def solve_structure(prob: StructureProblem, plan: BangBangPlan, *, tol: float = 1e-9, max_iterations: int = 60,
                    polish: int = 8, restore_first: float = 0.0) -> NlpOutcome:
    """Minimize t_f on the structure of ``plan``, starting from its instants (see module docstring);
    ``restore_first > 0``: when the seed misses the terminal equations by more, Levenberg–Marquardt on
    them (t_f free) before SLSQP."""
    ev = _Evaluator(prob, plan)
    z0 = plan.to_vector()
    if restore_first and np.max(np.abs(ev.values(z0)[0])) > restore_first:
        # far from the terminal conditions (a crude seed): first restore them, t_f free, then minimize
        z0 = _feasibility(ev, z0, plan, tol, iterations=40, free_tf=True)
    A = plan.order_constraints()
    cons = [
        {"type": "eq", "fun": lambda z: ev.values(z)[0], "jac": lambda z: ev.jac(z)[0]},
        {"type": "ineq", "fun": lambda z: A @ z, "jac": lambda z: A},
    ]
    if ev.values(z0)[1].size:
        cons.append({"type": "ineq", "fun": lambda z: ev.values(z)[1], "jac": lambda z: ev.jac(z)[1]})
    m = z0.size
    grad = np.zeros(m)
    grad[-1] = 1.0
    # against collapsing iterates: t_f ≥ t_s/20 (t_s the plan's scale); no upper box (it changes SLSQP's path)
    bounds = [(0.0, None)] * (m - 1) + [(0.05 * prob.t_scale, None)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = minimize(lambda z: z[-1], z0, jac=lambda z: grad, method="SLSQP", constraints=cons, bounds=bounds,
                       options={"maxiter": int(max_iterations), "ftol": 1e-13})
    z = np.asarray(res.x, float)
    if not np.all(np.isfinite(z)):
        z = z0
    # Gauss–Newton polish of the terminal equations (minimum-norm steps, order kept by projection)
    for _ in range(int(polish)):
        g, _p = ev.values(z)
        if np.max(np.abs(g)) <= 0.1 * tol:
            break
        Jg, _ = ev.jac(z)
        if not np.all(np.isfinite(Jg)):
            break
        step = np.linalg.lstsq(Jg, -g, rcond=None)[0]
        step *= min(1.0, 0.25 * z[-1] / max(float(np.max(np.abs(step))), 1e-300))  # at most t_f/4
        zn = _project(z + step, plan)
        gn, _ = ev.values(zn)
        if np.max(np.abs(gn)) >= np.max(np.abs(g)):
            zn = _project(z + 0.5 * step, plan)
            gn, _ = ev.values(zn)
            if np.max(np.abs(gn)) >= np.max(np.abs(g)):
                break
        z = zn
    g, p = ev.values(z)
    resid = float(np.max(np.abs(g)))
    if resid > tol and resid < 1e-2:
        # SLSQP stalled near a (degenerate) optimum: restore feasibility at a slightly longer t_f
        for slack in (1e-4, 1e-3, 1e-2):
            zt = z.copy()
            zt[-1] = z[-1] * (1.0 + slack)
            zt = _feasibility(ev, _project(zt, plan), plan, tol)
            gt, pt = ev.values(zt)
            if np.max(np.abs(gt)) <= tol and (not pt.size or np.min(pt) >= -1e-9):
                z = zt
                break
        g, p = ev.values(z)
        resid = float(np.max(np.abs(g)))
    margin = float(np.min(p)) if p.size else float("inf")
    feasible = resid <= tol and margin >= -1e-9
    return NlpOutcome(plan.with_vector(z), feasible, resid, margin, ev.n_rollouts, str(res.message))


def _feasibility(ev: _Evaluator, z: np.ndarray, plan: BangBangPlan, tol: float, iterations: int = 25,
                 free_tf: bool = False) -> np.ndarray:
    """Levenberg–Marquardt on the terminal equations over the switches, t_f frozen unless ``free_tf``
    (minimum-norm steps)."""
    mu = 1e-6
    g, _ = ev.values(z)
    for _ in range(iterations):
        if np.max(np.abs(g)) <= 0.1 * tol:
            break
        J = ev.jac(z)[0] if free_tf else ev.jac(z)[0][:, :-1]
        if not np.all(np.isfinite(J)):
            break
        try:
            step = J.T @ np.linalg.solve(J @ J.T + mu * np.eye(J.shape[0]), -g)
        except np.linalg.LinAlgError:
            break
        step = step if free_tf else np.concatenate([step, [0.0]])
        step *= min(1.0, 0.25 * z[-1] / max(float(np.max(np.abs(step))), 1e-300))
        zn = _project(z + step, plan)
        gn, _ = ev.values(zn)
        if np.linalg.norm(gn) < np.linalg.norm(g):
            z, g, mu = zn, gn, max(mu / 10, 1e-12)
        else:
            mu *= 10
            if mu > 1e6:
                break
    return z


def _project(z: np.ndarray, plan: BangBangPlan) -> np.ndarray:
    """Clip into the order box: t_f > 0, switches sorted within [0, t_f]."""
    z = z.copy()
    z[-1] = max(z[-1], 1e-9)
    k = 0
    for size in plan.sizes:
        z[k:k + size] = np.sort(np.clip(z[k:k + size], 0.0, z[-1]))
        k += size
    return z
