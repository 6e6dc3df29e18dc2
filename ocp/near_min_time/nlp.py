"""The small NLP of one switching structure: minimize t_f over the switching instants.

Unknowns ``z`` (:meth:`BangBangPlan.to_vector`): the switching instants of every joint and t_f, s.
Constraints: rest at the target at t_f (2n equations: ``q(t_f) − q_f`` and ``v(t_f)·t_s/2``, with
``t_s`` the plan's initial t_f), the order ``0 ≤ t_i1 ≤ … ≤ t_f`` (linear), and, where the arm has
them, velocity and position limits on the fixed-step grid (``v_max,i − max|v_i| ≥ 0``, ...).
A cruise arc of joint ``i`` (:class:`~ocp.near_min_time.plan.BangBangPlan`) adds one equation, the
entry where the velocity reaches its limit (``(v_i(t_entry) − σ v_max,i)·t_s/2 = 0``, σ the sign of
the arc before), and one inequality, its torque within the bound on the step grid
(``1 − max|τ_i|/τ_max,i ≥ 0``; the torque of the locked joint comes from the engine's RNEA). A
coast or a hold adds the torque inequality only. A joint at rest all along
(:meth:`~ocp.near_min_time.plan.BangBangPlan.rest_joints`) has its hold instant pinned at 0 and its
two terminal equations, which hold identically, dropped.

Solver: SLSQP (SciPy) on forward-difference derivatives of the compiled rollout
(:class:`ocp.near_min_time.shooting.Shooter`; on plans with plain switches the phases are built in
C and a Jacobian's m shots go in one call, :meth:`~ocp.near_min_time.shooting.Shooter.plain_batch`;
on plans with locked arcs likewise, :meth:`~ocp.near_min_time.shooting.Shooter.locked_batch`, each of
a Jacobian's shots restarting from the base point's state at the first phase it changes (without a C
compiler: the same arithmetic in Python, without plan objects); every evaluated point is cached
per structure, :meth:`StructureProblem.values_cache`), then Gauss–Newton
polishing of the terminal equations (minimum-norm steps). A structure whose terminal equations
cannot be met (SLSQP fails and the polish does not bring them below tolerance) is reported as
infeasible, never clipped.

Units: times s, positions rad or m, velocities rad/s or m/s.
"""

from __future__ import annotations

import functools
import logging
import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from .plan import BangBangPlan
from .secant import secant_lm
from .shooting import LockedLayout, PhaseRollout, Shooter

__all__ = ["StructureProblem", "NlpOutcome", "solve_structure", "restore_terminal", "descend_tf"]

logger = logging.getLogger(__name__)

STALL_STEP = 1e-7
"""A :func:`solve_structure` SLSQP step that moves no instant by more than this times t_s is a still one."""
STALL_STEPS = 5
"""Consecutive still SLSQP steps at an infeasible iterate after which :func:`solve_structure` stops (with 3,
SLSQP on Panda-7 move 0 of the benchmark was stopped at a terminal residual of 0.4 from which it went on,
after three still steps, to a plan 0.02 % faster)."""
STALL_RESIDUAL = 1e-2
"""The terminal residual above which a still SLSQP iterate counts as stalled: :func:`solve_structure`'s
slack restoration and rescue start from iterates closer than this."""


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
    #: The evaluated points per structure (:meth:`values_cache`); not part of the problem's data.
    _values: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    #: The state-limit masks of :meth:`extrema_margins` (imposed velocity limits, finite upper and lower
    #: position limits), each None where no joint has one; computed once (the evaluators' hot path).
    _masks: tuple = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        vm = np.isfinite(self.v_max) if self.v_active is None else np.asarray(self.v_active, bool)
        hi, lo = np.isfinite(self.q_upper), np.isfinite(self.q_lower)
        # (a mask that selects every joint as a full slice: the same values without a boolean index's copy)
        self._masks = tuple(None if not m.any() else (slice(None) if m.all() else m) for m in (vm, hi, lo))

    #: Points cached per problem before the cache is emptied (a bound on its memory).
    MAX_CACHED = 200_000

    def values_cache(self, plan: BangBangPlan) -> dict[bytes, tuple[np.ndarray, np.ndarray]]:
        """The cache of the NLP values (terminal equations, path margins) of ``plan``'s structure
        (first signs and events), keyed by the bytes of the unknowns ``z``: the values are a
        deterministic function of the structure and ``z`` on this problem, so every solve of the
        same structure on it (a screening run, then its continuation) shares them."""
        total = sum(len(c) for c in self._values.values())
        if total > self.MAX_CACHED:
            self._values.clear()
        key = (plan.first_sign.tobytes(), tuple(plan.events))
        return self._values.setdefault(key, {})

    def rollout(self, plan: BangBangPlan, base: PhaseRollout | None = None) -> PhaseRollout:
        """Shoot ``plan`` from rest at q0 (``base``: see :meth:`Shooter.rollout`)."""
        bounds, tau, w, mix = plan.phases_mixed(self.u_max)
        return self.shooter.rollout(np.concatenate([self.q0, np.zeros(len(self.q0))]), bounds, tau, w, base, mix,
                                    plan.phase_accelerations(bounds))

    def terminal(self, r: PhaseRollout, plan: BangBangPlan | None = None) -> np.ndarray:
        """The 2n terminal equations (position rad or m, velocity scaled by t_s/2), then one per
        cruise arc or rest of ``plan`` (:meth:`BangBangPlan.entry_arcs`: the entry velocity at the
        limit, or zero, scaled by t_s/2)."""
        n = len(self.q0)
        x = r.end_state
        out = [x[:n] - self.qf, x[n:] * (0.5 * self.t_scale)]
        if plan is not None and plan.has_cruise:
            vs = [(i, r.x[r.step_at(a), n + i], kind) for i, _k, a, _b, kind in plan.entry_arcs()]
            out.append(np.array([(v - np.sign(v) * (self.v_max[i] if kind in "ck" else 0.0)) * (0.5 * self.t_scale)
                                 for i, v, kind in vs]))
        return np.concatenate(out)

    def cruise_torque(self, r: PhaseRollout, plan: BangBangPlan) -> np.ndarray:
        """Per locked arc (cruise arc, coast, rest, hold), then per mixed arc, max |τ_i|/τ_max,i of its joint
        on the step grid (0 if empty; :meth:`BangBangPlan.torque_arcs`)."""
        return self.locked_torque_ratios(r, plan.torque_arcs())

    def locked_torque_ratios(self, r: PhaseRollout, arcs: list[tuple[int, float, float]]) -> np.ndarray:
        """Per locked arc ``(joint, start, end)``, max |τ_i|/τ_max,i on the step grid and at the phase
        starts within it (0 if empty)."""
        out = []
        for i, a, b in arcs:
            j0, j1, k0, k1 = r.arc_steps(a, b)
            seg = np.concatenate([r.tau_steps[k0:k1, i], r.tau_start[j0:j1, i], [0.0]])
            out.append(float(np.max(np.abs(seg))) / self.u_max[i])
        return np.array(out)

    def state_margins(self, xs: np.ndarray) -> list[np.ndarray]:
        """The state-limit margins (≥ 0 when feasible) of the states ``xs`` (K+1, 2n) on the step grid
        (:meth:`extrema_margins` of their extrema)."""
        n = len(self.q0)
        return self.extrema_margins(np.max(np.abs(xs[:, n:]), axis=0), np.max(xs[:, :n], axis=0),
                                    np.min(xs[:, :n], axis=0))

    def margin_parts(self) -> list[tuple[str, np.ndarray]]:
        """Per part of :meth:`state_margins` (in its order), the limit's name ("velocity limit", "upper
        position limit", "lower position limit") and the joints of its entries."""
        n = len(self.q0)
        return [(name, np.arange(n)[m]) for name, m in
                zip(("velocity limit", "upper position limit", "lower position limit"), self._masks) if m is not None]

    def extrema_margins(self, vabs: np.ndarray, qmax: np.ndarray, qmin: np.ndarray) -> list[np.ndarray]:
        """The state-limit margins of a motion with per-joint extrema ``max |v|``, ``max q``, ``min q``,
        in this order: velocity (the active limits), upper position, lower position (each part left out
        where no joint has that limit)."""
        vm, hi, lo = self._masks
        out = []
        if vm is not None:
            out.append((self.v_max - vabs)[..., vm])
        if hi is not None:
            out.append((self.q_upper - qmax)[..., hi])
        if lo is not None:
            out.append((qmin - self.q_lower)[..., lo])
        return out

    def path(self, r: PhaseRollout, plan: BangBangPlan | None = None) -> np.ndarray:
        """Path-limit margins (≥ 0 when feasible) on the step grid: :meth:`state_margins`, then the
        cruise-torque margins of ``plan``."""
        out = self.state_margins(r.x)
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
    """Terminal equations and path margins of one structure as functions of ``z``, with their
    forward-difference Jacobians.

    Every rollout is cached by the exact bytes of ``z`` in the problem's cache of the structure
    (:meth:`StructureProblem.values_cache`; the values are a deterministic function of ``z``), so a
    point that SLSQP, the Jacobian, the polish or a later solve of the same structure visit again
    costs no rollout. On a plan
    with plain switches only (no cruise arc or hold) the phases are built directly from ``z``
    (:meth:`_plain_values`: the same arithmetic as :meth:`BangBangPlan.with_vector`,
    :meth:`BangBangPlan.phases_masked`, :meth:`Shooter.rollout`, :meth:`StructureProblem.terminal`
    and :meth:`StructureProblem.path`, without building their objects).
    """

    def __init__(self, prob: StructureProblem, plan: BangBangPlan, hold: np.ndarray | None = None):
        self.prob = prob
        self.plan = plan
        #: Unknowns kept (no finite-difference column: :func:`restore_terminal`'s ``hold``).
        self.hold = np.zeros(0, int) if hold is None else np.asarray(hold, int)
        self.n_rollouts = 0
        self._cache = prob.values_cache(plan)
        self._jkey: bytes | None = None
        self._fd: tuple | None = None  # the finite-difference layout (_fd_layout)
        self._jac: tuple[np.ndarray, np.ndarray] | None = None
        self.delta = 1e-7 * max(prob.t_scale, 1e-3)
        self._plain = not plan.has_cruise
        # each joint's slice of z, and the start state (both layouts)
        offs = np.concatenate([[0], np.cumsum(plan.sizes)]).astype(int)
        self._slices = [(int(offs[i]), int(offs[i + 1])) for i in range(plan.n)]
        self._x0 = np.ascontiguousarray(np.concatenate([prob.q0, np.zeros(len(prob.q0))]).astype(float))
        # joints at rest for the whole motion (BangBangPlan.rest_joints): their hold instant pinned at 0
        # and their terminal equations (identically met) dropped; else the equations outnumber the unknowns
        rest = plan.rest_joints(prob.q0, prob.qf)
        self.pinned = np.array([self._slices[i][0] for i in rest], int)
        n, ne = plan.n, len(plan.entry_arcs())
        self._rows = None if not rest else \
            np.array([k for k in range(2 * n) if k % n not in rest] + list(range(2 * n, 2 * n + ne)), int)
        self._su = [float(plan.first_sign[i] * prob.u_max[i]) for i in range(plan.n)]  # first-arc torques
        if self._plain:
            self._sizes = np.asarray(plan.sizes, dtype=np.int32)
            self._su_arr = np.asarray(self._su, float)
        self._batch = self._plain and prob.shooter.has_plain_batch
        self._last: tuple[bytes, PhaseRollout] | None = None  # the last rollout shot (plans with locked arcs)
        self._lbatch = False
        # mixed and acceleration arcs: the plan objects' path (StructureProblem.rollout), no batch
        self._mixed = plan.has_mixed or plan.has_accel
        if not self._plain and not self._mixed:
            self._layout_locked(prob, plan)
            self._lbatch = prob.shooter.has_locked_batch
            if self._lbatch:
                self._c_layout(prob, plan)

    def _layout_locked(self, prob: StructureProblem, plan: BangBangPlan) -> None:
        """The index bookkeeping of a plan with locked arcs, from its structure alone (the arithmetic
        of :meth:`BangBangPlan.phases_masked`, :meth:`~BangBangPlan.cruise_arcs` and
        :meth:`~BangBangPlan.locked_arcs` on the instants, for :meth:`_locked_values`)."""
        # per joint: None (plain switches) or (flip instants, locks): indices into its sorted instants,
        # -1 standing for t_f (a hold's end; a hold's flip)
        self._joint_layout: list[tuple[list[int], list[tuple[int, int]]] | None] = []
        self._entries: list[tuple[int, int]] = []  # cruise arcs (c/k), rests (r): (joint, index of the entry in its instants)
        self._entry_target: list[float] = []  # their entry speeds: v_max (cruise arcs), 0 (rests)
        self._locks: list[tuple[int, int, int]] = []  # locked arcs: (joint, start index, end index or -1)
        self._levels: list[tuple[int, int, int, int]] = []  # level arcs: (joint, start, level and end index)
        for i, ev in enumerate(plan.events):
            if not any(k in ev.lower() for k in "cklmrhv"):
                self._joint_layout.append(None)
                continue
            flips, locks, k = [], [], 0
            for kind in ev:
                low = kind.lower()
                if kind == "s":
                    flips.append(k)
                    k += 1
                elif kind == "h":
                    flips.append(-1)
                    locks.append((k, -1))
                    self._locks.append((i, k, -1))
                    k += 1
                elif low == "v":  # (glued: its start is the previous event's end)
                    ia = k if kind == "v" else k - 1
                    self._levels.append((i, ia, ia + 1, ia + 2))
                    k = ia + 3
                else:
                    ia = k if kind == low else k - 1  # (glued: its start is the previous event's end)
                    if low not in "kmr":
                        flips.append(ia + 1)
                    locks.append((ia, ia + 1))
                    self._locks.append((i, ia, ia + 1))
                    if low in "ckr":
                        self._entries.append((i, ia))
                        self._entry_target.append(float(prob.v_max[i]) if low in "ck" else 0.0)
                    k = ia + 2
            self._joint_layout.append((flips, locks))

    def _c_layout(self, prob: StructureProblem, plan: BangBangPlan) -> None:
        """The layout of :meth:`_layout_locked` as the arrays of :meth:`Shooter.locked_batch`."""
        i32 = functools.partial(np.asarray, dtype=np.int32)
        flips, locks, fo, lo = [], [], [0], [0]
        for lay in self._joint_layout:
            if lay is not None:
                flips += lay[0]
                locks += [k for pair in lay[1] for k in pair]
            fo.append(len(flips))
            lo.append(len(locks) // 2)
        self._clay = LockedLayout(i32([lay is None for lay in self._joint_layout]), i32(fo), i32(flips), i32(lo),
                                  i32(locks), i32([k for e in self._entries for k in e]),
                                  i32([k for t in self._locks for k in t]), i32([k for t in self._levels for k in t]))
        self._csizes = i32(plan.sizes)
        self._csu = np.asarray(self._su, float)
        self._entry_vmax = np.array(self._entry_target, float)
        self._lock_umax = np.array([prob.u_max[i] for i, _a, _b in self._locks], float)

    def _locked_batch(self, zs: list[np.ndarray], base: PhaseRollout | None,
                      keep: bool = False) -> tuple[list[tuple[np.ndarray, np.ndarray] | None], PhaseRollout | None]:
        """:meth:`_locked_values` of several points in one call into C (:meth:`Shooter.locked_batch`;
        the same values to the bit), and with ``keep`` the rollout of ``zs[0]``."""
        prob = self.prob
        n = len(self._su)
        status, xend, vent, vabs, qmax, qmin, tmax, kept = prob.shooter.locked_batch(
            np.array(zs, float), self._csizes, self._csu, self._clay, self._x0, base, keep)
        half = 0.5 * prob.t_scale
        # every point's values at once (element by element the arithmetic of one point), rows kept
        B, ne = len(status), len(self._entries)
        g_all = np.empty((B, 2 * n + ne))
        np.subtract(xend[:, :n], prob.qf, out=g_all[:, :n])
        np.multiply(xend[:, n:], half, out=g_all[:, n:2 * n])
        if ne:
            g_all[:, 2 * n:] = (vent - np.sign(vent) * self._entry_vmax) * half
        if self._rows is not None:
            g_all = g_all[:, self._rows]
        parts = prob.extrema_margins(vabs, qmax, qmin)
        if prob.locked_torque:
            parts.append(1.0 - prob.torque_backoff - tmax / self._lock_umax)
        p_all = (parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)) if parts else np.zeros((B, 0))
        g_all.flags.writeable = False  # (the cached values share these rows)
        p_all.flags.writeable = False
        if not status.any():
            return list(zip(g_all, p_all)), kept
        out: list[tuple[np.ndarray, np.ndarray] | None] = []
        for b, z in enumerate(zs):
            if status[b] == 2:  # not decidable in C: the reference path
                val, r = self._locked_values(z, base)
                out.append(val)
                if b == 0 and keep:
                    kept = r if val is not None else None
                continue
            out.append((g_all[b], p_all[b]) if status[b] == 0 else None)
        return out, kept

    def _locked_values(self, z: np.ndarray, base: PhaseRollout | None) -> tuple[tuple[np.ndarray, np.ndarray] | None,
                                                                              PhaseRollout | None]:
        """``(values, rollout)`` at ``z`` of a plan with locked arcs, without building the plan object:
        the same arithmetic as ``prob.rollout(plan.with_vector(z), base)`` followed by
        :meth:`StructureProblem.terminal` and :meth:`StructureProblem.path` (same values to the bit;
        values None when the rollout fails)."""
        prob = self.prob
        n = len(self._su)
        if self._mixed:
            plan = self.plan.with_vector(z)
            r = prob.rollout(plan)
            if not r.ok:
                return None, r
            g = prob.terminal(r, plan)
            if self._rows is not None:
                g = g[self._rows]
            return (g, prob.path(r, plan)), r
        segs = [np.sort(np.asarray(z[a:b], float)) for a, b in self._slices]
        tf = float(z[-1])
        bounds = np.unique(np.clip(np.concatenate(segs + [[0.0, tf]]), 0.0, tf))
        mids = 0.5 * (bounds[:-1] + bounds[1:])
        tau = np.empty((len(mids), n))
        w = np.ones((len(mids), n))
        for i, lay in enumerate(self._joint_layout):
            sw = segs[i]
            if lay is None:
                cnt = np.searchsorted(sw, mids) if len(sw) else np.zeros(len(mids), int)
                tau[:, i] = self._su[i] * (1.0 - 2.0 * (cnt % 2))
                continue
            flips, locks = lay
            if flips:
                fl = np.asarray([tf if j < 0 else float(sw[j]) for j in flips])
                cnt = np.searchsorted(fl, mids)
            else:
                cnt = np.zeros(len(mids), int)
            tau[:, i] = self._su[i] * (1.0 - 2.0 * (cnt % 2))
            for ja, jb in locks:
                a = float(sw[ja])
                b = np.inf if jb < 0 else float(sw[jb])
                w[(mids > a) & (mids < b), i] = 0.0
        for i, ja, jm, jb in self._levels:  # (the arithmetic of BangBangPlan.level_arcs)
            a, m, b = float(segs[i][ja]), float(segs[i][jm]), float(segs[i][jb])
            level = float(np.clip(2.0 * (m - a) / (b - a) - 1.0, -1.0, 1.0)) if b > a else 0.0
            tau[(mids > a) & (mids < b), i] = level * prob.u_max[i]
        r = prob.shooter.rollout(self._x0, bounds, tau, w, base)
        if not r.ok:
            return None, r
        x = r.end_state
        out = [x[:n] - prob.qf, x[n:] * (0.5 * prob.t_scale)]
        if self._entries:
            vs = [r.x[r.step_at(float(segs[i][k])), n + i] for i, k in self._entries]
            out.append(np.array([(v - np.sign(v) * vt) * (0.5 * prob.t_scale) for v, vt in zip(vs, self._entry_target)]))
        g = np.concatenate(out)
        if self._rows is not None:
            g = g[self._rows]
        parts = prob.state_margins(r.x)
        if prob.locked_torque:
            arcs = [(i, float(segs[i][ja]), tf if jb < 0 else float(segs[i][jb])) for i, ja, jb in self._locks]
            parts.append(1.0 - prob.torque_backoff - prob.locked_torque_ratios(r, arcs))
        return (g, np.concatenate(parts) if parts else np.zeros(0)), r

    def values(self, z: np.ndarray, base=None) -> tuple[np.ndarray, np.ndarray]:
        """``(terminal equations, path margins)`` at ``z`` (failure values when the rollout fails);
        ``base``: a rollout of the same structure whose unchanged leading phases are reused (plans
        with locked arcs; :meth:`Shooter.rollout`, same values to the bit)."""
        key = z.tobytes()
        val = self._cache.get(key)
        if val is None:
            finite = bool(np.all(np.isfinite(z)))
            if finite and self._plain:
                self.n_rollouts += 1
                val = self._plain_batch([z])[0] if self._batch else self._plain_values(z)
            elif finite:
                self.n_rollouts += 1
                if self._lbatch:
                    vals, r = self._locked_batch([z], base, keep=True)
                    val = vals[0]
                else:
                    val, r = self._locked_values(z, base)
                if val is not None and r is not None:
                    self._last = (key, r)
            if val is None:
                val = self._failure()
            self._cache[key] = val
        return val

    def base_rollout(self, z: np.ndarray):
        """The rollout at ``z`` of a plan with locked arcs, for :meth:`values`' ``base`` (None for plain plans)."""
        if self._plain or not bool(np.all(np.isfinite(z))):
            return None
        key = z.tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        r = self._locked_batch([z], None, keep=True)[1] if self._lbatch else self._locked_values(z, None)[1]
        self._last = (key, r)
        return r

    def _failure(self) -> tuple[np.ndarray, np.ndarray]:
        ng = 2 * len(self.prob.q0) + len(self.plan.entry_arcs()) if self._rows is None else len(self._rows)
        return (np.full(ng, 1e3), np.full(self._path_size(), -1e3))

    def prefetch(self, zs: list[np.ndarray] | np.ndarray, base_z: np.ndarray | None = None,
                 keys: list[bytes] | None = None) -> None:
        """Shoot the points of ``zs`` not yet cached in one batch with the compiled driver (plans with
        locked arcs: from the rollout at ``base_z``, a Jacobian's base point; without the driver
        nothing: :meth:`values` shoots them one by one). ``keys``: the points' ``tobytes()``, if known."""
        if not ((self._plain and self._batch) or self._lbatch):
            return
        todo, seen = [], set()
        keys = keys if keys is not None else [z.tobytes() for z in zs]
        if isinstance(zs, np.ndarray) and math.isfinite(float(zs.sum())):
            finite = [True] * len(keys)  # (a finite sum: every entry finite)
        else:
            finite = [bool(np.isfinite(z).all()) for z in zs]
        for z, key, fin in zip(zs, keys, finite):
            if fin and key not in self._cache and key not in seen:
                seen.add(key)
                todo.append(z)
        if not todo:
            return
        self.n_rollouts += len(todo)
        if self._lbatch:
            base = self.base_rollout(base_z) if base_z is not None else None
            vals = self._locked_batch(todo, base if base is not None and base.ok else None)[0]
        else:
            vals = self._plain_batch(todo)
        for z, val in zip(todo, vals):
            self._cache[z.tobytes()] = val if val is not None else self._failure()

    def _plain_arrays(self, zs: list[np.ndarray] | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                       np.ndarray]:
        """``(status, end states, terminal equations, path margins)`` of several plain points in one call
        into C (:meth:`Shooter.plain_batch`), one row per point (read-only: the cached values share them)."""
        prob = self.prob
        n = len(self._su)
        status, xend, vabs, qmax, qmin = prob.shooter.plain_batch(np.asarray(zs, float), self._sizes, self._su_arr,
                                                                  self._x0)
        # every point's values at once (element by element the arithmetic of one point), rows kept
        g_all = np.empty((len(status), 2 * n))
        np.subtract(xend[:, :n], prob.qf, out=g_all[:, :n])
        np.multiply(xend[:, n:], 0.5 * prob.t_scale, out=g_all[:, n:])
        parts = prob.extrema_margins(vabs, qmax, qmin)
        p_all = (parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)) if parts else np.zeros((len(status), 0))
        g_all.flags.writeable = False  # (the cached values share these rows)
        p_all.flags.writeable = False
        return status, xend, g_all, p_all

    def _fd_fresh(self, points: np.ndarray, keys: list[bytes], g0: np.ndarray, p0: np.ndarray, d: np.ndarray,
                  Jg: np.ndarray, Jp: np.ndarray, free: np.ndarray) -> bool:
        """:meth:`jac`'s forward-difference columns of a plain plan from one batch, where none of ``points``
        is cached and every shot succeeds: what :meth:`prefetch` and the reads from the cache give, without
        their per-point lists (the same values to the bit, cached as there); False, with nothing done, otherwise."""
        cache = self._cache
        if any(k in cache for k in keys):
            return False
        status, xend, g_all, p_all = self._plain_arrays(points)
        if status.any() or not math.isfinite(float(xend.sum())):
            return False  # (prefetch shoots them again and sorts out the failures)
        self.n_rollouts += len(keys)
        for k, gr, pr in zip(keys, g_all, p_all):
            cache[k] = (gr, pr)
        Jg[:, free] = (g_all - g0).T / d
        Jp[:, free] = (p_all - p0).T / d
        return True

    def _plain_batch(self, zs: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """:meth:`_plain_values` of several points in one call into C (:meth:`Shooter.plain_batch`)."""
        status, xend, g_all, p_all = self._plain_arrays(zs)
        if not status.any() and math.isfinite(float(xend.sum())):  # (a finite sum: every end state finite)
            return list(zip(g_all, p_all))
        ok = (status == 0) & np.isfinite(xend).all(axis=1)
        return [(g_all[b], p_all[b]) if ok[b] else (self._plain_values(zs[b]) if status[b] == 2 else None)
                for b in range(len(status))]

    def _plain_values(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`values` of a plan with plain switches (None when the rollout fails)."""
        prob, sh = self.prob, self.prob.shooter
        n = len(self._su)
        segs = [np.sort(np.asarray(z[a:b], float)) for a, b in self._slices]
        tf = float(z[-1])
        bounds = np.unique(np.clip(np.concatenate(segs + [[0.0, tf]]), 0.0, tf))
        dur = np.ascontiguousarray(np.maximum(np.diff(bounds), 0.0))
        if not (np.all(np.isfinite(dur)) and dur.sum() <= 1e4 * sh.h):  # a runaway iterate: no rollout
            return None
        mids = 0.5 * (bounds[:-1] + bounds[1:])
        tau = np.empty((len(mids), n))
        for i, sw in enumerate(segs):
            cnt = np.searchsorted(sw, mids) if len(sw) else np.zeros(len(mids), int)
            tau[:, i] = self._su[i] * (1.0 - 2.0 * (cnt % 2))
        xs, _taus, _ts, ok = sh.shoot(self._x0, dur, tau, np.ones_like(tau), np.ascontiguousarray(sh.steps(dur)))
        x = xs[-1]
        if not (ok and bool(np.isfinite(x).all())):
            return None
        g = np.concatenate([x[:n] - prob.qf, x[n:] * (0.5 * prob.t_scale)])
        out = prob.state_margins(xs)
        return g, (np.concatenate(out) if out else np.zeros(0))

    def _path_size(self) -> int:
        pr = self.prob
        vm = np.isfinite(pr.v_max) if pr.v_active is None else pr.v_active
        return int(np.sum(vm) + np.isfinite(pr.q_upper).sum() + np.isfinite(pr.q_lower).sum()
                   + (len(self.plan.torque_arcs()) if pr.locked_torque else 0))

    def _fd_layout(self, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For :meth:`jac` on ``m`` unknowns: the free columns (pinned instants excepted), their row
        numbers (``arange``), per unknown
        the index in ``append(z, 0)`` of its lower and upper neighbour (``m``: the 0 before a joint's
        first instant; ``m - 1``: t_f after its last), and the indices of every joint's last instant."""
        lay = self._fd
        if lay is None or lay[0] != m:
            sizes = [int(s) for s in self.plan.sizes]
            lo_i, hi_i, last = np.full(m, m), np.full(m, m - 1), []
            k = 0
            for size in sizes:
                for j in range(size):
                    if j > 0:
                        lo_i[k + j] = k + j - 1
                    if j < size - 1:
                        hi_i[k + j] = k + j + 1
                k += size
                if size:
                    last.append(k - 1)
            free = np.setdiff1d(np.arange(m), np.union1d(self.pinned, self.hold))
            lay = self._fd = (m, free, np.arange(free.size), lo_i, hi_i, np.array(last, int))
        return lay[1:]

    def jac(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = z.tobytes()
        if key != self._jkey:
            g0, p0 = self.values(z)
            m = z.size
            Jg = np.zeros((g0.size, m))
            Jp = np.zeros((p0.size, m))
            free, rows, lo_i, hi_i, last = self._fd_layout(m)
            # the neighbours of each instant in its joint's sequence (0 before the first, t_f after the last;
            # t_f's: the latest last instant, or 0), for a one-sided step that keeps the order
            zz = np.empty(m + 1)
            zz[:m] = z
            zz[m] = 0.0
            lo, hi = zz[lo_i], zz[hi_i]
            lo[-1] = max(z[last].tolist() + [0.0])
            hi[-1] = np.inf
            zf = z[free]
            d = np.where((zf + self.delta > hi[free]) & (zf - self.delta >= lo[free]), -self.delta, self.delta)
            points = np.empty((free.size, m))
            points[:] = z
            points[rows, free] = zf + d
            keys = [zp.tobytes() for zp in points]
            if self._plain and self._batch and free.size and self._fd_fresh(points, keys, g0, p0, d, Jg, Jp, free):
                self.values(z)
                self._jkey, self._jac = key, (Jg, Jp)
                return self._jac
            self.prefetch(points, base_z=z, keys=keys)  # the m shots in one batch (from z's rollout with locked arcs)
            base = self.base_rollout(z)
            if free.size:
                cache = self._cache
                vals = [cache.get(k) or self.values(zp, base) for k, zp in zip(keys, points)]
                Jg[:, free] = (np.array([v[0] for v in vals]) - g0).T / d
                Jp[:, free] = (np.array([v[1] for v in vals]) - p0).T / d
            self.values(z)
            self._jkey, self._jac = key, (Jg, Jp)
        return self._jac


def solve_structure(prob: StructureProblem, plan: BangBangPlan, *, tol: float = 1e-9, max_iterations: int = 60,
                    polish: int = 8, restore_first: float = 0.0, restore_at_tf: bool = False,
                    rescue: bool = False, ftol: float = 1e-13,
                    give_up: tuple[int, float] | None = None, stall: bool = True) -> NlpOutcome:
    """Minimize t_f on the structure of ``plan``, starting from its instants (see module docstring);
    ``restore_first > 0``: when the seed misses the terminal equations by more, Levenberg–Marquardt on
    them (t_f free, or at the seed's t_f with ``restore_at_tf``) before SLSQP. ``rescue``: when the
    answer is infeasible, SLSQP's iterates nearest to feasible (by t_f, terminal residual below 1e-2,
    path margins above −1e-3; two) are restored by Levenberg–Marquardt at their t_f (or 0.2 %
    longer) and the first one that is feasible is the answer (SLSQP wanders on plans whose locked
    torques jump when another joint's switch crosses a lock's end). ``ftol``: SLSQP's stopping
    tolerance on t_f, s. ``give_up = (k, r)``: SLSQP stops when its iterate ``k`` (or any later one)
    misses the terminal equations by more than ``r`` (a refinement that is not getting anywhere).
    ``stall``: SLSQP also stops when its last ``STALL_STEPS`` steps each moved no instant by more than
    ``STALL_STEP``·t_s while the iterate misses the terminal equations by more than ``STALL_RESIDUAL``
    (beyond the reach of the polish and the rescue below; its line search failing in turn there: on
    Panda-7 move 2 of the benchmark it sat there for 23 iterations, 0.25 s, before its "positive
    directional derivative" exit); the outcome is then that of the stalled iterate, as at that exit."""
    ev = _Evaluator(prob, plan)
    z0 = plan.to_vector()
    if restore_first and np.max(np.abs(ev.values(z0)[0])) > restore_first:
        # far from the terminal conditions (a crude seed): first restore them, then minimize
        z0 = _feasibility(ev, z0, plan, tol, iterations=40, free_tf=not restore_at_tf)
    iterates: list[np.ndarray] = [z0.copy()]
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
    for j in ev.pinned:
        bounds[j] = (0.0, 0.0)

    step_tol = STALL_STEP * prob.t_scale
    still = [0]  # the consecutive steps below step_tol

    def callback(zk):
        iterates.append(np.array(zk, float))
        if give_up and len(iterates) > give_up[0] and np.max(np.abs(ev.values(iterates[-1])[0])) > give_up[1]:
            raise _GiveUp  # not StopIteration: SciPy before 1.16 does not catch that in SLSQP's callback
        if stall:
            still[0] = still[0] + 1 if np.max(np.abs(iterates[-1] - iterates[-2])) <= step_tol else 0
            if still[0] >= STALL_STEPS and np.max(np.abs(ev.values(iterates[-1])[0])) > STALL_RESIDUAL:
                raise _Stalled

    gave_up = False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            res = minimize(lambda z: z[-1], z0, jac=lambda z: grad, method="SLSQP", constraints=cons, bounds=bounds,
                           options={"maxiter": int(max_iterations), "ftol": float(ftol)},
                           callback=callback if (rescue or give_up or stall) else None)
            z, message = np.asarray(res.x, float), str(res.message)
        except _GiveUp:
            gave_up, z = True, iterates[-1].copy()
        except _Stalled:
            z = iterates[-1].copy()
            message = (f"stalled at iteration {len(iterates) - 1} ({STALL_STEPS} steps below {step_tol:.1e}, "
                       "infeasible)")
    if not np.all(np.isfinite(z)):
        z = z0
    if gave_up:
        return NlpOutcome(plan.with_vector(z), False, *_measures(*ev.values(z)), ev.n_rollouts,
                          f"given up at iteration {len(iterates) - 1} (terminal residual above {give_up[1]:g})")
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
    resid, margin = _measures(*ev.values(z))
    feasible = resid <= tol and margin >= -1e-9
    if rescue and not feasible:
        zr, near = _rescue(ev, iterates + [z], plan, tol)
        if zr is not None or (near is not None and not resid <= tol):
            z = zr if zr is not None else near
            resid, margin = _measures(*ev.values(z))
            feasible = zr is not None
            message += ("; an iterate restored to feasibility" if feasible else
                        "; an iterate restored to the terminal equations, just outside a limit")
    return NlpOutcome(plan.with_vector(z), feasible, resid, margin, ev.n_rollouts, message)


class _GiveUp(Exception):
    """Raised by :func:`solve_structure`'s SLSQP callback to stop a refinement that is not getting anywhere."""


class _Stalled(Exception):
    """Raised by :func:`solve_structure`'s SLSQP callback at an infeasible iterate it no longer moves."""


def restore_terminal(prob: StructureProblem, plan: BangBangPlan, *, tol: float = 1e-9,
                     iterations: int = 30, secant: bool = True, free_tf: bool = False,
                     hold: np.ndarray | None = None) -> NlpOutcome:
    """``plan`` with its instants moved by Levenberg–Marquardt toward the terminal equations, t_f
    kept (no minimization; ``free_tf``: t_f one more unknown of the minimum-norm steps): a seed restored
    before :func:`solve_structure`. ``feasible`` as there. ``secant``: Broyden's update between
    forward-difference Jacobians (False: a forward-difference Jacobian at every iterate; see
    :func:`_feasibility`). ``hold``: indices of unknowns kept as they are (e.g. the instants of acceleration
    arcs whose boundaries coincide across joints, :meth:`BangBangPlan.accel_indices`; no finite differences
    are taken for them)."""
    ev = _Evaluator(prob, plan, hold)
    z = _feasibility(ev, plan.to_vector(), plan, tol, iterations=iterations, secant=secant, free_tf=free_tf,
                     hold=ev.hold)
    resid, margin = _measures(*ev.values(z))
    return NlpOutcome(plan.with_vector(z), resid <= tol and margin >= -1e-9, resid, margin, ev.n_rollouts,
                      "terminal equations restored" if resid <= tol else "terminal equations not restored")


def descend_tf(prob: StructureProblem, plan: BangBangPlan, *, tol: float = 1e-9, first_step: float = 1e-2,
               min_step: float = 2e-4, max_restores: int = 40, iterations: int = 15) -> NlpOutcome:
    """t_f lowered by continuation from a feasible ``plan``: its instants scaled by ``(t_f − δ)/t_f``,
    the terminal equations restored at the new t_f by Levenberg–Marquardt (as :func:`restore_terminal`),
    the step kept when the restored plan is feasible (terminal residual ``≤ tol``, every path margin
    ``≥ −tol``, as :func:`solve_structure`'s; δ then grows 1.5x) and halved when not, from
    ``δ = first_step·t_f`` until ``δ < min_step·t_f`` or ``max_restores`` restorations. For the
    structures on which SLSQP stalls (coasts whose locked torques jump when another joint's switch
    crosses a coast's end: it stops at the iteration limit, at a plan whose path constraints are all
    inactive): every iterate is feasible, so the answer is never worse than ``plan``. ``feasible`` is True (the last feasible plan) unless
    ``plan`` itself is not."""
    ev = _Evaluator(prob, plan)
    z = plan.to_vector()
    resid, margin = _measures(*ev.values(z))
    if not (resid <= tol and margin >= -tol):
        return NlpOutcome(plan, False, resid, margin, ev.n_rollouts, "t_f descent: the start is not feasible")
    step, kept = first_step * z[-1], 0
    for _ in range(int(max_restores)):
        if step < min_step * z[-1]:
            break
        zt = _feasibility(ev, z * ((z[-1] - step) / z[-1]), plan, tol, iterations=iterations)
        rt, mt = _measures(*ev.values(zt))
        if rt <= tol and mt >= -tol and zt[-1] < z[-1]:
            z, resid, margin, kept = zt, rt, mt, kept + 1
            step *= 1.5
        else:
            step *= 0.5
    return NlpOutcome(plan.with_vector(z), True, resid, margin, ev.n_rollouts,
                      f"t_f descent by restoration: {kept} steps kept, t_f {plan.tf:.9g} -> {z[-1]:.9g} s")


def _measures(g: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """``(max |terminal equation|, min path margin)`` of evaluated values (margin inf without limits)."""
    return float(np.max(np.abs(g))), (float(np.min(p)) if p.size else float("inf"))


def _rescue(ev: _Evaluator, iterates: list[np.ndarray], plan: BangBangPlan, tol: float,
            max_tries: int = 2) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The first of the iterates nearest to feasible (sorted by t_f) that Levenberg–Marquardt on the
    terminal equations at its t_f, or 0.2 % longer, makes feasible (see :func:`solve_structure`'s
    ``rescue``; None when none does), and the first restored one that stays just outside a path
    limit (margin above −1e-3; None when none)."""
    cands = []
    for z in iterates:
        if not np.all(np.isfinite(z)):
            continue
        g, p = ev.values(z)
        if np.max(np.abs(g)) < 1e-2 and (not p.size or np.min(p) > -1e-3):
            cands.append(z)
    cands.sort(key=lambda z: float(z[-1]))
    seen: list[float] = []
    near = None
    for z in cands:
        if len(seen) >= max_tries:
            break
        if any(abs(z[-1] - t) <= 1e-9 * z[-1] for t in seen):
            continue
        seen.append(float(z[-1]))
        for slack in (0.0, 2e-3):
            zt = z.copy()
            zt[-1] = z[-1] * (1.0 + slack)
            zt = _feasibility(ev, _project(zt, plan), plan, tol, iterations=12)
            g, p = ev.values(zt)
            if np.max(np.abs(g)) <= tol and (not p.size or np.min(p) >= -1e-9):
                return zt, None
            if near is None and np.max(np.abs(g)) <= tol and (not p.size or np.min(p) > -1e-3):
                near = zt
    return None, near


def _feasibility(ev: _Evaluator, z: np.ndarray, plan: BangBangPlan, tol: float, iterations: int = 25,
                 free_tf: bool = False, secant: bool = True, hold: np.ndarray | None = None) -> np.ndarray:
    """Levenberg–Marquardt on the terminal equations over the switches, t_f frozen unless ``free_tf``
    (minimum-norm steps of at most t_f/4, the order kept by :func:`_project`), at most ``iterations`` steps
    (:func:`~ocp.near_min_time.secant.secant_lm`).

    The Jacobian is the forward-difference one of :meth:`_Evaluator.jac` (m + 1 shots) at the first
    iterate and after a step that a secant Jacobian failed to make (``secant=False``: at every
    iterate); after every other step it gets Broyden's rank-one update, for no shot beyond the step's
    own. The iteration also stops when the residual norm has not halved over the last
    :data:`~ocp.near_min_time.secant.LM_STALL` steps (a local minimum of the residual: the structure does
    not meet the terminal equations from there). ``hold``: indices of ``z`` kept."""
    cols: slice | np.ndarray = slice(None) if free_tf else slice(0, z.size - 1)
    if hold is not None and len(hold):
        cols = np.setdiff1d(np.arange(z.size if free_tf else z.size - 1), np.asarray(hold, int))
    return secant_lm(lambda zz: ev.values(zz)[0], lambda zz: ev.jac(zz)[0], z, tol, iterations,
                     cols=cols, project=lambda zz: _project(zz, plan),
                     max_step=lambda zz: 0.25 * zz[-1], secant=secant)


def _project(z: np.ndarray, plan: BangBangPlan) -> np.ndarray:
    """Clip into the order box: t_f > 0, switches sorted within [0, t_f]."""
    z = z.copy()
    z[-1] = max(z[-1], 1e-9)
    k = 0
    for size in plan.sizes:
        z[k:k + size] = np.sort(np.clip(z[k:k + size], 0.0, z[-1]))
        k += size
    return z
