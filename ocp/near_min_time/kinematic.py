"""The kinematic transfer of the ramp stage: the helpers' motion between the ramps as prescribed accelerations.

Between the ramps of :mod:`~ocp.near_min_time.ramps` the bottleneck ``b`` cruises on its velocity limit
for ``T_c`` and every helper must get from its state at the up-ramp's end ``(q_a, v_a)`` to its state at
the down-ramp's start ``(q_d, v_d)``. Constant torques (the level transfer) drift there on the Panda-7,
whose joints reach their limits from rest within 0.06–3 % of ``T_c``. This module prescribes the motion
instead: every helper ``k`` follows **piecewise-constant accelerations** ``a_k,p`` on ``K`` equal pieces of
``[0, T_c]``, so that its positions and speeds are linear in the unknowns::

    v_k(t) = v_a,k + Σ_j C^v_j(t) a_k,j,      q_k(t) = q_a,k + v_a,k t + Σ_j C^q_j(t) a_k,j

(``C^v_j(t)`` the time spent in piece ``j`` before ``t``, ``C^q_j(t)`` its share of the displacement). The
torques the motion needs come from Pinocchio's RNEA, ``τ(t) = M(q) q̈ + h(q, q̇)``, with their exact
derivatives (``computeRNEADerivatives``). :func:`kinematic_transfer` solves, by SLSQP, for the smallest
accelerations (Σ a², scaled) such that

* every helper arrives at its down-ramp state (two linear equations per helper),
* every speed stays within :data:`KINEMATIC_SPEED` of its limit at the pieces' inner ends (linear: speeds
  are piecewise linear),
* every joint's torque (``b``'s too) stays within :data:`KINEMATIC_MARGIN` of its bound at
  :data:`KINEMATIC_SAMPLES` instants per piece, and every position :data:`KINEMATIC_POSITION_MARGIN` inside
  its limits at :data:`KINEMATIC_CHECK` instants per piece (linear);

the answer is checked on :data:`KINEMATIC_CHECK` instants per piece against the full bounds.
:func:`kinematic_plan` states it as a plan: each helper's pieces as glued acceleration arcs (``"a"``,
:class:`~ocp.near_min_time.plan.BangBangPlan`: locked to the prescribed acceleration, the torque from the
dynamics), ``b`` on its cruise arc; :func:`kinematic_answer` restores that plan on the planner's rollouts
with t_f free, and :func:`kinematic_stage` keeps the fastest over the level stage's sets of ramps (the planner
runs it before the level transfers).

Units: s, rad or m, rad/s or m/s, rad/s² or m/s², N·m or N.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from .nlp import NlpOutcome, StructureProblem, restore_terminal
from .plan import BangBangPlan
from .ramps import Ramps, _events_from_arcs

__all__ = ["KinematicTransfer", "kinematic_transfer", "kinematic_plan", "kinematic_answer", "kinematic_stage",
           "piece_maps", "KINEMATIC_PIECES", "KINEMATIC_MARGIN"]

logger = logging.getLogger(__name__)

#: Pieces of constant acceleration per helper in the transfer (on Panda-7 moves 2, 3 and 5 of the benchmark 6 fit
#: where one constant acceleration per transition needed 1.07–1.35x the shoulder's bound; 10 or 12 fit on no
#: further move there).
KINEMATIC_PIECES = 6
#: Share of each torque bound the transfer's NLP keeps to on its samples (the rest covers the motion between them).
KINEMATIC_MARGIN = 0.98
#: Share of each velocity limit the NLP keeps to at the pieces' inner ends (the restoration on the planner's
#: rollouts moves the speeds by about 1e-4 of it: the ramps' limit crossings are cut within their steps).
KINEMATIC_SPEED = 0.998
#: Distance the NLP keeps from each position limit, rad or m (the planner's rollouts check positions on their
#: coarse steps only, the re-simulation between them: on Panda-7 move 5 of the benchmark a transfer that
#: touched a limit passed it by 7.5e-5 rad there after the restoration).
KINEMATIC_POSITION_MARGIN = 1e-3
#: Samples per piece of the NLP's torque constraints (both ends and the middle).
KINEMATIC_SAMPLES = 3
#: Samples per piece of the check of the solved transfer against the full bounds.
KINEMATIC_CHECK = 12
#: SLSQP iterations of the transfer's NLP.
KINEMATIC_ITERATIONS = 100
#: The transfer fits when its equations hold to this (rad or m, rad/s or m/s).
KINEMATIC_FIT = 1e-9


def _maps(T: float, pieces: int, t: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`piece_maps` at the instants ``t``, each in the piece ``p`` (an instant on a boundary may be either's)."""
    D = T / pieces
    js = np.arange(pieces)[None, :]
    sig = (t - p * D)[:, None]  # time into the instant's own piece
    before, own = js < p[:, None], js == p[:, None]
    Cq = np.where(before, D * (t[:, None] - js * D - 0.5 * D), 0.0) + np.where(own, 0.5 * sig ** 2, 0.0)
    Cv = np.where(before, D, 0.0) + np.where(own, sig, 0.0)
    return Cq, Cv, own.astype(float)


def piece_maps(T: float, pieces: int, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linear maps from ``pieces`` constant accelerations on equal pieces of ``[0, T]`` (s) to the
    displacement, speed change and acceleration at the instants ``t`` (from rest at 0): ``(C^q, C^v, C^a)``,
    each (len(t), pieces), so that ``q(t) − q(0) − v(0) t = C^q a``, ``v(t) − v(0) = C^v a`` and ``q̈(t) = C^a a``.
    An instant on a piece boundary belongs to the piece it starts (the last instant, ``T``, to the last)."""
    t = np.asarray(t, float)
    return _maps(T, pieces, t, np.clip((t / (T / pieces)).astype(int), 0, pieces - 1))


def _sampled(T: float, pieces: int, per_piece: int) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    """``per_piece`` instants on each piece, both ends included (a boundary twice, once as each piece's: the
    torque jumps there), whether each is a piece's end, and :func:`_maps` there."""
    s = np.linspace(0.0, T / pieces, per_piece)
    p = np.repeat(np.arange(pieces), per_piece)
    t = p * (T / pieces) + np.tile(s, pieces)
    return t, np.tile(np.arange(per_piece) == per_piece - 1, pieces), _maps(T, pieces, t, p)


@dataclass
class KinematicTransfer:
    """A solved kinematic transfer (module docstring).

    Attributes:
        acc: Per joint, its accelerations on the pieces (n, K; ``b``'s row zero), rad/s² or m/s².
        torque_ratio: Per joint, the peak ``|τ|/τ_max`` on the check's instants.
        speed_ratio: Per joint, the peak ``|q̇|/v_max`` (0 without a limit).
        position_excess: The largest excess over a position limit on the check's instants (0 within them), rad or m.
        miss: The largest residual of the arrival equations (rad or m, rad/s or m/s).
        message: SLSQP's message.
    """

    acc: np.ndarray
    torque_ratio: np.ndarray
    speed_ratio: np.ndarray
    position_excess: float
    miss: float
    message: str

    @property
    def fits(self) -> bool:
        """True when it arrives (to :data:`KINEMATIC_FIT`) within every torque, speed and position bound."""
        return bool(self.miss <= KINEMATIC_FIT and np.all(self.torque_ratio <= 1.0)
                    and np.all(self.speed_ratio <= 1.0 + 1e-12) and self.position_excess <= 0.0)


def _motion(rp: Ramps, n: int, acc: np.ndarray, t: np.ndarray, Cq: np.ndarray, Cv: np.ndarray,
            Ca: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, speeds and accelerations (len(t), n) of the transfer with the accelerations ``acc`` (n, K)."""
    qa, va = rp.xa[:n], rp.xa[n:]
    Q = qa[None, :] + va[None, :] * t[:, None] + Cq @ acc.T
    V = va[None, :] + Cv @ acc.T
    return Q, V, Ca @ acc.T


def kinematic_transfer(prob: StructureProblem, model: pin.Model, rp: Ramps, pieces: int = KINEMATIC_PIECES,
                       iterations: int = KINEMATIC_ITERATIONS) -> KinematicTransfer:
    """The transfer between the ramps ``rp`` with ``pieces`` constant accelerations per helper, solved by SLSQP
    (module docstring) from the least-squares accelerations that meet the arrival equations."""
    n, b, T = len(prob.q0), int(rp.b), float(rp.tc)
    if not T > 0.0:
        raise ValueError(f"the ramps leave no time between them (T_c = {T:g} s)")
    K = int(pieces)
    qa, va, qd, vd = rp.xa[:n], rp.xa[n:], rp.xd[:n], rp.xd[n:]
    u = np.asarray(prob.u_max, float)
    vmax = np.asarray(prob.v_max, float)
    qlo, qhi = np.asarray(prob.q_lower, float), np.asarray(prob.q_upper, float)
    H = [k for k in range(n) if k != b]
    nh = len(H)
    # unknowns: the accelerations over a scale (each helper's limit speed gained over T_c, or its distance's)
    scale = np.array([vmax[k] / T if np.isfinite(vmax[k]) else max(abs(qd[k] - qa[k]), 1e-3) / T ** 2 for k in H])
    t, at_end, (Cq, Cv, Ca) = _sampled(T, K, KINEMATIC_SAMPLES)
    D = T / K
    start = np.arange(K) * D
    # arrival: v(T) = v_d, q(T) = q_d (linear)
    Aeq = np.zeros((2 * nh, nh * K))
    beq = np.zeros(2 * nh)
    for h, k in enumerate(H):
        Aeq[2 * h, h * K:(h + 1) * K] = D * scale[h]
        beq[2 * h] = vd[k] - va[k]
        Aeq[2 * h + 1, h * K:(h + 1) * K] = D * (T - start - 0.5 * D) * scale[h]
        beq[2 * h + 1] = qd[k] - qa[k] - va[k] * T
    # speeds at the pieces' ends and positions at the check's instants (linear: G z + g >= 0)
    tp, _e, (Cqp, _v, _a) = _sampled(T, K, KINEMATIC_CHECK)
    rows, rhs = [], []
    ends = np.flatnonzero(at_end & (t < T * (1.0 - 1e-12)))  # (the last, T, is the down-ramp's own speed)
    for h, k in enumerate(H):
        sl = slice(h * K, (h + 1) * K)
        if np.isfinite(vmax[k]):
            for r in ends:
                for sg in (1.0, -1.0):
                    row = np.zeros(nh * K)
                    row[sl] = -sg * Cv[r] * scale[h]
                    rows.append(row)
                    rhs.append(KINEMATIC_SPEED * vmax[k] - sg * va[k])
        for r in range(len(tp)):
            if np.isfinite(qhi[k]):
                row = np.zeros(nh * K)
                row[sl] = -Cqp[r] * scale[h]
                rows.append(row)
                rhs.append(qhi[k] - KINEMATIC_POSITION_MARGIN - qa[k] - va[k] * tp[r])
            if np.isfinite(qlo[k]):
                row = np.zeros(nh * K)
                row[sl] = Cqp[r] * scale[h]
                rows.append(row)
                rhs.append(qa[k] + va[k] * tp[r] - qlo[k] - KINEMATIC_POSITION_MARGIN)
    G = np.array(rows) if rows else np.zeros((0, nh * K))
    g = np.array(rhs)
    data = model.createData()

    def accelerations(z: np.ndarray) -> np.ndarray:
        acc = np.zeros((n, K))
        acc[H] = z.reshape(nh, K) * scale[:, None]
        return acc

    memo: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def torques(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = z.tobytes()
        if key not in memo:
            memo.clear()
            Q, V, A = _motion(rp, n, accelerations(z), t, Cq, Cv, Ca)
            tau = np.zeros((len(t), n))
            J = np.zeros((len(t), n, nh * K))
            for s in range(len(t)):
                dq, dv, M = pin.computeRNEADerivatives(model, data, Q[s], V[s], A[s])
                tau[s] = data.tau
                for h, k in enumerate(H):
                    J[s, :, h * K:(h + 1) * K] = (np.outer(dq[:, k], Cq[s]) + np.outer(dv[:, k], Cv[s])
                                                  + np.outer(M[:, k], Ca[s])) * scale[h]
            memo[key] = (tau / u, J / u[None, :, None])
        return memo[key]

    cons = [{"type": "eq", "fun": lambda z: Aeq @ z - beq, "jac": lambda z: Aeq},
            {"type": "ineq", "fun": lambda z: np.concatenate([(KINEMATIC_MARGIN - torques(z)[0]).ravel(),
                                                              (KINEMATIC_MARGIN + torques(z)[0]).ravel()]),
             "jac": lambda z: np.concatenate([-torques(z)[1].reshape(-1, nh * K), torques(z)[1].reshape(-1, nh * K)])}]
    if len(g):
        cons.append({"type": "ineq", "fun": lambda z: G @ z + g, "jac": lambda z: G})
    z0 = np.linalg.lstsq(Aeq, beq, rcond=None)[0]
    m = float(nh * K)
    res = minimize(lambda z: 0.5 * float(z @ z) / m, z0, jac=lambda z: z / m, constraints=cons, method="SLSQP",
                   options={"maxiter": int(iterations), "ftol": 1e-12})
    acc = accelerations(res.x)
    # the check on a finer grid, against the full bounds
    tc_, _ends, maps = _sampled(T, K, KINEMATIC_CHECK)
    Q, V, A = _motion(rp, n, acc, tc_, *maps)
    tau = np.array([pin.rnea(model, data, Q[s], V[s], A[s]) for s in range(len(tc_))])
    Qe, Ve, _ = _motion(rp, n, acc, np.array([T]), *piece_maps(T, K, np.array([T])))
    miss = float(max(np.max(np.abs(Qe[0] - qd)), np.max(np.abs(Ve[0] - vd))))
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(np.isfinite(vmax), np.max(np.abs(V), axis=0) / vmax, 0.0)
    speed[b] = 0.0 if not np.isfinite(vmax[b]) else abs(float(va[b])) / vmax[b]
    over = float(max(np.max(qlo - Q), np.max(Q - qhi), 0.0))
    out = KinematicTransfer(acc, np.max(np.abs(tau), axis=0) / u, speed, over, miss, str(res.message))
    logger.debug("kinematic transfer (%d pieces): %s; peak torque %.3f, speed %.4f, position excess %.2g, miss %.1e",
                 K, out.message, float(np.max(out.torque_ratio)), float(np.max(out.speed_ratio)), over, miss)
    return out


def kinematic_plan(prob: StructureProblem, rp: Ramps, kt: KinematicTransfer) -> BangBangPlan:
    """The ramps with the kinematic transfer ``kt`` between them as a plan: a helper's up-ramp arcs, its
    pieces as glued acceleration arcs (levels ``a_k,p/A_k`` with ``A_k = 2 max_p |a_k,p|``, within ±1/2 so
    that the restoration may move them either way), its down-ramp arcs; ``b`` ``± c ∓``."""
    n, b = len(prob.q0), rp.b
    K = kt.acc.shape[1]
    D = rp.tc / K
    fs, inst, evs = np.zeros(n), [None] * n, [""] * n
    scale = np.ones(n)
    fs[b], inst[b], evs[b] = rp.sb, [rp.ta, rp.ta + rp.tc], "c"
    for k in range(n):
        if k == b:
            continue
        peak = float(np.max(np.abs(kt.acc[k])))
        scale[k] = 2.0 * peak if peak > 0.0 else 1.0
        up, down = [list(a) for a in rp.la[k]], [list(a) for a in rp.ld[k]]
        up[-1][2], down[0][1] = rp.ta, rp.ta + rp.tc
        mid = [("a", rp.ta + p * D, rp.ta + (p + 1) * D if p < K - 1 else rp.ta + rp.tc,
                float(kt.acc[k, p]) / scale[k]) for p in range(K)]
        fs[k], inst[k], evs[k], _parts = _events_from_arcs([tuple(a) for a in up] + mid + [tuple(a) for a in down])
    plan = BangBangPlan(fs, [np.array(i, float) for i in inst], rp.tf, events=evs, accel_scale=scale)
    plan.notes = [f"ramp stage with a kinematic transfer ({K} pieces)"]
    return plan


def _held(plan: BangBangPlan) -> np.ndarray:
    """The unknowns the restoration of a kinematic plan keeps: the pieces' boundaries, the transfer's start and
    end among them (they coincide across the helpers; moved apart, the phases between them would mix two
    pieces' accelerations, or a ramp's torques and a piece's, in their torques), and the levels of all but each
    joint's first and last piece (the restoration's other unknowns absorb the ramps' small mismatch on the
    planner's rollouts)."""
    out: list[int] = []
    for arcs in plan.accel_indices():
        if arcs:
            out += [arcs[0][0]] + [e for _s, _m, e in arcs]  # (the transfer's start, every piece's end)
            out += [m for _s, m, _e in arcs[1:-1]]
    return np.unique(np.asarray(out, int))


def kinematic_answer(prob: StructureProblem, model: pin.Model, rp: Ramps) -> NlpOutcome | None:
    """The kinematic transfer of ``rp``; where it fits, its plan restored on the planner's rollouts with t_f free
    from the ramp estimate (Levenberg–Marquardt); None where it does not fit."""
    try:
        kt = kinematic_transfer(prob, model, rp)
    except (ValueError, np.linalg.LinAlgError) as exc:
        logger.debug("kinematic transfer failed: %s", exc)
        return None
    if not kt.fits:
        return None
    plan = kinematic_plan(prob, rp, kt)
    rs = restore_terminal(prob, plan, iterations=60, free_tf=True, hold=_held(plan))
    rs.message = (f"ramp stage with a kinematic transfer ({kt.acc.shape[1]} pieces, ramp estimate {rp.tf:.6f} s): "
                  f"restored with t_f free" + ("" if rs.feasible else " (not within the limits)"))
    logger.debug("kinematic plan restored: residual %.1e, path margin %.1e, t_f %.9g s (%d rollouts)", rs.residual,
                 rs.path_margin, rs.plan.tf, rs.n_rollouts)
    return rs


def kinematic_stage(prob: StructureProblem, model: pin.Model, sets: Sequence[tuple[Ramps, str]],
                    log: list | None = None) -> tuple[NlpOutcome | None, int]:
    """The planner's kinematic stage: :func:`kinematic_answer` on every set of ramps ``sets``
    (:func:`~ocp.near_min_time.ramps.ramp_sets`: ``(ramps, which)``); returns the fastest feasible answer (None
    without one) and the rollouts spent. ``log`` gets every restoration."""
    best: NlpOutcome | None = None
    spent = 0
    for r, which in sets:
        rs = kinematic_answer(prob, model, r)
        if rs is None:
            continue
        spent += rs.n_rollouts
        rs.message = f"{rs.message} ({which})"
        if log is not None:
            log.append((rs.message, rs))
        if rs.feasible and (best is None or rs.plan.tf < best.plan.tf):
            best = rs
    return best, spent
