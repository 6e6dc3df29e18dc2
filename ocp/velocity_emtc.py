"""EMTC where velocity limits bind: direct transcription seeded from TOPP-RA, then boundary-arc refinement.

:func:`ocp.emtc.solve_emtc` takes this path first (instead of the bang-bang fast path of
:mod:`ocp.fast_path`, whose plans cannot cruise at a limit where a wrist's holding torque exceeds its
bound) when :func:`velocity_binds`: some joint's decoupled double integrator (full torque from rest
at ``q0``) would exceed its velocity limit. Stages (measured on the UR5-6 velocity-limited move of
``benchmarks/emtc_speed.py``, before: 22 s in the planner without a plan, then > 280 s in the first
unlifted direct solve of the multi-start without finishing):

1. **Seed**: the TOPP-RA motion on the straight joint-space path under the same torque and velocity
   limits (:mod:`ocp.toppra_bound`; a feasible motion, also the invariant's bound); without
   ``toppra``, the straight-line default guess.
2. **Direct transcription, coarse to fine**: :func:`ocp.core.direct.solve_direct` on the compiled
   lifted RK4 kernels (exact Hessians, :mod:`ocp.core.lifted`; velocity limits are simple bounds of
   the node states; variables scaled), ``coarse`` intervals from the seed, then ``fine`` intervals
   warm-started from it (within ``fine_max_iter`` iterations; past them the coarse solution is used).
   The fine solve and those of stage 4 also bound every interval's travel, ``|Δq_i| <= h v_max,i``
   (``travel_limits``; linear rows). No motion within the limits breaks them, but the RK4 step moves
   the position with the velocities of its stages, where the limits are not imposed, and without the
   rows the optimizer used them: on a random Panda-7 move the 80-interval t_f was 1.5738 s, below the
   velocity bound ``max_i |Δq_i|/v_max,i`` = 1.6443 s that no motion beats. The coarse cold start
   has none: their barrier terms push t_f up in IPOPT's first iterations (to 10 s on the UR5-6
   reference move; 36.8 s, and no convergence within 400 iterations, on the Panda-7 one). Measured on
   the random moves of ``benchmarks/near_min_time.py`` (the verified ``direct_verified`` motions, before
   -> with the rows): UR5-6, 10 moves, lower on all 10 by 0.01-3.2 % (move 7: 1.133624 -> 1.097722 s,
   whose 80-interval replay had passed a limit by 3.1 % and was run that much slower), median EMTC
   time 27.0 -> 15.5 s; UR5-3, 20 moves, within -0.59 % (#15, no longer run slower) and +0.03 % (the
   mesh values without the rows were that much too fast). The rows' relative margin
   (:data:`ocp.core.direct.TRAVEL_MARGIN`, 1e-6) keeps them apart from the node bounds of a cruising
   interval: without it the 162-interval solve of UR5-6 move 0 stopped at the iteration limit. The
   reference moves of ``benchmarks/emtc_speed.py``: UR5-6 0.323927 -> 0.323931 s (replay peak 1.0003 ->
   1.00005 of the limit), Panda-7 0.146092 -> 0.146096 s (1.0008 -> 1.00012).
3. **Boundary-arc refinement** (:func:`ocp.boundary_refine.refine_boundary`) of the structure read
   off the fine solution (arcs ``+ - s`` and boundary arcs ``c``/``k``), from IPOPT's warm start
   (the fine solution is near-optimal; the cold start pushed every phase duration at least 1e-2 s off
   zero: on the Panda-7 move t_f went from 0.1461 to 0.2797 s in 25 iterations), bounded by
   ``refine_max_iter`` iterations. Accepted when it converges to ``t_f <=`` the fine direct ``t_f``
   (1e-6 relative). Converges on the 2R test case (4 iterations) and on the UR5-3 reference move
   (0.332917644 s, ``-k+/-+c-/+csk+``, 17 iterations with casadi 3.8.1, 27 with 3.8.2, 0.6-0.9 s;
   direct 0.332954244 s); not on the UR5-6 and Panda-7 moves of the benchmark, nor on random UR5-3
   moves (below). Not run where some joint's interior arcs cover at least :data:`SLACK_SKIP` of the
   direct t_f (a slack joint, below): it has converged on no such move, and its 25 iterations (the
   budget then) took 2-9 s there. A structure whose refinement NLP has more equations than free
   variables (the random UR5-3 move "large" of ``reports/ur5``, ``+c-/+c-+/-k+``: one too many) is
   reported ``overconstrained`` and not run (:func:`ocp.core.ipopt.solve_nlp`).

4. **Mesh refinement of the direct value**, where stage 3 gives no extremal and the fine solve
   converged (:func:`_refined_direct`, :mod:`ocp.core.mesh_refinement`): every interval bisected and a node put
   where a joint is estimated to reach or leave its velocity limit inside an interval, solved again
   warm-started, while the last mesh step moved ``t_f`` by more than :data:`MESH_TOL` (0.1 %; the
   first step is the coarse-to-fine one) or the motion passes a velocity limit between nodes by more
   than :data:`MESH_EXCESS` (re-integrated with RK4 sub-steps), within ``mesh_rounds`` rounds and
   :data:`MESH_MAX_SIZE` intervals times coordinates. The benchmark's UR5-6 and Panda-7 reference
   moves need none (0.08 % and 0.05 % from 40 to 80 intervals, peaks 1.0003 and 1.0007 of the limit).

The caller (:func:`ocp.emtc.solve_emtc`) re-simulates whatever comes out independently and reports
``solved`` only for a refined, verified extremal that passes the state-constrained minimum principle
(:mod:`ocp.pontryagin_boundary`). Where the refined extremal fails it while a joint touches its limit at
its own switch (a point contact that the structure read off the mesh gives where the optimum rides the
limit a while), it refines once more with a short boundary arc there (:func:`contact_refinement`) and
checks that one. A direct value alone is ``direct_verified`` when its
torques (polished, and run slower where they pass a velocity limit between the nodes:
:mod:`ocp.direct_polish`) give a verified motion, else ``direct_only``.

**How far a ``direct_only`` value is from the minimum** (measured on the first random UR5-6 move of
``benchmarks/near_min_time.py --arms ur5-6 --n 3``, a 1.15 s move on which wrists 1 and 3 cruise at
their 3.2 rad/s for most of the motion; the velocity bound ``max |Δq_i|/v_max,i`` is 1.148181 s;
the meshes of stage 4, each solve warm-started from the previous one):

=========  ===========  ==================================================  =====================
intervals  t_f, s       its torques re-simulated: end error (rad, rad/s)    peak ``|v|``/limit
=========  ===========  ==================================================  =====================
80         1.161875     2.5e-4 / 2.7e-3                                     1.0277
162        1.154184     1.1e-5 / 4.5e-5                                     1.0016
325        1.153718     8.6e-7 / 2.0e-6                                     1.0003
=========  ===========  ==================================================  =====================

The 80-interval value is 0.7 % *above* the finer-mesh values (the piecewise-constant torques cost
more time than the velocity bulge between nodes gains), and its motion is no feasible motion either:
the stiff wrists (wrist 3: 1634 rad/s² from rest at its bound, at its limit within 2 ms) change
speed within one 14.5 ms interval, beyond what one RK4 step resolves, and pass the limit between the
nodes where it is imposed. This path returns the 162-interval value (21 s in all instead of 11 s):
the 325-interval mesh is beyond :data:`MESH_MAX_SIZE` for 6 coordinates (its solve takes 171 IPOPT
iterations, 50-62 s, crawling along the slack joints' flat valley, below). (The table is from
IPOPT's default MUMPS pivot tolerance; with this path's, ``_DIRECT_OPTIONS``, the 80- and 161-interval
values are 1.161886 and 1.154099 s, the latter's replay 3.2e-5 / 2.9e-4 from the target with a peak of
1.0017, in 23-27 s.)

**Why the refinement does not converge on UR5-6, Panda-7 and random UR5-3 moves** (measured; the
answer there is the direct value, ``direct_verified`` or ``direct_only``, no extremal):

* *Slack joints.* A joint with time to spare (the UR5 wrists, whose moves take 0.16-0.28 s of a
  0.324 s t_f at their limits; the Panda's joints 1, 2, 4; on random UR5-3 moves the pan or the lift
  while the elbow cruises at its limit) moves on long ``'s'`` arcs whose controls change t_f only
  through the dynamic coupling. The refinement NLP is flat and non-convex there: at a stalled UR5-6
  iterate (97 RK4 steps) the reduced Hessian has 212 dimensions, 187 eigenvalues below 1e-8 in
  magnitude, 13 negative down to -1.7e-6 (the largest 7e-5), the negative directions made of the
  wrists' and the elbow's stage accelerations, velocities and ``'s'`` controls. IPOPT becomes
  feasible within 5-10 iterations (UR5-6: t_f 0.323869 s vs direct 0.323927 s) and then needs an
  inertia correction at every iteration (Hessian perturbation 1e-4 to 1e-1); the dual infeasibility
  stalls at 2e-6 (tolerance 1e-10) and t_f creeps (a UR5-3 move with the elbow at -v_max throughout
  and pan/lift slack: 0.3715878, 0.3715390, 0.3715381 s after 5, 150, 300 iterations). Of 8 random
  UR5-3 moves (each with a slack joint) none converges in 150 iterations. On UR5-4 (the UR5-3 plus
  wrist 1) it fails, on the UR5-3 reference move (all three joints time-critical) it converges.
* *The slack joints' arcs move past the other joints' events.* The refinement keeps the order of all
  events; a slack joint's switch times want to cross other joints' events, so phases collapse to zero
  while others grow (UR5-4 with affine ``'s'`` controls: four phases collapse, three grow 5.7-9.9
  times beyond their guessed duration with their guessed number of RK4 steps; the re-simulation of
  that iterate ends 5e-4 rad off the target).
* *Fast joints exploit the discretization.* Joints that reach their velocity limit from rest within
  a few refinement steps (UR5 wrist 3: 1.9 ms; Panda joints 0, 2, 6: 0.9-1.4 ms; steps of 1.0 and
  0.46 ms) exceed the limit between nodes, where it is not imposed, and the optimizer uses it: their
  ``'s'`` controls oscillate from step to step (UR5 wrist 3 between -0.84 and +0.39 of its bound); at
  97 steps the re-simulated peak is 1.69 times the limit, at 320 steps on the Panda 1.007 (above the
  1e-3 the verification accepts, so even a converged Panda answer would be refused).
* *Coincident events.* Events of different joints at one mesh node (UR5-6: three pairs at one node;
  Panda-7: four pairs within one interval) become phases guessed at 0.2 % of t_f whose order is
  arbitrary; when the optimum reverses the order the phase collapses. With the held velocity pinned
  at both ends the collapsed phase has no constraint qualification (Panda-7: Hessian perturbation up
  to 1e14-1e15, 1.0-1.7 s an iteration, failed restoration); short phases are therefore held in
  acceleration form (:mod:`ocp.boundary_refine`), which removes that (25 iterations: 10.7 s instead of
  27.4 s) but not the slow crawl of the slack joints.

Tried without convergence within 100-150 iterations on these moves: detection thresholds (velocity
1e-3, torque 1e-2), warm and cold starts, IPOPT's adaptive barrier, a limited-memory Hessian, no NLP
scaling, other Hessian-perturbation settings, a diagonal control regularization 1e-6 to 1e-3 on the
``'s'`` controls, coarser ``'s'`` controls (a node every 4 to 400 steps), 640 steps, a slack wrist as
one ``'s'`` arc over the whole motion. Loosening the tolerance or the verification was not tried: it
would report a non-stationary point as an extremal. A refined answer on such moves needs the slack
joints resolved differently (no switching structure read off the 80-interval mesh, nor a free ``'s'``
arc, gave a stationary point) and the velocity limit imposed between RK4 nodes; both are open.

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .boundary_refine import detect_boundary_structure, refine_boundary
from .core.direct import DirectSolution, acceleration_scale, solve_direct
from .core.guess import Guess, default_guess
from .core.mesh_refinement import mesh_errors, refine_mesh
from .core.problem import TimeOptimalProblem
from .core.refine import RefinedSolution
from .core.structure import Arc

__all__ = ["VelocityPlan", "velocity_binds", "solve_velocity_limited", "direct_as_refined", "contact_structure",
           "contact_refinement", "SLACK_SKIP", "MESH_TOL", "MESH_EXCESS", "MESH_MAX_SIZE", "CONTACT_ARC_FRACTION"]

logger = logging.getLogger(__name__)

#: RK4 steps and IPOPT iterations of the boundary-arc refinement (``refine_steps``, ``refine_max_iter`` of
#: :func:`solve_velocity_limited`; :func:`contact_refinement` uses the same).
REFINE_STEPS = 320
REFINE_MAX_ITER = 40

#: The boundary-arc refinement is not run when some joint's interior (``'s'``) arcs cover at least this
#: fraction of the direct t_f (a slack joint). Measured on the direct solutions: the moves it converged
#: on have at most 0.04 (the 2R arm at 4 rad/s 0.00, the UR5-3 reference move 0.04); those it did not
#: converge on 0.57-1.00 (the five random UR5-3 moves of ``reports/ur5`` with a slack joint 0.57-1.00,
#: UR5-6 1.00 on its reference move and a random one, Panda-7 0.89-1.00), where its 25 iterations cost
#: 1-9 s for nothing.
SLACK_SKIP = 0.5

#: The direct value's mesh is refined (:mod:`ocp.core.mesh_refinement`) while the last refinement moved
#: ``t_f`` by more than this fraction, or some interval passes a velocity limit between its nodes by
#: more than :data:`MESH_EXCESS` of it.
MESH_TOL = 1e-3
#: See :data:`MESH_TOL`.
MESH_EXCESS = 1e-3
#: The finest mesh of that refinement has at most this many intervals times coordinates (an NLP-size
#: budget, not a time budget, so that the answer does not depend on the machine's load): 2R 600
#: intervals, UR5-3 400, UR5-6 200, Panda-7 171 (1000 until 2026-12-24, when the travel rows made the
#: Panda-7 meshes worth refining: with 1200 the third random Panda-7 move of ``benchmarks/near_min_time.py``,
#: ``resimulation_failed`` on 80 intervals, is ``direct_verified`` on 162, 0.693371 s, in 16 s instead of
#: 8 s; the first two stay ``resimulation_failed``, in 22 and 51 s instead of 11 and 13 s, their open
#: loops amplifying errors by 1.3e8 and 5.3e9; the other arms' mesh sequences, 80 -> ~162 -> ~325, keep
#: the same rounds). Measured on a random UR5-6 move (40/80/162/325
#: intervals: 1.174367/1.161875/1.154184/1.153718 s, 2, 6, 6 and 50-62 s): the 325-interval solve
#: crawls along the slack joints' flat valley for 171 IPOPT iterations at 0.3 s each (mostly MUMPS),
#: for 0.04 % of t_f. On a random Panda-7 move whose 80-interval replay ends 20 rad off (bang-bang
#: chatter), a 183-interval mesh (budget 2400) reached IPOPT's 250 iterations warm and cold (141 s
#: in all), and the answer stayed ``resimulation_failed``.
MESH_MAX_SIZE = 1200

#: IPOPT options of the direct solves of this path (the refinement makes ``t_f`` exact). MUMPS's pivot
#: tolerance is 1e-3 instead of IPOPT's 1e-6: the factorizations of these indefinite KKT systems are
#: then accurate enough for IPOPT's inertia test, and the solves stop crawling. Measured (coarse 40 and
#: fine 80 intervals, one process; 1e-6 -> 1e-3): Panda-7 reference move 16.8 -> 3.1 s, the fine solve
#: 134 iterations ending at the acceptable level (t_f 0.146099477 s) -> converged in 20 (0.146092470 s,
#: the same as SPRAL's); UR5-6 reference move 2.5 -> 1.1 s (0.323926918 -> 0.323926790 s); four random
#: UR5-3 moves with their mesh refinement 3.1/3.5/4.9/6.8 -> 2.7/1.7/5.2/4.6 s, t_f within 6e-6
#: relative, the last mesh converged where it stopped at the acceptable level; on a random UR5-6 move
#: the 161-interval refinement converged (1.102080 s) where it stopped at the iteration limit (34 -> 25 s;
#: on another 14 -> 23 s, that solve converged instead of acceptable, t_f 1.154184 -> 1.154099 s).
#: On 10 random UR5-6 moves the mesh refinement's solves converge on some where they stopped at the
#: iteration limit and the reverse on others (one: 0.898226 s at the acceptable level in 51
#: iterations -> the 160-interval solve at 250 iterations, 0.902109 s from 80 intervals; once more
#: with 1e-6 after such a failure gave 0.898662 s in 56 s instead of 12 s, not kept); EMTC's median
#: there 25.0 -> 25.8 s. 1e-4 was as fast on most of them and slower on two; 1e-8 took 34 s on the
#: Panda move without converging. (IPOPT's SPRAL, also in the casadi wheel, gave the Panda move's t_f in 7.5 s but was
#: 2-7x slower than MUMPS on the others.)
_DIRECT_OPTIONS: dict[str, Any] = {"lifted": True, "tol": 1e-7, "acceptable_tol": 1e-5, "max_iter": 400,
                                   "mumps_pivtol": 1e-3}


def velocity_binds(problem: TimeOptimalProblem) -> bool:
    """Whether some joint's decoupled double integrator, full torque from rest at ``q0`` for half of
    its move, would pass its velocity limit: ``sqrt(alpha_i |qf_i - q0_i|) > v_max,i`` with ``alpha_i``
    the acceleration of its full torque at ``q0`` (:func:`ocp.core.direct.acceleration_scale`)."""
    if problem.v_max is None:
        return False
    alpha = acceleration_scale(problem)
    peak = np.sqrt(alpha * np.abs(problem.qf - problem.q0))
    return bool(np.any(np.isfinite(problem.v_max) & (peak > problem.v_max)))


@dataclass
class VelocityPlan:
    """Outcome of :func:`solve_velocity_limited`.

    Attributes:
        direct: The fine direct solution (None when no direct solve converged).
        refined: The accepted boundary-arc refinement (None when not accepted; ``reason`` says why).
        structure: Per joint, the arcs read off the direct solution
            (:func:`ocp.boundary_refine.detect_boundary_structure`; empty without one).
        reason: What happened, one sentence.
        timings: Wall time of each stage, s (``seed``, ``coarse``, ``fine``, ``refine``).
        seed: ``"toppra"`` or ``"straight line"``.
        mesh: The direct solves, coarse to fine: ``(intervals, t_f, IPOPT status, converged)`` each
            (their spread is of the order of the mesh error of the direct value).
    """

    direct: DirectSolution | None
    refined: RefinedSolution | None
    structure: list[list[Arc]]
    reason: str
    timings: dict[str, float] = field(default_factory=dict)
    seed: str = ""
    mesh: list[tuple[int, float, str, bool]] = field(default_factory=list)

    @property
    def structure_patterns(self) -> list[str]:
        """Per joint, the pattern of :attr:`structure` (e.g. ``"+c-"``)."""
        return ["".join(a.kind for a in arcs) for arcs in self.structure]


def _toppra_guess(traj: Any, nodes: int) -> Guess:
    t = np.linspace(0.0, float(traj.duration), nodes + 1)
    return Guess(tf=float(traj.duration), t=t, q=np.asarray(traj(t)), v=np.asarray(traj(t, 1)))


def solve_velocity_limited(problem: TimeOptimalProblem, toppra_traj: Any = None, *, guess: Guess | None = None,
                           seed_name: str = "given", coarse: int = 40,
                           fine: int = 80, refine_steps: int = REFINE_STEPS, fine_max_iter: int = 250,
                           refine_max_iter: int = REFINE_MAX_ITER, slack_skip: float | None = SLACK_SKIP,
                           mesh_rounds: int = 3, mesh_tol: float = MESH_TOL,
                           mesh_max_size: int = MESH_MAX_SIZE, travel_limits: bool = True) -> VelocityPlan:
    """Direct transcription (coarse to fine), boundary-arc refinement, and where that gives no extremal
    the direct value on a refined mesh (see the module docstring).

    Args:
        problem: The problem (its ``inverse_dynamics`` is used by the kernels when set).
        toppra_traj: The TOPP-RA straight-path motion (seed), or None (straight-line guess).
        guess: A seed motion instead (e.g. the planner's verified motion), named ``seed_name``.
        coarse, fine: Mesh intervals of the two direct solves (80: on the UR5-6 move 33 IPOPT iterations
            from the coarse solution vs 74 with 100; on Panda-7 156 vs 232).
        fine_max_iter: IPOPT iterations of the fine solve; past them the coarse solution is used
            (iteration budgets, not wall time, so that the answer does not depend on the machine's load).
        refine_steps: RK4 steps of the refinement.
        refine_max_iter: IPOPT iterations of the refinement (the 2R test case converges in 4; the UR5-3
            reference move in 17 with casadi 3.8.1 and in 27 with 3.8.2, to the same t_f to 1e-15 -- the
            budget was 25 until 3.8.2; where slack joints make it crawl, more do not help: see the module
            docstring).
        slack_skip: The refinement is not run when some joint's interior (``'s'``) arcs cover at least
            this fraction of the fine direct solution's t_f (None: always run).
        mesh_rounds: Rounds of mesh refinement of the direct value when the boundary-arc refinement
            gives no extremal (:func:`_refined_direct`; 0: none).
        mesh_tol: A round follows while the last one moved t_f by more than this fraction (or the
            motion passes a velocity limit between nodes by more than :data:`MESH_EXCESS`).
        mesh_max_size: Intervals times coordinates of the finest mesh at most (:data:`MESH_MAX_SIZE`).
        travel_limits: Bound each interval's travel by its duration times the velocity limit in the fine
            and the mesh-refinement direct solves, which are warm-started (``travel_limits`` of
            :func:`ocp.core.direct.solve_direct`; see the module docstring).
    """
    plan = _direct_and_boundary(problem, toppra_traj, coarse=coarse, fine=fine, refine_steps=refine_steps,
                                fine_max_iter=fine_max_iter, refine_max_iter=refine_max_iter, slack_skip=slack_skip,
                                seed_guess=guess, seed_name=seed_name, travel_limits=travel_limits)
    if plan.refined is not None or plan.direct is None or int(mesh_rounds) <= 0:
        return plan
    if not (len(plan.mesh) > 1 and plan.mesh[-1][3]):
        # (on a random Panda-7 move the 88-interval refinement of the coarse value reached IPOPT's
        # iteration limit too, warm and then cold: 35 s for nothing)
        plan.reason += "; no mesh refinement: the fine direct solve did not converge"
    else:
        t0 = time.perf_counter()
        plan.direct, note = _refined_direct(problem, plan.direct, plan.mesh, rounds=int(mesh_rounds), tol=float(mesh_tol),
                                            max_intervals=int(mesh_max_size) // problem.n, max_iter=int(fine_max_iter),
                                            travel_limits=travel_limits)
        plan.timings["mesh"] = time.perf_counter() - t0
        if plan.direct.mesh is not None:  # the arcs as the finest mesh resolves them
            plan.structure = detect_boundary_structure(plan.direct, problem)
        plan.reason += f"; {note}"
    return plan


def _refined_direct(problem: TimeOptimalProblem, sol: DirectSolution, mesh: list[tuple[int, float, str, bool]], *,
                    rounds: int, tol: float, max_intervals: int, max_iter: int,
                    travel_limits: bool = True) -> tuple[DirectSolution, str]:
    """The direct solution ``sol`` solved again on refined meshes (:func:`ocp.core.mesh_refinement.refine_mesh`,
    warm-started from the previous mesh) while the last refinement moved ``t_f`` by more than ``tol``
    (the first by the change from the previous entry of ``mesh``) or some interval passes a velocity
    limit between its nodes by more than :data:`MESH_EXCESS`; each solve is appended to ``mesh``.
    Returns the finest converged solution and a note on the rounds."""
    prev = next((tf for _k, tf, _st, ok in reversed(mesh[:-1]) if ok and math.isfinite(tf)), math.nan)
    done = 0
    why = ""
    for _ in range(rounds):
        errs = mesh_errors(problem, sol)
        change = abs(prev - sol.tf) / sol.tf if math.isfinite(prev) else math.inf
        excess = float(np.max(errs.excess)) if errs.excess.size else -1.0
        if change <= tol and excess <= MESH_EXCESS:
            why = (f"t_f moved {100 * change:.3f} % in the last mesh step and no interval passes a velocity limit by "
                   f"more than {MESH_EXCESS:g} between its nodes")
            break
        frac, junctions = refine_mesh(problem, sol)
        if frac.size > max_intervals:
            still = (f"t_f moved {100 * change:.3f} % in the last mesh step" if change > tol else
                     f"the motion passes a velocity limit by {excess:.2g} of it between nodes")
            why = (f"{still}, but the next mesh ({frac.size} intervals) exceeds the budget of {max_intervals} intervals "
                   f"for {problem.n} coordinate{'s' if problem.n != 1 else ''}")
            break
        new = solve_direct(problem, frac.size, sol.as_guess(), {**_DIRECT_OPTIONS, "max_iter": max_iter}, warm=True,
                           mesh=frac, travel_limits=travel_limits)
        if not new.found and "Maximum_Iterations" not in new.status:
            # the warm start's small barrier can fail to restore the new nodes: once cold
            logger.info("velocity path: warm solve on %d intervals failed (%s), once more cold", frac.size, new.status)
            new = solve_direct(problem, frac.size, sol.as_guess(), {**_DIRECT_OPTIONS, "max_iter": max_iter},
                               mesh=frac, travel_limits=travel_limits)
        mesh.append((int(frac.size), float(new.tf), str(new.status), bool(new.found)))
        logger.info("velocity path: mesh refinement %d -> %d intervals (%d velocity-limit junctions): tf %.9g (%s)",
                    sol.nodes, frac.size, junctions, new.tf, new.status)
        if not new.found:
            why = f"the solve on {frac.size} intervals did not converge ({new.status})"
            break
        prev, sol = sol.tf, new
        done += 1
    else:
        why = f"{rounds} rounds, the budget"
    return sol, f"mesh refinement of the direct value: {done} round{'s' if done != 1 else ''} ({why})"


def _direct_and_boundary(problem: TimeOptimalProblem, toppra_traj: Any, *, coarse: int, fine: int, refine_steps: int,
                         fine_max_iter: int, refine_max_iter: int, slack_skip: float | None,
                         seed_guess: Guess | None = None, seed_name: str = "given",
                         travel_limits: bool = True) -> VelocityPlan:
    """Stages 1-3 of the module docstring (see :func:`solve_velocity_limited`)."""
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if seed_guess is not None:
        seed, guess = seed_name, seed_guess
    else:
        seed = "toppra" if toppra_traj is not None else "straight line"
        guess = _toppra_guess(toppra_traj, coarse) if toppra_traj is not None else default_guess(problem, coarse)
    timings["seed"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    # (no travel rows in this cold start: IPOPT's first barrier terms of 2nN rows, each looser with a
    # longer t_f, push t_f up: 10.0 s on the UR5-6 reference move, 36.8 s and 400 iterations, 93 s,
    # without convergence on the Panda-7 one)
    sol_c = solve_direct(problem, coarse, guess, dict(_DIRECT_OPTIONS))
    timings["coarse"] = time.perf_counter() - t1
    mesh = [(int(coarse), float(sol_c.tf), str(sol_c.status), bool(sol_c.found))]
    if not sol_c.found:
        return VelocityPlan(None, None, [], f"the coarse direct solve ({coarse} intervals, {seed} seed) did not "
                            f"converge ({sol_c.status})", timings, seed, mesh)
    t2 = time.perf_counter()
    sol_f = solve_direct(problem, fine, sol_c.as_guess(), {**_DIRECT_OPTIONS, "max_iter": int(fine_max_iter)},
                         warm=True, travel_limits=travel_limits)
    timings["fine"] = time.perf_counter() - t2
    mesh.append((int(fine), float(sol_f.tf), str(sol_f.status), bool(sol_f.found)))
    note = ""
    if not sol_f.found:
        note = (f"the fine direct solve ({fine} intervals) did not converge ({sol_f.status}), the coarse one "
                f"({coarse} intervals) is used; ")
        sol_f = sol_c
    structure = detect_boundary_structure(sol_f, problem)
    pats = ["".join(a.kind for a in arcs) for arcs in structure]
    cover = [sum(a.duration for a in arcs if a.kind == "s") / float(sol_f.tf) for arcs in structure]
    j_slack = int(np.argmax(cover)) if cover else -1
    if slack_skip is not None and cover and cover[j_slack] >= slack_skip:
        return VelocityPlan(sol_f, None, structure, note + f"boundary-arc refinement of {'/'.join(pats)} not run: joint "
                            f"{j_slack} is on interior ('s') arcs for {100 * cover[j_slack]:.0f} % of the motion, a "
                            f"joint with time to spare, on which the refinement NLP is flat (it converged on no such "
                            f"move; ocp.velocity_emtc)", timings, seed, mesh)
    t3 = time.perf_counter()
    try:
        ref = _refine(problem, structure, sol_f, refine_steps, refine_max_iter)
    except Exception as exc:  # noqa: BLE001 - reported, the direct value remains
        timings["refine"] = time.perf_counter() - t3
        return VelocityPlan(sol_f, None, structure, note + f"boundary-arc refinement of {'/'.join(pats)} failed: {exc}",
                            timings, seed, mesh)
    timings["refine"] = time.perf_counter() - t3
    if not ref.found:
        return VelocityPlan(sol_f, None, structure, note + f"boundary-arc refinement of {'/'.join(pats)} did not converge "
                            f"({ref.status}, {timings['refine']:.1f} s)", timings, seed, mesh)
    if not ref.tf <= sol_f.tf * (1.0 + 1e-6):
        return VelocityPlan(sol_f, None, structure, note + f"boundary-arc refinement of {'/'.join(pats)} ended above the direct "
                            f"t_f ({ref.tf:.9g} vs {sol_f.tf:.9g} s): the structure read off the mesh is wrong",
                            timings, seed, mesh)
    if ref.path_violation > 1e-6:
        return VelocityPlan(sol_f, None, structure, f"boundary-arc refinement violates the state bounds by "
                            f"{ref.path_violation:.2g}", timings, seed, mesh)
    logger.info("velocity path: direct %d/%d tf=%.9g, refined %s tf=%.12g (%s)", coarse, fine, sol_f.tf,
                "/".join(ref.patterns), ref.tf, ", ".join(f"{k} {v:.2f}s" for k, v in timings.items()))
    return VelocityPlan(sol_f, ref, structure, note + "ok", timings, seed, mesh)


#: Width of the boundary arc :func:`contact_refinement` puts at a contact, as a fraction of t_f (the
#: refinement sets its length; a random 2R move at 2 rad/s: 6 ms of 0.948 s).
CONTACT_ARC_FRACTION = 5e-3


def contact_structure(structure: list[list[Arc]], refined: RefinedSolution,
                      contacts: list[tuple[int, float, int, bool]]) -> list[list[Arc]] | None:
    """``structure`` with a short boundary arc (``'c'`` at +v_max, ``'k'`` at -v_max, by the sign of the
    speed; :data:`CONTACT_ARC_FRACTION` of t_f wide) at every contact where a joint touches its limit at
    its own switch (``contacts`` as :attr:`ocp.pontryagin.PontryaginCheck.contacts`, on ``refined``'s
    time, mapped onto the structure's by the ratio of their t_f); None when there is none."""
    tf_s = max(a.t_end for arcs in structure for a in arcs)
    scale = tf_s / float(refined.tf)
    out = [list(arcs) for arcs in structure]
    changed = False
    for j, t_c, o, at_switch in contacts:
        if not at_switch:
            continue
        arcs = out[j]
        edges = [k for k in range(len(arcs) - 1) if {arcs[k].kind, arcs[k + 1].kind} == {"+", "-"}]
        if not edges:
            continue
        k = min(edges, key=lambda k: abs(arcs[k].t_end - t_c * scale))
        a, b = arcs[k], arcs[k + 1]
        half = 0.5 * min(CONTACT_ARC_FRACTION * tf_s, a.t_end - a.t_start, b.t_end - b.t_start)
        t_b = a.t_end
        arcs[k:k + 2] = [Arc(a.kind, a.t_start, t_b - half), Arc("c" if o > 0 else "k", t_b - half, t_b + half),
                         Arc(b.kind, t_b + half, b.t_end)]
        changed = True
    return out if changed else None


def _refine(problem: TimeOptimalProblem, structure: list[list[Arc]], direct: DirectSolution, refine_steps: int,
            refine_max_iter: int) -> RefinedSolution:
    """The boundary-arc refinement of ``structure`` from ``direct`` (IPOPT's warm start only, at most
    ``refine_max_iter`` iterations, ``refine_steps`` RK4 steps); raises what it raises."""
    return refine_boundary(problem, structure, direct, steps_total=refine_steps, warm=True, cold_fallback=False,
                           ipopt_options={"max_iter": int(refine_max_iter)})


def contact_refinement(problem: TimeOptimalProblem, plan: VelocityPlan, contacts: list[tuple[int, float, int, bool]],
                       refine_steps: int = REFINE_STEPS, refine_max_iter: int = REFINE_MAX_ITER) -> RefinedSolution | None:
    """The boundary-arc refinement once more, on :func:`contact_structure` of the plan's structure: where
    the plan's refined extremal touches a limit at a joint's own switch and fails the minimum principle, the
    joint may have to ride its limit a while there (a random 2R move at 2 rad/s: the elbow's point
    contact fails it, max |H| 1.4e-3; with a 6 ms arc there the refinement gives t_f 2.1e-6 s lower and
    passes, 2.6e-6). The same settings and acceptance as the first refinement (found, not above the
    direct t_f, within the state bounds); None otherwise or without such a contact."""
    ok = plan.direct is not None and plan.refined is not None
    structure = contact_structure(plan.structure, plan.refined, contacts) if ok else None
    if structure is None:
        return None
    try:
        ref = _refine(problem, structure, plan.direct, refine_steps, refine_max_iter)
    except Exception as exc:  # noqa: BLE001 - reported, the first answer remains
        logger.info("velocity path: refinement with contact arcs failed: %s", exc)
        return None
    if not ref.found or not ref.tf <= plan.direct.tf * (1.0 + 1e-6) or ref.path_violation > 1e-6:
        logger.info("velocity path: refinement with contact arcs not accepted (%s, tf %.9g)", ref.status, ref.tf)
        return None
    return ref


def direct_as_refined(sol: DirectSolution) -> RefinedSolution:
    """A direct solution as a :class:`RefinedSolution` of ``N`` constant-control phases (for its
    independent re-simulation only; ``found`` is False: it is not a refined extremal)."""
    n = sol.tau.shape[1]
    N = sol.tau.shape[0]
    tf = float(sol.tf)
    return RefinedSolution(
        found=False, status="direct (mesh-limited)", tf=tf, switching_times=[[] for _ in range(n)],
        patterns=["" for _ in range(n)], structure=[], input_patterns=[],
        phase_durations=np.full(N, tf / N) if sol.mesh is None else np.diff(np.asarray(sol.t, float)),
        phase_kinds=["s" * n] * N, collapsed_phases=[], spurious_arcs=[], t=np.asarray(sol.t, float),
        q=np.asarray(sol.q, float), v=np.asarray(sol.v, float), tau=np.asarray(sol.tau, float),
        terminal_defect=math.nan, iterations=sol.iterations, solve_time_s=sol.solve_time_s,
        _phase_controls=[[np.full(2, sol.tau[k, j]) for j in range(n)] for k in range(N)],
    )
