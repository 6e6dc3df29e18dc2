"""Switching-position search on the fast engine (:mod:`znw_pin.fast_rollout`).

Unknowns: the switch fractions α_i ∈ (0, 1] of the joints that still have a switch ahead
(qsw_i = q_start,i + α_i·(qf_i − q_start,i)); equations: each joint comes to rest ``margin`` short of
its target, g_i(α) = s_i·(q_stop,i − qf_i) + margin = 0 (rad or m).

Route (measured, see ``benchmarks/znw_speed.py``): a rollout is one call into C (~0.05 ms on the
2R arm, ~1–3 ms on UR5/Panda), so a forward-difference Jacobian (m + 1 rollouts) is cheaper and
more robust than AD through the event-located integration. The iteration is a Levenberg–Marquardt
step (damping adapted by the ratio of actual to predicted decrease) on ‖g‖, with the α box
enforced by clipping, Broyden updates between forward-difference Jacobians, and an exit when
max|g| has not halved in ``STALL_WINDOW`` iterations. A warm start (previous α and Jacobian) first
tries chord steps with the old Jacobian (one rollout per iteration).

With gravity the residual is discontinuous (a link's rest position jumps where it passes over
the top; see :mod:`znw_pin.switch_scan`), so a local search alone can end on a jump. The global
stage of :mod:`znw_pin.switch_scan` follows: grid scan + multi-start (≤ 3 unknowns, always: the
distinct roots give ``n_roots``) or Halton starts (more unknowns, when the first search failed,
within a rollout budget), local searches on a coarser step polished on the fine one; with no root
the result carries the evidence on slices through the best point found.

Cost (2R benchmark move, ``benchmarks/znw_speed.py``): the local search runs first (5 rollouts);
the uniqueness scan's 81 grid points are one C call (``znw_rollout_batch``, 2.5× step, ~16 µs a
point) instead of 81 Python-level rollouts, and the centre is not searched twice: 87 rollouts,
~2.6 ms CPU (was 97 rollouts, ~20 ms). A coarse-step root that the fine step does not confirm
(|g| > ``COARSE_TRUST``) marks the coarse step unreliable on that move: the scan and the local
searches are redone on the fine step (``coverage["coarse_step_unreliable"]``). Budgets bound the
worst case: ``SCAN_STARTS_BUDGET`` rollouts for the local searches from the scan (≤ 3 unknowns),
12(m+1) + 60 + 6m + ``EVIDENCE_BUDGET`` beyond; ``coverage`` says when one ran out.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from .compiled import CompiledDynamics
from .fast_rollout import BatchResiduals, FastMode, FastRollout, fast_rollout
from .switch_scan import MAX_STARTS, SAME_ROOT, SCAN_MAX_DIM, SCAN_POINTS, Root, distinct, halton_starts, scan_starts, slice_evidence

__all__ = ["SearchProblem", "SearchResult", "search_switches", "engine_jacobian", "refine_on_finer_step"]

logger = logging.getLogger(__name__)

ALPHA_MIN = 1e-9
#: The global stage's scan rolls out with this multiple of the fine step (only signs are used).
SCAN_STEP_FACTOR = 2.5
#: The grid of the scan (signs only) rolls out with this multiple of the fine step. Measured on the
#: 2R arm (benchmark move): residuals at 2.5× / 5× / 10× agree with the fine step to 1e-8 / 7e-8 /
#: 3e-7 rad, a rollout costs ~16 / ~12 / ~11 µs against ~28 µs (1×) — the rest is event location —
#: but 5× diverges on long fast moves (fuzz: a 2R whirl of t_est = 2.7 s), so 2.5×, the step the
#: local searches were validated on; a grid point whose coarse rollout fails is redone on the fine step.
SCAN_GRID_FACTOR = 2.5
#: Rollout budgets beyond SCAN_MAX_DIM unknowns (6-7 joints: ~0.5-1.5 ms a rollout), measured on the
#: UR5 fuzz: a converging local search takes 18-40 rollouts; a move without a root took 473 (22 local,
#: 173 Halton + multi-start, 277 slice evidence: 6 slices x 46) = 2.2 s. Now at most
#: 12(m+1) + 60 + 6m + 80 (~270 for m = 6) rollouts.
#: The first local search: 7(m+1) rollouts (UR5/Panda fuzz: a converging first search took <= 41; the
#: roots the previous unbounded search found in 118-163 rollouts came from the Halton starts);
#: the whole search 32(m+1) (UR5 224, Panda 256: ~0.15 / ~0.4 s CPU): the global stage gets what the
#: first search left minus EVIDENCE_BUDGET, the evidence what is left then (at least EVIDENCE_BUDGET).
LOCAL_BUDGET_PER_UNKNOWN = 7
TOTAL_BUDGET_PER_UNKNOWN = 32
GLOBAL_BUDGET_BASE = 60
GLOBAL_BUDGET_PER_UNKNOWN = 6
#: Up to SCAN_MAX_DIM unknowns: rollouts of the local searches started from the scan at most
#: (2R fuzz: up to 5 starts took 335 rollouts, ~50 ms on a loaded machine).
SCAN_STARTS_BUDGET = 160
#: A coarse-step root whose fine-step residual exceeds this (rad or m) and from which the fine-step
#: polish fails is an artefact of the coarse step.
COARSE_TRUST = 1e-4
#: Slice evidence beyond SCAN_MAX_DIM unknowns: the slice ends of every joint (2m) and one bisection
#: (~34 steps to 1e-10) within EVIDENCE_BUDGET + 2m rollouts, reserved from the total.
EVIDENCE_BUDGET = 40
#: ``all_roots`` beyond SCAN_MAX_DIM unknowns: extra rollouts of the census (Halton sample + local
#: searches from its 5 best points), per unknown + 1.
ALL_ROOTS_BUDGET_PER_UNKNOWN = 24
#: LM gives up when max|g| has not halved over this many iterations.
STALL_WINDOW = 6
#: The coarse-step stage of a local search stops at this max|g| (rad or m), then the fine step polishes.
COARSE_TOL = 1e-8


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
    #: Every distinct root found (the first is ``alpha``/``rollout``); empty when none.
    roots: list = field(default_factory=list)
    #: When no root: why, on slices through the best point (see :func:`znw_pin.switch_scan.slice_evidence`).
    evidence: list = field(default_factory=list)
    #: What the search covered: local starts, scan points, budget.
    coverage: dict = field(default_factory=dict)


class _Counter:
    def __init__(self, prob: SearchProblem):
        self.prob = prob
        self.n = 0
        self.parent: _Counter | None = None  # a coarse-step counter also counts into its parent
        self.best: tuple[float, np.ndarray | None, FastRollout | None] = (np.inf, None, None)

    def __call__(self, alpha: np.ndarray) -> tuple[np.ndarray, FastRollout]:
        self.n += 1
        if self.parent is not None:
            self.parent.n += 1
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


def engine_jacobian(prob: SearchProblem, alpha: np.ndarray) -> tuple[np.ndarray, int]:
    """Forward-difference d g / d α on the fine-step engine at ``alpha`` (m + 1 rollouts)."""
    G = _Counter(prob)
    a = np.clip(np.asarray(alpha, float), ALPHA_MIN, 1.0)
    g, _ = G(a)
    return _jacobian(G, a, g), G.n


def refine_on_finer_step(prob: SearchProblem, alpha: np.ndarray, factor: int = 4,
                         max_iterations: int = 20) -> tuple[np.ndarray, np.ndarray | None, bool, int]:
    """Local search from ``alpha`` on the engine at step h/``factor`` (the verifier disagrees with the
    fine step on an ill-conditioned root). Returns (alpha, Jacobian, converged, rollouts)."""
    P = dataclasses.replace(prob, h=prob.h / factor)
    G = _Counter(P)
    a = np.clip(np.asarray(alpha, float), ALPHA_MIN, 1.0)
    g, r = G(a)
    a1, g1, _r1, J, ok = _lm(G, a, g, r, 0.5 * prob.margin, max_iterations, [])
    return a1, J, ok, G.n


def search_switches(prob: SearchProblem, alpha0: np.ndarray | None = None, jacobian0: np.ndarray | None = None,
                    max_iterations: int = 40, scan: bool = True, names=None,
                    max_rollouts: int | None = None, all_roots: bool = False) -> SearchResult:
    """Solve g(α) = 0 (converged when max|g| ≤ margin/2); every root found is in ``roots``.

    Stages: chord steps on ``jacobian0`` (warm start); Brent (one unknown) or Levenberg–Marquardt
    from ``alpha0`` (default 0.5); then (``scan``, or when that failed) the global stage of
    :mod:`znw_pin.switch_scan` — grid scan and multi-start for up to ``SCAN_MAX_DIM`` unknowns,
    Halton starts beyond — and, when no root is found, the evidence on slices through the best point.
    ``max_rollouts`` bounds the global stage (default: 120 + 20·m rollouts for m > ``SCAN_MAX_DIM``).
    ``all_roots`` (m > ``SCAN_MAX_DIM``): the Halton multi-start runs even after a root was found and
    keeps every distinct root within ``ALL_ROOTS_BUDGET_PER_UNKNOWN``·(m+1) more rollouts (a sampled
    census, not a proof of uniqueness); without it the search stops at the first root.
    """
    m = int(prob.free.sum())
    tol = 0.5 * prob.margin
    G = _Counter(prob)
    if m == 0:
        _, r = G(np.zeros(0))
        return SearchResult(np.zeros(0), r, True, 0.0, G.n, None, "none", roots=[Root(np.zeros(0), r, 0.0)])
    names = names if names is not None else [f"joint{i}" for i in range(prob.q_start.size)]
    alpha = np.full(m, 0.5) if alpha0 is None else np.clip(np.asarray(alpha0, float), ALPHA_MIN, 1.0)
    alpha_first = alpha.copy()
    g, r = G(alpha)
    hist: list = []
    roots: list[Root] = []
    J = None
    how = ""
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
                break
        how = "chord"
    scan_first = False
    if np.max(np.abs(g)) > tol and not scan_first:
        if m == 1:
            alpha, g, r, how = _brent_1d(G, alpha, g, r)
        else:
            alpha, g, r, J, _ok = _lm(G, alpha, g, r, tol, max_iterations, hist,
                                      budget=None if m <= SCAN_MAX_DIM else LOCAL_BUDGET_PER_UNKNOWN * (m + 1))
            how = "lm"
    if np.max(np.abs(g)) <= tol:
        roots.append(Root(alpha.copy(), r, float(np.max(np.abs(g)))))
    coverage: dict = {"local_starts": 0 if scan_first else 1, "scan_points": 0}
    evidence: list = []
    total_budget = TOTAL_BUDGET_PER_UNKNOWN * (m + 1)
    census = all_roots and m > SCAN_MAX_DIM
    if m > SCAN_MAX_DIM:
        if census:
            total_budget += ALL_ROOTS_BUDGET_PER_UNKNOWN * (m + 1)
            coverage["all_roots"] = True
        coverage["total_budget"] = total_budget
        if max_rollouts is None:
            max_rollouts = max(0, total_budget - G.n - EVIDENCE_BUDGET - 2 * m)
    if scan or not roots:
        _global_stage(prob, G, m, tol, max_iterations, roots, coverage, max_rollouts, alpha_first, census)
        how = how + "+scan" if m <= SCAN_MAX_DIM else how + "+multistart"
    roots = distinct(roots)
    if roots:
        first = roots[0]
        jac = J if (J is not None and np.max(np.abs(first.alpha - alpha)) <= SAME_ROOT) else None
        return SearchResult(first.alpha, first.rollout, True, first.residual_norm, G.n, jac, how, hist, roots, [], coverage)
    nrm, a_best, r_best = G.best
    big = m > SCAN_MAX_DIM
    evidence = slice_evidence(G, a_best, np.flatnonzero(prob.free), names, ALPHA_MIN, tol,
                              max_rollouts=max(EVIDENCE_BUDGET + 2 * m, total_budget - G.n) if big else None,
                              bisect_to=1e-10 if big else 1e-13, coverage=coverage, ends_first=big)
    coverage["rollouts"] = G.n
    g_best = r_best.residual[prob.free] + prob.margin
    return SearchResult(a_best, r_best, False, float(np.max(np.abs(g_best))), G.n, J, how, hist, [], evidence, coverage)


def _global_stage(prob, G, m, tol, max_iterations, roots, coverage, max_rollouts, alpha_first=None,
                  census: bool = False) -> None:
    """Scan / multi-start (see :mod:`znw_pin.switch_scan`); appends to ``roots``. ``census`` (more than
    ``SCAN_MAX_DIM`` unknowns): the multi-start runs although a root is known, and keeps every root."""
    h_scan = SCAN_STEP_FACTOR * prob.h
    dq = np.abs(prob.qf - prob.q_start)[prob.free]

    def coarse(alpha):
        G.n += 1
        rr = prob.rollout(np.clip(alpha, ALPHA_MIN, 1.0), h=h_scan)
        res = rr.residual[prob.free]
        return np.where(np.isfinite(res), res, dq + 1.0) + prob.margin

    batch = BatchResiduals(prob.eng, prob.q_start, prob.v_start, prob.qf, prob.direction, prob.effort_limit,
                           prob.velocity_limit, SCAN_GRID_FACTOR * prob.h, prob.t_max, prob.modes0, prob.t0)

    fine_batch = BatchResiduals(prob.eng, prob.q_start, prob.v_start, prob.qf, prob.direction, prob.effort_limit,
                                prob.velocity_limit, prob.h, prob.t_max, prob.modes0, prob.t0)

    def coarse_batch(alphas):
        alphas = np.clip(np.atleast_2d(alphas), ALPHA_MIN, 1.0)
        G.n += alphas.shape[0]
        Q = np.repeat(prob.fixed_switch[None, :], alphas.shape[0], axis=0)
        Q[:, prob.free] = prob.q_start[prob.free] + alphas * (prob.qf - prob.q_start)[prob.free]
        res, st = batch(Q)
        bad = np.flatnonzero(st == 2)
        if bad.size:  # the coarse step failed (non-finite state): the fine step decides
            G.n += bad.size
            res[bad] = fine_batch(Q[bad])[0]
        res = res[:, prob.free]
        return np.where(np.isfinite(res), res, dq + 1.0) + prob.margin

    n0 = G.n
    Gc = _Counter(dataclasses.replace(prob, h=h_scan))
    Gc.parent = G
    coverage["scan_step"] = SCAN_GRID_FACTOR * prob.h
    if m == 1:
        ax = np.linspace(0.0, 1.0, SCAN_POINTS[1])
        ax[0] = ALPHA_MIN
        vals = list(coarse_batch(ax[:, None])[:, 0])
        coverage["scan_points"] = len(ax)
        f = lambda xv: G(np.array([xv]))[0][0]  # noqa: E731
        for a, b, ga, gb in zip(ax[:-1], ax[1:], vals[:-1], vals[1:]):
            if ga <= 0.0 <= gb or gb <= 0.0 <= ga:
                if any(a - 1e-9 <= rt.alpha[0] <= b + 1e-9 for rt in roots):
                    continue
                fa, fb = f(a), f(b)
                if not (fa <= 0.0 <= fb or fb <= 0.0 <= fa):
                    continue
                x = brentq(f, a, b, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
                g1, r1 = G(np.array([x]))
                if abs(g1[0]) <= tol:
                    roots.append(Root(np.array([x]), r1, float(abs(g1[0]))))
        return
    if m <= SCAN_MAX_DIM:
        starts, npts = scan_starts(coarse, m, ALPHA_MIN, resid_batch=coarse_batch)
        if alpha_first is None or np.max(np.abs(alpha_first - 0.5)) > 0.0:
            # the centre as a start too (unless the first local search already started there)
            starts = starts[:MAX_STARTS - 1] + [np.full(m, 0.5)] + starts[MAX_STARTS - 1:]
        coverage["scan_points"] = npts
        width = 1.0 / (SCAN_POINTS[m] - 1)
        iters = min(max_iterations, 40)
    else:
        if roots and not census:
            return
        if max_rollouts is not None and max_rollouts < 5 * m + 9:  # not even the sample and one Jacobian
            coverage["budget_exhausted"] = True
            coverage["global_budget"] = int(max_rollouts)
            return
        starts = halton_starts(coarse, m, 4 * m + 8, ALPHA_MIN)
        coverage["scan_points"] = 4 * m + 8
        width = 0.0
        iters = 12
    if max_rollouts is not None:
        budget = max_rollouts
    elif m <= SCAN_MAX_DIM:
        budget = G.n - n0 + SCAN_STARTS_BUDGET  # the scan's points plus the local searches from it
    else:
        budget = GLOBAL_BUDGET_BASE + GLOBAL_BUDGET_PER_UNKNOWN * m
    coverage["global_budget"] = int(budget)
    false_roots: list[np.ndarray] = []

    def run(starts, fine: bool) -> bool:
        """Local searches from ``starts``; False when a coarse-step root is not one on the fine step
        (the coarse step is unreliable on this move: the caller redoes the stage on the fine step)."""
        for a0 in starts[:MAX_STARTS]:
            if G.n - n0 >= budget:
                coverage["budget_exhausted"] = True
                return True
            if width and any(np.max(np.abs(a0 - rt.alpha)) <= width for rt in roots):
                continue
            coverage["local_starts"] += 1
            if fine:
                g0, r0 = G(a0)
                a1, g1, r1, _J, ok = _lm(G, a0, g0, r0, tol, iters, [], budget=n0 + budget)
            else:
                # coarse step first (only the last digits need the fine step), then polish on the fine one
                gc0, rc0 = Gc(a0)
                ac, gc, rc, Jc, okc = _lm(Gc, a0, gc0, rc0, COARSE_TOL, iters, [], budget=n0 + budget)
                if not okc or any(np.max(np.abs(ac - f)) <= SAME_ROOT for f in false_roots):
                    continue
                g0, r0 = G(ac)
                a1, g1, r1, _J, ok = _lm(G, ac, g0, r0, tol, 10, [], budget=n0 + budget + 20, J0=Jc)
                if not ok and np.max(np.abs(g0)) > COARSE_TRUST:
                    # a coarse-step root the fine step neither confirms nor reaches
                    false_roots.append(ac)
                    coverage.setdefault("coarse_false_roots", []).append(ac.tolist())
                    if m <= SCAN_MAX_DIM:
                        return False
                    continue
            if ok and not any(np.max(np.abs(a1 - rt.alpha)) <= SAME_ROOT for rt in roots):
                roots.append(Root(a1.copy(), r1, float(np.max(np.abs(g1)))))
                if m > SCAN_MAX_DIM and not census:
                    return True
        return True

    if not run(starts, False):
        # a coarse-step root that the fine step does not confirm: the coarse step's signs are not to be
        # trusted on this move either -> the scan and the local searches again, on the fine step
        coverage["coarse_step_unreliable"] = True

        def fine_g(alphas):
            alphas = np.clip(np.atleast_2d(alphas), ALPHA_MIN, 1.0)
            G.n += alphas.shape[0]
            Q = np.repeat(prob.fixed_switch[None, :], alphas.shape[0], axis=0)
            Q[:, prob.free] = prob.q_start[prob.free] + alphas * (prob.qf - prob.q_start)[prob.free]
            res = fine_batch(Q)[0][:, prob.free]
            return np.where(np.isfinite(res), res, dq + 1.0) + prob.margin

        starts2, npts2 = scan_starts(coarse, m, ALPHA_MIN, resid_batch=fine_g)
        coverage["scan_points"] += npts2
        coverage["scan_step"] = prob.h
        budget += npts2
        coverage["global_budget"] = int(budget)
        run(starts2, True)


def _brent_1d(G, alpha, g, r):
    f = lambda xv: G(np.array([xv]))[0][0]  # noqa: E731
    lo, hi = f(ALPHA_MIN), f(1.0)
    if not (lo < 0 < hi):
        return alpha, g, r, f"brentq (no bracket: g(0)={lo:.3g}, g(1)={hi:.3g})"
    a = brentq(f, ALPHA_MIN, 1.0, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    g1, r1 = G(np.array([a]))
    return np.array([a]), g1, r1, "brentq"


def _lm(G, alpha, g, r, tol, max_iterations, hist, budget: int | None = None, J0: np.ndarray | None = None):
    """Levenberg–Marquardt on ‖g‖ with the α box by clipping; forward-difference Jacobian, refreshed
    by Broyden rank-one updates after accepted steps (a fresh one when a step fails)."""
    lam = 1e-6
    J = None if J0 is None else np.array(J0, float)
    fresh = False
    for _it in range(max_iterations):
        nrm = float(np.max(np.abs(g)))
        hist.append(nrm)
        if nrm <= tol:
            return alpha, g, r, J, True
        if budget is not None and (G.parent or G).n >= budget:
            break
        if _it >= STALL_WINDOW and nrm > 0.5 * hist[-1 - STALL_WINDOW]:
            break  # stalled (typically on a jump of the residual, see znw_pin.switch_scan)
        if J is None or not fresh and _it % 4 == 0:
            J = _jacobian(G, alpha, g)
            fresh = True
        improved = False
        for _k in range(8):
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
                step = a2 - alpha
                if step @ step > 0:
                    J = J + np.outer(g2 - g - J @ step, step) / (step @ step)  # Broyden
                fresh = False
                alpha, g, r = a2, g2, r2
                lam = lam * 0.2 if rho > 0.5 else (lam if rho > 0.1 else lam * 2.0)
                lam = max(lam, 1e-12)
                improved = True
                break
            if not fresh:
                J = _jacobian(G, alpha, g)
                fresh = True
                continue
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
