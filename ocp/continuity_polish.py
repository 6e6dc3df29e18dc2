"""Continuity polish of a direct solution: its node states and torques moved so that every interval's
exact motion ends on the next node (:func:`polish_continuity`).

A direct solution is a chain of intervals: node state ``X_k``, torque ``u_k`` held on ``[t_k, t_{k+1}]``.
The transcription integrates each interval with its own scheme (RK4 steps), so the exact motion of
``u_k`` from ``X_k`` ends a *local defect* ``d_k = φ_k(X_k, u_k) − X_{k+1}`` away from the next node
(on random Panda-7 moves of ``benchmarks/near_min_time.py`` 1e-5 to 1e-4 rad/s, 4.6e-3 on move 1).
Replayed open loop, the defects add up through the motion's state-transition matrices; where those
amplify errors by 1e5–1e9 (fast 7-joint motions, light arms), the replay of the mesh's torques ends 1e-2
to 41 rad off the target although every interval is nearly right: the shooting polish
(:func:`ocp.direct_polish.polish_direct`), which starts from that replay, cannot start.

This polish works on the intervals instead (multiple shooting):

* **Equations.** ``d_k = 0`` for every interval, with ``X_0`` rest at q0 and ``X_N`` rest at qf fixed:
  ``2n·N`` equations in the interior node states and the torques.
* **Step.** Gauss–Newton with the minimum-norm step over the interior node states (rad, rad/s) and the
  free torques (scaled by their bounds) on the linearization ``Φ_k δX_k + Z_k δu_k − δX_{k+1} = −d_k``
  (``Φ_k``, ``Z_k``: the interval's state-transition matrix and control sensitivity,
  :meth:`ocp.direct_polish.IntervalFlow.intervals`), a sparse system solved through its normal equations
  (with a relative ridge of 1e-12, so that it is the least-squares step where the equations outnumber the
  unknowns: every torque at its bound). A torque at its bound stays there; one the step would push past
  it is fixed at it and the step solved again. A step that does not lower the largest defect is halved
  (up to :data:`HALVINGS` times).
* **A correction, not a new solve.** The polish refuses a solution whose defects exceed
  :data:`MAX_DEFECT` (rad or rad/s), or a step that moves a torque by more than :data:`MAX_CHANGE` of its
  bound: there the mesh does not describe a motion of the arm, and its t_f is no time of it.

The result is a motion whose intervals join to near the integration's accuracy (defects ≤ ``tol``, 1e-10:
four orders below what the verification accepts; on the light SO-100 arm, at up to 10 rad/s, the DOP853
integrations at rtol 1e-11 leave 1e-11 to 1e-10 after six steps); the caller re-simulates it
independently. On Panda-7 move 3 of the benchmark (167 intervals, defects 4.0e-5,
open-loop replay 1.1e-2 rad and 1.3e-1 rad/s from rest at the target) one step brings the defects to
5.6e-12, moving the torques by at most 8.7e-6 of a bound, and the polished torques' replay then ends
3.7e-10 rad and 3.8e-9 rad/s from rest.

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from .direct_polish import IntervalFlow
from .exceptions import OcpError

__all__ = ["ContinuityPolish", "polish_continuity", "mesh_arrays", "MAX_DEFECT", "MAX_CHANGE",
           "HALVINGS"]

#: Largest local defect (rad or m, rad/s or m/s) the polish starts from: beyond it the mesh's torques and
#: states do not describe one motion (the transcription's own errors on the benchmark and survey arms are
#: 1e-5 to 5e-3: 4.6e-3 on Panda-7 move 1, whose polish moves no torque by more than 9e-4 of its bound).
MAX_DEFECT = 1e-2
#: Largest change of a torque in one step, as a fraction of its bound.
MAX_CHANGE = 1e-2
#: Halvings of a step that does not lower the largest defect.
HALVINGS = 4
#: Rounds of the active set in one step (torques fixed at a bound the step would pass).
BOUND_ROUNDS = 6


@dataclass
class ContinuityPolish:
    """Outcome of :func:`polish_continuity`.

    Attributes:
        converged: The largest defect reached ``tol``.
        tau: The polished torques, shape ``(N, n)``, N·m or N (the input where no step was taken).
        q, v: The polished node states, shape ``(N + 1, n)`` each (rest at q0 and qf at the ends).
        defect_before, defect_after: The largest local defect before and after, rad or m, rad/s or m/s.
        max_change: max |Δτ_i| / τ_max,i over the mesh.
        max_state_change: max |ΔX| over the interior nodes, rad or m, rad/s or m/s.
        iterations: Gauss–Newton steps taken.
        time_s: Wall time, s.
        message: What happened, in one line.
    """

    converged: bool
    tau: np.ndarray
    q: np.ndarray
    v: np.ndarray
    defect_before: float
    defect_after: float
    max_change: float
    max_state_change: float
    iterations: int
    time_s: float
    message: str


def mesh_arrays(what: str, t: np.ndarray, tau: np.ndarray, q: np.ndarray, v: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, int, int]:
    """``(t, tau, N, n)`` of a motion on a mesh (nodes ``t`` (N + 1,), torques ``tau`` (N, n), node states
    ``q``, ``v`` (N + 1, n) each) as float arrays; raises :class:`OcpError` naming ``what`` when the shapes do
    not match."""
    t = np.asarray(t, float)
    tau = np.asarray(tau, float)
    if tau.ndim != 2:
        raise OcpError(f"{what}: torques of shape {tau.shape}, need (intervals, joints)")
    N, n = tau.shape
    if t.shape != (N + 1,) or np.shape(q) != (N + 1, n) or np.shape(v) != (N + 1, n):
        raise OcpError(f"{what}: {t.size} nodes and states {np.shape(q)} for {N} intervals of {n} joints")
    return t, tau, N, n


def _step_matrix(phis: list[np.ndarray], zs: list[np.ndarray], free: np.ndarray, umax: np.ndarray) -> sp.csr_matrix:
    """The linearized continuity equations over (interior node states, free torques / bound)."""
    N = len(zs)
    m, n = zs[0].shape
    ar = np.arange(m)
    rr, cc = np.meshgrid(ar, ar, indexing="ij")
    rows, cols, vals = [], [], []
    for k in range(N):
        if k >= 1:  # Φ_k δX_k
            rows.append((k * m + rr).ravel())
            cols.append(((k - 1) * m + cc).ravel())
            vals.append(phis[k].ravel())
        if k <= N - 2:  # − δX_{k+1}
            rows.append(k * m + ar)
            cols.append(k * m + ar)
            vals.append(-np.ones(m))
    base = (N - 1) * m
    for c, f in enumerate(np.flatnonzero(free.ravel())):
        k, i = divmod(int(f), n)
        rows.append(k * m + ar)
        cols.append(np.full(m, base + c))
        vals.append(zs[k][:, i] * umax[i])
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(N * m, base + int(free.sum())))


def polish_continuity(model: pin.Model, t: np.ndarray, tau: np.ndarray, q: np.ndarray, v: np.ndarray,
                      q0: np.ndarray, qf: np.ndarray, effort_limit: np.ndarray, *, tol: float = 1e-10,
                      max_iterations: int = 8) -> ContinuityPolish:
    """Polish the node states ``(q, v)`` and torques ``tau`` of a motion from rest at ``q0`` to rest at ``qf``
    so that every interval's exact motion ends on the next node (see the module docstring).

    Args:
        model: The arm's Pinocchio model.
        t: Mesh nodes, s, shape ``(N + 1,)``.
        tau: Torques, shape ``(N, n)``, within ``effort_limit``.
        q, v: Node states, shape ``(N + 1, n)`` each (the ends are replaced by rest at q0 and qf).
        q0, qf: Start and target (rest), rad or m.
        effort_limit: Torque bounds, N·m or N, shape ``(n,)``.
        tol: Largest defect to reach (rad or m, rad/s or m/s).
        max_iterations: Gauss–Newton steps at most.

    Raises:
        OcpError: The inputs' shapes do not match, or an interval's integration fails.
    """
    t_start = time.perf_counter()
    t, tau0, N, n = mesh_arrays("continuity polish", t, tau, q, v)
    m = 2 * n
    umax = np.asarray(effort_limit, float)
    X = np.concatenate([np.asarray(q, float), np.asarray(v, float)], axis=1)
    X[0] = np.concatenate([np.asarray(q0, float), np.zeros(n)])
    X[-1] = np.concatenate([np.asarray(qf, float), np.zeros(n)])
    X0 = X.copy()
    u = np.clip(tau0, -umax, umax)
    flow = IntervalFlow(model, X[0])
    ends, phis, zs = flow.intervals(t, u, X)
    defect = float(np.max(np.abs(ends - X[1:])))
    before = defect
    its = 0

    def out(ok: bool, msg: str) -> ContinuityPolish:
        return ContinuityPolish(ok, u, X[:, :n].copy(), X[:, n:].copy(), before, defect,
                                float(np.max(np.abs(u - tau0) / umax)), float(np.max(np.abs(X - X0))), its,
                                time.perf_counter() - t_start, msg)

    if not defect <= MAX_DEFECT:
        return out(False, f"local defects up to {defect:.1e} (above {MAX_DEFECT:g}): the mesh's torques and states "
                          "do not describe one motion")
    fixed = np.abs(u) >= (1.0 - 1e-9) * umax
    while defect > tol and its < int(max_iterations):
        d = (ends - X[1:]).ravel()
        for _round in range(BOUND_ROUNDS):
            A = _step_matrix(phis, zs, ~fixed, umax)
            normal = (A @ A.T).tocsc()
            # (a relative 1e-12 ridge: with torques fixed at their bounds the equations can outnumber the
            # unknowns, and the step is then the least-squares one)
            ridge = 1e-12 * float(normal.diagonal().max())
            delta = A.T @ spl.spsolve(normal + ridge * sp.identity(normal.shape[0], format="csc"), -d)
            du = np.zeros(N * n)
            du[np.flatnonzero(~fixed.ravel())] = delta[(N - 1) * m:]
            du = du.reshape(N, n) * umax
            over = (np.abs(u + du) > umax) & ~fixed
            if not over.any():
                break
            fixed |= over
            u = np.where(over, np.sign(u + du) * umax, u)
        if not np.all(np.isfinite(delta)):
            return out(False, f"step {its + 1} is not finite (a singular linearization)")
        dX = delta[:(N - 1) * m].reshape(N - 1, m)
        if float(np.max(np.abs(du) / umax)) > MAX_CHANGE:
            return out(False, f"step {its + 1} moves a torque by {float(np.max(np.abs(du) / umax)):.1e} of its bound "
                              f"(above {MAX_CHANGE:g}): not a correction of the mesh")
        scale = 1.0
        for _h in range(HALVINGS + 1):
            u_try = np.clip(u + scale * du, -umax, umax)
            X_try = X.copy()
            X_try[1:-1] += scale * dX
            e_try, p_try, z_try = flow.intervals(t, u_try, X_try)
            d_try = float(np.max(np.abs(e_try - X_try[1:])))
            if d_try < defect:
                break
            scale *= 0.5
        its += 1
        if not d_try < defect:
            return out(False, f"step {its} did not lower the largest defect ({defect:.1e})")
        u, X, ends, phis, zs, defect = u_try, X_try, e_try, p_try, z_try, d_try
    ok = defect <= tol
    msg = (f"local defects {before:.1e} -> {defect:.1e} in {its} Gauss-Newton step{'s' if its != 1 else ''}, torques "
           f"changed by at most {float(np.max(np.abs(u - tau0) / umax)):.1e} of a bound, node states by "
           f"{float(np.max(np.abs(X - X0))):.1e}")
    return out(ok, msg if ok else msg + f"; not converged (tolerance {tol:g})")
