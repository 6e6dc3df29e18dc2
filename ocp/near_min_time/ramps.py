"""The ramp stage of the planner: a bottleneck joint on its velocity limit, helpers that ride theirs.

On velocity-limited moves of the larger arms the exact minimum-time motion often has one shape: the
joint with the largest ``|Δq_i|/v_max,i`` (the *bottleneck* ``b``) is on its limit almost all the time,
and while it accelerates and brakes the other joints (the *helpers*) ride **their own** velocity limits,
leaving them on interior arcs while ``b`` cruises. This stage builds that motion without costates:

1. **Ramps.** From rest at q0, ``b`` bangs toward its target and every helper bangs with the sign
   ``σ_b·sign((M⁻¹)_ib)`` (at q0: the sign that helps ``b`` accelerate), locked when it reaches its own
   limit, until ``b`` reaches its limit at ``t_a``. Where a locked helper's holding torque would exceed
   its bound it is released with the sign of the excess and locked again when it is back; where no
   torque within its bound can keep it on its limit (the others' motion drags it past), it turns
   earlier and reaches the limit later (:func:`_ramp`). The same backward in time from rest at qf
   (signs from M⁻¹ at qf), until ``t_d``. ``b`` cruises in between for ``T_c`` = the remaining distance / v_max,b, so
   the **ramp estimate** of t_f is ``t_a + T_c + t_d`` (the helpers' motion between the ramps left out).
2. **Transfer.** Between the ramps every helper makes a transition (a bang) from its limit speed to a
   coast speed, coasts, and makes a transition back to its limit speed at the start of the down-ramp
   (forward from the up-ramp's end, backward from the down-ramp's start); the coast speeds are solved
   so that the two coasts meet (Levenberg–Marquardt, one unknown per helper).
3. **Mixed arcs.** Where a bang transition needs more than ``b``'s bound to hold ``b`` on its limit,
   the transitions of the helper most coupled to ``b`` (largest ``|M_bj|``) become mixed arcs
   (:mod:`~ocp.near_min_time.mixed_step`: the helper gives way just enough), and step 2 is repeated;
   the plan with mixed arcs is tried first, the one with bang transitions after it.
4. **Plan.** The motion as a :class:`~ocp.near_min_time.plan.BangBangPlan` (``b``: ``± c ∓``; a helper:
   ``σ c X₁ coast X₂ c σ'``, the mixed arcs glued to their neighbours), restored by Levenberg–Marquardt
   with t_f free from the ramp estimate (:func:`ramp_stage`: coasts whose torque exceeds their bound
   split, a plan left near feasible handed to the planner's NLP); the planner verifies it like every
   answer.
5. **Level transitions** (:func:`level_stage`, the planner's level stage): where every full-torque
   transition needs more than a bound, each helper's transitions are constant interior torques instead
   (level arcs, ``α·τ_max`` for a duration, :class:`LevelTransfer`): SLSQP solves their levels and
   durations so that the helpers meet the down-ramp's start state within every bound
   (:func:`level_transfer`, on the planner's rollouts), first with the helpers that have little time to
   spare banging toward their own targets in the ramps (:func:`own_helpers`), then with the next one
   too, then with every helper helping; the plan (:func:`level_plan`; a helper whose coast is at its
   limit cruises there instead) is restored with t_f free from the ramp estimate.
6. **Kinematic transfer** (:mod:`~ocp.near_min_time.kinematic`, on the sets of :func:`ramp_sets`, before the
   level transfers): ``b`` cruises and every helper follows
   piecewise-constant accelerations, solved so that every torque the motion needs (Pinocchio's RNEA) is
   within its bound; its plan (acceleration arcs) is restored with t_f free. Constant torques drift on
   the Panda-7, whose joints reach their limits from rest within 0.06–3 % of the transfer's duration;
   prescribed accelerations do not.

The ramps and the transfer are fixed-step simulations on the arm's compiled mixed step
(:func:`~ocp.near_min_time.mixed_step.mixed_step`), with each limit crossing cut linearly within its
step (a seed: the restoration makes the equations exact on the planner's rollouts). The transfer's
simulations, most of the stage's steps, run in one call into C each
(:meth:`~ocp.near_min_time.shooting.Shooter.transfer`) where the planner's driver and the mixed step are
compiled, else in the Python loop; the two give the same values to the bit.

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from znw_pin.mass_matrix import mass_matrix

from .nlp import NlpOutcome, StructureProblem, restore_terminal
from .plan import BangBangPlan
from .secant import secant_lm

__all__ = ["Ramps", "LevelTransfer", "helping_signs", "ramps", "ramp_plan", "ramp_plans", "ramp_stage", "level_transfer",
           "level_plan", "level_stage", "ramp_sets", "own_helpers", "RampError"]

logger = logging.getLogger(__name__)

#: Largest residual of the transfer's position equations (rad or m) that the restoration starts from.
TRANSFER_TOL = 1e-6
#: Steps the transfer's simulations may take in all (its Levenberg–Marquardt's residuals and finite
#: differences): where the helpers' coasts meet it needs at most about 8000 (UR5-3: the stage in 6–42 ms with
#: the compiled transfer, 17–190 ms with the Python loop); on UR5-3 move 5, whose coasts do not meet,
#: 141 000 steps took 2.4 s in the Python loop.
TRANSFER_STEPS = 20_000
#: Steps of the transfer's Levenberg–Marquardt (:func:`~ocp.near_min_time.secant.secant_lm`; a residual is
#: two simulations, a fresh Jacobian one more residual per helper).
TRANSFER_ITERATIONS = 25
#: ... and stops when its residual has not halved over this many steps: where the helpers' coasts do not
#: meet (UR5-6 moves 3, 4, 6 of the benchmark) the default 20 spent 54-166 ms a transfer at the residual's
#: floor, 3 spends 14-31 ms; where they meet, 4-6 steps converge either way.
TRANSFER_STALL = 3
#: A restored plan this near to feasible (terminal residual, path margin) is returned for the NLP to finish.
NEAR_RESIDUAL = 1e-3
NEAR_MARGIN = 1e-2
#: Step of the ramp and transfer simulations, as a fraction of the ramp estimate's scale (s per s).
STEP_FRACTION = 5e-4
#: The level transfer's seed levels (:func:`level_stage`), tried in turn until one fits (on the UR5-6 and Panda-7 moves
#: of the benchmark the four transfers that fit came from 0.25; 0.4 and 0.6 found none more, at 0.2-1 s a move).
LEVELS = (0.25,)
#: A level transfer fits when it meets its equations to this (rad or m, rad/s or m/s) and its bounds to it.
LEVEL_FIT = 1e-6
#: Helpers whose own time is at least this share of the bottleneck's go on their own in the level stage's
#: first ramps (:func:`own_helpers`).
OWN_SHARE = 0.75
#: Weight of the level transfer's preference for gentle transitions (Σα² of its levels).
LEVEL_WEIGHT = 1e-5
#: SLSQP iterations of a level transfer (:func:`level_transfer`).
LEVEL_ITERATIONS = 150
#: ... given up at iteration k when its equations' residual is still above r, for each (k, r) (rad or m, rad/s or m/s):
#: on the UR5-6 and Panda-7 moves of the benchmark where the stage runs, the four transfers that fit had residuals
#: of at most 0.7 at iteration 15 and fit by iteration 30; the 18 that did not fit in 150 iterations were at 2 or
#: above at iteration 15.
LEVEL_GIVE_UP = ((15, 1.0), (30, 1e-2))


class RampError(ValueError):
    """The ramp stage does not apply to the move (the reason is the message)."""


class _Budget(Exception):
    """The transfer's simulations used up :data:`TRANSFER_STEPS`."""


@dataclass
class Ramps:
    """The two ramps of a move (module docstring, step 1).

    Attributes:
        b: The bottleneck joint; ``sb`` the sign of its motion.
        ta, xa, la: The up-ramp's duration (s), its end state, and per joint its arcs on ``[0, t_a]`` in time
            order: ``(sign, t0, t1)`` bangs and ``("c", t0, t1)`` locks on its limit.
        td, xd, ld: The same for the down-ramp (simulated backward from rest at qf), its arcs in forward time
            on ``[t_f − t_d, t_f]``.
        tc: The bottleneck's cruise between the ramps, s.
    """

    b: int
    sb: float
    ta: float
    xa: np.ndarray
    la: list[list[tuple]]
    td: float
    xd: np.ndarray
    ld: list[list[tuple]]
    tc: float

    @property
    def tf(self) -> float:
        """The ramp estimate of t_f, s."""
        return self.ta + self.tc + self.td


class _Stepper:
    """Fixed steps of the mixed dynamics under per-joint modes: ``("+",)``/``("-",)`` bang,
    ``("l",)`` locked, ``("x", b, s)`` mixed with partner b at ``s·τ_max,b``."""

    def __init__(self, prob: StructureProblem):
        self.shooter = prob.shooter
        self.ms = prob.shooter.mixed
        self.u = np.asarray(prob.u_max, float)
        self.n = len(self.u)
        self._par: dict[tuple, np.ndarray] = {}

    def params(self, modes: tuple) -> np.ndarray:
        p = self._par.get(modes)
        if p is None:
            n = self.n
            tau, w, mix = np.zeros(n), np.ones(n), np.zeros(n)
            for j, m in enumerate(modes):
                if m[0] in "+-":
                    tau[j] = (1.0 if m[0] == "+" else -1.0) * self.u[j]
                elif m[0] == "l":
                    w[j] = 0.0
            for j, m in enumerate(modes):
                if m[0] == "x":
                    mix[j] = m[1] + 1
                    tau[m[1]] = m[2] * self.u[m[1]]
            p = self._par[modes] = self.ms.parameters(tau, w, mix)[0]
        return p

    def step(self, x: np.ndarray, h: float, modes: tuple) -> tuple[np.ndarray, np.ndarray]:
        """``(x⁺, τ⁺)`` after one step of ``h`` (negative: backward in time)."""
        xn, _xd, tq = self.ms.step(x, h, self.params(modes))
        return np.asarray(xn).reshape(-1), np.asarray(tq).reshape(-1)


class _Unheld(Exception):
    """A locked helper that no torque within its bound keeps on its velocity limit in the simulation's time
    direction (its holding torque past the bound on the side that pushes it over): it must reach the limit
    later. ``joint``; ``lo``, ``hi``: the start of the bang that brought it there and the instant it locked
    (simulation time)."""

    def __init__(self, joint: int, lo: float, hi: float):
        super().__init__(joint, lo, hi)
        self.joint, self.lo, self.hi = joint, lo, hi


def _ramp_once(st: _Stepper, x0: np.ndarray, signs: np.ndarray, b: int, v_max: np.ndarray, h: float,
               direction: float, t_max: float, turn: dict[int, float]) -> tuple[float, np.ndarray, list[list[tuple]]]:
    """One simulation of :func:`_ramp`, helper ``j`` turning at ``turn[j]`` (simulation time) to the sign that
    slows it in the simulation's time direction, until it reaches its limit; raises :class:`_Unheld`."""
    n = st.n
    locked = [False] * n
    sign = [float(sg) for sg in signs]
    start = [0.0] * n
    pending = dict(turn)
    arcs: list[list[tuple]] = [[] for _ in range(n)]
    x, t = x0.copy(), 0.0
    while t < t_max:
        for j in [j for j, tj in pending.items() if t >= tj]:
            del pending[j]
            if not locked[j]:  # (the bang that took it to its limit turned)
                arcs[j].append((sign[j], start[j], t))
                sign[j], start[j] = -sign[j], t
        modes = tuple(("l",) if locked[j] else (("+",) if sign[j] > 0 else ("-",)) for j in range(n))
        xn, tq = st.step(x, direction * h, modes)
        if not np.all(np.isfinite(xn)):
            raise RampError("the ramp simulation diverged")
        for j in range(n):
            if locked[j] and j != b and abs(tq[j]) > st.u[j] * (1.0 + 1e-9) \
                    and np.sign(tq[j]) == -direction * np.sign(xn[n + j]):
                # (every torque within the bound lets it pass its limit in this time direction)
                raise _Unheld(j, arcs[j][-1][1] if arcs[j] else 0.0, start[j])
        over = [j for j in range(n) if not locked[j] and abs(xn[n + j]) >= v_max[j]]
        if over:  # the first joint to reach its limit in this step: cut there (linearly) and locked
            frac = {j: (v_max[j] - abs(x[n + j])) / max(abs(xn[n + j]) - abs(x[n + j]), 1e-300) for j in over}
            j = min(over, key=lambda k: frac[k])
            xn = x + frac[j] * (xn - x)
            xn[n + j] = np.sign(xn[n + j]) * v_max[j]
            t += frac[j] * h
            arcs[j].append((sign[j], start[j], t))
            locked[j], start[j] = True, t
            if j == b:
                for k in range(n):
                    arcs[k].append(("c" if locked[k] else sign[k], start[k], t))
                return t, xn, [[a for a in ak if a[2] > a[1]] for ak in arcs]
        else:
            t += h
            for j in range(n):
                if locked[j] and j != b and abs(tq[j]) > st.u[j] * (1.0 + 1e-9):  # (the sign of the excess slows it)
                    arcs[j].append(("c", start[j], t))
                    locked[j], start[j], sign[j] = False, t, float(np.sign(tq[j]))
        x = xn
    raise RampError(f"joint {b} does not reach its velocity limit within {t_max:.3g} s")


def _ramp(st: _Stepper, x0: np.ndarray, signs: np.ndarray, b: int, v_max: np.ndarray, h: float, direction: float,
          t_max: float) -> tuple[float, np.ndarray, list[list[tuple]]]:
    """Bang every joint with ``signs`` from ``x0`` (``direction`` −1: backward in time), locking each joint when
    it reaches its velocity limit, until ``b`` reaches its own. A locked helper whose holding torque exceeds its
    bound is released: where the sign of the excess takes it below its limit, with that sign, and locked again
    when it is back; where no torque within its bound keeps it at or below its limit (the excess on the other
    side: in forward time, a helper that the others' motion drags past its limit), it must reach the limit
    later, so it turns to the sign that slows it at the latest instant before it reached its limit from which
    it is not dragged past it (bisection to a step, on the simulation's time), and locks when it reaches the
    limit. Returns ``(duration, end state, per joint its arcs)``, the arcs in the simulation's own time
    (``(sign, t0, t1)`` bangs, ``("c", t0, t1)`` locks)."""
    turn: dict[int, float] = {}

    def dragged(j: int, at: float) -> bool:  # joint j, turning at `at`, still dragged past its limit
        try:
            _ramp_once(st, x0, signs, b, v_max, h, direction, t_max, {**turn, j: at})
        except _Unheld as un:
            return un.joint == j
        return False

    for _round in range(2 * st.n):
        try:
            return _ramp_once(st, x0, signs, b, v_max, h, direction, t_max, turn)
        except _Unheld as un:
            j, lo, hi = un.joint, un.lo, un.hi
            if j in turn or dragged(j, lo):
                raise RampError(f"joint {j} cannot be held on its velocity limit in a ramp") from None
            while hi - lo > h:  # the latest turn from which the joint is not dragged past its limit
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if dragged(j, mid) else (mid, hi)
            turn[j] = lo
    raise RampError("the ramp's helpers cannot be held on their velocity limits")


def helping_signs(model, data, q: np.ndarray, b: int, sb: float) -> np.ndarray:
    """Per joint, the torque sign that accelerates ``b`` fastest in the direction ``sb`` (±1) at rest at ``q``:
    ``sb·sign((M⁻¹)_ib)`` (``q̈_b = (M⁻¹(τ − g))_b`` is linear in τ, so over the torque box these signs
    maximize it; 0 where a joint is not coupled to ``b``), ``sb`` for ``b`` itself."""
    signs = sb * np.sign(np.linalg.inv(mass_matrix(model, data, q))[:, b])
    signs[b] = sb
    return signs


def ramps(prob: StructureProblem, model, b: int | None = None, own: Sequence[int] = ()) -> Ramps:
    """The ramps of ``prob``'s move (module docstring, step 1); ``b``: the bottleneck (default: the largest
    ``|Δq_i|/v_max,i``); ``own``: helpers that bang toward their own targets in both ramps instead of
    helping (``sign(Δq_i)`` up, its opposite down; the planner's stage passes none). Raises
    :class:`RampError` where the stage does not apply."""
    n = len(prob.q0)
    vmax = np.where(np.isfinite(prob.v_max) & (prob.v_active if prob.v_active is not None else True),
                    prob.v_max, np.inf)
    d = prob.qf - prob.q0
    if not np.isfinite(vmax).any():
        raise RampError("no velocity limit is active")
    b = int(np.argmax(np.abs(d) / vmax)) if b is None else int(b)
    if not np.isfinite(vmax[b]) or d[b] == 0.0:
        raise RampError("the bottleneck has no velocity limit or does not move")
    sb = float(np.sign(d[b]))
    data = model.createData()

    own_joints = [int(j) for j in own if int(j) != b]
    if any(not 0 <= j < n for j in own_joints):
        raise RampError(f"own helpers {list(own)} are not joints 0..{n - 1}")

    def helping(q: np.ndarray) -> np.ndarray:
        signs = helping_signs(model, data, q, b, sb)
        signs[own_joints] = np.sign(d[own_joints])
        return signs

    st = _Stepper(prob)
    t_scale = float(prob.t_scale)  # the problem's time scale (its first t_f), s
    h = STEP_FRACTION * t_scale
    t_max = 2.0 * t_scale
    up = _ramp(st, np.concatenate([prob.q0, np.zeros(n)]), helping(prob.q0), b, vmax, h, 1.0, t_max)
    down = _ramp(st, np.concatenate([prob.qf, np.zeros(n)]), -helping(prob.qf), b, vmax, h, -1.0, t_max)
    tc = (down[1][b] - up[1][b]) / (sb * vmax[b])
    if tc <= 0.0:
        raise RampError(f"joint {b} does not cruise: its ramps overlap by {-tc:.3g} s")
    tf = up[0] + tc + down[0]
    # the down-ramp's arcs in forward time (an arc of the backward simulation on [t0, t1] is on [t_f − t1, t_f − t0])
    down_arcs = [[(kind, tf - t1, tf - t0) for kind, t0, t1 in reversed(ak)] for ak in down[2]]
    return Ramps(b, sb, up[0], up[1], up[2], down[0], down[1], down_arcs, float(tc))


def _transfer(st: _Stepper, rp: Ramps, v_max: np.ndarray, mixed: dict, h: float, v0=None):
    """The helpers' coast speeds (module docstring, step 2): ``(speeds, largest position residual, forward
    switch times after t_a, backward ones before t_a + T_c)``; ``mixed[(k, "X1"|"X2")]``: a mixed transition's mode;
    ``v0``: the helpers' first coast speeds (default: the mean speeds between the ramps' ends)."""
    n, b = st.n, rp.b
    helpers = [k for k in range(n) if k != b]
    slot = {k: j for j, k in enumerate(helpers)}  # a helper's unknown
    spent = [0]

    sh = st.shooter
    fast = sh.has_transfer
    if fast:  # the mixed transitions' arrays of the compiled loop, per direction
        arrays = {}
        for backward in (False, True):
            mode, part, psg = np.zeros(n, np.int32), np.zeros(n, np.int32), np.zeros(n)
            for k in helpers:
                m = mixed.get((k, "X2" if backward else "X1"))
                if m is not None:
                    mode[k], part[k], psg[k] = 1, m[1], m[2]
            arrays[backward] = (mode, part, psg)

    def sim_c(vc, backward, budget):
        v = np.zeros(n)
        v[helpers] = vc
        rc, ts_, qs_, spent[0] = sh.transfer(rp.xd if backward else rp.xa, -h if backward else h, rp.tc, b, v,
                                             *arrays[backward], st.u, TRANSFER_STEPS if budget else -1, spent[0])
        if rc == 3:
            raise _Budget
        if rc:
            raise RampError({1: "a helper does not reach its coast speed", 2: "the transfer diverged"}.get(
                rc, "a step of the transfer failed"))
        return {k: float(ts_[k]) for k in helpers}, {k: float(qs_[k]) for k in helpers}

    def sim_py(vc, backward, budget):
        x, t = (rp.xd if backward else rp.xa).copy(), 0.0
        done = {k: False for k in helpers}
        tsw = {}
        qsw = {}
        while not all(done.values()):
            if t > rp.tc:
                raise RampError("a helper does not reach its coast speed")
            modes = []
            for k in range(n):
                if k == b or done[k]:
                    modes.append(("l",))
                    continue
                key = (k, "X2" if backward else "X1")
                target = vc[slot[k]]
                up_ = (target > x[n + k]) if not backward else (x[n + k] > target)
                modes.append(mixed[key] if key in mixed else (("+",) if up_ else ("-",)))
            xn, _ = st.step(x, -h if backward else h, tuple(modes))
            spent[0] += 1
            if budget and spent[0] > TRANSFER_STEPS:
                raise _Budget
            for k in helpers:
                target = vc[slot[k]]
                if not done[k] and (x[n + k] - target) * (xn[n + k] - target) <= 0.0:
                    fr = (target - x[n + k]) / (xn[n + k] - x[n + k]) if xn[n + k] != x[n + k] else 0.0
                    tsw[k], qsw[k], done[k] = t + fr * h, x[k] + fr * (xn[k] - x[k]), True
                    xn[n + k] = target
            if not np.all(np.abs(xn) < 1e6):
                raise RampError("the transfer diverged")
            x, t = xn, t + h
        return tsw, qsw

    def sim(vc, backward, budget=True):
        return (sim_c if fast else sim_py)(vc, backward, budget)

    def meet(vc, fwd, bwd):  # the coasts' position mismatch
        (tf_, qf_), (tb_, qb_) = fwd, bwd
        return np.array([qb_[k] - qf_[k] - vc[j] * (rp.tc - tf_[k] - tb_[k]) for j, k in enumerate(helpers)])

    seen: dict[bytes, np.ndarray] = {}  # (the Jacobian's base point is the iterate's: shot once)

    def resid(vc):
        key = vc.tobytes()
        if key not in seen:
            try:
                seen[key] = meet(vc, sim(vc, False), sim(vc, True))
            except (RampError, np.linalg.LinAlgError):
                seen[key] = np.full(len(helpers), 1e2)
        return seen[key]

    vm = v_max[helpers] * 0.999
    if v0 is None:
        v0 = [(rp.xd[k] - rp.xa[k]) / rp.tc for k in helpers]
    vc0 = np.clip(v0, -0.99 * vm, 0.99 * vm)

    def jac(vc):  # forward differences, stepping into the box
        f0 = resid(vc)
        out = np.empty((f0.size, vc.size))
        for j in range(vc.size):
            d = 1e-7 * max(1.0, abs(float(vc[j])))
            d = -d if vc[j] + d > vm[j] else d
            vp = vc.copy()
            vp[j] += d
            out[:, j] = (resid(vp) - f0) / d
        return out

    try:
        speeds = secant_lm(resid, jac, vc0, 1e-11, TRANSFER_ITERATIONS, project=lambda vc: np.clip(vc, -vm, vm),
                           stall=TRANSFER_STALL)
    except _Budget:
        raise RampError(f"the transfer did not converge within {TRANSFER_STEPS} simulation steps") from None
    fwd, bwd = sim(speeds, False, budget=False), sim(speeds, True, budget=False)  # the answer's own
    return speeds, float(np.max(np.abs(meet(speeds, fwd, bwd)))), fwd[0], bwd[0]


def _events_from_arcs(arcs: list[tuple]) -> tuple[float, list[float], str, list[tuple[int, float]]]:
    """``(first sign, instants, events, partners)`` of one joint's arcs in time order: ``(±1.0, t0, t1)``
    bangs and ``("c" | "l" | "x" | "v" | "a", t0, t1[, (partner, sign) | level])`` cruise arcs, coasts, mixed
    arcs, level arcs and acceleration arcs. A cruise arc or coast flips the torque to the next bang's sign or
    keeps it (``c``/``k``, ``l``/``m``); a mixed or level arc keeps it (a switch at its end where the next bang
    has the other sign); an acceleration arc flips it where a bang of the other sign follows it directly
    (``e``), else keeps it (``a``); a level or acceleration arc's level instant goes before its end; two bangs
    of opposite signs meet at a switch; an arc
    that starts where a locked, mixed or level arc ends is glued to it."""
    arcs = [a for a in arcs if a[2] > a[1] or not isinstance(a[0], float)]
    bangs = [a[0] for a in arcs if isinstance(a[0], float)]
    first = bangs[0] if bangs else 1.0
    cur, inst, ev, parts = first, [], "", []
    prev_locked_end = None
    for k, a in enumerate(arcs):
        kind, t0, t1 = a[0], float(a[1]), float(a[2])
        if isinstance(kind, float):
            if kind != cur:
                inst.append(t0)
                ev += "s"
                cur = kind
            prev_locked_end = None
            continue
        nxt = next((b[0] for b in arcs[k + 1:] if isinstance(b[0], float)), cur)
        if kind == "x":
            letter = "x"
            parts.append(a[3])
        elif kind == "v":
            letter = "v"
        elif kind == "a":  # (flipping the sign where a bang of the other sign follows it directly: no switch there)
            after = arcs[k + 1][0] if k + 1 < len(arcs) else None
            letter = "e" if isinstance(after, float) and after == -cur else "a"
        elif kind == "c":
            letter = "c" if nxt == -cur else "k"
        else:
            letter = "l" if nxt == -cur else "m"
        if letter in "cle":
            cur = -cur
        mid = [t0 + 0.5 * (float(a[3]) + 1.0) * (t1 - t0)] if kind in "va" else []  # (the level instant)
        if prev_locked_end is not None and t0 == prev_locked_end:
            ev += letter.upper()
            inst += mid + [t1]
        else:
            ev += letter
            inst += [t0] + mid + [t1]
        prev_locked_end = t1
    return first, inst, ev, parts


def _helper_arcs(vc: float, rp: Ramps, k: int, n: int, tsw_f: dict, tsw_b: dict, mixed: dict,
                 eps: float) -> list[tuple]:
    """One helper's arcs: ``σ c X₁ coast X₂ c σ'`` (without a cruise arc on a ramp where it did not reach
    its limit)."""
    ta, tc = rp.ta, rp.tc
    xa, xd = rp.xa, rp.xd
    m1, m2 = mixed.get((k, "X1")), mixed.get((k, "X2"))
    a1, b1 = ta + (eps if m1 else 0.0), ta + tsw_f[k]
    a2, b2 = ta + tc - tsw_b[k], ta + tc - (eps if m2 else 0.0)
    up, down = [list(a) for a in rp.la[k]], [list(a) for a in rp.ld[k]]
    up[-1][2] = a1  # the up-ramp's last arc reaches the transition (t_a + eps for a mixed one)
    down[0][1] = b2
    arcs: list[tuple] = [tuple(a) for a in up]
    arcs.append(("x", a1, b1, (m1[1], m1[2])) if m1 else (1.0 if vc > xa[n + k] else -1.0, a1, b1))
    arcs.append(("l", b1, a2))
    arcs.append(("x", a2, b2, (m2[1], m2[2])) if m2 else (1.0 if xd[n + k] > vc else -1.0, a2, b2))
    arcs += [tuple(a) for a in down]
    return arcs


@dataclass
class LevelTransfer:
    """The helpers' **level transitions** between the ramps: per helper (joint order, ``b`` left out) the
    levels ``a1``, ``a2`` (shares of its bound, in [−1, 1]) and durations ``d1``, ``d2`` (s) of the constant
    torques after the up-ramp and before the down-ramp, a coast (locked) between them; ``residual``: the
    largest mismatch of the helpers' states at the down-ramp's start (rad or m, rad/s or m/s); ``margin``:
    the smallest path margin of the transfer (1 − |τ|/τ_max of the locked joints, 1 − |v|/v_max);
    ``rollouts``: the transfers shot to solve it."""

    a1: np.ndarray
    d1: np.ndarray
    a2: np.ndarray
    d2: np.ndarray
    residual: float = float("nan")
    margin: float = float("nan")
    rollouts: int = 0

    @property
    def fits(self) -> bool:
        """True when the transfer meets its equations to :data:`LEVEL_FIT` and its bounds to −:data:`LEVEL_FIT`."""
        return bool(self.residual <= LEVEL_FIT and self.margin >= -LEVEL_FIT)


def _level_seed(prob: StructureProblem, model, rp: Ramps, level: float) -> LevelTransfer:
    """Every helper ``k`` leaves its speed at the up-ramp's end for its mean speed between the ramps
    (within 0.99 of its limit) at ``±level·τ_max,k``, and reaches its speed at the down-ramp's start the
    same way; the durations from the accelerations ``level·τ_max,k·(M_hh⁻¹)_kk`` at the ramps' ends
    (``M_hh``: the helpers' block of M, ``b`` locked), at most 0.45 T_c each."""
    n, b = len(prob.q0), rp.b
    hs = [k for k in range(n) if k != b]
    data = model.createData()
    diag = []
    for x in (rp.xa, rp.xd):
        m = mass_matrix(model, data, x[:n])
        diag.append(np.diag(np.linalg.inv(m[np.ix_(hs, hs)])))
    vmax, u = np.asarray(prob.v_max, float)[hs], np.asarray(prob.u_max, float)[hs]
    vc = np.clip((rp.xd[hs] - rp.xa[hs]) / rp.tc, -0.99 * vmax, 0.99 * vmax)
    dv1, dv2 = vc - rp.xa[[n + k for k in hs]], rp.xd[[n + k for k in hs]] - vc
    d1 = np.minimum(np.abs(dv1) / (level * u * diag[0]), 0.45 * rp.tc)
    d2 = np.minimum(np.abs(dv2) / (level * u * diag[1]), 0.45 * rp.tc)
    return LevelTransfer(np.sign(dv1) * level, d1, np.sign(dv2) * level, d2)


def _transfer_rollout(prob: StructureProblem, rp: Ramps, z: np.ndarray, base=None):
    """The level transfer ``z = (a1, d1, a2, d2)`` from the up-ramp's end state for ``T_c``, on the
    planner's rollouts (``base``: an earlier one whose leading phases are reused,
    :meth:`~ocp.near_min_time.shooting.Shooter.rollout`): ``(rollout, end state, per joint the peak
    |τ|/τ_max while locked, per joint the peak |v|/v_max)``; None when the rollout fails."""
    n, b, tc = len(prob.q0), rp.b, rp.tc
    hs = [k for k in range(n) if k != b]
    a1, d1, a2, d2 = np.split(np.asarray(z, float), 4)
    ev = np.unique(np.clip(np.concatenate([[0.0, tc], d1, tc - d2]), 0.0, tc))
    mids = 0.5 * (ev[:-1] + ev[1:])
    u = np.asarray(prob.u_max, float)
    tau, w = np.zeros((len(mids), n)), np.ones((len(mids), n))
    w[:, b] = 0.0
    for j, k in enumerate(hs):
        first, last = mids < d1[j], mids > tc - d2[j]
        tau[first, k] = a1[j] * u[k]
        tau[last & ~first, k] = a2[j] * u[k]
        w[~first & ~last, k] = 0.0
    ro = prob.shooter.rollout(rp.xa, ev, tau, w, base)
    if not ro.ok:
        return None
    phase = np.repeat(np.arange(len(mids)), np.diff(ro.first_step))  # each step's phase
    locked = np.concatenate([w[phase] == 0.0, w == 0.0])
    torques = np.abs(np.concatenate([ro.tau_steps, ro.tau_start])) / u
    vm = np.where(np.isfinite(prob.v_max), prob.v_max, np.inf)
    return ro, ro.x[-1], np.max(np.where(locked, torques, 0.0), axis=0), np.max(np.abs(ro.x[:, n:]), axis=0) / vm


class _Stop(Exception):
    """Raised by :func:`level_transfer`'s SLSQP callback at an iterate that fits, or on a transfer that is not
    getting anywhere."""


def level_transfer(prob: StructureProblem, model, rp: Ramps, level: float,
                   iterations: int | None = None) -> LevelTransfer:
    """The level transfer (:class:`LevelTransfer`) from the seed at ``level`` (:func:`_level_seed`): SLSQP
    over its ``4(n−1)`` unknowns on the helpers' states at the down-ramp's start (``2(n−1)`` equations,
    velocities weighted by 0.1 s), subject to every locked joint's torque within its bound and every speed
    within its limit, with a mild preference (:data:`LEVEL_WEIGHT` Σα²) for gentle transitions; on the planner's rollouts
    (its step), forward-difference derivatives (each from the iterate's rollout, its unchanged leading
    phases reused); at most ``iterations`` (default :data:`LEVEL_ITERATIONS`), stopped at the first iterate that
    fits, and given up where the equations' residual is still above the thresholds of :data:`LEVEL_GIVE_UP`."""
    from scipy.optimize import minimize  # noqa: PLC0415 - only this stage needs it

    n, b = len(prob.q0), rp.b
    hs = [k for k in range(n) if k != b]
    nh = len(hs)
    vi = [n + k for k in hs]
    target = np.concatenate([rp.xd[hs], rp.xd[vi]])
    scale = np.concatenate([np.ones(nh), 0.1 * np.ones(nh)])
    cache: dict[bytes, tuple] = {}

    def sim(z: np.ndarray, base=None) -> tuple:
        key = z.tobytes()
        val = cache.get(key)
        if val is None:
            r = _transfer_rollout(prob, rp, z, base)
            if r is None:
                val = (np.full(2 * nh, 1e3), np.full(2 * nh, -1e3), None)
            else:
                ro, x, tq, sp = r
                val = ((np.concatenate([x[hs], x[vi]]) - target) * scale, np.concatenate([1.0 - tq[[b, *hs]], 1.0 - sp[hs]]),
                       ro)
            cache[key] = val
        return val

    seed = _level_seed(prob, model, rp, level)
    half = 0.5 * rp.tc
    lo = np.concatenate([-np.ones(nh), np.zeros(nh), -np.ones(nh), np.zeros(nh)])
    hi = np.concatenate([np.ones(nh), np.full(nh, half), np.ones(nh), np.full(nh, half)])
    z0 = np.clip(np.concatenate([seed.a1, seed.d1, seed.a2, seed.d2]), lo, hi)
    wsel = np.r_[0:nh, 2 * nh:3 * nh]
    jkey: list = [None, None]

    def jac(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = z.tobytes()
        if jkey[0] != key:
            g0, p0, ro = sim(z)
            Jg, Jp = np.zeros((g0.size, z.size)), np.zeros((p0.size, z.size))
            for c in range(z.size):
                d = 1.5e-8 * max(1.0, abs(float(z[c])))
                d = -d if z[c] + d > hi[c] else d
                zp = z.copy()
                zp[c] += d
                g1, p1, _ = sim(zp, ro)
                Jg[:, c], Jp[:, c] = (g1 - g0) / d, (p1 - p0) / d
            jkey[0], jkey[1] = key, (Jg, Jp)
        return jkey[1]

    def obj(z: np.ndarray) -> float:
        return LEVEL_WEIGHT * float(np.sum(z[wsel] ** 2))

    def obj_grad(z: np.ndarray) -> np.ndarray:
        g = np.zeros_like(z)
        g[wsel] = 2.0 * LEVEL_WEIGHT * z[wsel]
        return g

    its = [0, z0]

    def callback(zk: np.ndarray) -> None:
        its[0] += 1
        its[1] = np.array(zk, float)
        g, p, _ = sim(np.clip(its[1], lo, hi))
        resid = float(np.max(np.abs(g / scale)))
        if resid <= LEVEL_FIT and float(np.min(p)) >= -LEVEL_FIT:
            raise _Stop  # (it fits)
        if any(its[0] >= k and resid > r for k, r in LEVEL_GIVE_UP):
            raise _Stop

    try:
        res = minimize(obj, z0, jac=obj_grad, method="SLSQP", bounds=list(zip(lo, hi)),
                       constraints=[{"type": "eq", "fun": lambda z: sim(z)[0], "jac": lambda z: jac(z)[0]},
                                    {"type": "ineq", "fun": lambda z: sim(z)[1], "jac": lambda z: jac(z)[1]}],
                       options={"maxiter": int(iterations or LEVEL_ITERATIONS), "ftol": 1e-12}, callback=callback)
        z, how = np.asarray(res.x, float), f"{res.nit} iterations"
    except _Stop:
        z, how = its[1], f"stopped at iteration {its[0]}"
    z = np.clip(z, lo, hi)
    g, p, _ = sim(z)
    a1, d1, a2, d2 = np.split(z, 4)
    out = LevelTransfer(a1, d1, a2, d2, float(np.max(np.abs(g / scale))), float(np.min(p)), len(cache))
    logger.debug("level transfer from level %g: %s, %d rollouts, residual %.1e, margin %.1e", level, how,
                 len(cache), out.residual, out.margin)
    return out


def level_plan(prob: StructureProblem, model, rp: Ramps, level: float,
               transfer: LevelTransfer | None = None, cruising: Sequence[int] = ()) -> BangBangPlan:
    """The ramps with **level transitions** between them (:class:`LevelTransfer`; default the seed at
    ``level``, :func:`_level_seed`) as a plan: a helper ``σ c V₁ coast V₂ c σ'`` (level arcs ``v``), ``b``
    ``± c ∓``; the helpers of ``cruising`` cruise on their limits between their level arcs instead of
    coasting (:func:`_cruising`). For the restoration and the NLP (where the full-torque transitions of
    :func:`ramp_plans` need more than ``b``'s bound to hold ``b``, or drag a helper past its own)."""
    n, b = len(prob.q0), rp.b
    hs = [k for k in range(n) if k != b]
    tr = _level_seed(prob, model, rp, level) if transfer is None else transfer
    fs, inst, evs = np.zeros(n), [None] * n, [""] * n
    fs[b], inst[b], evs[b] = rp.sb, [rp.ta, rp.ta + rp.tc], "c"
    for j, k in enumerate(hs):
        d1, d2 = float(tr.d1[j]), float(tr.d2[j])  # (each at most T_c/2: the transfer's bounds and the seed's)
        a1, b1 = rp.ta, rp.ta + d1
        a2, b2 = rp.ta + rp.tc - d2, rp.ta + rp.tc
        up, down = [list(a) for a in rp.la[k]], [list(a) for a in rp.ld[k]]
        up[-1][2], down[0][1] = a1, b2
        arcs = [tuple(a) for a in up] + [("v", a1, b1, float(tr.a1[j])), ("c" if k in cruising else "l", b1, a2),
                                         ("v", a2, b2, float(tr.a2[j]))] + [tuple(a) for a in down]
        fs[k], inst[k], evs[k], _parts = _events_from_arcs(arcs)
    plan = BangBangPlan(fs, [np.array(i, float) for i in inst], rp.tf, events=evs)
    plan.notes = [f"ramp stage with level transitions ({'solved transfer, ' if transfer is not None else ''}seed "
                  f"level {level:g})"]
    return plan


def _own_times(prob: StructureProblem) -> np.ndarray:
    """Per joint its own time ``|Δq_j|/v_max,j``, s (0 without a limit)."""
    return np.abs(prob.qf - prob.q0) / np.where(np.isfinite(prob.v_max), prob.v_max, np.inf)


def own_helpers(prob: StructureProblem, b: int, share: float = OWN_SHARE) -> list[int]:
    """The helpers with little time to spare: those whose own time ``|Δq_j|/v_max,j`` is at least ``share``
    of the bottleneck ``b``'s (they bang toward their own targets in the ramps instead of helping ``b``,
    :func:`ramps`' ``own``)."""
    own_t = _own_times(prob)
    return [j for j in range(len(prob.q0)) if j != b and own_t[j] >= share * own_t[b]]


def _cruising(prob: StructureProblem, rp: Ramps, tr: LevelTransfer) -> list[int]:
    """The helpers whose coast in the transfer ``tr`` is at their velocity limit (to :data:`LEVEL_FIT`,
    relative): their coast is a cruise arc, whose entry equation the restoration meets exactly (as a coast
    the restoration leaves it a hair above the limit)."""
    n, b = len(prob.q0), rp.b
    hs = [k for k in range(n) if k != b]
    r = _transfer_rollout(prob, rp, np.concatenate([tr.a1, tr.d1, tr.a2, tr.d2]))
    if r is None:
        return []
    ro = r[0]
    out = []
    for j, k in enumerate(hs):
        if not np.isfinite(prob.v_max[k]) or tr.d1[j] + tr.d2[j] >= rp.tc:
            continue
        p = int(np.searchsorted(ro.bounds, tr.d1[j], side="right")) - 1  # the phase the coast starts with
        v = abs(float(ro.x[ro.first_step[min(max(p, 0), len(ro.bounds) - 1)], n + k]))
        if v >= prob.v_max[k] * (1.0 - LEVEL_FIT):
            out.append(k)
    return out


def _own_sets(prob: StructureProblem, b: int) -> list[list[int]]:
    """The level stage's own helpers, in the order tried: :func:`own_helpers`; those and the helper with the
    next largest own time; none (every helper helping), each once."""
    own = own_helpers(prob, b)
    own_t = _own_times(prob)
    rest = sorted((j for j in range(len(prob.q0)) if j != b and j not in own), key=lambda j: -own_t[j])
    out: list[list[int]] = []
    for cand in (own, sorted(own + rest[:1]), []):
        if cand not in out:
            out.append(cand)
    return out


def ramp_sets(prob: StructureProblem, model, rp: Ramps):
    """The ramps of the level stage's sets of own helpers, in the order tried (:func:`_own_sets`): with the helpers
    of :func:`own_helpers` on their own, then with those and the helper with the next largest own time, then ``rp``
    (every helper helping), each where it exists; yields ``(ramps, which)`` (``which`` in words), each set's ramps
    built only when the previous ones are used up."""
    for own in _own_sets(prob, rp.b):
        if not own:
            yield rp, "every helper helping"
            continue
        try:
            r_own = ramps(prob, model, b=rp.b, own=own)
        except (RampError, np.linalg.LinAlgError) as exc:
            logger.debug("level stage: ramps with helpers %s on their own: %s", own, exc)
            continue
        yield r_own, f"helpers {own} on their own"


def level_stage(prob: StructureProblem, model, rp: Ramps, levels: Sequence[float] = LEVELS,
                log: list | None = None, sets: Sequence[tuple[Ramps, str]] | None = None
                ) -> tuple[NlpOutcome | None, int]:
    """The ramp stage with level transitions. For the ramps of :func:`ramp_sets` (or ``sets``, already built):
    the level transfer (:func:`level_transfer`) from each seed level of ``levels`` in turn until one fits; the
    first ramps whose transfer fits and whose plan (:func:`level_plan`) the restoration by Levenberg–Marquardt with
    t_f free (its start the ramp estimate, near-minimal) brings within :data:`NEAR_RESIDUAL` of the terminal
    equations give the answer. Returns ``(the restoration or None, rollouts spent)``; the restoration's
    ``feasible`` may be False (near, for the planner to finish); None when no ramps give one (the reasons
    logged)."""
    spent = 0
    for r, which in ramp_sets(prob, model, rp) if sets is None else sets:
        tr, used = None, float("nan")
        for level in levels:
            tr, used = level_transfer(prob, model, r, float(level)), float(level)
            spent += tr.rollouts
            if tr.fits:
                break
        if tr is None or not tr.fits:
            logger.debug("level stage (%s): no transfer fits", which)
            continue
        plan = level_plan(prob, model, r, used, tr, cruising=_cruising(prob, r, tr))
        rs = restore_terminal(prob, plan, iterations=60, free_tf=True)
        spent += rs.n_rollouts
        what = f"ramp stage with level transitions ({which}, seed level {used:g}, ramp estimate {r.tf:.6f} s)"
        if log is not None:
            log.append((what + ", restored", rs))
        if rs.residual > NEAR_RESIDUAL:
            logger.debug("level stage (%s): not restored (residual %.1e)", which, rs.residual)
            continue
        rs.message = f"{what}: restored with t_f free" + ("" if rs.feasible else " (near)")
        return rs, spent
    return None, spent


def ramp_plan(prob: StructureProblem, model, rp: Ramps | None = None) -> BangBangPlan:
    """The stage's first plan (:func:`ramp_plans`)."""
    return ramp_plans(prob, model, rp)[0]


def ramp_plans(prob: StructureProblem, model, rp: Ramps | None = None) -> list[BangBangPlan]:
    """The stage's plans (module docstring, steps 1–4 before the restoration), in the order to try: with
    mixed arcs where a bang transition needs more than the bottleneck's bound (when their transfer
    converges), then with bang transitions only (when theirs does); raises :class:`RampError` when neither
    does."""
    rp = ramps(prob, model) if rp is None else rp
    n, b = len(prob.q0), rp.b
    st = _Stepper(prob)
    vmax = np.asarray(prob.v_max, float)
    h = STEP_FRACTION * float(prob.t_scale)
    helpers = [k for k in range(n) if k != b]

    def assemble(mixed: dict, speeds, tsw_f, tsw_b) -> BangBangPlan:
        fs, inst, evs, parts = np.zeros(n), [None] * n, [""] * n, [[] for _ in range(n)]
        fs[b], inst[b], evs[b] = rp.sb, [rp.ta, rp.ta + rp.tc], "c"
        for k in helpers:
            fs[k], inst[k], evs[k], parts[k] = _events_from_arcs(
                _helper_arcs(speeds[helpers.index(k)], rp, k, n, tsw_f, tsw_b, mixed, 1e-6 * rp.tf))
        plan = BangBangPlan(fs, [np.array(i, float) for i in inst], rp.tf, events=evs,
                            partners=parts if any(parts) else None)
        plan.notes = ["ramp stage: the bottleneck on its velocity limit, helpers riding theirs"
                      + (" with mixed arcs" if mixed else "")]
        return plan

    if any(not np.isfinite(vmax[k]) for k in helpers):
        raise RampError("a helper has no velocity limit")
    mixed: dict = {}
    speeds, res, tsw_f, tsw_b = _transfer(st, rp, vmax, mixed, h)
    bang = assemble(mixed, speeds, tsw_f, tsw_b)
    out = [bang] if res <= TRANSFER_TOL else []
    # the bottleneck's torque during the helpers' bang transitions
    r = prob.rollout(bang)
    if not r.ok:
        raise RampError("the transfer plan's rollout failed")
    tq = r.tau_steps[:, b] / prob.u_max[b]
    ts = r.t[1:]
    M = mass_matrix(model, model.createData(), prob.q0)
    top = max(helpers, key=lambda k: abs(M[b, k]))
    for key, lo, hi in ((("X1"), rp.ta, rp.ta + tsw_f[top]), (("X2"), rp.ta + rp.tc - tsw_b[top], rp.ta + rp.tc)):
        sel = (ts >= lo) & (ts <= hi)
        if sel.any():
            peak = tq[sel][np.argmax(np.abs(tq[sel]))]
            if abs(peak) > 1.0:
                mixed[(top, key)] = ("x", b, float(np.sign(peak)))
    logger.debug("ramp stage: bottleneck %d, ramp t_f %.6f s, transfer residual %.1e, mixed %s", b, rp.tf, res,
                 sorted(mixed))
    if mixed:
        try:
            speeds, res_x, tsw_f, tsw_b = _transfer(st, rp, vmax, mixed, h, v0=speeds)  # from the bang transfer's
            if res_x <= TRANSFER_TOL:
                out.insert(0, assemble(mixed, speeds, tsw_f, tsw_b))
            res = min(res, res_x)
        except RampError as exc:
            logger.debug("ramp stage: transfer with mixed arcs: %s", exc)
    if not out:
        raise RampError(f"the helpers' coasts do not meet (transfer residual {res:.1e})")
    return out


def ramp_stage(prob: StructureProblem, model, rp: Ramps | None = None,
               split: Callable[[StructureProblem, BangBangPlan], BangBangPlan | None] | None = None,
               rounds: int = 3, log: list | None = None) -> NlpOutcome | None:
    """The stage's answer (module docstring): the plan restored by Levenberg–Marquardt with t_f free (its
    start the ramp estimate, a near-minimum: the structure has almost no slack, so the restoration moves
    t_f little). Where the restored plan meets the terminal equations but a coast's torque exceeds its
    bound (a helper that cannot hold its coast speed, e.g. a lift against gravity), ``split`` (the
    planner's coast split: the joint driven with the sign of the excess there) and the restoration
    again, at most ``rounds`` times. When no plan is restored, the one nearest to it (terminal residual
    below :data:`NEAR_RESIDUAL`, path margins above −:data:`NEAR_MARGIN`; ``feasible`` False), for the
    planner's NLP to finish; else None (the reasons logged). ``log``: a list that gets ``(how, outcome)`` of
    every restoration (the planner names the nearest one when nothing is feasible)."""
    try:
        plans = ramp_plans(prob, model, rp)
    except (RampError, np.linalg.LinAlgError) as exc:
        logger.debug("ramp stage: %s", exc)
        return None
    n_roll = 0
    near: NlpOutcome | None = None
    for plan in plans:
        rs = restore_terminal(prob, plan, iterations=60, free_tf=True)
        n_roll += rs.n_rollouts
        what = f"ramp stage{' with mixed arcs' if plan.has_mixed else ''} (ramp estimate {plan.tf:.6f} s)"
        if log is not None:
            log.append((what, rs))
        splits = 0
        while not rs.feasible and split is not None and splits < rounds and rs.residual <= 1e-6:
            sp = split(prob, rs.plan)
            if sp is None:
                break
            splits += 1
            rs = restore_terminal(prob, sp, iterations=60, free_tf=True)
            n_roll += rs.n_rollouts
            if log is not None:
                log.append((f"{what}, {splits} coast split{'s' if splits > 1 else ''}", rs))
        if rs.feasible:
            rs.n_rollouts = n_roll
            rs.message = (f"ramp stage{' with mixed arcs' if plan.has_mixed else ''}: restored from the ramp "
                          f"estimate {plan.tf:.6f} s with t_f free" + (f", {splits} coast splits" if splits else ""))
            return rs
        logger.debug("ramp stage: %s not restored (residual %.1e, path margin %.1e; %d coast splits)",
                     "the plan with mixed arcs" if plan.has_mixed else "the bang plan", rs.residual, rs.path_margin,
                     splits)
        if rs.residual < NEAR_RESIDUAL and rs.path_margin > -NEAR_MARGIN and (
                near is None or (rs.residual, -rs.path_margin) < (near.residual, -near.path_margin)):
            near = rs
            near.message = (f"ramp stage{' with mixed arcs' if plan.has_mixed else ''}: near the terminal equations "
                            f"from the ramp estimate {plan.tf:.6f} s" + (f", {splits} coast splits" if splits else ""))
    if near is not None:
        near.n_rollouts = n_roll
    return near
