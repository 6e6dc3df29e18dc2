"""The kinematic motion: the whole move as piecewise-linear joint speeds, on pieces of free length.

On velocity-limited moves of the Panda-7 EMTC's optimum keeps the bottleneck (the joint of the velocity bound
``max_i |Δq_i|/v_max,i``) on its limit for all but 0.5–7 % of the move and puts most other joints on interior
arcs for the whole of it: there is no bang-bang structure to find. What sets t_f there is how fast the bottleneck
gets up to its limit and down again while every other joint makes its own move within its bounds. This module
states that problem directly. Every joint ``j`` follows a **piecewise-linear speed** through the knots ``w_j,k``
at the ends of ``P`` pieces of durations ``d_p`` (shared by all joints, each free), from rest at ``q0``
(``w_j,0 = 0``) to rest at ``qf`` (``w_j,P = 0``): on piece ``p`` its acceleration is the constant
``(w_j,p+1 − w_j,p)/d_p``. For given durations, speeds and positions are linear in the knots::

    q̇_j(t) = Σ_k L^v_k(t) w_j,k,      q_j(t) = q0_j + Σ_k L^q_k(t; d) w_j,k

and the torques come from Pinocchio's RNEA (``τ = M(q) q̈ + h(q, q̇)``) with their exact derivatives
(``computeRNEADerivatives``). :func:`kinematic_motion` minimizes ``t_f = Σ d_p`` by SLSQP subject to

* arrival at ``qf`` (one equation per joint: ``Σ_p d_p (w_j,p + w_j,p+1)/2 = Δq_j``; it arrives at rest by
  construction),
* every speed within its limit (a bound on each knot: exact, the speeds are piecewise linear),
* every position :data:`MOTION_POSITION_MARGIN` inside its limits at the knots,
* every torque within :data:`MOTION_MARGIN` of its bound at :data:`MOTION_SAMPLES` instants per piece;

from the straight joint-space path with a trapezoidal speed profile (ramps of constant acceleration, the shortest
whose torques stay within the margin). The knots, not the accelerations, are the unknowns: a speed limit is then a
bound, and the torque on a ramp limits its duration almost directly (with accelerations as unknowns SLSQP took
300–800 iterations on Panda-7 moves where it takes 39–146 here). Its answer is checked against the full bounds
on :data:`MOTION_CHECK` instants per piece, and where SLSQP stops short of them it is slowed down uniformly until
it is within them (speeds scale by ``1/λ``, accelerations by ``1/λ²``; the path is the same).
:func:`motion_plan` states it as a plan of glued acceleration arcs (every joint locked to its prescribed
acceleration, the torque from the dynamics: :class:`~ocp.near_min_time.plan.BangBangPlan`), which the planner
verifies as any other: independent re-simulation, torques and speeds within their bounds, arrival at rest.

It is a candidate of the planner's (:func:`ocp.solve_multi`), not a bang-bang structure: on those moves the optimum
has none. Units: s, rad or m, rad/s or m/s, rad/s² or m/s², N·m or N.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from .nlp import NlpOutcome, StructureProblem, restore_terminal
from .plan import BangBangPlan
from .ramps import _events_from_arcs

__all__ = ["KinematicMotion", "kinematic_motion", "motion_plan", "motion_answer", "knot_maps", "straight_seed",
           "MOTION_RAMP_PIECES", "MOTION_CRUISE_PIECES", "MOTION_MARGIN"]

logger = logging.getLogger(__name__)

#: Pieces of each ramp (up and down) in the seed (on the 8 Panda-7 moves of the benchmark: with 2 ramp and 4 cruise
#: pieces all 8 within 0.64 % of EMTC's t_f, in 0.23–0.96 s; with 2 and 2, 7 of 8 within 1 %, #3 at +1.77 %; with 3
#: and 4 the same as 2 and 4 to 0.05 % in up to 1.16 s).
MOTION_RAMP_PIECES = 2
#: Pieces between the ramps in the seed.
MOTION_CRUISE_PIECES = 4
#: Share of each torque bound the NLP keeps to on its samples (the rest covers the motion between them).
MOTION_MARGIN = 0.99
#: Samples per piece of the NLP's torque constraints (both ends and the middle).
MOTION_SAMPLES = 3
#: Samples per piece of the second solve, where the first one's answer passes a bound between its samples (a torque
#: bulging between them, or a position between the knots): the torques and positions on all of them.
MOTION_SAMPLES_FINE = 5
#: Share of each velocity limit the knots keep to.
MOTION_SPEED = 1.0 - 1e-6
#: Distance the NLP keeps from each position limit, rad or m.
MOTION_POSITION_MARGIN = 1e-3
#: Samples per piece of the check of the solved motion against the full bounds.
MOTION_CHECK = 12
#: SLSQP iterations.
MOTION_ITERATIONS = 150
#: SLSQP's stopping tolerance on t_f over its scale (the seed's piece length).
MOTION_FTOL = 1e-7
#: The slowest uniform slow-down (``λ − 1``) that may bring an answer within its bounds.
MOTION_SLOWDOWN = 1e-2
#: The motion fits when it arrives at the target to this, rad or m.
MOTION_FIT = 1e-9
#: No piece shorter than this share of the seed's mean piece.
MOTION_MIN_PIECE = 1e-4


def knot_maps(d: np.ndarray, per_piece: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                      np.ndarray]:
    """The linear maps from the knots' speeds (``P + 1`` per joint) on pieces of durations ``d`` (s, ``P``) to the
    speed, displacement and acceleration at ``per_piece`` instants of each piece (both ends included: a boundary
    twice, once as each piece's, at fractions ``linspace(0, 1, per_piece)`` of it), and the displacement map's
    derivative in ``d``: ``(Lq, Lv, La, dLq, piece, fraction)`` with ``Lq, Lv, La`` (S, P + 1), ``dLq``
    (S, P + 1, P) (``[s, k, m]``: ``∂Lq[s, k]/∂d_m``) and each instant's piece and fraction of it (S)."""
    d = np.asarray(d, float)
    P = d.size
    piece = np.repeat(np.arange(P), per_piece)
    frac = np.tile(np.linspace(0.0, 1.0, per_piece), P)
    k = np.arange(P + 1)[None, :]
    p, f = piece[:, None], frac[:, None]
    dp = d[piece][:, None]
    dk = np.concatenate([d, [0.0]])[None, :]  # d_k (the piece after knot k)
    dkm = np.concatenate([[0.0], d])[None, :]  # d_(k-1) (the piece before it)
    Lv = np.where(k == p, 1.0 - f, 0.0) + np.where(k == p + 1, f, 0.0)
    # the pieces before p by the trapezoid rule, then the own piece to its fraction f
    Lq = (np.where(k < p, 0.5 * dk, 0.0) + np.where((k >= 1) & (k <= p), 0.5 * dkm, 0.0)
          + np.where(k == p, dp * (f - 0.5 * f ** 2), 0.0) + np.where(k == p + 1, 0.5 * dp * f ** 2, 0.0))
    La = np.where(k == p, -1.0 / dp, 0.0) + np.where(k == p + 1, 1.0 / dp, 0.0)
    m = np.arange(P)[None, None, :]
    k3, p3, f3 = k[:, :, None], p[:, :, None], f[:, :, None]
    dLq = (np.where((m == k3) & (k3 < p3), 0.5, 0.0) + np.where((m == k3 - 1) & (k3 >= 1) & (k3 <= p3), 0.5, 0.0)
           + np.where((k3 == p3) & (m == p3), f3 - 0.5 * f3 ** 2, 0.0)
           + np.where((k3 == p3 + 1) & (m == p3), 0.5 * f3 ** 2, 0.0))
    return Lq, Lv, La, dLq, piece, frac


def _excess(Q: np.ndarray, qlo: np.ndarray, qhi: np.ndarray) -> float:
    """The largest excess of the positions ``Q`` (S, n) over a limit (0 within them), rad or m."""
    with np.errstate(invalid="ignore"):
        return float(max(np.max(qlo[None, :] - Q), np.max(Q - qhi[None, :]), 0.0))


def _states(q0: np.ndarray, W: np.ndarray, Lq: np.ndarray, Lv: np.ndarray,
            La: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, speeds and accelerations (S, n) of the knots ``W`` (n, P + 1) at the maps' instants."""
    return q0[None, :] + Lq @ W.T, Lv @ W.T, La @ W.T


def _peak_torque(model: pin.Model, data, q0: np.ndarray, d: np.ndarray, W: np.ndarray, u: np.ndarray,
                 per_piece: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per joint the peak ``|τ|/τ_max`` at ``per_piece`` instants of every piece, and the positions and speeds
    there."""
    Lq, Lv, La, _dLq, _p, _f = knot_maps(d, per_piece)
    Q, V, A = _states(q0, W, Lq, Lv, La)
    tau = np.array([pin.rnea(model, data, Q[s], V[s], A[s]) for s in range(len(Q))])
    return np.max(np.abs(tau), axis=0) / u, Q, V


def straight_seed(model: pin.Model, q0: np.ndarray, qf: np.ndarray, u: np.ndarray, v_max: np.ndarray,
                  ramp_pieces: int = MOTION_RAMP_PIECES,
                  cruise_pieces: int = MOTION_CRUISE_PIECES) -> tuple[np.ndarray, np.ndarray] | None:
    """The straight path ``q0 + s (qf − q0)`` with a trapezoidal ``ṡ`` (at most ``MOTION_SPEED`` of the velocity
    bound's): the shortest ramps of constant acceleration (tried on a geometric grid) whose torques stay within
    :data:`MOTION_MARGIN` on the samples, as ``(durations (P,), knots (n, P + 1))``; without a cruise between them
    (the ramps alone cover the path) its pieces split the ramps. None when no ramp stays within the margin."""
    dq = qf - q0
    with np.errstate(divide="ignore"):
        w_max = MOTION_SPEED * float(np.min(np.where(np.abs(dq) > 0.0, v_max / np.abs(dq), np.inf)))
    t_unit = 1.0 / w_max if np.isfinite(w_max) else 1.0
    data = model.createData()
    R, C = int(ramp_pieces), int(cruise_pieces)
    for t_r in np.geomspace(1e-3, 10.0, 80) * t_unit:
        w = min(w_max, 1.0 / t_r)  # (a triangle when the ramps alone cover the path)
        t_c = 1.0 / w - t_r
        if t_c > 1e-9 * t_r:
            d = np.concatenate([np.full(R, t_r / R), np.full(C, t_c / C), np.full(R, t_r / R)])
            s_dot = np.concatenate([np.linspace(0.0, w, R + 1), np.full(C - 1, w), np.linspace(w, 0.0, R + 1)])
        else:
            h = R + C // 2
            d = np.full(2 * R + C, 2.0 * t_r / (2 * R + C))
            s_dot = np.concatenate([np.linspace(0.0, w, h + 1), np.linspace(w, 0.0, 2 * R + C - h + 1)[1:]])
        W = dq[:, None] * s_dot[None, :]
        peak, _Q, _V = _peak_torque(model, data, q0, d, W, u, MOTION_SAMPLES)
        if float(np.max(peak)) <= MOTION_MARGIN:
            return d, W
    return None


@dataclass
class KinematicMotion:
    """A solved kinematic motion (module docstring).

    Attributes:
        durations: The pieces' durations (P,), s; their sum is t_f.
        knots: Per joint, its speeds at the pieces' ends (n, P + 1; the first and last 0), rad/s or m/s.
        torque_ratio: Per joint, the peak ``|τ|/τ_max`` on the check's instants.
        speed_ratio: Per joint, the peak ``|q̇|/v_max`` (0 without a limit).
        position_excess: The largest excess over a position limit on the check's instants (0 within them), rad or m.
        miss: The largest residual of the arrival equations, rad or m.
        seed_tf: The seed's t_f (the straight path's trapezoid), s.
        slowdown: The uniform slow-down ``λ`` applied after SLSQP (1: none).
        iterations: SLSQP's iterations.
        message: SLSQP's message.
    """

    durations: np.ndarray
    knots: np.ndarray
    torque_ratio: np.ndarray
    speed_ratio: np.ndarray
    position_excess: float
    miss: float
    seed_tf: float
    slowdown: float
    iterations: int
    message: str

    @property
    def tf(self) -> float:
        """Its t_f, s."""
        return float(np.sum(self.durations))

    @property
    def acc(self) -> np.ndarray:
        """Per joint, its accelerations on the pieces (n, P), rad/s² or m/s²."""
        return np.diff(self.knots, axis=1) / self.durations[None, :]

    @property
    def fits(self) -> bool:
        """True when it arrives (to :data:`MOTION_FIT`) within every torque, speed and position bound."""
        return bool(self.miss <= MOTION_FIT and np.all(self.torque_ratio <= 1.0)
                    and np.all(self.speed_ratio <= 1.0) and self.position_excess <= 0.0)


def kinematic_motion(prob: StructureProblem, model: pin.Model, ramp_pieces: int = MOTION_RAMP_PIECES,
                     cruise_pieces: int = MOTION_CRUISE_PIECES,
                     iterations: int = MOTION_ITERATIONS) -> KinematicMotion | None:
    """The kinematic motion of ``prob``'s move (module docstring), solved by SLSQP from :func:`straight_seed`;
    None where that seed has no ramp within the torque margin."""
    q0, qf = np.asarray(prob.q0, float), np.asarray(prob.qf, float)
    n = q0.size
    u = np.asarray(prob.u_max, float)
    vmax = np.asarray(prob.v_max, float)
    qlo, qhi = np.asarray(prob.q_lower, float), np.asarray(prob.q_upper, float)
    seed = straight_seed(model, q0, qf, u, vmax, ramp_pieces, cruise_pieces)
    if seed is None:
        return None
    d0, W0 = seed
    P = d0.size
    T0 = float(d0.sum())
    data = model.createData()
    # unknowns: the durations over T0/P, the inner knots over each joint's speed limit (or its mean speed's double)
    sd = T0 / P
    sv = np.where(np.isfinite(vmax), vmax, 2.0 * np.maximum(np.abs(qf - q0), 1e-3) / T0)
    nw = n * (P - 1)
    nz = P + nw
    inner = slice(1, P)

    def split(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        W = np.zeros((n, P + 1))
        W[:, inner] = z[P:].reshape(n, P - 1) * sv[:, None]
        return z[:P] * sd, W

    def knot_columns(L: np.ndarray) -> np.ndarray:
        """(S, n, nw): the map ``L`` (S, P + 1) on each joint's own inner knots (scaled)."""
        out = np.zeros((L.shape[0], n, nw))
        for j in range(n):
            out[:, j, j * (P - 1):(j + 1) * (P - 1)] = L[:, inner] * sv[j]
        return out

    q_lim = np.isfinite(qlo) | np.isfinite(qhi)
    lo = np.where(np.isfinite(qlo), qlo + MOTION_POSITION_MARGIN, -1e9)[q_lim]
    hi = np.where(np.isfinite(qhi), qhi - MOTION_POSITION_MARGIN, 1e9)[q_lim]

    def miss(d: np.ndarray, W: np.ndarray) -> np.ndarray:
        """Per joint, the end position's miss (the trapezoid rule on the knots: exact), rad or m."""
        return q0 + 0.5 * (W[:, :-1] + W[:, 1:]) @ d - qf

    def arrival(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d, W = split(z)
        J = np.zeros((n, nz))
        J[:, :P] = 0.5 * (W[:, :-1] + W[:, 1:]) * sd
        for j in range(n):
            J[j, P + j * (P - 1):P + (j + 1) * (P - 1)] = 0.5 * (d[:-1] + d[1:]) * sv[j]
        return miss(d, W), J

    def solve(z_start: np.ndarray, per_piece: int, every: bool, its: int):
        """SLSQP from ``z_start`` with the torques at ``per_piece`` instants of each piece, the positions there
        (``every``) or at the inner knots."""
        memo: dict[bytes, tuple] = {}

        def evaluate(z: np.ndarray) -> tuple:
            key = z.tobytes()
            if key in memo:
                return memo[key]
            memo.clear()
            d, W = split(z)
            Lq, Lv, La, dLq, piece, frac = knot_maps(d, per_piece)
            Q, V, A = _states(q0, W, Lq, Lv, La)
            S = len(Q)
            dQd = np.einsum("skm,jk->sjm", dLq, W)  # ∂q/∂d (S, n, P)
            tau = np.empty((S, n))
            Jt = np.zeros((S, n, nz))
            for s in range(S):
                p = piece[s]
                dtq, dtv, M = pin.computeRNEADerivatives(model, data, Q[s], V[s], A[s])
                M = np.triu(M) + np.triu(M, 1).T  # (a copy: Pinocchio's own, whose lower triangle it may use)
                tau[s] = data.tau
                Jd = dtq @ dQd[s]
                Jd[:, p] -= M @ (A[s] / d[p])  # (the piece's acceleration ∝ 1/d_p)
                Jt[s, :, :P] = Jd * sd
                Jt[s, :, P:] = (dtq[:, :, None] * Lq[s, inner][None, None, :]
                                + dtv[:, :, None] * Lv[s, inner][None, None, :]
                                + M[:, :, None] * La[s, inner][None, None, :]).reshape(n, nw) * sw[None, :]
            memo[key] = (d, W, Lq, dLq, frac, Q, tau / u[None, :], Jt / u[None, :, None])
            return memo[key]

        last: list = [None, None]  # the key and the value of the last margins (SLSQP asks for values, then the Jacobian)

        def margins(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = z.tobytes()
            if last[0] == key:
                return last[1]
            d, W, Lq, dLq, frac, Q, tau, Jt = evaluate(z)
            vals = [MOTION_MARGIN - tau.ravel(), MOTION_MARGIN + tau.ravel()]
            jacs = [-Jt.reshape(-1, nz), Jt.reshape(-1, nz)]
            if q_lim.any():
                ks = np.arange(len(frac)) if every else np.flatnonzero(frac == 1.0)[:-1]
                Jq = np.zeros((len(ks), n, nz))
                Jq[:, :, :P] = np.einsum("skm,jk->sjm", dLq[ks], W) * sd
                Jq[:, :, P:] = knot_columns(Lq[ks])
                Qk, Jq = Q[ks][:, q_lim], Jq[:, q_lim]
                vals += [(hi[None, :] - Qk).ravel(), (Qk - lo[None, :]).ravel()]
                jacs += [-Jq.reshape(-1, nz), Jq.reshape(-1, nz)]
            last[:] = key, (np.concatenate(vals), np.concatenate(jacs))
            return last[1]

        cons = [{"type": "eq", "fun": lambda z: arrival(z)[0], "jac": lambda z: arrival(z)[1]},
                {"type": "ineq", "fun": lambda z: margins(z)[0], "jac": lambda z: margins(z)[1]}]
        return minimize(lambda z: float(np.sum(z[:P])) / P, z_start, jac=lambda z: grad, constraints=cons,
                        bounds=bounds, method="SLSQP", options={"maxiter": int(its), "ftol": MOTION_FTOL})

    def finished(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The durations and knots of ``z``, arriving to the bit: the least-norm change of each joint's inner
        knots that meets its (linear) equation."""
        d, W = split(np.asarray(z, float))
        d = np.maximum(d, MOTION_MIN_PIECE * sd)
        g = 0.5 * (d[:-1] + d[1:])
        W[:, inner] -= np.outer(miss(d, W), g / float(g @ g))
        return d, W

    def worst(d: np.ndarray, W: np.ndarray, lam: float = 1.0) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """The largest torque or speed ratio of the motion slowed down by ``lam`` on the check's instants, the
        torque and speed ratios, and the positions there."""
        peak, Q, V = _peak_torque(model, data, q0, d * lam, W / lam, u, MOTION_CHECK)
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.where(np.isfinite(vmax), np.max(np.abs(V), axis=0) / vmax, 0.0)
        return max(float(np.max(peak)), float(np.max(speed))), peak, speed, Q

    z0 = np.concatenate([d0 / sd, (W0[:, inner] / sv[:, None]).ravel()])
    grad = np.concatenate([np.full(P, 1.0 / P), np.zeros(nw)])
    sw = np.repeat(sv, P - 1)
    vb = np.where(np.isfinite(vmax), MOTION_SPEED, None)
    bounds = [(MOTION_MIN_PIECE, None)] * P + [(None if b is None else -b, b) for b in vb for _k in range(P - 1)]
    res = solve(z0, MOTION_SAMPLES, False, iterations)
    its = int(res.nit)
    d, W = finished(res.x)
    w, peak, speed, Q = worst(d, W)
    if w > 1.0 or _excess(Q, qlo, qhi) > 0.0:
        # between the samples a torque bulged past its bound, or a position past its limit between the knots:
        # once more from there, on MOTION_SAMPLES_FINE instants per piece and the positions on all of them
        res = solve(np.asarray(res.x, float), MOTION_SAMPLES_FINE, True, iterations)
        its += int(res.nit)
        d, W = finished(res.x)
        w, peak, speed, Q = worst(d, W)
    # where SLSQP stopped short of the full bounds: the smallest uniform slow-down within them (bisection)
    lam = 1.0
    if w > 1.0:
        w_hi = worst(d, W, 1.0 + MOTION_SLOWDOWN)
        if w_hi[0] <= 1.0:
            a_, b_ = 1.0, 1.0 + MOTION_SLOWDOWN
            for _round in range(14):
                mid = 0.5 * (a_ + b_)
                if worst(d, W, mid)[0] <= 1.0:
                    b_ = mid
                else:
                    a_ = mid
            lam = b_
            w, peak, speed, Q = worst(d, W, lam)
    d, W = d * lam, W / lam
    end_miss = float(np.max(np.abs(miss(d, W))))
    over = _excess(Q, qlo, qhi)
    out = KinematicMotion(d, W, peak, speed, over, end_miss, T0, lam, its, str(res.message))
    logger.debug("kinematic motion (%d pieces, %d iterations): %s; t_f %.6f s (seed %.6f s, slowed by %.2e), peak "
                 "torque %.4f, speed %.6f, position excess %.2g, miss %.1e", P, out.iterations, out.message, out.tf,
                 T0, lam - 1.0, float(np.max(peak)), float(np.max(speed)), over, end_miss)
    return out


def motion_plan(km: KinematicMotion) -> BangBangPlan:
    """The motion ``km`` as a plan: every joint's pieces as glued acceleration arcs (levels ``a_j,p/A_j`` with
    ``A_j = 2 max_p |a_j,p|``)."""
    acc = km.acc
    n, P = acc.shape
    ends = np.cumsum(km.durations)
    starts = np.concatenate([[0.0], ends[:-1]])
    fs, inst, evs = np.ones(n), [None] * n, [""] * n
    scale = np.ones(n)
    for j in range(n):
        peak = float(np.max(np.abs(acc[j])))
        scale[j] = 2.0 * peak if peak > 0.0 else 1.0
        arcs = [("a", float(starts[p]), float(ends[p]), float(acc[j, p]) / scale[j]) for p in range(P)]
        fs[j], inst[j], evs[j], _parts = _events_from_arcs(arcs)
    plan = BangBangPlan(fs, [np.array(i, float) for i in inst], float(ends[-1]), events=evs, accel_scale=scale)
    plan.notes = [f"kinematic motion ({P} pieces)"]
    return plan


def motion_answer(prob: StructureProblem, model: pin.Model) -> tuple[NlpOutcome | None, KinematicMotion | None]:
    """The kinematic motion of ``prob``; where it fits, its plan on the planner's rollouts (the terminal equations
    restored there with every instant held but each joint's last level, t_f kept: the rollouts integrate the
    prescribed accelerations exactly, so this only checks them). Returns ``(outcome or None, motion or None)``."""
    try:
        km = kinematic_motion(prob, model)
    except (ValueError, np.linalg.LinAlgError) as exc:
        logger.debug("kinematic motion failed: %s", exc)
        return None, None
    if km is None or not km.fits:
        return None, km
    plan = motion_plan(km)
    hold = []
    for arcs in plan.accel_indices():
        hold += [i for s, _m, e in arcs for i in (s, e)] + [m for _s, m, _e in arcs[:-1]]
    rs = restore_terminal(prob, plan, iterations=20, hold=np.unique(np.asarray(hold, int)))
    rs.message = (f"kinematic motion ({km.durations.size} pieces, {km.iterations} SLSQP iterations, from the straight "
                  f"path's trapezoid at {km.seed_tf:.6f} s" + (f", slowed down by {km.slowdown - 1.0:.1e}"
                                                               if km.slowdown > 1.0 else "") + ")"
                  + ("" if rs.feasible else " (not within the limits on the rollouts)"))
    return rs, km
