"""Global stage of the switch search: scan of the switch-fraction box, multi-start, distinct roots,
and the evidence when no switching positions bring every joint to rest.

Why it is needed (diagnosed on the fuzz failures of the 2R arms, ``benchmarks/znw_fuzz.py``): with
gravity, the rest position of a decelerating joint is *discontinuous* in the switching positions.
A link that decelerates against gravity either comes to rest short of the upright position or —
switching a little later — passes over it, and then gravity helps it on: its rest position jumps
by radians (measured: from 0.39 rad short to 3.17 rad beyond the target between two neighbouring
switch fractions). A local root finder then converges onto the jump, where the residual changes
sign without vanishing; 49 Levenberg–Marquardt starts spread over the box found no root in any of
the 2R failures. They are not solver failures but moves the one-switch law cannot serve.

This module:

* ``m ≤ SCAN_MAX_DIM`` unknowns: evaluates the residual on a grid of the box (coarser fixed step:
  only signs are used), keeps the cells over whose corners every residual changes sign, and runs
  the local search from each (at most ``MAX_STARTS``); distinct roots are kept (uniqueness).
* more unknowns: a Halton sample of the box ranked by max|residual| supplies starts for the local
  search when the first one failed.
* no root: the evidence, on slices through the best point found (the other fractions fixed): a
  joint that stops short even switching at its target ("short_at_full_torque"), one that passes
  its target even decelerating from the start ("overshoots_decelerating_from_start"), one that
  never comes to rest ("never_stops"), or the residual's jump over zero located by bisection to
  ~1e-12 in the switch fraction, with the rest positions on both sides ("rest_position_jumps").
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

__all__ = ["Root", "scan_starts", "halton_starts", "slice_evidence", "distinct", "SCAN_MAX_DIM", "MAX_STARTS"]

#: Unknowns up to which the box is scanned on a grid (points per axis: ``SCAN_POINTS``).
SCAN_MAX_DIM = 3
SCAN_POINTS = {1: 17, 2: 9, 3: 5}
#: Local searches started from scan cells / sample points at most.
MAX_STARTS = 5
#: Two roots are the same when their switch fractions agree to this (max norm).
SAME_ROOT = 1e-6
#: A located sign change is a jump (not a root) when the residual's two sides differ by more (rad or m).
JUMP_MIN = 1e-7


@dataclass
class Root:
    """A converged set of switch fractions and its (fine-step) rollout."""

    alpha: np.ndarray
    rollout: object
    residual_norm: float


def distinct(roots: list[Root]) -> list[Root]:
    """The roots with distinct switch fractions (first of each kept)."""
    out: list[Root] = []
    for r in roots:
        if all(np.max(np.abs(r.alpha - o.alpha)) > SAME_ROOT for o in out):
            out.append(r)
    return out


def _nodes(k: int, alpha_min: float) -> np.ndarray:
    x = np.linspace(0.0, 1.0, k)
    x[0] = alpha_min
    return x


def scan_starts(resid, m: int, alpha_min: float, resid_batch=None) -> tuple[list[np.ndarray], int]:
    """Grid scan of [alpha_min, 1]^m; starts at the centres of the cells over whose corners every
    residual changes sign, best (smallest corner residual) first, then the best grid point.
    ``resid(alpha) -> g``; ``resid_batch(alphas N×m) -> g N×m`` (optional, one call for the grid).
    Returns (starts, number of scan points)."""
    k = SCAN_POINTS[m]
    ax = _nodes(k, alpha_min)
    grid = np.empty((k,) * m + (m,))
    idxs = list(itertools.product(range(k), repeat=m))
    if resid_batch is not None:
        vals = resid_batch(np.array([ax[list(idx)] for idx in idxs]))
        grid[...] = np.asarray(vals).reshape((k,) * m + (m,))  # itertools.product order = C order
    else:
        for idx in idxs:
            grid[idx] = resid(ax[list(idx)])
    # corners of every cell at once: min / max of each residual component and the best corner max|g|
    corners = [grid[tuple(slice(c_, k - 1 + c_) for c_ in c)] for c in itertools.product((0, 1), repeat=m)]
    C = np.stack(corners)  # (2^m, (k-1,)*m, m)
    lo_ok = np.all(np.min(C, axis=0) <= 0.0, axis=-1)
    hi_ok = np.all(np.max(C, axis=0) >= 0.0, axis=-1)
    score_all = np.min(np.max(np.abs(C), axis=-1), axis=0)
    cells = []
    for idx in zip(*np.nonzero(lo_ok & hi_ok)):
        lo = ax[list(idx)]
        hi = ax[[i + 1 for i in idx]]
        cells.append((float(score_all[idx]), 0.5 * (lo + hi)))
    cells.sort(key=lambda c: c[0])
    flat = grid.reshape(-1, m)
    best = np.unravel_index(int(np.argmin(np.max(np.abs(flat), axis=1))), (k,) * m)
    return [c[1] for c in cells] + [ax[list(best)]], k**m


def halton_starts(resid, m: int, n_points: int, alpha_min: float) -> list[np.ndarray]:
    """Halton points of the box, ranked by max|residual| (best first)."""
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37][:m]
    pts = []
    for k in range(1, n_points + 1):
        p = []
        for b in primes:
            f, r, kk = 1.0, 0.0, k
            while kk > 0:
                f /= b
                r += f * (kk % b)
                kk //= b
            p.append(r)
        a = np.clip(np.array(p), alpha_min, 1.0)
        pts.append((float(np.max(np.abs(resid(a)))), a))
    pts.sort(key=lambda x: x[0])
    return [p[1] for p in pts]


def slice_evidence(G, alpha: np.ndarray, free_idx: np.ndarray, names, alpha_min: float, tol: float,
                   max_rollouts: int | None = None, bisect_to: float = 1e-13, coverage: dict | None = None,
                   ends_first: bool = False) -> list[dict]:
    """Why the one-switch law misses, on slices through ``alpha`` (one fraction varied, the others
    fixed). ``G(alpha) -> (g, rollout)`` with g = residual + margin of the free joints (``G.n`` counts).
    ``max_rollouts``: stop starting new slices beyond this many rollouts (``coverage["evidence_budget_exhausted"]``);
    ``bisect_to``: width of the located jump in the switch fraction; ``ends_first``: the slice ends of
    every joint (the cheap obstructions) before any bisection."""
    n0 = G.n
    g0, r0 = G(alpha)
    ev: list[dict] = []
    sliced = 0
    ends: dict = {}
    if ends_first:
        # the cheap obstructions of every joint first (2 rollouts a joint), the bisections after
        for k in np.argsort(-np.abs(g0)):
            if abs(g0[k]) <= tol:
                continue
            i = free_idx[k]
            a = alpha.copy()
            a[k] = alpha_min
            g_lo, r_lo = G(a)
            a[k] = 1.0
            g_hi, r_hi = G(a)
            ends[k] = (g_lo[k], r_lo, g_hi[k], r_hi)
            rec = {"joint": names[i], "switch_fractions": alpha.tolist(), "varied": int(k)}
            if not np.isfinite(r_hi.stop_time[i]) or not np.isfinite(r_lo.stop_time[i]):
                rec.update(kind="never_stops", at_fraction=1.0 if not np.isfinite(r_hi.stop_time[i]) else alpha_min)
            elif g_hi[k] < 0.0:
                rec.update(kind="short_at_full_torque", stops_short_by=float(-g_hi[k]))
            elif g_lo[k] > 0.0:
                rec.update(kind="overshoots_decelerating_from_start", overshoot=float(g_lo[k]))
            else:
                continue
            return [rec]
    for k in np.argsort(-np.abs(g0)):  # worst joint first; one obstruction is enough
        i = free_idx[k]
        if abs(g0[k]) <= tol or ev:
            continue
        if max_rollouts is not None and G.n - n0 + (0 if k in ends else 2) + int(np.ceil(np.log2(1.0 / bisect_to))) > max_rollouts:
            if coverage is not None:
                coverage["evidence_budget_exhausted"] = True
            break
        sliced += 1
        if coverage is not None:
            coverage["evidence_slices"] = sliced

        def gk(x, k=k):
            a = alpha.copy()
            a[k] = x
            g, r = G(a)
            return g[k], r

        if k in ends:
            g_lo, r_lo, g_hi, r_hi = ends[k]
        else:
            g_lo, r_lo = gk(alpha_min)
            g_hi, r_hi = gk(1.0)
        rec: dict = {"joint": names[i], "switch_fractions": alpha.tolist(), "varied": int(k)}
        if not np.isfinite(r_hi.stop_time[i]) or not np.isfinite(r_lo.stop_time[i]):
            rec.update(kind="never_stops", at_fraction=1.0 if not np.isfinite(r_hi.stop_time[i]) else alpha_min)
        elif g_hi < 0.0:
            rec.update(kind="short_at_full_torque", stops_short_by=float(-g_hi))
        elif g_lo > 0.0:
            rec.update(kind="overshoots_decelerating_from_start", overshoot=float(g_lo))
        else:
            a, b, ga, gb, ra, rb = alpha_min, 1.0, g_lo, g_hi, r_lo, r_hi
            for _ in range(64):
                c = 0.5 * (a + b)
                gc, rc = gk(c)
                if gc < 0.0:
                    a, ga, ra = c, gc, rc
                else:
                    b, gb, rb = c, gc, rc
                if b - a <= bisect_to:
                    break
            if gb - ga <= JUMP_MIN:
                continue  # a genuine root of this joint's residual on the slice: not the obstruction
            rec.update(kind="rest_position_jumps", at_fraction=float(0.5 * (a + b)), fraction_interval=float(b - a),
                       stops_short_by=float(-ga), overshoot=float(gb),
                       rest_positions_short=ra.stop_position.tolist(), rest_positions_beyond=rb.stop_position.tolist(),
                       tf_short=float(ra.tf), tf_beyond=float(rb.tf))
        ev.append(rec)
    return ev
