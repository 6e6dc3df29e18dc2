"""Near-minimum-time planner: bang-bang torques with few switches, EMTC quality at ZNW cost.

:func:`solve_multi` plans a rest-to-rest motion in which every joint is saturated all the time
(``τ_i = ±τ_max,i``) and switches a few times, all joints arriving together at t_f
(:class:`~ocp.near_min_time.plan.BangBangPlan`). No costate guess and no direct transcription:

1. **Seed** from the ZNW solution (:func:`znw_pin.solve_znw`, fast engine; its switch data is used
   even when its status is a limit violation): t_f⁰ = ZNW t_f (or the decoupled double-integrator
   estimate without one) and, per joint, the three-arc pattern ``(−s, s, −s)`` of a double
   integrator that reaches its target exactly at t_f⁰ (``s`` the direction of motion): a first arc
   "away" of ``a = (t_f⁰² − t_i²)/(4 t_f⁰)`` (t_i: the joint's own ZNW arrival time; 0 for the slowest
   joint), then the ZNW switch fraction; or ``(s, −s, s)`` (overshoot and return). Joints that do
   not move get switches at ``t_f⁰/4, 3t_f⁰/4``; after every other stage, the ZNW structures with
   them **at rest** all along (held from t = 0, as ZNW holds them; ``seed_plans(which="at_rest")``)
   are solved as further candidates. Several first-sign combinations are solved
   (:func:`seed_plans`), at t_f⁰ and at the shorter horizons :data:`SEED_HORIZONS` (above the
   velocity bound; on the arms with every combination among the seeds, all but the one in which
   every joint overshoots first, :data:`SCREEN_ALL_OVERSHOOT`); when none is feasible, again with a
   1.3× longer horizon and every combination. Further seeds:
   the ZNW structure itself (one switch, arrive, **hold** at the target with the holding torque;
   on the arms with every combination among the seeds only where a velocity limit is active,
   :data:`SCREEN_ZNW_HOLD`), and, where a velocity limit
   binds, **cruise arcs** (the joint locked at ±v_max, its torque from the dynamics): joints
   whose double integrator would exceed v_max get two velocity-limited rest-to-rest legs
   (away/forward or forward/back) that take t_f⁰, and a velocity-limited ZNW structure (one
   gravity-aware leg per joint, then hold). Crude seeds with locked arcs first restore the
   terminal conditions by Levenberg–Marquardt (t_f free). Last, where ZNW is verified and faster
   than the best plan, ZNW's own motion (:func:`znw_structure`: its cruise arcs on the velocity limits
   included) is restored on the planner's rollouts and kept as one more candidate, so that the answer
   is not slower than a verified ZNW (where the two engines agree: to 1e-10 on Panda-7 move 4).
2. **NLP on a structure** (:func:`~ocp.near_min_time.nlp.solve_structure`): SLSQP over the switching
   instants and t_f, minimize t_f subject to rest at the target, the switch order, velocity and
   position limits, on the compiled fixed-step DOP853 rollout (:mod:`~ocp.near_min_time.shooting`).
   Arcs that collapse are removed (:meth:`BangBangPlan.cleaned`). A cruise arc adds its entry
   equation (|v| = v_max) and its torque bound on the step grid and at every phase start.
   **Cruise rules**: where the motion touches a velocity limit outside a cruise arc, the joint's
   nearest switch is widened into a cruise arc (kept when t_f drops); with no feasible seed, the
   motion without velocity limits gets cruise arcs where it exceeds them (continuation); a cruise
   arc whose holding torque exceeds the bound is split around the excess (a saturated arc with the
   sign of the excess between two cruise arcs, found on the problem without that bound); a cruise arc
   whose joint passes its limit before the entry (the speed overshoots, then falls back to the limit at
   the entry) is entered where the joint first reaches the limit and restored (:func:`_enter_earlier`:
   on a near plan of the ramp stage and on every near answer before the limits are tightened).
   **Position holds**: where a plan that meets the terminal equations faster than the best passes a
   position limit, the joint gets a rest (``"r"``: locked at zero speed) at its extreme position
   (:func:`_position_holds`: it waits at the limit while the others go on; the position limit is a
   state constraint of order two, entered at rest), solved, and solved again with the limits tightened
   by twice the miss when it ends a hair outside them.
3. **Structure rule**: the switching functions ``S_i = (M⁻¹λ_v)_i`` of the current solution, with
   costates by backward integration on Pinocchio's ABA derivatives and ``λ(t_f)`` fitted to the
   minimum principle (:func:`ocp.pontryagin.check_pontryagin`). Where ``τ_i·S_i > 0`` (the sign the
   minimum principle forbids) on an interval, an arc of the opposite sign is inserted at the worst
   instant and the NLP re-solved; the new structure is kept when t_f decreases. Repeated until no
   joint violates the sign condition (or ``max_structure_updates``). Not applied while a velocity or
   position limit is active (the unconstrained minimum principle does not hold there; the answer's reported
   check is then that of the state-constrained problem where its only locked arcs are cruise arcs,
   :func:`cruise_switching_functions`).
**Coast structure** (velocity limits binding; tried first. On arms with more first-sign combinations
than seeds, UR5-6 and Panda-7, where the stages above cost seconds and their cruise and hold arcs need
1.5-4x a wrist's bound while a big joint bangs, its answer stands alone; on smaller arms first on
moves the limits shape, ZNW's t_f within :data:`COAST_EARLY` of the velocity bound, alone only when
its answer is within :data:`COAST_ALONE` of it, else stages 1-3 run as without it and the better
answer is kept; on the other moves of smaller arms it is the last resort, and so it is, with coasts
at any speed, where no velocity limit is active and no bang-bang structure is feasible): every joint
accelerates, **coasts** (locked below its limit at the speed it reached, no entry equation) and brakes
into t_f, nobody holds (:func:`coast_seed`; per joint the acceleration of its effective inertia with
the joints that reach their coast speed sooner locked, :func:`_coast_accelerations`). Its terminal
equations are restored at 1.15x (else 1.4x, else 2x: :data:`COAST_SCALES`) the slowest joint's own time
by Levenberg–Marquardt; a coast whose locked torque exceeds the bound is driven there with the sign of
the excess (entered later, left earlier or split, :meth:`BangBangPlan.with_coast_split`) and restored
again; SLSQP then minimizes t_f (iterates restored to feasibility when it ends off it); where it stops with no limit
active, t_f is lowered further by restoration at shorter t_f (:func:`~ocp.near_min_time.nlp.descend_tf`;
the second random Panda move of ``benchmarks/near_min_time.py``: 1.575390 -> 1.461434 s); then once
more with a short arc of the opposite sign at both ends of every joint's motion (:func:`coast_ends`),
and, on the smaller arms, first with **coupling arcs** (:func:`coupling_arcs`): while the bottleneck joint ``b``
accelerates to its coast and brakes from it, every other joint takes the torque sign that speeds it up
through the inertial coupling, ``σ·sign((M⁻¹)_ib)`` (the minimum principle's sign with the costate of
b's velocity alone; on a UR5-3 move the elbow's acceleration from rest triples), its own motion moved
into the rest of the time; terminal equations restored, then SLSQP (the opposite end arcs then only
where they do not lower t_f).
Coasts at the limit are reported as cruise arcs.
**Ramp stage** (a velocity limit active; after the stages above, one more candidate, kept where it is
faster; :mod:`~ocp.near_min_time.ramps`): the bottleneck joint cruises on its limit between two ramps at
full torque, while every other joint rides its own limit during the ramps, leaves it on a bang transition,
coasts and returns to it; the coast speeds come from the ramps' end states (Levenberg–Marquardt on the
helpers' positions). Where a transition at full torque would need more than the bottleneck's bound to hold
it on its limit, the most coupled helper's transitions become **mixed arcs** (its torque the one that
keeps the bottleneck's at its bound: ``"x"`` events, glued to their neighbours,
:mod:`~ocp.near_min_time.mixed_step`). The plan is restored with t_f free from the ramp estimate; a
coast whose torque exceeds its bound is split as above; a plan left near feasible is finished by SLSQP.
On the UR5-3 moves where the lift is the bottleneck this is EMTC's own shape (the planner's other
structures end 1-4 % slower there).
**Level stage** (``levels``; where no answer so far is within :data:`LEVEL_TRIGGER` of the ramp estimate;
one more candidate, :func:`~ocp.near_min_time.ramps.level_stage`): the same ramps, the helpers' transitions
between them constant **interior** torques (level arcs ``"v"``, their levels NLP unknowns through a third
instant): the transfer solved by SLSQP on the planner's rollouts within every bound, the plan restored
with t_f free from the ramp estimate; a near plan gets its late entries and early exits moved
(:func:`_enter_earlier`, :func:`_late_exits`), then the tightening rounds, then SLSQP. On UR5-6 moves 4,
5 and 6 of the benchmark, where every full-torque transition needs more than a bound, it comes within
0.8 % of EMTC (the other stages 1.1-8 % above). For each set of ramps the stage first tries the
**kinematic transfer** (:mod:`~ocp.near_min_time.kinematic`): the helpers' motion between the ramps as
piecewise-constant accelerations solved within every torque, speed and position bound (RNEA), stated as
acceleration arcs (``"a"``: locked to a prescribed acceleration, the torque from the dynamics) and
restored with t_f free; the level transfers run after it on the ramps whose estimate is more than
:data:`KINEMATIC_ACCEPT` below its answer (on all where it gives none within the limits).
**Kinematic motion** (``kinematic``; a velocity limit active, :mod:`~ocp.near_min_time.kinematic_motion`):
the whole move as piecewise-linear joint speeds through knots on 8 pieces of free length, t_f minimized by
SLSQP within every torque (RNEA), speed and position bound, from the straight path's trapezoid, and stated as
a plan of acceleration arcs for every joint. On the arms with more first-sign combinations than seeds (UR5-6,
Panda-7) it runs before every stage above. No motion within the speed limits beats the velocity bound, so
where its t_f is within :data:`MOTION_ALONE` of it the answer is within that of the optimum: it is then the
answer and no other stage runs. Elsewhere it is one more candidate, weighed after the stages above (which run
as without it). On the smaller arms it runs after them, where their answer is more than
:data:`MOTION_TRIGGER` above the bound (their exact arcs come within 0.03 % of EMTC on 16 of the 20 UR5-3
moves of the benchmark). It is not a bang-bang structure: on the Panda-7's velocity-limited moves the optimum
has none (EMTC's own answers hold most joints on interior arcs all along), and there it comes within 0.76 % of
EMTC's verified t_f on all 12 benchmark moves (up to 0.57 % below it: EMTC's direct mesh is no finer).

4. **Verification** (never trusted from the planner's own integrator): the switching instants are
   re-simulated phase by phase with adaptive DOP853 (rtol 1e-11) on ``pinocchio.aba``
   (:func:`ocp.core.resimulation.integrate_phases`); the answer is ``solved`` only when it ends at
   rest at the target (:data:`ocp.emtc.VERIFY_POSITION_TOL`, :data:`ocp.emtc.VERIFY_VELOCITY_TOL`)
   within the velocity and position limits; phases with a locked joint are integrated on the
   locked dynamics from Pinocchio's CRBA and non-linear effects (:func:`locked_dynamics`; with a mixed
   arc, the mixed solve on them, :func:`~ocp.near_min_time.mixed_step.mixed_dynamics`), and the
   locked or mixed joint's torque is checked against its bound (``torque_limit_exceeded`` when above; never
   clipped). A plan whose re-simulation fails is re-solved on 4x finer steps, with the position
   limits, velocity limits and locked torques it exceeded backed off, else the next-best structure
   that verifies is returned.

Units: times s, positions rad or m, velocities rad/s or m/s, torques N·m or N.
The module logs to ``logging.getLogger("ocp.near_min_time")`` (silent unless configured).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from znw_pin import Arm, solve_znw
from znw_pin.compiled import reporting_compile_time
from znw_pin.mass_matrix import mass_matrix
from znw_pin.result import TerminalError

from ..core.refine import RefinedSolution
from ..core.resimulation import PhaseMotion, dop853_flow, integrate_phases, sample_dense
from ..invariants import velocity_bound
from ..verification import VERIFY_POSITION_EXCESS_TOL, VERIFY_POSITION_TOL, VERIFY_VELOCITY_TOL, velocity_limit
from ..exceptions import OcpError
from ..phase_simulation import aba_acceleration
from ..pontryagin import DEFAULT_TOLERANCES, PontryaginCheck, check_pontryagin
from ..pontryagin_boundary import check_boundary_arcs
from .kinematic import kinematic_stage
from .kinematic_motion import motion_answer
from .mixed_step import mixed_dynamics
from .nlp import NlpOutcome, StructureProblem, descend_tf, restore_terminal, solve_structure
from .plan import BangBangPlan
from .ramps import level_stage, ramp_sets, ramp_stage, ramps
from .result import MultiResult, MultiStatus
from .shooting import Shooter

__all__ = ["limit_violations", "solve_multi", "INTEGRATOR", "seed_plans", "znw_structure", "verify_plan",
           "switching_functions", "simulate_plan", "locked_dynamics", "cruise_torque_ratio"]

logger = logging.getLogger(__name__)

#: The independent re-simulation, as reported with terminal errors.
INTEGRATOR = "scipy DOP853 rtol=1e-11 on pinocchio.aba (phase by phase)"

#: The message of a re-simulated locked arc (cruise or hold) whose torque exceeds the bound.
TORQUE_MESSAGE = "a locked joint (cruise arc or hold) needs {:.6f} x its torque bound in the re-simulation (reported, not clipped)"

#: Arcs shorter than this fraction of t_f are removed.
COLLAPSE_FRACTION = 1e-7

#: Further horizons of the first-sign seeds, as fractions of t_f⁰ (ZNW's t_f), screened with the other
#: seeds. Measured on every other verified move of the 2R grid of reports/two_link (106 moves, starts
#: within ±π): within 1 % of EMTC on 83 with the seeds at t_f⁰ alone (and a reseed at the answer's t_f
#: or the decoupled time when below 0.7 t_f⁰), 97 with (0.6,), 102 with (0.75, 0.5); median planner
#: time 0.101, 0.113 and 0.135 s there, and on the 40 random 2R/RP moves of
#: ``benchmarks/near_min_time.py`` (0.6,) costs 20-40 % more planner time than t_f⁰ alone.
SEED_HORIZONS = (0.6,)

#: On arms whose first-sign seeds are every combination (``2**n <= max_seeds``: 2R, RP, UR5-3), the main
#: screening (at t_f⁰ and :data:`SEED_HORIZONS`) leaves out the combination in which every joint overshoots
#: first (False; the longer horizon of the globalisation keeps it), and, where no velocity limit is
#: active, the ZNW structure (:data:`SCREEN_ZNW_HOLD`). Measured on the 224 moves of the 2R grid of
#: reports/two_link and the 40 random 2R/RP moves of ``benchmarks/near_min_time.py``: without both, the
#: same t_f on 256 moves, lower on 8 (1.8-22 %: the screening then continues another seed), higher on
#: none; the planner's median time 16 % lower on the 2R moves and 13 % on the RP moves (paired runs). On
#: the 20 random UR5-3 moves of the benchmark the same t_f to 1e-12 with the URDF limits, and to 1e-9
#: torque only.
SCREEN_ALL_OVERSHOOT = False

#: See :data:`SCREEN_ALL_OVERSHOOT` (False: the ZNW structure, one switch, arrive, hold, is left out of the
#: main screening where no velocity limit is active; ZNW's own verified motion is still restored last).
SCREEN_ZNW_HOLD = False

#: Coupling arcs (:func:`coupling_arcs`) are minimized from their restored seed only when it misses no
#: path limit (the NLP's path margins) by more than this. On 9 of the 10 random UR5-6 moves of
#: ``benchmarks/near_min_time.py`` the restored seed missed by 0.6-31 (SLSQP from such seeds ended
#: infeasible after up to 0.5 s); on the UR5-3 moves where the arcs lowered t_f the restored seeds
#: were within every limit.
COUPLING_MARGIN = 1e-2

#: On arms where the coast structure is not first (``2**n <= max_seeds``) it is tried first all the same
#: on moves the velocity limits shape: ZNW's t_f (the seeds' horizon t_f⁰) within this fraction of the
#: velocity bound ``max_i |Δq_i|/v_max,i``; elsewhere it stays the last resort. Measured on the 20 random
#: UR5-3 moves of ``benchmarks/near_min_time.py`` with the coast structure first on all of them: t_f⁰ is
#: 1.2-3.1 % above the bound on the 13 where the coast answer was the planner's best or tied with it (or
#: none was found), and 5.6-32 % above it on the 7 where the bang-bang stages did better.
COAST_EARLY = 0.04

#: ... and the coast answer stands alone (the bang-bang stages are skipped) when its t_f is within this
#: fraction of the velocity bound; otherwise they run as without it and the better answer is kept. On
#: those 20 moves the coast answers of 12 are within 0.8-1.2 % of the bound and within 0.40 % of EMTC
#: (median 0.00 %); the others are 5.9-35 % above it (or none).
COAST_ALONE = 0.02

#: The level stage (``levels``) runs where the best answer before it is more than this fraction above the ramp
#: estimate t_a + T_c + t_d (:class:`~ocp.near_min_time.ramps.Ramps`).
LEVEL_TRIGGER = 5e-3
#: After a kinematic answer the level transfers run only on the sets of ramps whose estimate is more than this
#: fraction below it (SO-101 move 0 of ``--arms so101 --n 2``: the kinematic answer 0.243947 s, +4.1 % of EMTC, from
#: ramps 5 % above the fastest set's; the level transfer on that set, finished by SLSQP, 0.235301 s, +0.43 %).
KINEMATIC_ACCEPT = 5e-3
#: The kinematic motion (:mod:`~ocp.near_min_time.kinematic_motion`, run first where a velocity limit is active on
#: the arms with more first-sign combinations than ``max_seeds``) stands alone (every other stage skipped) where its t_f is within this fraction of the velocity bound: no motion is
#: faster than the bound, so the answer is then within this fraction of the optimum. Elsewhere it is one more
#: candidate, weighed after the other stages (which run as without it).
MOTION_ALONE = 5e-3
#: On the arms with at most ``max_seeds`` first-sign combinations (UR5-3, 2R, RP), where the other stages take
#: 0.05-0.8 s, the kinematic motion runs after them where their answer is more than this fraction above the velocity
#: bound. On the 20 UR5-3 moves of the benchmark their answers are within 0.03 % of EMTC's t_f on 16, at up to 1.069x
#: the bound; run on every move, the kinematic motion lowered three (#7 from +1.17 to +0.69 %, #5 and #16 by 0.07
#: and 0.02 %), all more than 5 % above the bound, and raised the planner's median time from 0.24 to 0.33 s.
MOTION_TRIGGER = 0.02
#: SLSQP iterations of the level stage's NLP, where its restored plan is near but not within every bound.
LEVEL_NLP_ITERATIONS = 20

#: A coast seed whose restoration leaves it further than this from the terminal equations is not
#: minimized by SLSQP: from seeds 0.45-2.0 off (Panda-7 moves 0 and 4, xArm7 move 1) it found no plan in
#: 1-2.6 s each; from 1e-4 off (Panda-7 move 7) it did.
COAST_UNRESTORED = 1e-2

#: Rounds of coast splits and restorations of a coast seed (:func:`_split_coasts`) before SLSQP starts from
#: the last one: on two random Panda-7 moves (``--seed 1``, moves 1 and 2) whose locked joints need 1.02-1.2x
#: their bounds, 4 rounds left the seeds 1.6-60 % over a bound and SLSQP found no plan from there; after
#: 8 it found 1.567213 s (EMTC 1.562279 s) and 1.670873 s (EMTC 1.539150 s).
COAST_SPLIT_ROUNDS = 8

#: Horizons of the coast seeds, as multiples of the slowest joint's own time, tried in turn until one gives a
#: plan. The third: on Panda-7 move 0 of ``--seed 2`` the seeds at 1.15x and 1.4x lock joints against more than
#: their bounds, and at 2x (slower coasts, smaller coupling) the plan is 0.836616 s (EMTC 0.739735 s), where
#: there was none.
COAST_SCALES = (1.15, 1.4, 2.0)

#: A coast answer whose every path margin exceeds this (no limit active) is descended
#: (:func:`~ocp.near_min_time.nlp.descend_tf`).
DESCENT_MARGIN = 1e-3


def _accelerations(arm: Arm, q0: np.ndarray) -> np.ndarray:
    """Per joint, its double-integrator acceleration ``τ_max/M_ii(q0)``, rad/s² or m/s²."""
    M = pin.crba(arm.model, arm.new_data(), q0)
    return np.asarray(arm.effort_limit, float) / np.maximum(np.diag(M), 1e-12)


def _decoupled_times(arm: Arm, q0: np.ndarray, qf: np.ndarray, v_max: np.ndarray | None = None) -> np.ndarray:
    """Per joint, its double-integrator time at q0, s: ``2√(|Δq|/α)`` (``α = τ_max/M_ii``), or with a
    velocity limit that it reaches ``|Δq|/v_max + v_max/α`` (accelerate, cruise, brake)."""
    alpha = _accelerations(arm, q0)
    d = np.abs(qf - q0)
    t = 2.0 * np.sqrt(d / alpha)
    if v_max is not None:
        lim = np.isfinite(v_max) & (np.sqrt(alpha * d) > v_max)
        t = np.where(lim, d / np.where(lim, v_max, 1.0) + np.where(lim, v_max, 0.0) / alpha, t)
    return t


def _cruise_hold_seed(arm: Arm, q0: np.ndarray, qf: np.ndarray, v_max: np.ndarray, tf_scale: float) -> BangBangPlan:
    """The ZNW structure under velocity limits: every joint makes one velocity-limited rest-to-rest
    leg toward its target (switch, or accelerate-cruise-brake) with its gravity-aware acceleration
    ``(τ_max − s·g_i)/M_ii`` at q0 and ``(τ_max + s·g_i)/M_ii`` at q_f (the smaller), then holds until
    the slowest joint arrives; joints that do not move switch at t_f/4 and 3t_f/4."""
    n = arm.n
    s = np.sign(qf - q0)
    data = arm.new_data()
    M = pin.crba(arm.model, data, q0)
    g0 = pin.computeGeneralizedGravity(arm.model, data, q0)
    gf = pin.computeGeneralizedGravity(arm.model, data, qf)
    u = np.asarray(arm.effort_limit, float)
    m = np.maximum(np.diag(M), 1e-12)
    alpha = np.minimum(u - s * g0, u + s * gf) / m
    alpha = np.maximum(alpha, 0.1 * u / m)
    d = np.abs(qf - q0)
    T = np.array([_leg_time(d[i], alpha[i], v_max[i]) * tf_scale if s[i] != 0 else 0.0 for i in range(n)])
    tf = float(np.max(T)) if np.max(T) > 0 else 1.0
    legs = [[(k, a * tf_scale, b * tf_scale) for k, a, b in _leg_events(0.0, d[i], alpha[i], v_max[i])]
            if s[i] != 0 else [] for i in range(n)]
    return _legs_then_hold(s, tf, legs, T,
                           f"velocity-limited ZNW structure (one leg per joint, hold), t_f x {tf_scale:g}")


def _legs_then_hold(s: np.ndarray, tf: float, legs: list[list[tuple[str, float, float]]], ends: np.ndarray,
                    note: str) -> BangBangPlan:
    """The plan in which every moving joint (``s_i ≠ 0``, its first sign) makes the events ``legs[i]``,
    arrives at ``ends[i]`` and holds until ``tf``; joints that do not move switch at tf/4 and 3tf/4."""
    n = len(s)
    plan = BangBangPlan(np.where(s != 0, s, 1.0), [np.zeros(0)] * n, tf, [note])
    for i in range(n):
        if s[i] == 0:
            plan = plan._with_joint(i, 1.0, [("s", 0.25 * tf, 0.25 * tf), ("s", 0.75 * tf, 0.75 * tf)])
            continue
        evs = list(legs[i])
        if ends[i] < tf * (1 - 1e-9):
            evs.append(("h", ends[i], tf))
        plan = plan._with_joint(i, float(s[i]), evs)
    return plan


def _leg_time(d: float, alpha: float, vmax: float) -> float:
    """Rest-to-rest time of a double integrator (``±alpha``, ``|v| ≤ vmax``) over the distance ``d``, s."""
    d = max(d, 0.0)
    if not np.isfinite(vmax) or alpha * d <= vmax * vmax:
        return 2.0 * math.sqrt(d / alpha)
    return d / vmax + vmax / alpha


def _leg_events(t0: float, d: float, alpha: float, vmax: float) -> list[tuple[str, float, float]]:
    """The event of one rest-to-rest leg started at ``t0``: its switch, or its cruise arc."""
    T = _leg_time(d, alpha, vmax)
    if not np.isfinite(vmax) or alpha * d <= vmax * vmax:
        return [("s", t0 + 0.5 * T, t0 + 0.5 * T)]
    return [("c", t0 + vmax / alpha, t0 + T - vmax / alpha)]


def _cruise_joint_seed(sign_first: float, s: float, d: float, alpha: float, vmax: float,
                       tf: float) -> tuple[float, list[tuple[str, float, float]]]:
    """First sign and events of a velocity-limited double integrator reaching ``d`` (direction ``s``)
    at ``tf`` as two rest-to-rest legs: away by ``x`` then forward by ``d + x`` (``sign_first = −s``),
    or forward by ``d + x`` then back by ``x`` (``sign_first = s``), ``x`` by bisection so that the legs
    take ``tf`` (``x = 0`` when even the direct move is slower). Consecutive legs share the torque
    sign at their junction, so the events are the legs' switches or cruise arcs."""
    def total(x: float) -> float:
        return _leg_time(x, alpha, vmax) + _leg_time(d + x, alpha, vmax)

    lo, hi = 0.0, max(d, 1e-3)
    while total(hi) < tf and hi < 1e6:
        hi *= 2.0
    x = 0.0
    if total(0.0) < tf:
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if total(mid) < tf else (lo, mid)
        x = 0.5 * (lo + hi)
    if x <= 1e-12 * max(d, 1.0):
        return float(s), _leg_events(0.0, d, alpha, vmax)
    if sign_first == -s:  # away, then forward
        t1 = _leg_time(x, alpha, vmax)
        return float(-s), _leg_events(0.0, x, alpha, vmax) + _leg_events(t1, d + x, alpha, vmax)
    t1 = _leg_time(d + x, alpha, vmax)  # forward past the target, then back
    return float(s), _leg_events(0.0, d + x, alpha, vmax) + _leg_events(t1, x, alpha, vmax)


def _coast_accelerations(arm: Arm, q0: np.ndarray, qf: np.ndarray, tf: float | None = None,
                         v_max: np.ndarray | None = None) -> np.ndarray:
    """Per joint, its gravity-aware acceleration in the coast structure, rad/s² or m/s²: the smaller
    of ``τ_max − s·g_i(q0)`` and ``τ_max + s·g_i(q_f)`` (``s`` the direction of motion; at least a
    tenth of the bound) over its effective inertia at q0. Without ``tf``: every other joint driven too,
    ``1/(M⁻¹)_ii``. With ``tf``: the joints that reach their coast speed sooner are locked by then,
    ``1/((M_FF)⁻¹)_ii`` with F the joint and those that accelerate longer (two rounds from the first
    estimate; a joint that must coast fast, e.g. the Panda's first joint beside its near-coaxial
    third, drives the two as one body, and its braking takes correspondingly long)."""
    s = np.sign(qf - q0)
    data = arm.new_data()
    M = mass_matrix(arm.model, data, q0)
    g0 = pin.computeGeneralizedGravity(arm.model, data, q0)
    gf = pin.computeGeneralizedGravity(arm.model, data, qf)
    u = np.asarray(arm.effort_limit, float)
    push = np.maximum(np.minimum(u - s * g0, u + s * gf), 0.1 * u)
    alpha = push * np.maximum(np.diag(np.linalg.inv(M)), 1e-12)
    if tf is None:
        return alpha
    d = np.abs(qf - q0)
    vm = np.full(arm.n, np.inf) if v_max is None else np.asarray(v_max, float)
    for _ in range(2):
        ta = np.array([_coast_speed(d[i], alpha[i], tf, vm[i]) / alpha[i] for i in range(arm.n)])
        new = alpha.copy()
        for i in range(arm.n):
            F = np.flatnonzero(ta >= ta[i])
            k = int(np.flatnonzero(F == i)[0])
            new[i] = push[i] * max(float(np.linalg.inv(M[np.ix_(F, F)])[k, k]), 1e-12)
        alpha = new
    return alpha


def _coast_speed(d: float, alpha: float, tf: float, vmax: float) -> float:
    """The coast speed of a leg over ``d`` that takes ``tf`` with accelerations ``±alpha``:
    ``(α t_f − √(α² t_f² − 4 α d))/2`` (α t_f/2 when no coast fits), at most ``vmax``."""
    disc = max(alpha * alpha * tf * tf - 4.0 * alpha * d, 0.0)
    return min(0.5 * (alpha * tf - math.sqrt(disc)), vmax)


def coast_times(arm: Arm, q0: np.ndarray, qf: np.ndarray, v_max: np.ndarray) -> np.ndarray:
    """Per joint, the rest-to-rest time of its velocity-limited double integrator with the
    accelerations of :func:`_coast_accelerations`, s (0 for a joint that does not move)."""
    alpha = _coast_accelerations(arm, q0, qf)
    d = np.abs(qf - q0)
    return np.array([_leg_time(d[i], alpha[i], v_max[i]) if d[i] > 0 else 0.0 for i in range(arm.n)])


def coast_seed(arm: Arm, q0: np.ndarray, qf: np.ndarray, v_max: np.ndarray, tf: float) -> BangBangPlan:
    """The coast structure: every moving joint makes one rest-to-rest leg that takes exactly ``tf``:
    full torque toward its target, a **coast** (``"l"``: locked at whatever speed it has, below its
    limit; the speed is set by the entry instant, not by an equation), full torque back to rest at
    ``tf`` (accelerations of :func:`_coast_accelerations`, coast speed
    ``v_c = (α t_f − √(α² t_f² − 4 α d))/2``, capped at v_max). Joints that do not move are locked
    at rest for the whole motion. Every joint arrives at ``tf``, none holds: on the UR5-6 and Panda-7
    a hold (or a cruise) of a wrist while a big joint brakes needs 1.5-4x the wrist's bound."""
    n = arm.n
    s = np.sign(qf - q0)
    alpha = _coast_accelerations(arm, q0, qf, tf, v_max)
    d = np.abs(qf - q0)
    plan = BangBangPlan(np.where(s != 0, s, 1.0), [np.zeros(0)] * n, float(tf),
                        [f"coast structure (accelerate, coast below the limit, brake; every joint arrives at t_f), "
                         f"t_f {tf:.6g} s"])
    for i in range(n):
        if s[i] == 0:
            plan = plan._with_joint(i, 1.0, [("l", 0.0, float(tf))])
            continue
        a = alpha[i]
        vc = _coast_speed(d[i], a, tf, v_max[i])
        ta = min(vc / a, 0.5 * tf)
        tb = max(tf - vc / a, ta)
        plan = plan._with_joint(i, float(s[i]), [("l", ta, tb)])
    return plan


def _joint_seed(sign_first: float, s: float, t_own: float, frac: float, tf: float) -> np.ndarray:
    """Switching instants of a double integrator reaching its target at ``tf`` with three arcs.

    ``sign_first = −s`` (``(−s, s, −s)``: a first arc away from the target, ``a = (tf² − t_own²)/(4 tf)``,
    then the joint's own switch fraction ``frac``) or ``+s`` (``(s, −s, s)``: overshoot and return,
    ``a = (tf² + t_own²)/(4 tf)``, second switch at ``a + tf/2``); ``s = 0``: ``tf/4, 3 tf/4``.
    """
    if s == 0:
        return np.array([0.25 * tf, 0.75 * tf])
    if sign_first == -s:
        a = max(0.0, (tf ** 2 - t_own ** 2) / (4.0 * tf))
        return np.array([a, min(a + frac * tf, tf)])
    a = min(0.5 * tf, (tf ** 2 + t_own ** 2) / (4.0 * tf))
    return np.array([a, min(a + 0.5 * tf, tf)])


def znw_structure(znw: Any | None, s: np.ndarray, tf_scale: float = 1.0, cruise: bool = True) -> BangBangPlan | None:
    """The ZNW solution's own structure as a plan, its instants scaled by ``tf_scale``: every moving joint
    (``s_i ≠ 0``, the sign of its move) bangs toward its target, cruises on its velocity limit where ZNW
    cruises (``znw.cruise``; not with ``cruise=False``), switches, arrives and holds; joints that do not
    move switch at t_f/4 and 3t_f/4 (:func:`_at_rest` holds them as ZNW does). At ``tf_scale = 1`` with
    them at rest it is ZNW's motion (on Panda-7 move 4 of the benchmark, every joint cruising, it meets
    the terminal equations on the planner's rollouts to 1e-10). None without a ZNW answer with finite
    instants."""
    if znw is None or not (np.isfinite(getattr(znw, "tf", np.nan)) and znw.tf > 0):
        return None
    n = len(s)
    arr = np.asarray(znw.arrival_time, float)
    sw = np.asarray(znw.switch_time, float)
    cruises = list(getattr(znw, "cruise", None) or [None] * n) if cruise else [None] * n
    if not (np.all(np.isfinite(arr) | (s == 0)) and np.all(np.isfinite(sw) | (s == 0))):
        return None
    k = float(tf_scale)
    tz = float(znw.tf) * k
    how = "cruise where ZNW cruises, switch, arrive, hold" if any(
        c is not None for c, si in zip(cruises, s) if si != 0) else "switch, arrive, hold"
    legs = [[("c", cr[0] * k, cr[1] * k)] if cr is not None else [("s", sw[i] * k, sw[i] * k)]
            for i, cr in enumerate(cruises)]
    return _legs_then_hold(s, tz, legs, arr * k, f"ZNW structure ({znw.status}): {how}; t_f x {tf_scale:g}")


def _at_rest(plan: BangBangPlan, s: np.ndarray) -> BangBangPlan:
    """``plan`` with every joint that does not move (``s_i = 0``) at rest for the whole motion (a
    hold from t = 0, :meth:`BangBangPlan.rest_joints`), as ZNW holds it."""
    out = plan.copy()
    for i in np.flatnonzero(s == 0):
        out = out._with_joint(int(i), 1.0, [("h", 0.0, float(plan.tf))])
    out.notes = [out.notes[0] + ", joints that do not move at rest"] if out.notes else []
    return out


def seed_plans(arm: Arm, q0: np.ndarray, qf: np.ndarray, znw: Any | None, *, tf_scale: float = 1.0,
               max_seeds: int = 8, v_max: np.ndarray | None = None, which: str = "all",
               all_overshoot: bool = True) -> list[BangBangPlan]:
    """The seed plans of step 1 of the module docstring (ZNW-based, or decoupled without ZNW data).

    First signs: every combination when ``2**n <= max_seeds`` (with ``all_overshoot=False`` every one
    but the combination in which every joint overshoots first, :data:`SCREEN_ALL_OVERSHOOT`); else all
    joints "away" (``−s``), all "overshoot" (``+s``) and, from all-away, each joint flipped in turn.
    ``which``: ``"all"``;
    ``"signs"``, only those first-sign combinations; ``"at_rest"``, instead, the ZNW structures (the
    ZNW solution's own, and the velocity-limited one with ``v_max``) with every joint that does not
    move at rest for the whole motion, as ZNW holds it (:func:`_at_rest`; none when every joint moves).
    """
    if which not in ("all", "signs", "at_rest"):
        raise ValueError(f"which: 'all', 'signs' or 'at_rest', got {which!r}")
    n = arm.n
    s = np.sign(qf - q0)
    if which == "at_rest" and not np.any(s == 0):
        return []  # (every joint moves)
    t_own = _decoupled_times(arm, q0, qf, v_max)
    frac = np.full(n, 0.5)
    tf0 = float(np.max(t_own))
    note = "decoupled double-integrator seed"
    if znw is not None and np.isfinite(getattr(znw, "tf", np.nan)) and znw.tf > 0:
        arr = np.asarray(znw.arrival_time, float)
        sw = np.asarray(znw.switch_time, float)
        ok = np.isfinite(arr) & (arr > 0) & np.isfinite(sw) & (s != 0)
        t_own = np.where(ok, arr, t_own)
        frac = np.where(ok, np.clip(sw / np.where(ok, arr, 1.0), 0.05, 0.95), 0.5)
        tf0 = float(max(znw.tf, np.max(t_own)))
        note = f"ZNW seed ({znw.status})"
    if not tf0 > 0:
        tf0 = 1.0
    tf0 *= float(tf_scale)
    away = np.where(s != 0, -s, -1.0)
    if 2 ** n <= max_seeds:
        combos = [np.array([away[i] * (1 - 2 * ((c >> i) & 1)) for i in range(n)])
                  for c in range(2 ** n if all_overshoot else 2 ** n - 1)]  # (the last: every joint overshoots)
    else:
        combos = [away, -away] + [away * np.where(np.arange(n) == i, -1.0, 1.0) for i in range(n)]
    plans: list[BangBangPlan] = []
    held: list[BangBangPlan] = []  # the ZNW structures (for at_rest)
    for sig in combos:
        sws = [_joint_seed(sig[i], s[i], t_own[i], frac[i], tf0) for i in range(n)]
        tag = "".join("a" if sig[i] == away[i] else "o" for i in range(n))
        plan = BangBangPlan(sig.astype(float), sws, tf0, [f"{note}, t_f x {tf_scale:g}, first arcs {tag}"])
        if v_max is not None and np.isfinite(v_max).any():
            # joints whose double integrator would exceed v_max: two velocity-limited legs (cruise arcs)
            alpha = _accelerations(arm, q0)
            d = np.abs(qf - q0)
            for i in range(n):
                if s[i] != 0 and np.isfinite(v_max[i]) and alpha[i] * d[i] > v_max[i] ** 2:
                    sg, evs = _cruise_joint_seed(sig[i], s[i], d[i], alpha[i], v_max[i], tf0)
                    plan = plan._with_joint(i, sg, evs)
            if plan.has_cruise:
                plan.notes = [plan.notes[0] + ", cruise arcs where the double integrator reaches v_max"]
        plans.append(plan)
    if which == "signs":
        return plans
    # (without ZNW's cruise arcs: a crude seed where ZNW cruises, but with them the screening picks other
    # seeds, and Panda-7 move 0 of the benchmark lost its plan; ZNW's own motion is a candidate of its own)
    plan = znw_structure(znw, s, tf_scale, cruise=False)
    if plan is not None:
        plans.append(plan)
        held.append(plan)
    if v_max is not None and np.isfinite(v_max).any():
        plans.append(_cruise_hold_seed(arm, q0, qf, v_max, tf_scale))
        held.append(plans[-1])
    if which == "at_rest":
        plans = [_at_rest(p, s) for p in held]  # (some joint rests: see the start)
    # distinct seeds only
    out, seen = [], set()
    for p in plans:
        key = (tuple(p.first_sign), tuple(p.events), tuple(np.round(p.to_vector(), 9)))
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


def _refined_view(plan: BangBangPlan, prob: StructureProblem) -> RefinedSolution:
    """The plan as an :class:`ocp.core.refine.RefinedSolution` (bang-bang phases) for the checks of
    :mod:`ocp.pontryagin`."""
    bounds, tau = plan.phases(prob.u_max)
    r = prob.rollout(plan)
    n = plan.n
    kinds = ["".join("+" if x > 0 else "-" for x in row) for row in tau]
    idx = np.clip(np.searchsorted(bounds, r.t[:-1], side="right") - 1, 0, len(tau) - 1)
    return RefinedSolution(
        found=True, status="near_min_time", tf=float(plan.tf),
        switching_times=[list(map(float, sw)) for sw in plan.switches], patterns=plan.patterns(), structure=[],
        input_patterns=plan.patterns(), phase_durations=np.diff(bounds), phase_kinds=kinds, collapsed_phases=[],
        spurious_arcs=[], t=r.t, q=r.x[:, :n], v=r.x[:, n:], tau=tau[idx], terminal_defect=float("nan"),
        iterations=0, solve_time_s=0.0, _phase_controls=[[np.array([tau[p, j]]) for j in range(n)] for p in range(len(tau))])


def locked_dynamics(model: pin.Model, driven: np.ndarray):
    """``(accel, torque)`` of ``model`` with the joints where ``driven`` is False locked (q̈_i = 0), on
    Pinocchio's CRBA and non-linear effects (independent of the planner's CasADi ABA):
    ``q̈_F = M_FF⁻¹ (τ_F − h_F)``, and the torque that holds a locked joint, ``τ_L = M_LF q̈_F + h_L``
    (:func:`~ocp.near_min_time.mixed_step.mixed_dynamics` without mixed joints)."""
    return mixed_dynamics(model, np.asarray(driven, float))


def _phase_modes(w: np.ndarray, mix: np.ndarray | None, p: int,
                 acc: np.ndarray | None = None) -> tuple[bytes, np.ndarray | None, np.ndarray | None]:
    """Phase ``p``'s modes of :meth:`BangBangPlan.phases_mixed`'s masks ``w`` and partner map ``mix`` and of
    :meth:`BangBangPlan.phase_accelerations` ``acc``: a key (the driven joints, the partner map, the prescribed
    accelerations), the partner map and the accelerations for :func:`mixed_dynamics` (None where no mixed arc,
    or no acceleration arc, acts)."""
    mixed = mix[p] if mix is not None and bool(np.any(mix[p])) else None
    ap = acc[p] if acc is not None and bool(np.any(acc[p])) else None
    return ((w[p] > 0.5).tobytes() + (mixed.tobytes() if mixed is not None else b"")
            + (b"a" + ap.tobytes() if ap is not None else b"")), mixed, ap


def simulate_plan(arm: Arm, plan: BangBangPlan, q0: np.ndarray) -> PhaseMotion:
    """Independent re-simulation of ``plan`` (DOP853 on ``pinocchio.aba``, phase by phase; in a phase
    with a cruising joint, on the locked dynamics of :func:`locked_dynamics`, with the acceleration arcs'
    accelerations prescribed); raises OcpError."""
    bounds, tau, w, mix = plan.phases_mixed(arm.effort_limit)
    acc = plan.phase_accelerations(bounds)
    free = dop853_flow(aba_acceleration(arm.model), lambda p, t: tau[p])
    flows: dict[bytes, Any] = {}

    def flow(p, t0, t1, x):
        key, mixed, ap = _phase_modes(w, mix, p, acc)
        if mixed is None and np.all(w[p] > 0.5):
            return free(p, t0, t1, x)
        if key not in flows:
            flows[key] = dop853_flow(mixed_dynamics(arm.model, w[p], mixed, ap)[0], lambda pp, t: tau[pp])
        return flows[key](p, t0, t1, x)

    return integrate_phases(flow, np.concatenate([q0, np.zeros(arm.n)]), bounds)


def cruise_torque_ratio(arm: Arm, plan: BangBangPlan, motion: PhaseMotion, samples: int = 25) -> float:
    """max |τ_i|/τ_max,i of the locked joints on their locked arcs and of the mixed joints on their mixed
    arcs, along the re-simulated ``motion`` (0 without either)."""
    if not plan.has_cruise:
        return 0.0
    bounds, tau, w, mix = plan.phases_mixed(arm.effort_limit)
    acc = plan.phase_accelerations(bounds)
    n = arm.n
    torques: dict[bytes, Any] = {}
    peak = 0.0
    for p, sol in motion.dense.items():
        key, mixed, ap = _phase_modes(w, mix, p, acc)
        watch = (w[p] < 0.5) | (mixed > 0) if mixed is not None else w[p] < 0.5
        if not watch.any():
            continue
        if key not in torques:
            torques[key] = mixed_dynamics(arm.model, w[p], mixed, ap)[1]
        torque = torques[key]
        tp = np.linspace(motion.bounds[p], motion.bounds[p + 1], samples)
        xp = sample_dense(sol, tp)
        for c in range(tp.size):
            x = xp[:, c]
            tq = torque(x[:n], x[n:], tau[p])
            peak = max(peak, float(np.max(np.abs(tq[watch]) / arm.effort_limit[watch])))
    return peak


#: Relative tolerance of the costate integration of the planner's switching functions (measured on
#: the 40 random 2R and RP moves of benchmarks/near_min_time.py: the same t_f to the bit as at 1e-10, the
#: planner 19 % faster; the check's pass thresholds are 1e-3).
SWITCHING_COSTATE_RTOL = 1e-6


def switching_functions(arm: Arm, plan: BangBangPlan, prob: StructureProblem, motion: PhaseMotion,
                        v_max: np.ndarray | None) -> PontryaginCheck:
    """The Pontryagin check of ``plan`` (costates, switching functions; :func:`ocp.pontryagin.check_pontryagin`),
    its costates integrated to :data:`SWITCHING_COSTATE_RTOL`: they place inserted switches (a sign
    test at 2 % of each switching function's peak) and give the plan's reported check, whose
    residuals are then good to about that accuracy (EMTC's check of its optima keeps 1e-10)."""
    ref = _refined_view(plan, prob)
    return check_pontryagin(arm.model, ref, prob.q0, arm.effort_limit, q_lower=arm.q_lower, q_upper=arm.q_upper,
                            v_max=v_max, motion=motion, samples_per_phase=12, costate_rtol=SWITCHING_COSTATE_RTOL)


def cruise_switching_functions(arm: Arm, plan: BangBangPlan, prob: StructureProblem,
                               motion: PhaseMotion) -> PontryaginCheck | None:
    """The Pontryagin check of a plan whose only locked arcs are cruise arcs
    (:func:`ocp.pontryagin_boundary.check_boundary_arcs`): they are boundary arcs of the velocity limit
    (kinds ``'c'``/``'k'`` by the sign of the speed; the limit's multiplier and the costate's jumps at
    their ends fitted), their torques from the dynamics (:func:`locked_dynamics`); costates to
    :data:`SWITCHING_COSTATE_RTOL`. None for a plan with a hold, coast or rest (a joint locked off a limit
    by choice, which no extremal does). A joint that touches its velocity limit outside its cruise arcs is a
    contact point (a jump fitted there too). Raises OcpError when the costates cannot be integrated."""
    n = plan.n
    bounds, tau, w = plan.phases_masked(prob.u_max)
    mids = 0.5 * (bounds[:-1] + bounds[1:])
    kinds = [["+" if tau[p, j] > 0 else "-" for j in range(n)] for p in range(len(mids))]
    for i, _k, a, b, sign in plan.cruise_arcs():
        for p in np.flatnonzero((mids > a) & (mids < b)):
            kinds[p][i] = "c" if sign > 0 else "k"
    if any(w[p, j] < 0.5 and kinds[p][j] in "+-" for p in range(len(mids)) for j in range(n)):
        return None  # a hold, coast or rest
    torques: dict[bytes, Any] = {}

    def control(p: int, t: float, x: np.ndarray) -> np.ndarray:
        if np.all(w[p] > 0.5):
            return tau[p]
        key = (w[p] > 0.5).tobytes()
        if key not in torques:
            torques[key] = locked_dynamics(arm.model, w[p] > 0.5)[1]
        return torques[key](x[:n], x[n:], tau[p])

    # (the bang-bang view, its phases with the cruise arcs' kinds; its locked joints' torques are control's)
    ref = dataclasses.replace(_refined_view(plan, prob), phase_kinds=["".join(k) for k in kinds])
    try:
        out = check_boundary_arcs(arm.model, ref, prob.u_max, motion, DEFAULT_TOLERANCES, samples_per_phase=12,
                                  costate_rtol=SWITCHING_COSTATE_RTOL, v_max=prob.v_max, control=control)
    except (RuntimeError, np.linalg.LinAlgError) as exc:
        raise OcpError(f"switching functions of the cruise plan: {exc}") from exc
    return PontryaginCheck.from_boundary(out, n)


def _cruise_candidates(prob: StructureProblem, plan: BangBangPlan, over: bool = False,
                       rel: float = 1e-6) -> list[tuple[int, float]]:
    """``(joint, instant of its peak |v|)`` of the joints whose velocity limit is active (``over``:
    exceeded) on the plan's rollout, outside their cruise arcs."""
    act = np.isfinite(prob.v_max) if prob.v_active is None else prob.v_active
    if not np.any(act):
        return []  # (no velocity limit in the NLP: no rollout)
    r = prob.rollout(plan)
    if not r.ok:
        return []
    n = plan.n
    out = []
    for i in np.flatnonzero(act):
        v = np.abs(r.x[:, n + i])
        inside = np.zeros(len(r.t), bool)
        for kind, a, b in plan.event_list(i):
            if kind in "chlm":
                inside |= (r.t >= a - 1e-12) & (r.t <= b + 1e-12)
        v = np.where(inside, 0.0, v)
        k = int(np.argmax(v))
        lim = prob.v_max[i]
        if (v[k] > lim * (1 + rel)) if over else (v[k] >= lim * (1 - rel)):
            out.append((int(i), float(r.t[k])))
    return out


def coast_ends(plan: BangBangPlan, frac: float) -> BangBangPlan:
    """``plan`` with, for every joint whose motion has a coast (``"l"``/``"m"``), an arc of the opposite
    sign at the start (``frac`` of the time before its first coast) and at the end (``frac`` of the
    time after its last): the freedom to shape the first and last arcs, where the joints' couplings
    act."""
    out = plan
    for i in range(plan.n):
        lk = [(a, b) for k, a, b in out.event_list(i) if k in "lm"]
        if not lk:
            continue
        a, b = lk[0][0], lk[-1][1]
        if a > 0.0:
            out = out.with_arc(i, 0.5 * frac * a, frac * a)
        if plan.tf - b > 0.0:
            w = frac * (plan.tf - b)
            out = out.with_arc(i, plan.tf - 0.5 * w, w)
    out.notes = list(plan.notes)
    return out


def coupling_arcs(arm: Arm, plan: BangBangPlan, q0: np.ndarray, qf: np.ndarray,
                  v_max: np.ndarray) -> BangBangPlan | None:
    """``plan`` (a coast answer) with the other joints **helping the bottleneck** ``b`` (the joint
    whose own velocity-limited time ``|Δq_b|/v_max,b`` is the largest) while it accelerates to its
    coast and brakes from it; None when no joint's arc changes or no joint has a velocity limit.

    The rule is the minimum principle's sign condition with the costate of the bottleneck's velocity
    alone: before ``b`` reaches its velocity limit (and after it leaves it) the switching functions
    are ``S_i ≈ c·(M⁻¹)_ib``, so joint ``i`` takes ``τ_i = σ·sign((M⁻¹)_ib)·τ_max,i`` at the start
    (``σ`` the sign of b's motion) and ``−σ·sign((M⁻¹)_ib)·τ_max,i`` at the end, ``M`` at ``q0`` and
    ``qf``. On the UR5-3 the elbow's own reaction on a pan or lift pushing toward its target can
    cut its acceleration to a third (a random move: 117 against 354 rad/s²). A joint whose first
    (last) arc has the other sign gets an arc of the helping sign over b's acceleration (braking),
    its own events moved linearly into the rest of the motion; b's acceleration and braking are
    shortened by the ratio of its accelerations with and without the help (its coast entry and exit
    moved accordingly). Holding joints are left as they are. The caller restores the terminal
    equations and minimizes t_f from there."""
    dq = qf - q0
    with np.errstate(divide="ignore", invalid="ignore"):
        own = np.where(np.isfinite(v_max) & (v_max > 0), np.abs(dq) / v_max, 0.0)
    b = int(np.argmax(own))
    locks = [e for e in plan.event_list(b) if e[0] in "lmck"]
    tf = float(plan.tf)
    if not locks or not own[b] > 0.0:  # no bottleneck at a velocity limit
        return None
    ta, tb = locks[0][1], locks[-1][2]
    if not 0.0 < ta <= tb < tf:
        return None
    data = arm.new_data()
    u = np.asarray(arm.effort_limit, float)
    sb = float(np.sign(dq[b]))

    def accel(q: np.ndarray, signs: np.ndarray) -> tuple[float, np.ndarray]:
        minv = np.linalg.inv(mass_matrix(arm.model, data, q))
        g = pin.computeGeneralizedGravity(arm.model, data, q)
        return float(abs((minv @ (signs * u - g))[b])), minv[b]

    first = np.asarray(plan.first_sign, float)
    last = np.array([plan.last_sign(i) for i in range(plan.n)])
    a0_own, row0 = accel(q0, first)
    a1_own, row1 = accel(qf, last)
    help0 = np.where(row0 != 0.0, sb * np.sign(row0), first)
    help1 = np.where(row1 != 0.0, -sb * np.sign(row1), last)
    help0[b], help1[b] = first[b], last[b]
    a0, _ = accel(q0, help0)
    a1, _ = accel(qf, help1)
    if not (a0 > 0.0 and a1 > 0.0):
        return None
    ta2 = ta * min(1.0, a0_own / a0)
    tb2 = tf - (tf - tb) * min(1.0, a1_own / a1)
    out = plan
    changed = False
    for i in range(plan.n):
        evs = out.event_list(i)
        if i == b or dq[i] == 0.0 or any(k == "h" for k, _a, _b in evs):
            continue
        lo = ta2 if help0[i] != first[i] else 0.0
        hi = tb2 if help1[i] != last[i] else tf
        if lo == 0.0 and hi == tf:
            continue
        # (the helping switches first and last in the list: the plan sorts events by their start, stably,
        # and a joint's own first event may start at lo itself)
        new = ([("s", lo, lo)] if lo > 0.0 else []) + [(k, lo + a * (hi - lo) / tf, lo + e * (hi - lo) / tf)
                                                      for k, a, e in evs] + ([("s", hi, hi)] if hi < tf else [])
        out = out._with_joint(i, -first[i] if lo > 0.0 else first[i], new)
        changed = True
    if not changed:
        return None

    def moved(t: float) -> float:  # b's events: [0, ta] -> [0, ta2], [ta, tb] -> [ta2, tb2], [tb, tf] -> [tb2, tf]
        if t <= ta:
            return t * ta2 / ta
        if t >= tb:
            return tb2 + (t - tb) * (tf - tb2) / (tf - tb)
        return ta2 + (t - ta) * (tb2 - ta2) / max(tb - ta, 1e-300)

    out = out._with_joint(b, first[b], [(k, moved(a), moved(e)) for k, a, e in out.event_list(b)])
    out.notes = [f"coupling arcs: the other joints helping {arm.joint_names[b]} accelerate and brake "
                 f"(from the coast answer, {tf:.6f} s)"]
    return out


def _cruise_labels(prob: StructureProblem, plan: BangBangPlan, rel: float = 1e-6) -> BangBangPlan:
    """``plan`` with every coast (``"l"``/``"m"``) whose speed on the rollout is at the velocity limit
    (within ``rel``) labelled a cruise arc (``"c"``/``"k"``: the same locked motion, at the limit)."""
    if not any("l" in e or "m" in e for e in plan.events):
        return plan
    r = prob.rollout(plan)
    if not r.ok:
        return plan
    out = plan
    for i in range(plan.n):
        evs = plan.event_list(i)
        new = []
        for kind, a, b in evs:
            if kind in "lm" and np.isfinite(prob.v_max[i]) and b > a:
                v = abs(float(r.x[r.step_at(a), plan.n + i]))
                if v >= prob.v_max[i] * (1.0 - rel):
                    kind = "c" if kind == "l" else "k"
            new.append((kind, a, b))
        if new != evs:
            out = out._with_joint(i, float(plan.first_sign[i]), new)
    out.notes = list(plan.notes)
    return out


def _shot_vector(prob: StructureProblem, plan: BangBangPlan) -> tuple[Any, np.ndarray] | None:
    """``plan``'s rollout on the planner's step and its unknowns (:meth:`BangBangPlan.to_vector`), for the edits
    of :func:`_early_entries` and :func:`_late_exits`; None when the rollout fails."""
    r = prob.rollout(plan)
    return (r, plan.to_vector()) if r.ok else None


def _early_entries(prob: StructureProblem, plan: BangBangPlan, rel: float = 1e-7) -> BangBangPlan | None:
    """``plan`` with every cruise arc whose joint passes its velocity limit before or at the entry (on the
    rollout, a grid instant after the joint's previous event, up to the entry, where ``|v| > (1 + rel) v_max``:
    the speed overshoots the limit, and falls back to it at the entry or is locked above it) entered where the
    joint first reaches the limit (linear within the step); None where no cruise arc is entered late. An
    entry glued to the previous event stays, except after a level arc: that arc then ends at the new entry,
    with its level kept."""
    shot = _shot_vector(prob, plan)
    if shot is None:
        return None
    r, z = shot
    n = plan.n
    changed = False
    for i, iz, a, _b, _sign in plan.cruise_arcs():
        vmax = float(prob.v_max[i])
        events = plan.event_list(i)
        j = next((k for k, (kind, t0, _t1) in enumerate(events) if kind in "ck" and t0 == a), None)
        if j is None or not np.isfinite(vmax):
            continue
        start = events[j - 1][2] if j > 0 else 0.0  # the end of the joint's previous event
        level = j > 0 and events[j - 1][0] == "v" and a <= start + 1e-12  # glued to a level arc: within it
        if level:
            start = events[j - 1][1]
        elif a <= start + 1e-12:  # (an entry glued to the previous event stays)
            continue
        v = np.abs(r.x[:, n + i])
        over = np.flatnonzero((r.t > start) & (r.t <= a + 1e-12) & (v > vmax * (1.0 + rel)))
        if not over.size:
            continue
        k = int(over[0])
        t_star = float(r.t[k])
        if k > 0 and v[k] > v[k - 1] and r.t[k - 1] >= start:
            t_star = float(r.t[k - 1] + (vmax - v[k - 1]) / (v[k] - v[k - 1]) * (r.t[k] - r.t[k - 1]))
        z[iz] = max(t_star, start)
        if level and a > start:  # the level arc ends at the new entry, its level kept (its level instant scaled)
            z[iz - 1] = start + (z[iz - 1] - start) * (z[iz] - start) / (a - start)
        changed = True
    return plan.with_vector(z) if changed else None


def _late_exits(prob: StructureProblem, plan: BangBangPlan, rel: float = 1e-10) -> BangBangPlan | None:
    """``plan`` with every cruise arc that a level arc follows (the level stage's helpers leaving their limits
    between the ramps), whose joint passes its velocity limit after the exit (on the rollout, a grid instant
    within the level arc where ``|v| > (1 + rel) v_max``: it left its limit while another joint's motion still
    drives it outward), left twice as far from it as that excess peaks (within the level arc's first half:
    the restoration gives back part of each move), the level arc's level kept (its level instant scaled);
    None where no such exit is early."""
    shot = _shot_vector(prob, plan) if plan.has_levels else None
    if shot is None:
        return None
    r, z = shot
    n = plan.n
    changed = False
    off = 0
    for i in range(n):
        vmax = float(prob.v_max[i])
        evs, lay = plan.event_list(i), plan._layout(i)
        for k in range(len(evs) - 1):
            kind, b = evs[k][0], evs[k][2]
            nkind, na, nb = evs[k + 1]
            if kind not in "ck" or nkind != "v" or na > b + 1e-12 or not np.isfinite(vmax) or nb <= b:
                continue
            v = np.abs(r.x[:, n + i])
            sel = np.flatnonzero((r.t > b) & (r.t <= nb) & (v > vmax * (1.0 + rel)))
            if not sel.size:
                continue
            t_p = min(b + 2.0 * (float(r.t[sel[np.argmax(v[sel])]]) - b), 0.5 * (b + nb))
            ib, im = off + lay[k][2], off + lay[k + 1][2] - 1  # the exit (the level arc's start) and its level instant
            z[im] = t_p + (z[im] - b) * (nb - t_p) / (nb - b)
            z[ib] = t_p
            changed = True
        off += plan.sizes[i]
    return plan.with_vector(z) if changed else None


#: Rounds of :func:`_early_entries` and restorations (:func:`_enter_earlier`).
EARLY_ENTRY_ROUNDS = 4


def _enter_earlier(prob: StructureProblem, plan: BangBangPlan) -> tuple[NlpOutcome | None, int]:
    """``plan`` (at or near the terminal equations) with its late cruise entries moved to where their joints
    first reach the limit (:func:`_early_entries`) and its early exits into level arcs to where the excess
    after them peaks (:func:`_late_exits`), restored with t_f free; repeated while the restoration
    meets the terminal equations but leaves an entry late, at most :data:`EARLY_ENTRY_ROUNDS` times. Returns
    the first restoration within the limits (else None) and the rollouts spent."""
    cur = plan
    n_roll = 0
    for _round in range(EARLY_ENTRY_ROUNDS):
        moved = _early_entries(prob, cur)
        late = _late_exits(prob, cur if moved is None else moved)  # (plans with level arcs only)
        moved = late if late is not None else moved
        if moved is None:
            break
        rs = restore_terminal(prob, moved, tol=1e-9, iterations=60, free_tf=True)
        n_roll += rs.n_rollouts
        if rs.feasible:
            rs.n_rollouts = n_roll
            return rs, n_roll
        if not rs.residual <= 1e-6:
            break
        cur = rs.plan
    return None, n_roll


def _split_coasts(prob: StructureProblem, plan: BangBangPlan, over: float = 1.0) -> BangBangPlan | None:
    """``plan`` with every coast (``"l"``/``"m"``) whose locked torque on the rollout exceeds ``over``
    times the bound driven with the sign of the excess over the grid instants where it exceeds
    (:meth:`BangBangPlan.with_coast_split`; the joint's speed cannot be held there, it leaves the
    coast); None when no coast exceeds."""
    r = prob.rollout(plan)
    if not r.ok:
        return None
    out, changed = plan, False
    for i in range(plan.n):
        for kind, a, b in plan.event_list(i):
            if kind not in "lm" or not b > a:
                continue
            arc = _arc_torques(r, prob, i, a, b)
            if arc is None:
                continue
            tq, ts = arc
            exc = np.abs(tq) > over
            if not exc.any():
                continue
            sign = float(np.sign(tq[int(np.argmax(np.abs(tq)))]))
            idx = np.flatnonzero(exc & (np.sign(tq) == sign))
            h = float(np.median(np.diff(ts))) if len(ts) > 1 else (b - a) / 4
            lo = float(ts[idx[0]]) - 0.5 * h
            hi = float(ts[idx[-1]]) + 0.5 * h
            # the torque at a phase start belongs to the phase after it: the excess reaches back to the
            # previous grid instant at most
            lo = a if lo <= a + 0.5 * h else lo
            hi = b if hi >= b - 0.5 * h else hi
            nxt = out.with_coast_split(i, lo, hi, sign)
            if nxt.events[i] != out.events[i] or not np.array_equal(nxt.switches[i], out.switches[i]):
                out, changed = nxt, True
            break  # one coast per joint and round
    return out if changed else None


#: Width of a position hold (:func:`_position_holds`) as a fraction of t_f, before the NLP sizes it.
HOLD_WIDTH = 0.02


def _position_holds(prob: StructureProblem, plan: BangBangPlan) -> tuple[BangBangPlan, list[int]] | None:
    """``plan`` with a **position hold** on every joint whose rollout passes a position limit: a rest
    (``"r"``: locked at zero speed, its entry velocity an equation, the torque sign kept) of
    :data:`HOLD_WIDTH` · t_f centred on the instant of its extreme position, where its velocity is zero,
    so the joint waits there (at the limit, once the NLP has moved it) while the others go on; and the
    joints held. None when no joint passes a limit (or its extreme lies in a locked arc). A position
    limit is a state constraint of order two: on the optimum the joint reaches it at rest and stays
    there as long as the coupling makes that worth it (rp_set1, a random move of
    ``benchmarks/near_min_time.py``: the prismatic joint held at its lower limit while the revolute
    joint turns, 2.352379 s, the direct value of EMTC 2.352394 s; the bang-bang structures pass the
    limit by 2.2 cm and the coast structure takes 3.000 s)."""
    r = prob.rollout(plan)
    if not r.ok:
        return None
    out, held = plan, []
    for i in range(plan.n):
        q = r.x[:, i]
        over_hi = q - prob.q_upper[i]
        over_lo = prob.q_lower[i] - q
        k = int(np.argmax(over_hi)) if over_hi.max() >= over_lo.max() else int(np.argmin(q))
        if not max(float(over_hi.max()), float(over_lo.max())) > 0.0:
            continue
        t = float(r.t[k])
        evs = out.event_list(i)
        if any(kind in "cklmrh" and a <= t <= b for kind, a, b in evs):
            continue
        # between the joint's neighbouring events (its instants stay in order)
        lo = max([b for _k, _a, b in evs if b <= t] + [0.0])
        hi = min([a for _k, a, _b in evs if a >= t] + [out.tf])
        w = HOLD_WIDTH * out.tf
        a, b = max(lo, t - w / 2), min(hi, t + w / 2)
        if not b > a:
            continue
        out = out._with_joint(i, float(out.first_sign[i]), evs + [("r", a, b)])
        held.append(i)
    return (out, held) if held else None


def _arc_torques(r: Any, prob: StructureProblem, i: int, a: float, b: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Joint ``i``'s torques / its bound over ``[a, b]`` on the rollout ``r`` and their instants, in time
    order: the grid torques and those at every phase start (where another joint switches); None when
    the arc spans no step."""
    j0, j1, k0, k1 = r.arc_steps(a, b)
    if k1 <= k0:
        return None
    tq = np.concatenate([r.tau_steps[k0:k1, i], r.tau_start[j0:j1, i]]) / prob.u_max[i]
    ts = np.concatenate([r.t[k0 + 1:k1 + 1], r.bounds[j0:j1]])
    order = np.argsort(ts, kind="stable")
    return tq[order], ts[order]


def _split_violations(prob: StructureProblem, plan: BangBangPlan) -> BangBangPlan | None:
    """``plan`` with every cruise arc whose locked torque exceeds the bound on the rollout split
    around the excess (:meth:`BangBangPlan.with_split`: a bang arc with the sign of the excess
    torque over the grid instants where it exceeds); None when no arc exceeds."""
    r = prob.rollout(plan)
    if not r.ok:
        return None
    out, changed = plan, False
    for i, a, b in plan.locked_arcs():
        if b >= plan.tf - 1e-12 * plan.tf and any(k == "h" and ea == a for k, ea, _eb in plan.event_list(i)):
            continue  # a hold is not split
        if any(k == "l" and ea == a for k, ea, _eb in plan.event_list(i)):
            continue  # nor a coast (its speed is free: the NLP moves its ends)
        arc = _arc_torques(r, prob, i, a, b)
        if arc is None:
            continue
        tq, ts = arc
        over = np.abs(tq) > 1.0
        if not over.any():
            continue
        k = int(np.argmax(np.abs(tq)))
        sign = float(np.sign(tq[k]))
        idx = np.flatnonzero(over & (np.sign(tq) == sign))
        lo, hi = float(ts[idx[0]]), float(ts[idx[-1]])
        h = float(np.median(np.diff(ts))) if len(ts) > 1 else (b - a) / 4
        lo, hi = max(a + 0.5 * h, lo - 0.5 * h), min(b - 0.5 * h, hi + 0.5 * h)
        if hi > lo:
            # the saturated arc lasts until |v| is back at the limit: shoot with the second arc's
            # entry at the old exit and take the first grid instant after `hi` where |v| >= v_max
            trial = out.with_split(i, lo, b - 1e-9 * plan.tf, sign)
            rt = prob.rollout(trial)
            re_entry = hi
            if rt.ok:
                vv = np.abs(rt.x[:, plan.n + i])
                after = np.flatnonzero((rt.t > hi) & (rt.t < b) & (vv >= prob.v_max[i]))
                re_entry = float(rt.t[after[0]]) if after.size else 0.5 * (hi + b)
            out = out.with_split(i, lo, min(max(re_entry, hi), b - 1e-6 * plan.tf), sign)
            changed = True
    return out if changed else None


def _insertions(chk: PontryaginCheck, plan: BangBangPlan, threshold: float = 0.02) -> list[tuple[float, int, float]]:
    """Candidate arcs ``(violation, joint, t)``: per joint, the worst instant where ``τ_i S_i > 0``."""
    if chk.passed is None or chk.t.size == 0:
        return []
    S = chk.switching_functions
    tau = chk.tau
    scale = np.max(np.abs(S), axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    viol = np.sign(tau) * S / scale
    out = []
    for i in range(plan.n):
        k = int(np.argmax(viol[:, i]))
        if viol[k, i] > threshold:
            out.append((float(viol[k, i]), i, float(chk.t[k])))
    out.sort(reverse=True)
    return out


def verify_plan(arm: Arm, plan: BangBangPlan, q0: np.ndarray, qf: np.ndarray, v_max: np.ndarray,
                motion: PhaseMotion | None = None) -> tuple[TerminalError, float, float, list[list[float]], str]:
    """Terminal error, peak |q̇|/v_max, max position-limit excess, switch positions and a message ('' when ok).

    The cruise torque is checked by :func:`cruise_torque_ratio` (see :func:`solve_multi`)."""
    n = arm.n
    m = motion if motion is not None else simulate_plan(arm, plan, q0)
    x = m.end_state
    te = TerminalError.from_state(x[:n], x[n:], qf, INTEGRATOR, float(m.bounds[-1]))
    peak_v = 0.0
    excess = 0.0
    for p, sol in m.dense.items():
        ts = np.linspace(m.bounds[p], m.bounds[p + 1], 25)
        X = np.atleast_2d(sol(ts).T)
        with np.errstate(divide="ignore", invalid="ignore"):
            rv = np.abs(X[:, n:]) / v_max
        peak_v = max(peak_v, float(np.nanmax(np.where(np.isfinite(v_max), rv, 0.0))))
        excess = max(excess, float(np.max(np.maximum(X[:, :n] - arm.q_upper, arm.q_lower - X[:, :n]))))
    sw_pos = []
    for i, sw in enumerate(plan.switches):
        pos = []
        for t in sw:
            p = int(np.clip(np.searchsorted(m.bounds, t, side="right") - 1, 0, len(m.bounds) - 2))
            if p not in m.dense:
                p = max(k for k in m.dense if m.bounds[k] <= t) if any(m.bounds[k] <= t for k in m.dense) else min(m.dense)
            pos.append(float(m.dense[p](float(np.clip(t, m.bounds[p], m.bounds[p + 1])))[i]))
        sw_pos.append(pos)
    msg = ""
    if not (te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL):
        msg = (f"independent re-simulation ends {te.position:.2e} from the target at {te.velocity:.2e} velocity "
               f"(tolerances {VERIFY_POSITION_TOL:g}, {VERIFY_VELOCITY_TOL:g})")
    elif peak_v > 1.0 + 1e-6:
        msg = f"re-simulation exceeds a velocity limit ({peak_v:.6f} x)"
    elif excess > VERIFY_POSITION_EXCESS_TOL:
        msg = f"re-simulation leaves a position limit by {excess:.3g}"
    return te, peak_v, excess, sw_pos, msg


#: What :func:`limit_violations` counts as leaving a limit: a torque ratio above 1 + this, a velocity or
#: position margin below −this (rad/s or m/s, rad or m).
LIMIT_SLACK = 1e-6


def limit_violations(arm: Arm, prob: StructureProblem, plan: BangBangPlan) -> str:
    """Which limits ``plan`` leaves on the planner's rollout, worst first of each kind, in words: a joint's
    locked or mixed arc that needs more than its torque bound (the ratio and the arc, s), a velocity limit
    or a position limit passed (by how much, rad/s or m/s, rad or m; beyond :data:`LIMIT_SLACK`); "within
    the limits" when none is; "its rollout fails" when it does."""
    r = prob.rollout(plan)
    if not r.ok:
        return "its rollout fails"
    names, units = list(arm.joint_names), arm.units()
    out = []
    arcs = plan.torque_arcs()
    if arcs:
        ratios = prob.locked_torque_ratios(r, arcs)
        k = int(np.argmax(ratios))
        if ratios[k] > 1.0 + LIMIT_SLACK:
            i, a, b = arcs[k]
            kind = "mixed" if k >= len(plan.locked_arcs()) else "locked"
            out.append(f"{names[i]} needs {ratios[k]:.3g}x its torque bound on its {kind} arc {a:.4f}-{b:.4f} s")
    for (lab, joints), margin in zip(prob.margin_parts(), prob.state_margins(r.x)):
        k = int(np.argmin(margin))
        if margin[k] < -LIMIT_SLACK:
            j = int(joints[k])
            unit = units[j] + ("/s" if lab == "velocity limit" else "")
            out.append(f"{names[j]} passes its {lab} by {-float(margin[k]):.3g} {unit}")
    return "; ".join(out) if out else "within the limits"


def _nearest_miss(misses: list[tuple[str, NlpOutcome]]) -> tuple[str, NlpOutcome] | None:
    """Of the outcomes ``(how, outcome)`` tried, the nearest to a plan: at the terminal equations (residual at
    most 1e-6) the one with the largest path margin, else the one with the smallest residual."""
    at = [m for m in misses if m[1].residual <= 1e-6]
    if at:
        return max(at, key=lambda m: m[1].path_margin)
    return min(misses, key=lambda m: m[1].residual) if misses else None


@reporting_compile_time
def solve_multi(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None = None, *, velocity_limits: bool = True,
                steps: int = 30, max_structure_updates: int = 3, znw_seed: bool = True, pmp_check: bool = True,
                max_iterations: int = 60, max_seeds: int = 8, screen_iterations: int = 8,
                keep_seeds: int = 1, cruise: bool = True, coast: bool = True,
                coast_iterations: int = 40, descend: bool = True, ramp: bool = True, levels: bool = True,
                kinematic: bool = True) -> MultiResult:
    """Near-minimum-time bang-bang motion ``q0 -> qf`` of ``arm`` (see the module docstring).

    Args:
        arm: The arm (:func:`znw_pin.load_arm`); torque bounds ``arm.effort_limit``.
        q0: Start configuration (rest), rad or m.
        qf: Target configuration (rest), rad or m; default zeros.
        velocity_limits: Impose the arm's velocity limits (:func:`ocp.emtc.velocity_limit`).
        steps: Fixed DOP853 steps per motion of the planner's rollouts.
        max_structure_updates: Rounds of the switching-function structure rule.
        znw_seed: Seed from the ZNW solution (else the decoupled double-integrator guess).
        pmp_check: Report the Pontryagin check of the answer (``pmp``).
        max_iterations: SLSQP iterations per structure.
        max_seeds: Seeds per horizon (first-sign combinations, :func:`seed_plans`).
        screen_iterations: SLSQP iterations of the screening run of every seed; the ``keep_seeds``
            best (by t_f, penalized by the terminal residual) are then solved to convergence.
        keep_seeds: See ``screen_iterations``.
        cruise: Use cruise arcs (velocity-limit boundary arcs) where a velocity limit binds: in the
            seeds, where the NLP's motion touches the limit, and by continuation from the motion
            without velocity limits when no seed is feasible.
        coast: Use the coast structure (:func:`coast_seed`: every joint accelerates, coasts locked below
            its limit and brakes, arriving at t_f; with coupling arcs) where a velocity limit binds,
            first on arms with more first-sign combinations than ``max_seeds`` (the bang-bang stages
            then run only when it finds no plan); on the others first where ZNW's t_f is within
            :data:`COAST_EARLY` of the velocity bound (the bang-bang stages then run too when its t_f
            is more than :data:`COAST_ALONE` above it, and the better answer is kept), elsewhere as
            the last resort; without an active velocity limit, the last resort when no bang-bang
            structure is feasible.
        coast_iterations: SLSQP iterations of the coast answer's refinement with short arcs at both
            ends of every joint's motion (:func:`coast_ends`).
        ramp: Run the ramp stage (:func:`~ocp.near_min_time.ramps.ramp_stage`) where a velocity limit is
            active: its answer is one more candidate.
        levels: Run the ramp stage with level transitions (:func:`~ocp.near_min_time.ramps.level_stage`:
            prescribed accelerations between the ramps, :mod:`~ocp.near_min_time.kinematic`, else interior
            torques) where no answer so far is within :data:`LEVEL_TRIGGER` of the ramp estimate: its answer is
            one more candidate.
        kinematic: Run the kinematic motion where a velocity limit is active
            (:func:`~ocp.near_min_time.kinematic_motion.motion_answer`: every joint on piecewise-linear speeds
            through knots on pieces of free length, t_f minimized under the torque, speed and position bounds,
            stated as a plan of acceleration arcs). On arms with more first-sign combinations than ``max_seeds``
            it runs first, and where its t_f is within :data:`MOTION_ALONE` of the velocity bound it is the
            answer and no other stage runs; on the others it runs after them where their answer is more than
            :data:`MOTION_TRIGGER` above the bound. Elsewhere it is one more candidate.
        descend: Lower the coast answer's t_f by restoration at shorter t_f
            (:func:`~ocp.near_min_time.nlp.descend_tf`) before that refinement, when none of its limits
            is active (every path margin above :data:`DESCENT_MARGIN`: SLSQP stopped short).

    Returns:
        A :class:`MultiResult` (never raises for an unverified answer; bad input raises a
        :class:`znw_pin.exceptions.ZnwError`).
    """
    t_start = time.perf_counter()
    q0a = arm.as_configuration(q0, "q0")
    qfa = np.zeros(arm.n) if qf is None else arm.as_configuration(qf, "qf")
    if int(steps) < 4:
        raise OcpError(f"steps: need at least 4 fixed steps per motion, got {steps}")
    n = arm.n
    vmax = velocity_limit(arm) if velocity_limits else np.full(n, np.inf)
    common = dict(arm=arm.name, joint_names=tuple(arm.joint_names), units=tuple(arm.units()), q0=q0a, qf=qfa,
                  effort_limit=np.asarray(arm.effort_limit, float).copy())
    if np.all(q0a == qfa):
        te = TerminalError.from_state(q0a, np.zeros(n), qfa, "none (at rest at the target)", 0.0)
        return MultiResult(MultiStatus.SOLVED, True, "q0 = qf: at rest at the target, t_f = 0", tf=0.0,
                           switch_times=[[] for _ in range(n)], switch_positions=[[] for _ in range(n)],
                           patterns=["" for _ in range(n)], terminal_error=te, peak_torque_ratio=0.0,
                           peak_velocity_ratio=0.0, solve_time_s=time.perf_counter() - t_start, verify_time_s=0.0,
                           znw_status="solved", znw_tf=0.0, n_rollouts=0, **common)
    znw = None
    if znw_seed:
        try:
            znw = solve_znw(arm, q0a, qfa, resimulate=False, trajectory=False, velocity_limits=bool(velocity_limits))
        except Exception as exc:  # noqa: BLE001 - the seed is optional
            logger.info("multi: ZNW seed failed: %s", exc)
    znw_status = str(znw.status) if znw is not None else "not_run"
    znw_tf = float(znw.tf) if znw is not None and np.isfinite(znw.tf) else float("nan")
    # the main screening's seeds; on the arms with every first-sign combination among them, without the one in
    # which every joint overshoots first and, where no velocity limit is active, without the ZNW structure
    # (SCREEN_ALL_OVERSHOOT, SCREEN_ZNW_HOLD)
    every = 2 ** n <= max_seeds
    all_over = SCREEN_ALL_OVERSHOOT or not every
    seeds = seed_plans(arm, q0a, qfa, znw, max_seeds=max_seeds, all_overshoot=all_over)
    # velocity limits far above any speed of the motion (10 max|Δq|/t_f⁰) are left out of the NLP
    v_active = np.isfinite(vmax) & (vmax < 10.0 * float(np.max(np.abs(qfa - q0a))) / seeds[0].tf)
    v_seed = np.where(v_active, vmax, np.inf)
    if cruise and v_active.any():
        seeds = seed_plans(arm, q0a, qfa, znw, max_seeds=max_seeds, v_max=v_seed, all_overshoot=all_over)
    if every and not SCREEN_ZNW_HOLD and not v_active.any():
        seeds = [sd for sd in seeds if not sd.has_cruise]  # (the ZNW structure: its hold is a locked arc)
    shooter = Shooter.for_model(arm.model, seeds[0].tf / int(steps))
    prob = StructureProblem(shooter, q0a, qfa, np.asarray(arm.effort_limit, float), vmax, np.asarray(arm.q_lower, float),
                            np.asarray(arm.q_upper, float), seeds[0].tf, v_active)
    n_roll = 0
    tried: list[dict[str, Any]] = []
    best: NlpOutcome | None = None
    best_bb: NlpOutcome | None = None  # the best without locked joints (where the switching-function rule applies)
    near: list[NlpOutcome] = []  # screening outcomes at the target but outside a limit
    misses: list[tuple[str, NlpOutcome]] = []  # every outcome, for the reason of an infeasible answer

    def run(plan: BangBangPlan, how: str, iterations: int | None = None) -> NlpOutcome:
        nonlocal n_roll
        # crude velocity-limited seeds (locked arcs from the decoupled model) first restore the terminal
        # conditions by Levenberg–Marquardt
        out = solve_structure(prob, plan, max_iterations=iterations or max_iterations,
                              restore_first=0.1 if plan.has_cruise else 0.0)
        n_roll += out.n_rollouts
        if iterations is None and not out.feasible and out.message.startswith("Iteration limit"):
            out = solve_structure(prob, out.plan, max_iterations=max_iterations)  # one more round
            n_roll += out.n_rollouts
        if iterations is not None and not out.feasible:
            if out.residual < 1e-6 and out.plan.has_cruise:
                near.append(out)  # at the target but off a limit: a start for the cruise rules
            misses.append((how, out))
            return out  # a screening run: not recorded
        return keep(out, how)

    def keep(out: NlpOutcome, how: str) -> NlpOutcome:
        nonlocal best, best_bb
        misses.append((how, out))
        if out.feasible:
            out.plan = out.plan.cleaned(COLLAPSE_FRACTION * out.plan.tf)
        tried.append({"how": how, "patterns": out.plan.patterns(), "tf": out.plan.tf, "feasible": out.feasible,
                      "residual": out.residual, "path_margin": out.path_margin, "nlp": out.message, "_out": out})
        if out.feasible and (best is None or out.plan.tf < best.plan.tf - 1e-12):
            best = out
        if out.feasible and not out.plan.has_cruise and (best_bb is None or out.plan.tf < best_bb.plan.tf - 1e-12):
            best_bb = out
        return out

    def settle(out: NlpOutcome, rounds: int = 1) -> NlpOutcome:
        # a coast answer near the target (terminal residual below 1e-3) that misses a limit by less than
        # 1e-2 (or none): once more with every limit tightened by twice the miss (at least 1e-6), from there.
        # rounds > 1 (position holds): the tightening grows by twice the remaining miss each round, and a
        # round's answer at the terminal equations is taken where it is within the real limits even when it
        # misses the tightened ones. First, where a cruise arc is entered late (its joint passes the limit
        # before the entry), the entry moved to where the joint first reaches the limit (_enter_earlier)
        nonlocal n_roll
        n_roll += out.n_rollouts
        cur, dm = out, 0.0
        if not out.feasible and out.residual < 1e-3 and -1e-2 < out.path_margin and out.plan.cruise_arcs():
            early, spent = _enter_earlier(prob, out.plan)  # a cruise entered late: where its joint first reaches it
            n_roll += spent
            if early is not None:
                early.message = f"{out.message}; a cruise arc entered where its joint first reaches the limit"
                return early
        for _round in range(int(rounds)):
            if cur.feasible or not (cur.residual < 1e-3 and -1e-2 < cur.path_margin):
                break
            dm += max(2.0 * -cur.path_margin, 1e-6)
            tight = StructureProblem(shooter, q0a, qfa, prob.u_max, vmax - dm, prob.q_lower + dm, prob.q_upper - dm,
                                     prob.t_scale, v_active, torque_backoff=dm)
            o2 = solve_structure(tight, cur.plan, max_iterations=max_iterations)
            n_roll += o2.n_rollouts
            if not (o2.feasible or (rounds > 1 and o2.residual <= 1e-9)):
                break
            o3 = solve_structure(prob, o2.plan, max_iterations=0, polish=0)  # its values on the real limits
            n_roll += o3.n_rollouts
            if o3.feasible:
                o3.message = f"{out.message}; feasible after a solve with the limits tightened by {dm:.2g}"
                return o3
            cur = o3
        return out

    def coast_stage(restored_only: bool = False, coupling: bool = False) -> None:
        # the coast structure (coast_seed) at 1.15x, else 1.4x, else 2x (COAST_SCALES), the slowest joint's own
        # time: the terminal equations restored at that t_f (Levenberg–Marquardt; coasts whose torque exceeds
        # the bound split), then t_f minimized (from there even when they are not restored: SLSQP may still
        # get there, e.g. on the third Panda move of the benchmark; with restored_only, where the bang-bang stages
        # follow, not: on a UR5-3 move that SLSQP took 0.6 s and found nothing); then once more with
        # coupling arcs (coupling_arcs; with coupling: on the smaller arms, where the coast stage is early.
        # On the coast-first arms they lowered no t_f by more than 1e-6 on 31 moves, UR5-6, Panda-7 and 8
        # other arms, and their SLSQP took up to 0.8 s, on the UR5-6 reference move, ending infeasible)
        # and, where they do not lower t_f, with a short arc of the opposite sign at both ends of every
        # joint's motion (coast_ends: the freedom to shape the starts and stops, where the joints'
        # couplings act), from the answer
        nonlocal n_roll
        t_own = float(np.max(coast_times(arm, q0a, qfa, v_seed)))
        found = None
        for scale in COAST_SCALES:
            sd = coast_seed(arm, q0a, qfa, v_seed, scale * t_own)
            for _round in range(COAST_SPLIT_ROUNDS):
                rs = restore_terminal(prob, sd, tol=1e-9, iterations=30)
                n_roll += rs.n_rollouts
                misses.append((f"{sd.notes[0] if sd.notes else 'coast structure'}, restored at {scale:g}x", rs))
                sd = rs.plan
                logger.debug("multi: coast seed %s at %gx: restored to %.1e, path margin %.2e", sd.patterns(), scale,
                             rs.residual, rs.path_margin)
                if rs.residual <= 1e-6 and rs.path_margin >= 0.0:
                    break
                # a coast whose speed cannot be held (its locked torque above the bound): driven there
                sp = _split_coasts(prob, sd)
                if sp is None:
                    break
                sd = sp
            if restored_only and not rs.residual <= 1e-6:
                continue  # (the bang-bang stages follow)
            if not rs.residual <= COAST_UNRESTORED:
                continue  # far from the terminal equations (COAST_UNRESTORED)
            _t0 = time.perf_counter()
            out = settle(solve_structure(prob, sd, max_iterations=max_iterations, rescue=True))
            logger.debug("multi: coast run %s: %.3f s, tf %.6f feasible %s res %.1e margin %.1e", sd.patterns(),
                         time.perf_counter() - _t0, out.plan.tf, out.feasible, out.residual, out.path_margin)
            keep(out, sd.notes[0])
            if out.feasible:
                found = out
                break
        if found is None:
            return
        if descend and found.path_margin > DESCENT_MARGIN:
            # SLSQP can stop at the iteration limit on a coast plan with every path constraint inactive
            # (an optimum has one active, or t_f could still drop): t_f lowered from there by restoration
            # at shorter t_f (every iterate feasible)
            _t0 = time.perf_counter()
            d = descend_tf(prob, found.plan)
            n_roll += d.n_rollouts
            logger.debug("multi: coast descent: %.3f s, %s", time.perf_counter() - _t0, d.message)
            if d.feasible and d.plan.tf < found.plan.tf:
                found = keep(d, f"coast structure, t_f lowered by restoration from {found.plan.tf:.6f} s")
        coupled = False
        cp = coupling_arcs(arm, found.plan, q0a, qfa, v_seed) if coupling else None
        if cp is not None:
            _t0 = time.perf_counter()
            rs = restore_terminal(prob, cp, tol=1e-9, iterations=30)
            n_roll += rs.n_rollouts
            out = None
            if rs.residual <= 1e-6 and rs.path_margin > -COUPLING_MARGIN:
                out = settle(solve_structure(prob, rs.plan, max_iterations=max_iterations, ftol=1e-9 * found.plan.tf))
                keep(out, cp.notes[0])
                coupled = out.feasible and out.plan.tf < found.plan.tf
            logger.debug("multi: coupling arcs %s: restored to %.1e, path margin %.2e; %.3f s%s", cp.patterns(),
                         rs.residual, rs.path_margin, time.perf_counter() - _t0,
                         "" if out is None else f", tf {out.plan.tf:.6f} feasible {out.feasible}")
        if not coupled:  # (where the coupling arcs lowered t_f they shaped the starts and stops)
            _t0 = time.perf_counter()
            pl = coast_ends(found.plan, 0.05)
            # given up from iteration 6 on when an iterate is more than 1 off the terminal equations: on 19
            # random moves of UR5-6, Panda-7, UR10, UR3, xArm7 and Z1 this refinement found one plan (UR10
            # move 2, its iterates all within 0.7) and diverged on 18, most past 1 from iteration 2 on; on
            # the Panda-7 reference move of emtc_speed.py (0.152370 -> 0.147769 s) its iterates are within
            # 1 from iteration 5 on (with the earlier limit, iteration 12: 0.1-0.5 s on each diverging move)
            out = settle(solve_structure(prob, pl, max_iterations=coast_iterations, ftol=1e-9 * found.plan.tf,
                                         give_up=(6, 1.0)))
            logger.debug("multi: coast ends %s: %.3f s, tf %.6f feasible %s res %.1e margin %.1e", pl.patterns(),
                         time.perf_counter() - _t0, out.plan.tf, out.feasible, out.residual, out.path_margin)
            keep(out, "coast structure with short opposite arcs at both ends of every joint's motion, from "
                      f"the coast answer ({found.plan.tf:.6f} s)")
        best.plan = _cruise_labels(prob, best.plan)

    held_from: set[int] = set()  # the outcomes position_holds has tried

    def position_holds() -> None:
        # position holds where a plan that meets the terminal equations faster than the best passes a
        # position limit by less than 1 rad or m (torque only, UR5-6 random_1 of reports/ur5: wrist 3 passes
        # its 2π by 0.87 rad at 29x its URDF speed), the nearest to feasible first, two at most; after the
        # bang-bang and cruise stages, and again after the switching-function rule (its insertions can pass
        # a limit: rp_set1, move 13 of the benchmark)
        if coasted or not np.isfinite(np.concatenate([prob.q_lower, prob.q_upper])).any():
            return
        passing = sorted((o for o in [t["_out"] for t in tried if t.get("_out") is not None]
                          if id(o) not in held_from and not o.feasible and o.residual < 1e-3
                          and -1.0 < o.path_margin < -1e-9 and (best is None or o.plan.tf < best.plan.tf * (1 - 1e-3))),
                         key=lambda o: -o.path_margin)
        before_hold = best.plan.tf if best is not None else math.inf
        for o in passing[:2]:
            held_from.add(id(o))
            ph = _position_holds(prob, o.plan)
            if ph is None:
                continue
            # (settle: a hold that ends a hair outside its limit is solved again with the limits tightened, up
            # to three rounds: the joint enters the hold at a speed the NLP only drives to zero, and on a long
            # hold it drifts)
            out = settle(solve_structure(prob, ph[0], max_iterations=max_iterations, restore_first=0.1), rounds=3)
            keep(out, "position holds (at rest at the limit) on " + ", ".join(arm.joint_names[i] for i in ph[1]))
            if best is not None and best.plan.tf < before_hold:
                break

    def multistart(plans: list[BangBangPlan]) -> None:
        # screening: a few SLSQP iterations per seed, then the most promising ones to convergence
        if len(plans) <= 1:
            for sd in plans:
                run(sd, sd.notes[0])
            return
        screened = []
        for sd in plans:
            out = run(sd, sd.notes[0] + " (screening)", iterations=screen_iterations)
            screened.append((out.plan.tf + 10.0 * out.plan.tf * min(out.residual, 1.0), out, sd))
        screened.sort(key=lambda e: e[0])
        chosen = screened[:keep_seeds]
        # and the most promising seed without locked joints (the switching-function rule works on it)
        # (identity, not ==: the entries hold dataclasses with arrays, whose == is ambiguous)
        chosen += [e for e in screened if not e[2].has_cruise and not any(e is c for c in chosen)][:1]
        for _score, out, sd in chosen:
            if not out.feasible or out.message.startswith("Iteration limit"):
                run(out.plan, sd.notes[0])

    # the kinematic motion where a velocity limit is active: first on the arms with more first-sign combinations
    # than seeds (where the other stages cost seconds), and alone within MOTION_ALONE of the velocity bound (no
    # motion is faster), else weighed after the other stages, which run as without it; on the smaller arms after
    # them, where their answer is more than MOTION_TRIGGER above the bound (or there is none)
    v_bound = velocity_bound(q0a, qfa, vmax)  # nan without limits
    motion_out: NlpOutcome | None = None
    motion_alone = False
    motion_on = bool(kinematic and cruise and v_active.any() and n > 1)

    def kinematic_motion_stage() -> NlpOutcome | None:
        nonlocal n_roll
        _t0 = time.perf_counter()
        out, _km = motion_answer(prob, arm.model)
        if out is not None:
            n_roll += out.n_rollouts
        logger.info("multi: kinematic motion in %.3f s: %s", time.perf_counter() - _t0,
                    "no plan" if out is None else f"t_f {out.plan.tf:.9g}, {out.plan.tf / v_bound:.5f}x the velocity bound")
        return out

    if motion_on and 2 ** n > max_seeds:
        motion_out = kinematic_motion_stage()
        motion_alone = motion_out is not None and motion_out.feasible and \
            motion_out.plan.tf <= (1.0 + MOTION_ALONE) * v_bound
        if motion_alone:
            keep(motion_out, motion_out.message + f", within {MOTION_ALONE:g} of the velocity bound")
    # the coast structure first where velocity limits bind on arms with more first-sign combinations than
    # seeds (UR5-6, Panda-7: the bang-bang/cruise/hold multistart costs seconds there and its locked arcs
    # need more than the wrists' bounds): its answer stands alone
    coast_first = not motion_alone and bool(coast and cruise and v_active.any() and 2 ** n > max_seeds)
    # on the smaller arms the coast structure comes first too on moves the velocity limits shape (COAST_EARLY),
    # and its answer stands alone when it is within COAST_ALONE of the velocity bound (there its coupling arcs
    # serve); otherwise the bang-bang stages run as without it, and the better answer is kept
    coast_early = not motion_alone and bool(coast and cruise and v_active.any() and not coast_first
                       and seeds[0].tf <= (1.0 + COAST_EARLY) * v_bound)
    coast_answer: NlpOutcome | None = None
    coast_tried: list[dict[str, Any]] = []
    if coast_first or coast_early:
        coast_stage(restored_only=coast_early, coupling=coast_early)
        logger.info("multi: coast structure %s at %.3f s", "found no plan" if best is None else f"t_f {best.plan.tf:.9g}",
                    time.perf_counter() - t_start)
    # answered: the bang-bang stages are skipped
    coasted = motion_alone or ((coast_first or coast_early) and best is not None)
    if coast_early and not (coasted and best.plan.tf <= (1.0 + COAST_ALONE) * v_bound):
        coasted, coast_answer, best = False, best, None
        coast_tried, tried[:] = list(tried), []  # the bang-bang stages run as without the coast stage
    if not coasted:
        # the first-sign seeds at shorter horizons too, screened with the others (a horizon far above the
        # optimum gives the seeds' double integrators long arcs away from the target that SLSQP does not
        # untangle: on large moves of the 2R grid of reports/two_link EMTC takes as little as 0.68 of ZNW's t_f;
        # UR5-3 torque only, (-1.5, -1, 1.5) -> (0.5, 0.3, -0.5): from t_f⁰ = 0.458 s alone 0.297340 s, a
        # local extremal, with 0.6 t_f⁰ 0.253141 s, EMTC's optimum); none below the velocity bound, which
        # no motion beats
        shorter = [sd for h in SEED_HORIZONS if not h * seeds[0].tf < v_bound
                   for sd in seed_plans(arm, q0a, qfa, znw, tf_scale=h, max_seeds=max_seeds,
                                        v_max=v_seed if cruise and v_active.any() else None, which="signs",
                                        all_overshoot=all_over)]
        multistart(seeds + shorter)
    if best is None:  # globalisation: a longer horizon is easier to meet
        multistart(seed_plans(arm, q0a, qfa, znw, tf_scale=1.3, max_seeds=max_seeds,
                              v_max=v_seed if cruise and v_active.any() else None))
    if best is None and cruise and v_active.any():
        # continuation: the best motion without velocity limits, cruise arcs where it exceeds them
        free = StructureProblem(shooter, q0a, qfa, prob.u_max, vmax, prob.q_lower, prob.q_upper, prob.t_scale,
                                np.zeros(n, bool))
        loose = [solve_structure(free, sd, max_iterations=max_iterations) for sd in seed_plans(arm, q0a, qfa, znw,
                                                                                             max_seeds=2)]
        n_roll += sum(o.n_rollouts for o in loose)
        for o in sorted((o for o in loose if o.feasible), key=lambda o: o.plan.tf):
            cand = _cruise_candidates(prob, o.plan, over=True)
            if cand:
                pl = o.plan
                for i, t in cand:
                    pl = pl.with_cruise(i, t, 0.05 * pl.tf)
                run(pl, "continuation: motion without velocity limits, cruise arcs where it exceeds them")
            if best is not None:
                break
    # infeasible plans with locked arcs that meet the terminal conditions faster than the best
    better = [] if coasted else [o for o in [t["_out"] for t in tried if t.get("_out") is not None] + near
                                 if o.plan.has_cruise and not o.feasible and o.residual < 1e-6
                                 and (best is None or o.plan.tf < best.plan.tf * (1 - 1e-3))]
    if better and cruise and v_active.any():
        # ... where they exceed a velocity limit outside their cruise arcs: cruise arcs there
        for o in sorted(better, key=lambda o: o.plan.tf)[:2]:
            cur = o
            for _round in range(3):  # a new cruise arc can move the excess to the next velocity peak
                cand = _cruise_candidates(prob, cur.plan, over=True)
                if not cand:
                    break
                pl = cur.plan
                for i, t in cand:
                    pl = pl.with_cruise(i, t, 0.02 * pl.tf)
                cur = run(pl, "cruise arcs where a faster infeasible plan exceeds the velocity limit on "
                              + ", ".join(arm.joint_names[i] for i, _t in cand))
                if cur.feasible or cur.residual > 1e-6:
                    break
        better = [o for o in [t["_out"] for t in tried if t.get("_out") is not None] + near
                  if o.plan.has_cruise and not o.feasible and o.residual < 1e-6
                  and (best is None or o.plan.tf < best.plan.tf * (1 - 1e-3))]
    if (best is None or better) and cruise and v_active.any():
        # cruise arcs whose torque exceeds the bound: solve without that bound, split the arcs
        # around the excess (saturated with its sign), solve again with it (two rounds)
        relaxed = StructureProblem(shooter, q0a, qfa, prob.u_max, vmax, prob.q_lower, prob.q_upper, prob.t_scale,
                                   v_active, locked_torque=False)
        pool = sorted((o["_out"] for o in tried if o.get("_out") is not None and o["_out"].plan.has_cruise),
                      key=lambda o: o.residual)
        by_margin = sorted(better, key=lambda o: -o.path_margin)[:2]  # the nearest to feasible first
        starts = ([o.plan for o in by_margin] if best is not None else
                  [o.plan for o in by_margin] + [o.plan for o in pool[:2]] + [sd for sd in seeds if sd.has_cruise][:1])
        before_split = best.plan.tf if best is not None else math.inf
        for pl in starts:
            for _round in range(2):
                o = solve_structure(relaxed, pl, max_iterations=max_iterations)
                n_roll += o.n_rollouts
                if not o.feasible:
                    break
                sp = _split_violations(relaxed, o.plan)
                if sp is None:
                    break
                out = run(sp, "cruise arcs split where holding v_max needs more than the torque bound")
                if out.feasible:
                    break
                pl = out.plan
            if best is not None and best.plan.tf < before_split:
                break
    # cruise arcs where a velocity limit is active
    for _ in range(int(max_structure_updates) if cruise and not coasted else 0):
        if best is None:
            break
        cand = _cruise_candidates(prob, best.plan)
        if not cand:
            break
        before = best.plan.tf
        base = best.plan
        newp = base
        for i, t in cand:
            newp = newp.with_cruise(i, t, 0.01 * base.tf)
        run(newp, "cruise arcs where the velocity limit is active on " + ", ".join(arm.joint_names[i] for i, _t in cand))
        if best.plan.tf >= before - 1e-12 and len(cand) > 1:
            for i, t in cand:
                run(base.with_cruise(i, t, 0.01 * base.tf), f"cruise arc on {arm.joint_names[i]}")
        if best.plan.tf >= before - 1e-12:
            break
    position_holds()
    if best is None and coast and not (coast_first or coast_early) and (cruise or not v_active.any()):
        # the last resort of the smaller arms; and with torque bounds only (no velocity limit active), the coast
        # structure with coasts at any speed (UR5-6, reports/ur5 random_3 torque only: no plan among the 8
        # first-sign seeds; with it 0.283438 s, verified, against EMTC's 0.239523 s)
        coast_stage()
    tried[:0] = coast_tried
    if coast_answer is not None:
        if best is None or coast_answer.plan.tf < best.plan.tf - 1e-12:
            best = coast_answer
    # structure rule: switching-function sign changes
    motion: PhaseMotion | None = None
    chk: PontryaginCheck | None = None
    for _ in range(int(max_structure_updates)):
        if best_bb is None or best_bb.path_margin < 1e-6 * max(1.0, float(np.max(np.abs(qfa - q0a)))):
            break
        try:
            motion = simulate_plan(arm, best_bb.plan, q0a)
            chk = switching_functions(arm, best_bb.plan, prob, motion, vmax if np.isfinite(vmax).any() else None)
        except OcpError as exc:
            logger.info("multi: switching functions failed: %s", exc)
            break
        cands = _insertions(chk, best_bb.plan)
        if not cands:
            break
        before = best_bb.plan.tf
        base = best_bb.plan
        width = 1e-2 * base.tf
        newp = base
        for _v, i, t in cands:
            newp = newp.with_arc(i, t, width)
        run(newp, "switching function: arcs inserted on " + ", ".join(arm.joint_names[i] for _v, i, _t in cands))
        if best_bb.plan.tf >= before - 1e-12 and len(cands) > 1:
            _v, i, t = cands[0]
            run(base.with_arc(i, t, width), f"switching function: arc inserted on {arm.joint_names[i]}")
        if best_bb.plan.tf >= before - 1e-12:
            break
        motion, chk = None, None
    position_holds()
    # joints that do not move: also the ZNW structures with them at rest all along, as ZNW holds them. The
    # seeds give them bang-bang arcs, whose structures may all fail (UR5-3 (1.5, 0, 0) -> 0 with velocity
    # limits, where the coast fallback gave 0.646 s and ZNW 0.568 s); their holding torque may exceed the
    # bound instead (UR5-3 (0, 0, 2) -> 0, where the bang-bang arcs serve). Last, as one more candidate:
    # the stages above run as without it
    if ramp and cruise and v_active.any() and n > 1 and not motion_alone:
        # the ramp stage (ocp.near_min_time.ramps): the bottleneck on its velocity limit, the helpers riding
        # theirs while it accelerates and brakes (mixed arcs where holding it there would need more than its
        # bound); one more candidate, kept where it is faster
        _t0 = time.perf_counter()
        rp = None
        ramp_log: list[tuple[str, NlpOutcome]] = []
        try:
            rp = ramps(prob, arm.model)
            out = ramp_stage(prob, arm.model, rp=rp, split=_split_coasts, log=ramp_log)
        except (ValueError, np.linalg.LinAlgError, OcpError) as exc:  # a candidate stage: the others stand
            logger.info("multi: ramp stage failed: %s", exc)
            out = None
        misses.extend(ramp_log)
        if out is not None and not out.feasible:  # near: SLSQP from there, the limits tightened if it ends a hair out
            how = out.message
            n_roll += out.n_rollouts
            start = out.plan
            early, spent = _enter_earlier(prob, start)  # (a cruise entered late: where its joint first reaches it)
            n_roll += spent
            if early is not None:
                start = early.plan
                how += "; a cruise arc entered where its joint first reaches the limit, restored within the limits"
            out = settle(solve_structure(prob, start, max_iterations=max_iterations, rescue=True))
            if early is not None and not out.feasible:
                out = early
            out.message = f"{how}; {out.message}"
            keep(out, how)
        elif out is not None:
            n_roll += out.n_rollouts
            keep(out, out.message)
        logger.debug("multi: ramp stage %.3f s: %s", time.perf_counter() - _t0,
                     "no plan" if out is None else f"t_f {out.plan.tf:.9g}")
        if levels and rp is not None and (best is None or best.plan.tf > (1.0 + LEVEL_TRIGGER) * rp.tf):
            # where no answer so far is within LEVEL_TRIGGER of the ramp estimate: first the kinematic transfer
            # (prescribed accelerations between the ramps) on every set of own helpers, its fastest feasible answer
            # one more candidate; then the ramp stage with level transitions (interior torques between the ramps)
            # on the sets whose ramp estimate is more than KINEMATIC_ACCEPT below that answer (all without one)
            _t0 = time.perf_counter()
            level_log: list[tuple[str, NlpOutcome]] = []
            out = kin = None
            try:
                sets = list(ramp_sets(prob, arm.model, rp))
                kin, spent = kinematic_stage(prob, arm.model, sets, log=level_log)
                n_roll += spent
                if kin is not None:
                    keep(kin, kin.message)
                # (after a kinematic answer, only on the ramps whose estimate beats it by more than KINEMATIC_ACCEPT)
                faster = [(r, w) for r, w in sets if kin is None or (1.0 + KINEMATIC_ACCEPT) * r.tf < kin.plan.tf]
                if faster:
                    out, spent = level_stage(prob, arm.model, rp, log=level_log, sets=faster)
                    n_roll += spent  # (the transfers' and the restorations' rollouts)
            except (ValueError, np.linalg.LinAlgError, OcpError) as exc:
                logger.info("multi: level stage failed: %s", exc)
                out = None
            misses.extend(level_log)
            if out is not None:
                how = out.message
                if not out.feasible:  # near: its late entries moved, its limits tightened; else SLSQP from there
                    start = out
                    start.n_rollouts = 0  # (counted above; settle counts its input's)
                    out = settle(start)
                    if not out.feasible:
                        out = settle(solve_structure(prob, start.plan, max_iterations=LEVEL_NLP_ITERATIONS, rescue=True))
                    out.message = f"{how}; {out.message}"
                keep(out, how)
            logger.debug("multi: kinematic and level stages %.3f s: kinematic %s, level %s", time.perf_counter() - _t0,
                         "no plan" if kin is None else f"t_f {kin.plan.tf:.9g}",
                         "not run or no plan" if out is None else
                         f"t_f {out.plan.tf:.9g} ({'' if out.feasible else 'in'}feasible)")
    if motion_on and 2 ** n <= max_seeds and (best is None or best.plan.tf > (1.0 + MOTION_TRIGGER) * v_bound):
        motion_out = kinematic_motion_stage()
    if motion_out is not None and not motion_alone:
        keep(motion_out, motion_out.message)
    for sd in [] if motion_alone else seed_plans(arm, q0a, qfa, znw, max_seeds=max_seeds,
                                                 v_max=v_seed if cruise and v_active.any() else None, which="at_rest"):
        out = solve_structure(prob, sd, max_iterations=max_iterations, restore_first=0.1)
        n_roll += out.n_rollouts
        keep(out, sd.notes[0])
    if znw is not None and znw.found:
        # ZNW's own verified motion, restored on the planner's rollouts: the answer is never slower than it
        # (on the coast-first arms no other stage starts from it: Panda-7 move 4 of the benchmark, ZNW
        # 0.858962 s with every joint cruising, got the coast structure's 0.877152 s)
        sgn = np.sign(qfa - q0a)
        zp = znw_structure(znw, sgn)
        if zp is not None:
            zp = _at_rest(zp, sgn) if np.any(sgn == 0) else zp
            if best is None or zp.tf < best.plan.tf - 1e-12:
                out = restore_terminal(prob, zp, tol=1e-9, iterations=30)
                n_roll += out.n_rollouts
                keep(out, zp.notes[0] + ", ZNW's own motion restored on the planner's rollouts")
    if best is not None and best_bb is not None and best.plan is not best_bb.plan:
        motion, chk = None, None
    solve_time = time.perf_counter() - t_start
    tv = time.perf_counter()
    if best is None:
        te = None
        last = tried[-1] if tried else {}
        for o in tried:
            o.pop("_out", None)
        nearest = _nearest_miss(misses)
        why = ""
        if nearest is not None:
            how_n, o_n = nearest
            try:
                viol = limit_violations(arm, prob, o_n.plan)
            except (OcpError, ValueError, np.linalg.LinAlgError) as exc:
                viol = f"its limits could not be evaluated ({exc})"
            why = (f"; the nearest: {how_n} (t_f {o_n.plan.tf:.6f} s, {o_n.residual:.1e} off the terminal equations): "
                   f"{viol}")
        return MultiResult(MultiStatus.INFEASIBLE, False,
                           f"no structure met the terminal conditions within the limits ({len(tried)} tried; "
                           f"last residual {last.get('residual', float('nan')):.2e}){why}",
                           tf=float("nan"), switch_times=[[] for _ in range(n)], switch_positions=[[] for _ in range(n)],
                           patterns=["" for _ in range(n)], terminal_error=None, peak_torque_ratio=float("nan"),
                           peak_velocity_ratio=float("nan"), solve_time_s=solve_time, verify_time_s=0.0,
                           znw_status=znw_status, znw_tf=znw_tf, n_rollouts=n_roll, structures=tried, **common)
    status, message = MultiStatus.SOLVED, ""

    def check(pl: BangBangPlan, m: PhaseMotion | None = None):
        try:
            m = m if m is not None else simulate_plan(arm, pl, q0a)
            te_, pv_, ex_, sp_, msg_ = verify_plan(arm, pl, q0a, qfa, vmax, m)
            cr_ = cruise_torque_ratio(arm, pl, m)
            if not msg_ and cr_ > 1.0 + 1e-6:
                msg_ = TORQUE_MESSAGE.format(cr_)
            return m, te_, pv_, ex_, sp_, msg_, cr_
        except OcpError as exc:
            return None, None, float("nan"), 0.0, [[math.nan] * len(x) for x in pl.switches], str(exc), float("nan")

    def record(out: NlpOutcome, how: str) -> None:
        tried.append({"how": how, "patterns": out.plan.patterns(), "tf": out.plan.tf, "feasible": out.feasible,
                      "residual": out.residual, "path_margin": out.path_margin, "nlp": out.message})

    plan = best.plan
    motion, te, peak_v, excess, sw_pos, msg, cruise_ratio = check(plan, motion)
    if msg and te is not None:
        # the fixed-step rollouts were too coarse for this plan: re-solve its structure on 4x finer steps,
        # with the position limits it left backed off by twice the excess (the velocity limits by twice
        # the relative excess)
        back = 2.0 * excess if "position limit" in msg else 0.0
        tb = min(0.5, 1.0 - 1.0 / cruise_ratio) if msg.startswith(TORQUE_MESSAGE[:12]) else 0.0
        vb = min(0.1, 2.0 * (peak_v - 1.0)) if "velocity limit" in msg and np.isfinite(peak_v) else 0.0
        for h, off, tback, vback in ((shooter.h / 4.0, 0.0, 0.0, 0.0), (shooter.h, back, tb, vb),
                                     (shooter.h / 4.0, back, tb, vb)):
            if h == shooter.h and off == 0.0 and tback == 0.0 and vback == 0.0:
                continue
            fine = StructureProblem(shooter.with_step(h), q0a, qfa, prob.u_max, vmax * (1.0 - vback),
                                    prob.q_lower + off, prob.q_upper - off, prob.t_scale, v_active,
                                    torque_backoff=tback)
            out = solve_structure(fine, plan, max_iterations=max_iterations)
            n_roll += out.n_rollouts
            record(out, f"re-solved on {shooter.h / h:g}x finer steps, position limits backed off by {off:.3g}, "
                        f"locked torques by {tback:.3g}, velocity limits by {vback:.3g} (relative), after a "
                        f"failed re-simulation")
            if out.feasible:
                plan2 = out.plan.cleaned(COLLAPSE_FRACTION * out.plan.tf)
                res2 = check(plan2)
                if not res2[5]:
                    plan, (motion, te, peak_v, excess, sw_pos, msg, cruise_ratio), chk = plan2, res2, None
                    break
            if back == 0.0 and tb == 0.0 and vb == 0.0:
                break
    if msg:
        # the next-best structures that verify (at most three tried)
        for sd in sorted({id(o["_out"]): o["_out"] for o in tried if o.get("_out") is not None}.values(),
                         key=lambda o: o.plan.tf)[:4]:
            if sd.plan is plan or not sd.feasible:
                continue
            res2 = check(sd.plan)
            if not res2[5]:
                tried.append({"how": f"answer: the next-best verified structure (the best, {plan.tf:.6f} s, failed: "
                                     f"{msg})", "patterns": sd.plan.patterns(), "tf": sd.plan.tf, "feasible": True,
                              "residual": sd.residual, "path_margin": sd.path_margin, "nlp": sd.message})
                plan, (motion, te, peak_v, excess, sw_pos, msg, cruise_ratio), chk = sd.plan, res2, None
                break
    for o in tried:
        o.pop("_out", None)
    if msg.startswith(TORQUE_MESSAGE[:12]):
        status, message = MultiStatus.TORQUE_LIMIT_EXCEEDED, msg
    elif msg:
        status, message = MultiStatus.RESIMULATION_FAILED, msg
    # (on the bound on every bang arc; a plan with none, every joint locked all along, has only its torque arcs')
    banged = any(sum(b - a for i, a, b in plan.torque_arcs() if i == j) < plan.tf * (1.0 - 1e-12) for j in range(n))
    peak_tau = (max(1.0, cruise_ratio) if banged else cruise_ratio) if np.isfinite(cruise_ratio) else float("nan")
    pmp = None
    chk_c = None
    if pmp_check and te is not None and plan.has_cruise and not plan.has_mixed and not plan.has_levels \
            and not plan.has_accel:
        try:
            chk_c = cruise_switching_functions(arm, plan, prob, motion)
        except OcpError as exc:
            logger.info("multi: switching functions of the cruise plan failed: %s", exc)
    if pmp_check and te is not None and plan.has_mixed:
        pmp = {"passed": None, "message": "not checked: the plan has mixed arcs (a helper's torque set by its "
                                          "partner's bound), which the check's arc kinds do not cover"}
    elif pmp_check and te is not None and plan.has_levels:
        pmp = {"passed": None, "message": "not checked: the plan has level arcs (a constant interior torque), which "
                                          "the check's arc kinds do not cover"}
    elif pmp_check and te is not None and plan.has_accel:
        pmp = {"passed": None, "message": "not checked: the plan has acceleration arcs (a prescribed constant "
                                          "acceleration, its torque from the dynamics), which the check's arc kinds "
                                          "do not cover"}
    elif chk_c is not None:
        pmp = chk_c.to_dict()
    elif pmp_check and te is not None and plan.has_cruise:
        pmp = {"passed": None, "message": "not checked: the plan has locked arcs off a velocity limit (coast, rest or "
                                          "hold: a joint kept locked by choice, which no extremal does), or the check "
                                          "of its cruise arcs failed"}
    elif pmp_check and te is not None:
        if chk is None:
            try:
                chk = switching_functions(arm, plan, prob, motion, vmax if np.isfinite(vmax).any() else None)
            except OcpError:
                chk = None
        pmp = chk.to_dict() if chk is not None else None
    verify_time = time.perf_counter() - tv
    bb = None
    if plan.has_cruise and best_bb is not None:
        bb = {"tf": float(best_bb.plan.tf), "patterns": best_bb.plan.patterns(),
              "switch_times": [[float(t) for t in sw] for sw in best_bb.plan.switches],
              "first_sign": [float(x) for x in best_bb.plan.first_sign]}
    logger.info("multi on %s: %s tf=%.9g %s (%d rollouts) in %.3f s", arm.name, status, plan.tf, plan.patterns(),
                n_roll, solve_time)
    return MultiResult(status, status == MultiStatus.SOLVED, message, tf=float(plan.tf),
                       switch_times=[[float(t) for t in s] for s in plan.switches], switch_positions=sw_pos,
                       patterns=plan.patterns(), terminal_error=te, peak_torque_ratio=peak_tau, peak_velocity_ratio=peak_v,
                       solve_time_s=solve_time, verify_time_s=verify_time, znw_status=znw_status, znw_tf=znw_tf,
                       n_rollouts=n_roll, structures=tried, pmp=pmp, first_sign=[float(x) for x in plan.first_sign],
                       events=list(plan.events), bang_bang=bb,
                       partners=[[[int(b), float(sg)] for b, sg in pj] for pj in plan.partners] if plan.partners else
                       [[] for _ in range(n)],
                       accel_scale=None if plan.accel_scale is None else [float(a) for a in plan.accel_scale], **common)
