"""Switching-time refinement of a pure bang-bang structure by sensitivities (:func:`refine_bang_bang`).

A cheaper alternative to :func:`ocp.core.refine.refine` when every arc is ``'+'``/``'-'``: the
only unknowns are the phase durations ``d_p >= 0`` (the horizon cut at the union of all joints'
switches, their order fixed), the constraint is the terminal state ``x(t_f; d) = x_f`` and the
objective ``t_f = sum d_p``. Each evaluation integrates the state *and* its state-transition
matrix (``Φ' = A(x) Φ``, ``A`` from ``pinocchio.computeABADerivatives``) phase by phase with SciPy
DOP853 (rtol 1e-12), so the Jacobian ``∂x(t_f)/∂d_p = Φ(t_f, t_{p+1}) f_p(x(t_{p+1}))`` is exact to
integration accuracy. The small NLP (``P`` variables, ``2n`` equalities) is solved by a
reduced-space Newton method: a min-norm Gauss-Newton step onto the terminal manifold plus a Newton
step in the null space of the Jacobian, whose reduced Hessian of the Lagrangian is a finite
difference of Jacobians along the (``P - 2n``, typically 1) null-space directions. The result is a
:class:`ocp.core.refine.RefinedSolution` like :func:`~ocp.core.refine.refine`'s, so the same
re-simulation and Pontryagin check apply.

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from .core.problem import TimeOptimalProblem
from .core.refine import RefinedSolution
from .core.structure import Arc, arc_sign, pattern

__all__ = ["refine_bang_bang", "bang_bang_phases"]

logger = logging.getLogger(__name__)

_RTOL = 1e-12
_ATOL = 1e-13


def bang_bang_phases(structure: Sequence[Sequence[Arc]]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Phases of a bang-bang structure: per phase one kind char per joint, the guessed durations
    (s) and ``arc_index[p, j]`` (ties between joints broken by joint index)."""
    n = len(structure)
    tf = float(structure[0][-1].t_end)
    events = sorted((float(a.t_end), j, k) for j, arcs in enumerate(structure) for k, a in enumerate(arcs[:-1]))
    times = np.array([0.0] + [e[0] for e in events] + [tf])
    cur = np.zeros(n, dtype=int)
    kinds: list[str] = []
    idx = np.zeros((len(events) + 1, n), dtype=int)
    for p in range(len(events) + 1):
        idx[p] = cur
        kinds.append("".join(structure[j][cur[j]].kind for j in range(n)))
        if p < len(events):
            cur[events[p][1]] += 1
    return kinds, np.maximum(np.diff(times), 0.0), idx


class _Flow:
    """State and state-transition matrix of the bang-bang phases on ``pinocchio``."""

    def __init__(self, model: pin.Model, x0: np.ndarray, u: list[np.ndarray]):
        self.model = model
        self.data = model.createData()
        self.n = model.nv
        self.x0 = x0
        self.u = u
        self._cache: tuple[bytes, tuple] | None = None

    def f(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        n = self.n
        return np.concatenate([x[n:], pin.aba(self.model, self.data, x[:n], x[n:], u)])

    def _rhs(self, u: np.ndarray):
        n, model, data = self.n, self.model, self.data
        m = 2 * n
        A = np.zeros((m, m))
        A[:n, n:] = np.eye(n)

        def rhs(_t: float, y: np.ndarray) -> np.ndarray:
            v = y[n:m]
            # (the derivatives as returned: the values of data.ddq_dq and data.ddq_dv, without their
            # attribute reads, which cost a third of this function on the 2R arm)
            dq, dv, _ = pin.computeABADerivatives(model, data, y[:n], v, u)
            A[n:, :n] = dq
            A[n:, n:] = dv
            return np.concatenate([v, data.ddq, (A @ y[m:].reshape(m, m)).ravel()])

        return rhs

    def run(self, d: np.ndarray, dense: bool = False) -> tuple:
        """``(x(t_f), ∂x(t_f)/∂d, states at the phase starts, dense outputs)``."""
        key = np.asarray(d, float).tobytes()
        if not dense and self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        m = 2 * self.n
        x = self.x0.copy()
        phis: list[np.ndarray] = []
        fends: list[np.ndarray] = []
        starts: list[np.ndarray] = []
        dens = []
        for p, dp in enumerate(d):
            starts.append(x.copy())
            y0 = np.concatenate([x, np.eye(m).ravel()])
            if dp <= 0.0:
                phis.append(np.eye(m))
                dens.append(None)
            else:
                sol = solve_ivp(self._rhs(self.u[p]), (0.0, float(dp)), y0, method="DOP853", rtol=_RTOL,
                                atol=_ATOL, dense_output=dense)
                if not sol.success:
                    raise RuntimeError(f"phase {p}: {sol.message}")
                x = sol.y[:m, -1].copy()
                phis.append(sol.y[m:, -1].reshape(m, m))
                dens.append(sol.sol if dense else None)
            fends.append(self.f(x, self.u[p]))
        P = len(d)
        jac = np.empty((m, P))
        back = np.eye(m)  # Φ(t_f, t_{p+1})
        for p in range(P - 1, -1, -1):
            jac[:, p] = back @ fends[p]
            back = back @ phis[p]
        out = (x, jac, starts, dens)
        if not dense:
            self._cache = (key, out)
        return out


def refine_bang_bang(
    model: pin.Model,
    problem: TimeOptimalProblem,
    structure: Sequence[Sequence[Arc]],
    *,
    max_iter: int = 12,
    samples_per_phase: int = 24,
    collapse_tol: float = 1e-6,
    defect_tol: float = 1e-9,
) -> RefinedSolution:
    """Refine the durations of a pure bang-bang ``structure`` (see the module docstring).

    Args:
        model: Pinocchio model of the problem's dynamics.
        problem: The problem (``q0``, ``qf``, ``u_max``, ``tf_bounds``; velocity and position boxes
            are checked on the result, not imposed: :attr:`RefinedSolution.path_violation`).
        structure: Per joint, ``'+'``/``'-'`` arcs covering ``[0, t_f guess]``.
        max_iter: Newton iterations.
        samples_per_phase: Samples of the returned trajectory per phase.
        collapse_tol: Phases/arcs shorter than ``collapse_tol * t_f`` are reported collapsed.
        defect_tol: ``found`` needs ``max |x(t_f) - x_f|`` below this (state units).

    Returns:
        A :class:`RefinedSolution`; ``status`` names the method, ``terminal_defect`` is the
        DOP853 end-state defect.
    """
    t0 = time.perf_counter()
    if any(a.kind not in "+-" for arcs in structure for a in arcs):
        raise ValueError("refine_bang_bang: only '+'/'-' arcs")
    n = problem.n
    kinds, d0, arc_idx = bang_bang_phases(structure)
    u = [np.array([arc_sign(k) * problem.u_max[j] for j, k in enumerate(ks)]) for ks in kinds]
    x0 = np.concatenate([problem.q0, np.zeros(n)])
    xf = np.concatenate([problem.qf, np.zeros(n)])
    flow = _Flow(model, x0, u)
    P = len(d0)
    status = "bang-bang reduced-space Newton (sensitivities)"
    found = False
    iterations = 0
    ones = np.ones(P)
    try:
        d = d0.copy()
        free = np.ones(P, dtype=bool)
        converged = False
        for it in range(int(max_iter)):
            iterations = it + 1
            x, jac, _, _ = flow.run(d)
            r = x - xf
            jf = jac[:, free]
            lam = np.linalg.lstsq(jf.T, ones[free], rcond=None)[0]
            _, sv, vt = np.linalg.svd(jf)
            rank = int(np.sum(sv > sv[0] * 1e-10)) if sv.size else 0
            z = vt[rank:].T  # null space of the free Jacobian
            g_r = z.T @ ones[free]
            res_r = float(np.max(np.abs(r)))
            if res_r < 1e-12 and (z.shape[1] == 0 or float(np.max(np.abs(g_r))) < 1e-10):
                converged = True
                break
            p_y = -np.linalg.pinv(jf) @ r
            p_z = np.zeros(z.shape[1])
            if z.shape[1]:
                h = 1e-5 * max(float(np.sum(d)), 1e-9)
                hz = np.empty((int(np.sum(free)), z.shape[1]))
                for k in range(z.shape[1]):
                    dk = d.copy()
                    dk[free] += h * z[:, k]
                    _, jk, _, _ = flow.run(np.maximum(dk, 0.0))
                    hz[:, k] = -(jk[:, free] - jf).T @ lam / h
                b = z.T @ hz
                b = 0.5 * (b + b.T)
                w, vecs = np.linalg.eigh(b)
                w = np.maximum(np.abs(w), 1e-8 * max(float(np.max(np.abs(w))), 1e-12))
                p_z = -(vecs @ ((vecs.T @ (g_r + z.T @ (hz @ (z.T @ p_y)))) / w))
            step = p_y + z @ p_z
            # keep d >= 0: cut the step at the first phase it would empty, and freeze that phase
            cand = d[free] + step
            if np.any(cand < 0.0):
                neg = cand < 0.0
                alpha = float(np.min(d[free][neg] / -step[neg]))
                cand = d[free] + alpha * step
                idx = np.flatnonzero(free)
                hit = idx[np.argmin(np.where(neg, d[free] / np.maximum(-step, 1e-300), np.inf))]
                cand = np.maximum(cand, 0.0)
                d[free] = cand
                d[hit] = 0.0
                free[hit] = False
            else:
                d[free] = cand
        x, _, _, _ = flow.run(d)
        defect = float(np.max(np.abs(x - xf)))
        found = defect <= defect_tol
        status += (": converged" if converged else f": stopped after {iterations} iterations") + \
            f" (terminal defect {defect:.2g})"
    except Exception as exc:  # noqa: BLE001 - reported, never raised
        logger.info("refine_bang_bang: %s", exc)
        d = d0.copy()
        defect = float("nan")
        status = f"exception: {exc}"
    _, _, starts, dens = flow.run(d, dense=True) if math.isfinite(defect) else (None, None, None, None)
    tf = float(np.sum(d))
    # trajectory samples, phase by phase (the phase's control on each sample interval)
    ts, qs, vs, taus = [np.zeros(1)], [problem.q0[None, :]], [np.zeros((1, n))], []
    bounds = np.concatenate([[0.0], np.cumsum(d)])
    path_violation = 0.0
    lo, hi = problem.q_bounds
    vb = problem.v_bound
    if dens is not None:
        for p in range(P):
            if d[p] <= 0.0 or dens[p] is None:
                continue
            s = np.linspace(0.0, d[p], samples_per_phase + 1)[1:]
            y = dens[p](s)[: 2 * n].T
            ts.append(bounds[p] + s)
            qs.append(y[:, :n])
            vs.append(y[:, n:])
            taus.append(np.tile(u[p], (s.size, 1)))
    t = np.concatenate(ts)
    q = np.vstack(qs)
    v = np.vstack(vs)
    tau = np.vstack(taus) if taus else np.zeros((0, n))
    path_violation = float(max(0.0, np.max(q - hi), np.max(lo - q), np.max(np.abs(v) - vb)))
    thr = collapse_tol * max(tf, 1e-300)
    collapsed = [p for p in range(P) if d[p] < thr]
    refined: list[list[Arc]] = []
    spurious: list[tuple[int, int]] = []
    for j, arcs in enumerate(structure):
        out: list[Arc] = []
        for a, arc in enumerate(arcs):
            ph = [p for p in range(P) if arc_idx[p, j] == a]
            dur = float(sum(d[p] for p in ph))
            if dur < thr:
                if len(arcs) > 1:
                    spurious.append((j, a))
                continue
            t_a, t_b = float(bounds[ph[0]]), float(bounds[ph[-1] + 1])
            if out and out[-1].kind == arc.kind:
                out[-1] = Arc(arc.kind, out[-1].t_start, t_b)
            else:
                out.append(Arc(arc.kind, t_a, t_b))
        if not out:
            out = [Arc(arcs[0].kind, 0.0, tf)]
        edges = [0.0] + [0.5 * (a.t_end + b.t_start) for a, b in zip(out[:-1], out[1:])] + [tf]
        refined.append([Arc(a.kind, edges[i], edges[i + 1]) for i, a in enumerate(out)])
    pcs = [[np.full(2, u[p][j]) for j in range(n)] for p in range(P)]
    return RefinedSolution(
        found=found, status=status, tf=tf,
        switching_times=[[a.t_end for a in arcs[:-1]] for arcs in refined],
        patterns=[pattern(a) for a in refined], structure=refined,
        input_patterns=[pattern(a) for a in structure], phase_durations=d, phase_kinds=kinds,
        collapsed_phases=collapsed, spurious_arcs=spurious, t=t, q=q, v=v, tau=tau,
        terminal_defect=defect, iterations=iterations, solve_time_s=time.perf_counter() - t0,
        path_violation=path_violation, _phase_controls=pcs,
    )
