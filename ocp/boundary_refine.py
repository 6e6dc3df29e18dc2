"""Switching-time refinement with velocity-constrained (boundary) arcs: :func:`refine_boundary`.

Arc kinds of a joint (one character each, as in :mod:`ocp.core.structure`):

* ``'+'`` / ``'-'``: ``tau_i = +-u_max,i`` (bang);
* ``'s'``: unsaturated, velocity free (singular or non-unique control): piecewise-linear torque;
* ``'c'`` / ``'k'``: **boundary arc**, ``q̇_i = +v_max,i`` / ``-v_max,i`` held (``q̈_i = 0``) with the
  torque interior to its bounds: the joint's torque is whatever keeps it at the limit.

:func:`detect_boundary_structure` reads these arcs off a direct solution (an interval is a boundary
interval when the velocity sits at the same limit at both its nodes). :func:`refine_boundary` keeps
the order of all switches and junctions (across joints) and optimizes the phase durations ``d_p``
(``t_f = sum d_p``) with the controls of the ``'s'`` and boundary arcs as piecewise-linear,
continuous-along-the-arc node values. Each phase is ``K_p`` RK4 steps of size ``d_p / K_p``, lifted
(:mod:`ocp.core.lifted`: every step's start/end state and stage accelerations are variables, tied by
the compiled per-step residual with exact Hessians), so the state boxes, the terminal state and the
boundary arcs are *simple variable bounds*: on a boundary arc of joint ``i`` every step node has
``v_i = +-v_max,i`` (lower = upper bound, including the junction node where the arc is entered).
Controls are scaled by ``u_max`` and stage accelerations by :func:`ocp.core.direct.acceleration_scale`.

Short phases (guessed shorter than ``short_phase`` = 2 intervals of the direct mesh: events of
different joints that the mesh does not order, or a spurious arc) may collapse to zero length in the
optimum. A held velocity pinned at both ends of a collapsed phase makes its steps' velocity rows
``v_{k+1} - v_k - h/6 (a1 + 2 a2 + 2 a3 + a4) = 0`` depend on the duration only (no constraint
qualification; on the Panda-7 move IPOPT's Hessian perturbation reached 1e14-1e15, 1.0-1.7 s an
iteration, and it ended in a failed restoration). In those phases the boundary joint is held in
*acceleration form* instead: each step's ``a1 + 2 a2 + 2 a3 + a4 = 0`` (a linear row in the stage
accelerations, regular at ``h = 0``), the velocity after the step implied (not bounded). For a phase
of positive length the two forms are the same constraint.

Accuracy: on bang arcs the integration is the only approximation (RK4, ``(d_p/K_p)^4``); on ``'s'``
and boundary arcs the torque is piecewise linear per step, so within a step a boundary joint's
velocity can leave its limit by ~``h^3`` (reported by the independent re-simulation as
``peak_velocity_ratio``) and ``t_f`` is as accurate as that parametrization (checked by halving the
step: :func:`refine_boundary` with ``steps_total`` doubled).

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from .core.direct import DirectSolution, acceleration_scale
from .core.ipopt import WARM_START_OPTIONS, solve_nlp, solver_options
from .compiled_nlp import StepMap, lifted_nlp, stage_guess, step_kernel  # registers the kernel compiler
from .core.problem import FloatArray, TimeOptimalProblem
from .core.refine import RefinedSolution
from .core.structure import (Arc, arc_sign, bang_labels, label_runs, merge_equal_runs, pattern, place_smeared_switch,
                             runs_as_arcs, shortest_mergeable_run, structure_events)

__all__ = ["BOUNDARY_KINDS", "boundary_torque_ratio", "detect_boundary_structure", "locked_acceleration", "refine_boundary",
           "simulate_boundary"]

logger = logging.getLogger(__name__)

#: Arc kinds of a boundary arc: at ``+v_max`` (``'c'``) and at ``-v_max`` (``'k'``).
BOUNDARY_KINDS = "ck"

_REFINE_IPOPT: dict[str, Any] = {
    "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8, "ipopt.acceptable_iter": 5, "ipopt.max_iter": 150,
    "ipopt.constr_viol_tol": 1e-11,
}


def _runs_to_arcs(labels: np.ndarray, r: np.ndarray, t: np.ndarray, min_nodes: int) -> list[Arc]:
    """Arcs of one joint from per-interval labels (``+ - s c k``), short runs merged shortest first."""
    runs = label_runs(labels, t)
    for _ in range(10 * len(runs) + 10):
        if len(runs) <= 1:
            break
        best = shortest_mergeable_run(runs, min_nodes)  # a short bang next to a bang or a boundary arc is kept
        if best is None:
            break
        i = best
        run = runs[i]
        left_run = runs[i - 1] if i > 0 else None
        right_run = runs[i + 1] if i < len(runs) - 1 else None
        near_boundary = any(x is not None and x[0] in BOUNDARY_KINDS for x in (left_run, right_run))
        if run[0] != "s":
            run[0] = "s"  # a touch of the limit, or ringing: unsaturated
        elif near_boundary and (left_run is None or right_run is None or
                                not (left_run[0] in "+-" or right_run[0] in "+-")):
            # entering or leaving a boundary arc (e.g. braking from the limit to rest at t_f) is a
            # bang, never part of the boundary arc: the sign of its mean torque
            run[0] = "+" if float(np.mean(r[run[1]:run[2]])) >= 0.0 else "-"
        elif left_run is None or right_run is None:
            other = right_run if left_run is None else left_run
            assert other is not None
            run[0] = other[0]
        elif left_run[0] == right_run[0]:
            run[0] = left_run[0]
        elif left_run[0] in "+-" and right_run[0] in "+-":
            place_smeared_switch(runs, i, r)
        else:  # between a bang and a boundary arc (or 's'): the bang side takes it
            run[0] = left_run[0] if left_run[0] in "+-" else right_run[0]
        merge_equal_runs(runs)
    return runs_as_arcs(runs)


def detect_boundary_structure(sol: DirectSolution, problem: TimeOptimalProblem, tol: float = 1e-3,
                              v_tol: float = 1e-3, min_nodes: int = 2) -> list[list[Arc]]:
    """Per joint, the arcs of a direct solution with boundary arcs (see the module docstring).

    An interval is ``'c'``/``'k'`` when ``v_i >= (1 - v_tol) v_max,i`` (resp. ``<= -``) at both its
    nodes; otherwise ``'+'``/``'-'`` when ``|tau_i| >= (1 - tol) u_max,i``, else ``'s'``. Runs of at
    most ``min_nodes`` intervals are merged as in :func:`ocp.core.structure.detect_structure`
    (a short boundary run is a touch of the limit: unsaturated).

    ``v_tol``: the interior-point direct solutions of :mod:`ocp.velocity_emtc` ride a velocity limit
    at a nearly constant relative gap of 1e-4 to 4e-4 (UR5-3 reference move: elbow 4e-4 where it enters
    its arc, Panda-7 move: base 2.5e-4), so with 1e-4 those arcs were read as ``'s'``; the refinement of
    such an ``'s'`` arc (the UR5-3 elbow's ``sk+`` instead of ``+csk+``) took 99 IPOPT iterations and
    its answer failed the re-simulation (3.8e-5 off the target, peak velocity 1.022 of the limit
    between nodes), that of ``+csk+`` takes 19 and is verified (2e-8). A run read as a boundary arc
    that is not one (a wrist within 1e-3 of its limit) collapses in the refinement (reported in
    ``spurious_arcs``).
    """
    tau = np.asarray(sol.tau, float)
    v = np.asarray(sol.v, float)
    t = np.asarray(sol.t, float)
    vb = problem.v_bound
    out = []
    for j in range(problem.n):
        r = tau[:, j] / problem.u_max[j]
        lab = bang_labels(r, tol).astype("<U1")
        if math.isfinite(vb[j]):
            up = v[:, j] >= vb[j] * (1.0 - v_tol)
            dn = v[:, j] <= -vb[j] * (1.0 - v_tol)
            lab[up[:-1] & up[1:]] = "c"
            lab[dn[:-1] & dn[1:]] = "k"
        out.append(_runs_to_arcs(lab, r, t, int(min_nodes)))
    return out


class _Layout:
    """Phases, steps, nodes and variable offsets of one boundary-arc refinement NLP."""

    def __init__(self, problem: TimeOptimalProblem, structure: Sequence[Sequence[Arc]], tf: float,
                 steps_total: int, min_steps: int):
        n = problem.n
        events = structure_events(structure, tf)
        self.P = len(events) + 1
        self.times = np.array([0.0] + [e[0] for e in events] + [tf])
        d0 = np.maximum(np.diff(self.times), 0.0)
        # events that coincide on the mesh (switches of different joints at one node) would start as
        # phases of zero length, where a step's continuity is redundant with the pinned velocities of a
        # boundary arc (no constraint qualification): every phase starts with at least 0.2 % of t_f
        floor = 2e-3 * tf
        short = d0 < floor
        if np.any(short) and np.sum(d0[~short]) > 0:
            extra = floor * np.sum(short) - np.sum(d0[short])
            d0 = np.where(short, floor, d0 * (1.0 - extra / np.sum(d0[~short])))
            self.times = np.concatenate([[0.0], np.cumsum(d0)])
        self.d0 = d0
        arc_idx = np.zeros((self.P, n), dtype=int)
        cur = np.zeros(n, dtype=int)
        for p in range(self.P):
            arc_idx[p] = cur
            if p < self.P - 1:
                cur[events[p][1]] += 1
        self.arc_idx = arc_idx
        self.kinds = [[structure[j][arc_idx[p, j]].kind for j in range(n)] for p in range(self.P)]
        self.K = [max(int(min_steps), int(round(steps_total * self.d0[p] / max(tf, 1e-300)))) for p in range(self.P)]
        self.start = np.concatenate([[0], np.cumsum(self.K)]).astype(int)  # first node of each phase
        self.M = int(self.start[-1])  # steps; nodes 0..M
        self.n = n
        nx = 2 * n
        self.od = 0
        self.ox = self.P
        off = self.ox + nx * (self.M + 1)
        # free-control node blocks: (joint, arc) -> (offset, first node)
        self.ctrl: dict[tuple[int, int], tuple[int, int]] = {}
        for j, arcs in enumerate(structure):
            for a, arc in enumerate(arcs):
                if arc.kind == "+" or arc.kind == "-":
                    continue
                ph = [p for p in range(self.P) if arc_idx[p, j] == a]
                if not ph:
                    continue
                i0, i1 = int(self.start[ph[0]]), int(self.start[ph[-1] + 1])
                self.ctrl[(j, a)] = (off, i0)
                off += i1 - i0 + (0 if arc.kind in BOUNDARY_KINDS else 1)
        self.oa = off
        self.nw = off + 4 * n * self.M

    def phase_of_step(self) -> np.ndarray:
        return np.repeat(np.arange(self.P), self.K)

    def step_controls(self, w: np.ndarray, u_max: FloatArray) -> tuple[np.ndarray, np.ndarray]:
        """``(UA, UB)``, each ``(n, M)``: every step's torques at its start and end (N·m or N) from the
        NLP variables ``w`` (bang arcs ``+-u_max``; free arcs their node values, boundary arcs one per step)."""
        UA = np.empty((self.n, self.M))
        UB = np.empty((self.n, self.M))
        for g, p in enumerate(self.phase_of_step()):
            for j in range(self.n):
                kind = self.kinds[p][j]
                if kind in "+-":
                    UA[j, g] = UB[j, g] = arc_sign(kind) * u_max[j]
                else:
                    off, i0 = self.ctrl[(j, self.arc_idx[p, j])]
                    nxt = 0 if kind in BOUNDARY_KINDS else 1
                    UA[j, g] = w[off + g - i0] * u_max[j]
                    UB[j, g] = w[off + g + nxt - i0] * u_max[j]
        return UA, UB

    def phases_of(self, j: int, a: int) -> list[int]:
        return [p for p in range(self.P) if self.arc_idx[p, j] == a]


def refine_boundary(problem: TimeOptimalProblem, structure: Sequence[Sequence[Arc]], direct: DirectSolution, *,
                    steps_total: int = 160, min_steps: int = 3, collapse_tol: float = 1e-6,
                    ipopt_options: dict[str, Any] | None = None, warm: bool = True, cold_fallback: bool = True,
                    short_phase: float = 2.0) -> RefinedSolution:
    """Refine a structure with boundary arcs (see the module docstring); never raises on non-convergence.

    Args:
        problem: The problem (``v_max`` needed for boundary arcs; ``inverse_dynamics`` gives the
            RNEA-residual kernel).
        structure: Per joint, arcs ``'+' '-' 's' 'c' 'k'`` covering ``[0, direct.tf]``.
        direct: The direct solution the guess is interpolated from.
        steps_total: RK4 steps over the horizon (per phase in proportion to its guessed duration).
        min_steps: At least this many steps per phase.
        collapse_tol: Phases/arcs shorter than ``collapse_tol * t_f`` are reported collapsed.
        ipopt_options: Extra IPOPT options.
        warm: First try IPOPT's warm start (:data:`ocp.core.ipopt.WARM_START_OPTIONS`), then the cold one;
            False: cold only.
        cold_fallback: With ``warm``, retry with IPOPT's cold start when the warm one fails (False: the warm
            start only; the cold start pushes every phase duration at least 1e-2 s off its bound, several
            percent of a t_f of 0.15-0.35 s, and its barrier 0.1 outweighs such an objective).
        short_phase: A phase whose guessed duration is below this many intervals of ``direct`` has its
            boundary joints held in acceleration form (see the module docstring), so that it may collapse.

    Returns:
        A :class:`ocp.core.refine.RefinedSolution` whose ``phase_kinds`` may contain ``'c'``/``'k'``.
    """
    t0 = time.perf_counter()
    n = problem.n
    nx = 2 * n
    vb = problem.v_bound
    for j, arcs in enumerate(structure):
        for arc in arcs:
            if arc.kind in BOUNDARY_KINDS and not math.isfinite(vb[j]):
                raise ValueError(f"structure[{j}]: boundary arc {arc.kind!r} on a joint without a velocity limit")
    kernel = step_kernel(problem)
    a_scale = acceleration_scale(problem)
    tf_d = float(direct.tf)
    L = _Layout(problem, structure, tf_d, int(steps_total), int(min_steps))
    M, P = L.M, L.P
    ph_of = L.phase_of_step()
    steps = np.arange(M)
    sm = StepMap(kernel, M, L.nw)
    sm.var(kernel.ix, steps, L.ox + nx * steps[:, None] + np.arange(nx)[None, :])
    sm.var(kernel.ixn, steps, L.ox + nx * (steps[:, None] + 1) + np.arange(nx)[None, :])
    sm.var(kernel.ih, steps, ph_of[:, None], 1.0 / np.asarray(L.K, float)[ph_of][:, None])
    sm.var(kernel.ia, steps, L.oa + 4 * n * steps[:, None] + np.arange(4 * n)[None, :], np.tile(a_scale, 4))
    # controls: constants on bangs, node variables (scaled by u_max) on free arcs
    for j in range(n):
        for g in range(M):
            p = ph_of[g]
            a = L.arc_idx[p, j]
            kind = L.kinds[p][j]
            if kind in "+-":
                val = arc_sign(kind) * problem.u_max[j]
                sm.const(kernel.iua + j, np.array([g]), np.array([[val]]))
                sm.const(kernel.iub + j, np.array([g]), np.array([[val]]))
            else:
                off, i0 = L.ctrl[(j, a)]
                nxt = 0 if kind in BOUNDARY_KINDS else 1  # boundary arcs: one constant torque per step
                sm.var(kernel.iua + j, np.array([g]), np.array([[off + g - i0]]), problem.u_max[j])
                sm.var(kernel.iub + j, np.array([g]), np.array([[off + g + nxt - i0]]), problem.u_max[j])
    c = np.zeros(L.nw)
    c[:P] = 1.0
    # boundary joints in short phases (acceleration form): per step (a1 + 2 a2 + 2 a3 + a4) / 6 = 0, a
    # linear row in the step's scaled stage accelerations (stage s of joint j at L.oa + 4 n g + n s + j)
    short = L.d0 < float(short_phase) * tf_d / max(len(direct.t) - 1, 1)
    acc_cols: list[np.ndarray] = []
    for (j, a), (off, i0) in L.ctrl.items():
        if structure[j][a].kind in BOUNDARY_KINDS:
            for g in range(i0, int(L.start[L.phases_of(j, a)[-1] + 1])):
                if short[ph_of[g]]:
                    acc_cols.append(L.oa + 4 * n * g + n * np.arange(4) + j)
    A_lin = None
    if acc_cols:
        m = len(acc_cols)
        A_lin = sp.csr_matrix((np.tile([1.0 / 6, 2.0 / 6, 2.0 / 6, 1.0 / 6], m),
                               (np.repeat(np.arange(m), 4), np.concatenate(acc_cols))), shape=(m, L.nw))
    nl = lifted_nlp(kernel, sm.matrix(), sm.b, c, A_lin=A_lin)

    # bounds
    lo, hi = problem.q_bounds
    box_lo = np.concatenate([lo, -vb])
    box_hi = np.concatenate([hi, vb])
    lbx = np.full(L.nw, -np.inf)
    ubx = np.full(L.nw, np.inf)
    lbx[:P] = 0.0
    ubx[:P] = problem.tf_bounds[1]
    held: list[tuple[int, int, int, float]] = []  # boundary arcs: (joint, first node, last node, velocity)
    X_lo = np.tile(box_lo, (M + 1, 1))
    X_hi = np.tile(box_hi, (M + 1, 1))
    X_lo[0] = X_hi[0] = problem.x0
    X_lo[M] = X_hi[M] = problem.xf
    for (j, a), (off, i0) in L.ctrl.items():
        ph = L.phases_of(j, a)
        i1 = int(L.start[ph[-1] + 1])
        kind = structure[j][a].kind
        size = i1 - i0 + (0 if kind in BOUNDARY_KINDS else 1)
        lbx[off:off + size] = -1.0
        ubx[off:off + size] = 1.0
        if kind in BOUNDARY_KINDS:
            vv = vb[j] if kind == "c" else -vb[j]
            X_lo[i0:i1 + 1, n + j] = vv
            X_hi[i0:i1 + 1, n + j] = vv
            # after a step of a short phase the velocity is implied by that step's acceleration row
            free = i0 + 1 + np.flatnonzero(short[ph_of[i0:i1]])
            X_lo[free, n + j] = -np.inf
            X_hi[free, n + j] = np.inf
            held.append((j, i0, i1, vv))
    lbx[L.ox:L.ox + nx * (M + 1)] = X_lo.ravel()
    ubx[L.ox:L.ox + nx * (M + 1)] = X_hi.ravel()

    # initial point from the direct solution
    t_nodes = np.concatenate([L.times[p] + L.d0[p] * np.arange(L.K[p]) / L.K[p] for p in range(P)] + [[tf_d]])
    xd = np.hstack([direct.q, direct.v])
    X0 = np.column_stack([np.interp(t_nodes, direct.t, xd[:, r]) for r in range(nx)])
    X0 = np.clip(X0, X_lo, X_hi)
    for j, i0, i1, vv in held:
        X0[i0:i1 + 1, n + j] = vv
    w0 = np.zeros(L.nw)
    w0[:P] = L.d0
    w0[L.ox:L.ox + nx * (M + 1)] = X0.ravel()
    t_mid = 0.5 * (direct.t[:-1] + direct.t[1:])
    U0 = np.zeros((M + 1, n))
    for j in range(n):
        U0[:, j] = np.interp(t_nodes, t_mid, direct.tau[:, j])
    for (j, a), (off, i0) in L.ctrl.items():
        arc = structure[j][a]
        ph = L.phases_of(j, a)
        i1 = int(L.start[ph[-1] + 1])
        inside = (t_mid >= arc.t_start) & (t_mid <= arc.t_end)
        src_t, src_u = (t_mid[inside], direct.tau[inside, j]) if np.any(inside) else (t_mid, direct.tau[:, j])
        tt = t_nodes[i0:i1 + 1]
        if arc.kind in BOUNDARY_KINDS:
            tt = 0.5 * (tt[:-1] + tt[1:])
        u_nodes = np.clip(np.interp(tt, src_t, src_u), -problem.u_max[j], problem.u_max[j])
        w0[off:off + tt.size] = u_nodes / problem.u_max[j]
    UA, UB = L.step_controls(w0, problem.u_max)
    H0 = L.d0[ph_of] / np.asarray(L.K, float)[ph_of]
    A0 = stage_guess(kernel, X0[:-1].T, UA, UB, H0)
    A0 = np.where(np.isfinite(A0), A0, 0.0) / np.tile(a_scale, 4)[:, None]
    w0[L.oa:] = A0.ravel(order="F")

    out = None
    attempts: tuple[tuple[str, dict[str, Any]], ...] = (("cold", {}),)
    if warm:
        attempts = (("warm", WARM_START_OPTIONS),) + (attempts if cold_fallback else ())
    for label, extra in attempts:
        opts = solver_options({**_REFINE_IPOPT, **extra}, ipopt_options)
        opts.update(nl.options)
        out = solve_nlp("znw_boundary_refine", nl.nlp, opts, w0, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        if out.found:
            break
        logger.info("refine_boundary: %s start failed (%s)", label, out.status)
    assert out is not None
    w = out.x
    d = np.maximum(w[:P], 0.0)
    tf = float(np.sum(d))
    X = w[L.ox:L.ox + nx * (M + 1)].reshape(M + 1, nx)
    # per output phase and joint, the control nodes (N·m or N); an NLP phase with a boundary arc is
    # split into its steps (the boundary torque is constant per step)
    pcs: list[list[FloatArray]] = []
    out_d: list[float] = []
    out_kinds: list[str] = []
    for p in range(P):
        has_b = any(k in BOUNDARY_KINDS for k in L.kinds[p])
        pieces = [(g, g + 1) for g in range(int(L.start[p]), int(L.start[p + 1]))] if has_b else \
            [(int(L.start[p]), int(L.start[p + 1]))]
        for g0, g1 in pieces:
            row = []
            for j in range(n):
                kind = L.kinds[p][j]
                if kind in "+-":
                    row.append(np.full(2, arc_sign(kind) * problem.u_max[j]))
                    continue
                off, i0 = L.ctrl[(j, L.arc_idx[p, j])]
                if kind in BOUNDARY_KINDS:
                    row.append(np.full(2, w[off + g0 - i0] * problem.u_max[j]))
                else:
                    row.append(w[off + g0 - i0:off + g1 - i0 + 1] * problem.u_max[j])
            pcs.append(row)
            out_d.append(d[p] * (g1 - g0) / L.K[p])
            out_kinds.append("".join(L.kinds[p]))
    bounds_t = np.concatenate([[0.0], np.cumsum(d)])
    t_fine = np.concatenate([bounds_t[p] + d[p] * np.arange(L.K[p]) / L.K[p] for p in range(P)] + [[tf]])
    tau = L.step_controls(w, problem.u_max)[0].T
    with np.errstate(invalid="ignore"):
        excess = np.maximum(X - box_hi[None, :], box_lo[None, :] - X)
    path_violation = float(max(0.0, np.nanmax(excess)))
    thr = collapse_tol * max(tf, 1e-300)
    collapsed = [p for p in range(P) if d[p] < thr]
    refined: list[list[Arc]] = []
    spurious: list[tuple[int, int]] = []
    for j, arcs in enumerate(structure):
        arcs_j: list[Arc] = []
        for a, arc in enumerate(arcs):
            ph = L.phases_of(j, a)
            dur = float(sum(d[p] for p in ph)) if ph else 0.0
            if dur < thr:
                if len(arcs) > 1:
                    spurious.append((j, a))
                continue
            ta, tb = float(bounds_t[ph[0]]), float(bounds_t[ph[-1] + 1])
            if arcs_j and arcs_j[-1].kind == arc.kind:
                arcs_j[-1] = Arc(arc.kind, arcs_j[-1].t_start, tb)
            else:
                arcs_j.append(Arc(arc.kind, ta, tb))
        if not arcs_j:
            arcs_j = [Arc(arcs[0].kind, 0.0, tf)]
        edges = [0.0] + [0.5 * (x.t_end + y.t_start) for x, y in zip(arcs_j[:-1], arcs_j[1:])] + [tf]
        refined.append([Arc(x.kind, edges[i], edges[i + 1]) for i, x in enumerate(arcs_j)])
    status = f"boundary-arc refinement (lifted RK4, {M} steps, IPOPT {out.status})"
    logger.info("refine_boundary: %s tf=%.12g (direct %.12g) phases=%d iter=%d %.2fs", out.status, tf, tf_d, P,
                out.iterations, time.perf_counter() - t0)
    return RefinedSolution(
        found=out.found, status=status, tf=tf,
        switching_times=[[x.t_end for x in arcs[:-1]] for arcs in refined],
        patterns=[pattern(x) for x in refined], structure=refined,
        input_patterns=[pattern(x) for x in structure], phase_durations=np.asarray(out_d),
        phase_kinds=out_kinds, collapsed_phases=collapsed, spurious_arcs=spurious,
        t=t_fine, q=X[:, :n].copy(), v=X[:, n:].copy(), tau=tau, terminal_defect=float("nan"),
        iterations=out.iterations, solve_time_s=time.perf_counter() - t0, path_violation=path_violation,
        _phase_controls=pcs,
    )


def boundary_torque_ratio(refined: RefinedSolution, u_max: FloatArray) -> float:
    """Largest ``|tau_i| / u_max,i`` over the boundary arcs of ``refined`` (0 when it has none)."""
    worst = 0.0
    for p, kinds in enumerate(refined.phase_kinds):
        for j, k in enumerate(kinds):
            if k in BOUNDARY_KINDS:
                worst = max(worst, float(np.max(np.abs(refined._phase_controls[p][j]))) / float(u_max[j]))
    return worst


def locked_acceleration(model: Any, locked: np.ndarray) -> Any:
    """``(accel, torque)`` of ``model`` with the joints where ``locked`` is True held at ``q̈_i = 0``,
    on Pinocchio's CRBA and non-linear effects (independent of the CasADi kernels of the NLP):
    ``q̈_F = M_FF⁻¹ (τ_F − h_F)`` and the holding torque ``τ_L = M_LF q̈_F + h_L``, N·m or N."""
    import pinocchio as pin

    data = model.createData()
    L = np.flatnonzero(locked)
    F = np.flatnonzero(~np.asarray(locked, bool))

    def solve(q: FloatArray, v: FloatArray, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        h = pin.nle(model, data, q, v)
        a = np.zeros(model.nv)
        if F.size:
            a[F] = np.linalg.solve(m[np.ix_(F, F)], np.asarray(tau, float)[F] - h[F])
        full = np.array(tau, float)
        full[L] = m[np.ix_(L, F)] @ a[F] + h[L]
        return a, full

    return solve


def simulate_boundary(model: Any, ref: RefinedSolution, q0: FloatArray, u_max: FloatArray,
                      v_max: FloatArray, samples_per_phase: int = 40) -> tuple[Any, float, float]:
    """Independent re-simulation of a boundary-arc refinement: DOP853 (rtol 1e-11) phase by phase on
    ``pinocchio.aba``; in a phase where some joint is on a boundary arc, on the dynamics with that joint
    *locked* at its velocity (:func:`locked_acceleration`: ``q̈_i = 0`` exactly, its torque computed, never
    clipped), the other joints driven by the refined controls.

    Returns ``(motion, peak |tau|/u_max, peak |v|/v_max)`` over ``samples_per_phase`` samples per phase
    (the locked joints' holding torques included); raises :class:`ocp.exceptions.OcpError` if a phase
    fails.
    """
    import pinocchio as pin
    from scipy.integrate import solve_ivp

    from .core.resimulation import PhaseMotion, phase_law
    from .exceptions import OcpError

    n = model.nv
    d = np.asarray(ref.phase_durations, float)
    bounds = np.concatenate([[0.0], np.cumsum(d)])
    law = phase_law(ref, bounds)
    data = model.createData()
    solvers: dict[bytes, Any] = {}
    x = np.concatenate([np.asarray(q0, float), np.zeros(n)])
    dense: dict[int, Any] = {}
    peak_tau = 0.0
    peak_v = 0.0
    vm = np.where(np.isfinite(v_max), v_max, np.inf)
    for p in range(len(d)):
        if not bounds[p + 1] > bounds[p]:
            continue
        locked = np.array([k in BOUNDARY_KINDS for k in ref.phase_kinds[p]])
        if np.any(locked):
            key = locked.tobytes()
            if key not in solvers:
                solvers[key] = locked_acceleration(model, locked)
            solve = solvers[key]

            def rhs(t: float, y: FloatArray, p: int = p, solve: Any = solve) -> FloatArray:
                return np.concatenate([y[n:], solve(y[:n], y[n:], law(p, t))[0]])

            def torque(t: float, y: FloatArray, p: int = p, solve: Any = solve) -> FloatArray:
                return solve(y[:n], y[n:], law(p, t))[1]
        else:
            def rhs(t: float, y: FloatArray, p: int = p) -> FloatArray:
                return np.concatenate([y[n:], pin.aba(model, data, y[:n], y[n:], law(p, t))])

            def torque(t: float, y: FloatArray, p: int = p) -> FloatArray:
                return law(p, t)
        sol = solve_ivp(rhs, (bounds[p], bounds[p + 1]), x, method="DOP853", rtol=1e-11, atol=1e-12,
                        dense_output=True)
        if not sol.success:
            raise OcpError(f"re-simulation failed in phase {p} [{bounds[p]:.4f}, {bounds[p + 1]:.4f}] s: {sol.message}")
        x = sol.y[:, -1]
        dense[p] = sol.sol
        for t in np.linspace(bounds[p], bounds[p + 1], int(samples_per_phase)):
            y = sol.sol(t)
            peak_tau = max(peak_tau, float(np.max(np.abs(torque(t, y)) / u_max)))
            peak_v = max(peak_v, float(np.max(np.abs(y[n:]) / vm)))
    return PhaseMotion(bounds, dense, x), peak_tau, peak_v
