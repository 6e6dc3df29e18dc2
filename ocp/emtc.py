"""Exact minimum-time control (EMTC) of a :class:`znw_pin.Arm`, warm-started from ZNW.

:func:`solve_emtc` builds a :class:`ocp.transcription.TimeOptimalProblem` from an arm
(CasADi ABA dynamics, torque bounds ``arm.effort_limit``, joint limits
``arm.q_lower``/``arm.q_upper``), solves it from several starts (the ZNW solution,
the straight-line default and seeded random perturbations), refines the switching
times and re-simulates the refined control with an independent integrator
(SciPy ``solve_ivp`` DOP853 on ``pinocchio.aba``).

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, times s.

Every refined solution is checked against the minimum principle
(:func:`ocp.pontryagin.check_pontryagin`: costates by backward integration on Pinocchio's ABA
derivatives, ``H ≡ 0``, ``τ_i = −τ_max,i·sign(S_i)``, ``S_i ≈ 0`` on unsaturated arcs);
:attr:`EmtcResult.pmp_ok` is its verdict.

The module logs to ``logging.getLogger("ocp")`` (silent unless configured).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from znw_pin import Arm, ZnwResult, holding_torque, solve_znw
from znw_pin.exceptions import ConfigurationError
from znw_pin.result import StrEnum, TerminalError, joint_record, result_envelope

from znw_pin.casadi_dynamics import forward_dynamics
from znw_pin.compiled import reporting_compile_time
from .exceptions import OcpError
from . import compiled_nlp as _compiled_nlp  # noqa: F401 - registers the kernel compiler
from .global_audit import AUDIT_MAX_JOINTS, AUDIT_NODES, AUDIT_STARTS, AuditResult, audit_extremal
from .invariants import PLANNER_RTOL, InvariantCheck, check_planner, check_toppra, check_velocity_bound, check_znw
from .core.resimulation import sample_dense
from .continuity_polish import polish_continuity
from .direct_polish import RTOL as RESIM_RTOL, open_loop_gain, polish_direct, time_scaled
from .phase_simulation import INTEGRATOR, PhaseMotion, interval_defects, simulate_phases
from .verification import VERIFY_POSITION_EXCESS_TOL, VERIFY_POSITION_TOL, VERIFY_VELOCITY_TOL, velocity_limit
from .pontryagin import PontryaginCheck, check_pontryagin
from .tracking_check import track_motion
from .velocity_emtc import (MESH_TOL, VelocityPlan, contact_refinement, direct_as_refined, solve_velocity_limited,
                            velocity_binds)
from .transcription import Guess, RefinedSolution, TimeOptimalProblem, default_guess, solve

__all__ = ["EmtcResult", "EmtcStatus", "LocalOptimum", "build_problem", "solve_emtc", "resimulate", "velocity_limit",
           "VERIFY_POSITION_TOL", "VERIFY_VELOCITY_TOL", "DIRECT_REPLAY_POSITION_TOL", "DIRECT_REPLAY_VELOCITY_EXCESS"]

logger = logging.getLogger(__name__)


#: Guesses of the direct multi-start when ``solve_emtc(starts=None)`` falls back to it.
DEFAULT_STARTS = 4

#: On arms with at least this many joints, where the velocity limits do not bind and the planner has no
#: bang-bang plan for the fast path, ``solve_emtc(starts=None)`` takes the direct path of
#: :mod:`ocp.velocity_emtc` (one TOPP-RA-seeded lifted direct solve, 40 -> 80 intervals, the refinement,
#: the direct value polished and verified) instead of the multi-start, and returns its answer when it is
#: verified. UR5-6 torque only, random_3 of ``reports/ur5`` (the planner's answer is a coast plan):
#: ``direct_verified`` 0.239553 s in about 10 s (5.6 s of it the path), against the 4-start multi-start's
#: 0.239523 s in 333-337 s (``local_optimum``: its refined structure fails the Pontryagin check). On fewer
#: joints the multi-start takes seconds.
DIRECT_PATH_JOINTS = 4


class EmtcStatus(StrEnum):
    """Status of :func:`solve_emtc`.

    * ``solved``: switching times refined to an exact bang-bang(-singular) extremal, re-simulated
      independently to rest at the target (``found`` is True).
    * ``direct_only``: only the mesh-limited direct value is available (the refinement does not
      handle the structure or did not converge); ``found`` is False. On the velocity-limited path
      (:mod:`ocp.velocity_emtc`) its piecewise-constant torques are still re-simulated independently:
      ``terminal_error``, ``peak_torque_ratio`` and ``peak_velocity_ratio`` are those of that motion
      and the message says why the refinement was not accepted.
    * ``direct_verified``: the velocity-limited path's direct value (mesh-limited, not an exact
      extremal: no Pontryagin check; or the same path's without velocity limits, the direct path of
      :data:`DIRECT_PATH_JOINTS` or after a mesh-limited multi-start), whose piecewise-constant
      torques -- as they are, or polished so that the exact motion ends at rest at the target
      (:mod:`ocp.direct_polish`, on the torques off their bounds; where they pass a velocity limit
      between the nodes, the motion run that much slower first, so ``tf`` is then above the mesh
      value) -- are re-simulated independently to rest at the target within the torque, velocity
      and position limits (velocity up to :data:`VELOCITY_EXCESS_TOL`, position up to
      :data:`ocp.verification.VERIFY_POSITION_EXCESS_TOL`): a feasible motion, so ``tf`` is an upper
      bound of the minimum, not the minimum (other verified motions can be faster: the planner's on
      some random UR5-6 moves); ``found`` is True and ``refined`` holds those torques.
    * ``not_converged``: no direct solve converged.
    * ``resimulation_failed``: the refined control, re-simulated independently, misses the target; or,
      on the velocity-limited path, the direct value's torques replayed open loop leave the target or
      the velocity limits by more than :data:`DIRECT_REPLAY_POSITION_TOL` /
      :data:`DIRECT_REPLAY_VELOCITY_EXCESS` (the mesh does not resolve the arm's dynamics: ``tf`` is the
      discretized model's optimum, not a time of the arm; ``found`` is False).
    * ``local_optimum``: a verified extremal (``found`` is True: refined and re-simulated; on the
      velocity-limited path also a ``direct_verified`` motion), but an
      invariant of :mod:`ocp.invariants` failed even after extra starts -- a feasible motion of the
      same problem (ZNW or the TOPP-RA straight path) is faster, so this is *not* the minimum;
      :attr:`EmtcResult.message` says which. Also the multi-start's refined motion that fails the
      Pontryagin check (``pmp_ok`` False: verified, but not an extremal, so not the minimum either).
    """

    SOLVED = "solved"
    LOCAL_OPTIMUM = "local_optimum"
    DIRECT_ONLY = "direct_only"
    DIRECT_VERIFIED = "direct_verified"
    NOT_CONVERGED = "not_converged"
    RESIMULATION_FAILED = "resimulation_failed"


@dataclass(frozen=True)
class LocalOptimum:
    """One distinct direct optimum of the multi-start: its final time (s) and per-joint patterns."""

    tf: float
    patterns: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"tf": self.tf if math.isfinite(self.tf) else None, "patterns": list(self.patterns)}


@dataclass
class EmtcResult:
    """Outcome of :func:`solve_emtc`.

    Attributes:
        status: An :class:`EmtcStatus`.
        found: True when the answer is verified: refined (exact) and re-simulated independently to
            rest at the target (within :data:`VERIFY_POSITION_TOL`, :data:`VERIFY_VELOCITY_TOL`).
        message: Why (empty when there is nothing to add).
        arm: Arm name.
        tf: Minimum time, s (nan when no direct solve converged).
        joint_names: Names of the moving joints.
        q0, qf: Start and target configurations, rad or m.
        effort_limit: Torque/force bounds, N·m or N.
        switch_times: Per joint, the switching instants, s.
        patterns: Per joint, the arc pattern (e.g. ``"+-"``, ``"-+-"``; ``s`` = unsaturated).
        local_optima: Distinct direct optima, sorted by tf.
        terminal_error: Re-simulation error of the refined control (None if not refined).
        peak_torque_ratio: max_i max_t |tau_i| / effort_limit_i of the solution.
        peak_velocity_ratio: max_i max_t |q̇_i| / URDF velocity limit_i (nan if not refined; 0 where
            the URDF gives none). Above 1, the motion is faster than the URDF allows (see
            ``velocity_limits``).
        velocity_limits: Whether the URDF velocity limits were imposed.
        pmp_ok: Verdict of the Pontryagin check (None when not applicable, e.g. not refined or a
            joint limit active).
        pmp: The Pontryagin check with costates and switching functions (None if not refined).
        solve_time_s: Wall time of the whole solve (including the ZNW warm start), s.
        compile_time_s: The part of ``solve_time_s`` spent generating and compiling this arm's C
            kernels, a one-time cost (cached on disk; 0 when they were), s
            (:func:`znw_pin.compiled.compile_seconds`).
        znw_tf: ZNW t_f of the warm start, s (nan if ZNW found no solution).
        units: Position unit per joint ("rad" or "m").
        refined: The refined solution (not serialized).
    """

    status: EmtcStatus
    found: bool
    tf: float
    joint_names: tuple[str, ...]
    switch_times: list[list[float]]
    patterns: list[str]
    local_optima: list[LocalOptimum]
    terminal_error: TerminalError | None
    peak_torque_ratio: float
    peak_velocity_ratio: float
    pmp_ok: bool | None
    solve_time_s: float
    znw_tf: float
    message: str = ""
    arm: str = ""
    q0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qf: np.ndarray = field(default_factory=lambda: np.zeros(0))
    effort_limit: np.ndarray = field(default_factory=lambda: np.zeros(0))
    units: tuple[str, ...] = ()
    velocity_limits: bool = True
    refined: RefinedSolution | None = field(default=None, repr=False)
    pmp: PontryaginCheck | None = field(default=None, repr=False)
    method: str = "emtc"
    invariants: list[InvariantCheck] = field(default_factory=list)
    #: The fast path's global audit (:mod:`ocp.global_audit`), None when it did not run.
    audit: AuditResult | None = field(default=None, repr=False)
    #: The velocity path's direct solves, coarse to fine, as ``{"intervals", "tf", "status", "converged"}`` (empty
    #: elsewhere): for a ``direct_only`` value their spread is of the order of its mesh error.
    direct_mesh: list[dict[str, Any]] = field(default_factory=list)
    compile_time_s: float = 0.0

    def switch_positions(self) -> list[list[float]] | None:
        """Per joint, its positions at its switching instants, rad or m (None when not refined)."""
        if self.refined is None:
            return None
        t = np.asarray(self.refined.t, dtype=float)
        q = np.asarray(self.refined.q, dtype=float)
        return [[float(np.interp(ts, t, q[:, i])) for ts in sw] for i, sw in enumerate(self.switch_times)]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict in the common result shape (:func:`znw_pin.result.result_envelope`); the
        EMTC-specific fields (``pmp_ok``, ``pmp``, ``local_optima``, ``peak_velocity_ratio``,
        ``znw_tf``, ``velocity_limits``, ``invariants``, ``audit``) are nested under ``"emtc"``."""
        sw_pos = self.switch_positions()
        joints = []
        for i, name in enumerate(self.joint_names):
            joints.append(joint_record(
                name, self.units[i] if self.units else None,
                self.q0[i] if i < self.q0.size else math.nan, self.qf[i] if i < self.qf.size else math.nan,
                self.effort_limit[i] if i < self.effort_limit.size else math.nan,
                switch_times=self.switch_times[i] if i < len(self.switch_times) else [],
                switch_positions=sw_pos[i] if sw_pos is not None else None,
                pattern=self.patterns[i] if i < len(self.patterns) else None,
            ))
        return result_envelope(
            method=self.method, arm=self.arm, status=self.status, found=self.found, message=self.message,
            tf=self.tf, solve_time_s=self.solve_time_s, terminal_error=self.terminal_error,
            peak_torque_ratio=self.peak_torque_ratio, joints=joints,
            specific={"emtc": {
                "pmp_ok": self.pmp_ok,
                "pmp": self.pmp.to_dict() if self.pmp is not None else None,
                "local_optima": [o.to_dict() for o in self.local_optima],
                "peak_velocity_ratio": self.peak_velocity_ratio,
                "velocity_limits": self.velocity_limits,
                "znw_tf": self.znw_tf,
                "invariants": [c.to_dict() for c in self.invariants],
                "audit": self.audit.to_dict() if self.audit is not None else None,
                "direct_mesh": list(self.direct_mesh),
                "compile_time_s": self.compile_time_s,
            }},
        )


def _znw_guess(traj: Any, tf: float) -> Guess | None:
    """ZNW trajectory as a Guess (duplicate event instants removed; last sample kept)."""
    t = np.asarray(traj.t, dtype=float)
    if t.size < 2 or not math.isfinite(tf) or tf <= 0:
        return None
    keep = np.append(np.diff(t) > 1e-12, True)
    t = t[keep]
    if t.size < 2:
        return None
    return Guess(tf=float(tf), t=t, q=np.asarray(traj.q)[keep], v=np.asarray(traj.v)[keep],
                 tau=np.asarray(traj.tau)[keep])


def _perturbed_guess(problem: TimeOptimalProblem, nodes: int, rng: np.random.Generator) -> Guess:
    """Straight-line default with a random re-timing and random sine bumps in q (v, tau by inverse dynamics)."""
    base = default_guess(problem, nodes)
    tf = float(np.clip(base.tf * rng.uniform(0.7, 1.4), *problem.tf_bounds))
    s = np.linspace(0.0, 1.0, nodes + 1)
    dq = problem.qf - problem.q0
    scale = np.maximum(np.abs(dq), 0.1 * float(np.max(np.abs(dq))))
    q = base.q.copy()
    for k in (1, 2, 3):
        amp = rng.normal(0.0, 0.3 / k, size=problem.n) * scale
        q += np.outer(np.sin(math.pi * k * s) ** 2, amp)
    lo, hi = problem.q_bounds
    q = np.clip(q, lo, hi)
    return Guess(tf=tf, t=s * tf, q=q)


def resimulate(arm: Arm, ref: RefinedSolution, q0: np.ndarray, qf: np.ndarray,
               motion: PhaseMotion | None = None) -> TerminalError:
    """Terminal error of the refined control re-simulated on ``pinocchio.aba`` (DOP853, rtol 1e-11,
    phase by phase; see :mod:`ocp.phase_simulation`). ``motion``: an existing re-simulation."""
    m = motion if motion is not None else simulate_phases(arm.model, ref, q0)
    n = arm.model.nv
    x = m.end_state
    return TerminalError.from_state(x[:n], x[n:], qf, INTEGRATOR, float(m.bounds[-1]))


def build_problem(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None = None, *,
                  velocity_limits: bool = True) -> TimeOptimalProblem:
    """The time-optimal problem of ``arm`` from rest at ``q0`` to rest at ``qf`` (default zeros).

    Dynamics: CasADi ABA of ``arm.model``; bounds: ``arm.effort_limit`` (N·m or N) and the joint
    limits ``arm.q_lower``/``arm.q_upper`` (rad or m). With ``velocity_limits`` (the default, as
    for ZNW) the velocity limits (:func:`velocity_limit`) are imposed too; ``False`` gives the
    thesis' torque-only problem. The thesis arms' 100 rad/s is never reached, so it does not change
    their numbers.
    """
    q0a = arm.as_configuration(q0, "q0")
    qfa = np.zeros(arm.n) if qf is None else arm.as_configuration(qf, "qf")
    vmax = velocity_limit(arm) if velocity_limits else None
    if vmax is not None and not np.any(np.isfinite(vmax)):
        vmax = None
    return TimeOptimalProblem(
        v_max=vmax,
        dynamics=forward_dynamics(arm.model),
        q0=q0a,
        qf=qfa,
        u_max=np.asarray(arm.effort_limit, dtype=float),
        q_lower=np.asarray(arm.q_lower, dtype=float),
        q_upper=np.asarray(arm.q_upper, dtype=float),
    )


@reporting_compile_time
def solve_emtc(
    arm: Arm,
    q0: Sequence[float],
    qf: Sequence[float] | None = None,
    *,
    nodes: int = 100,
    starts: int | None = None,
    seed: int = 0,
    refine: bool = True,
    znw_warm_start: bool = True,
    ipopt_options: dict[str, Any] | None = None,
    refine_options: dict[str, Any] | None = None,
    velocity_limits: bool = True,
    znw_result: ZnwResult | None = None,
    check_invariants: bool = True,
    audit: bool = True,
) -> EmtcResult:
    """Exact minimum-time rest-to-rest motion ``q0 -> qf`` of ``arm`` under ``|tau_i| <= effort_limit_i``.

    Args:
        arm: The arm (see :func:`znw_pin.load_arm`).
        q0: Start configuration (rest), rad or m.
        qf: Target configuration (rest), rad or m; default zeros.
        nodes: Mesh intervals of the direct multiple-shooting solves.
        starts: Number of initial guesses of the direct multi-start: ZNW, straight line, then
            ``starts - 2`` random ones. ``None`` (default): where the velocity limits bind
            (:func:`ocp.velocity_emtc.velocity_binds`), first the velocity-limited path
            (:mod:`ocp.velocity_emtc`: TOPP-RA seed, lifted direct 40 -> 80 intervals, boundary-arc
            refinement of :mod:`ocp.boundary_refine`), returned as ``solved`` (refined, re-simulated
            independently, boundary-arc torques interior, invariants), ``direct_verified`` (refinement
            not accepted; the direct value on a refined mesh while t_f still moves by more than 0.1 %,
            its torques polished into a verified motion, :mod:`ocp.direct_polish`) or ``direct_only``
            (the same, not verified; its motion re-simulated) -- the multi-start, which has no boundary
            arcs, is not run then. Otherwise first the fast path
            (:mod:`ocp.fast_path`: a bang-bang plan of :func:`ocp.near_min_time.solve_multi` refined
            directly by :func:`ocp.bang_refine.refine_bang_bang`); it is returned -- without
            the direct multi-start, which the message says -- only when it is verified (independent
            re-simulation), passes the Pontryagin check and no invariant fails; otherwise the
            multi-start runs with :data:`DEFAULT_STARTS` guesses (when a plan of the fast path cruised
            at a velocity limit, the velocity-limited path is tried first and returned if it gives a
            verified refined extremal with boundary arcs). An integer forces the full multi-start
            with that many guesses. Where the multi-start's best value is mesh-limited only (no refined
            extremal: e.g. a joint that rides a position limit), the direct path runs after it, and its
            verified motion is returned (``direct_verified``, or ``solved`` for a refined extremal with
            boundary arcs); a direct value whose motion bulges past a position limit between the nodes
            is solved again with that limit moved inward (:data:`POSITION_BACKOFFS`).
        seed: Seed of the random guesses.
        refine: Refine the switching times of the best direct optimum.
        znw_warm_start: Use the ZNW solution as the first guess. ZNW can be slow where its root
            finder does not converge (all six UR5 joints: ~80 s, then ``not_converged``, no
            guess); ``False`` skips it (the straight-line guess comes first).
        ipopt_options: Extra IPOPT options of the direct solves (see
            :func:`ocp.transcription.solve_direct`).
        refine_options: Keyword arguments of :func:`ocp.transcription.refine`, e.g.
            ``{"substeps_per_phase": 40}`` or ``{"ipopt_options": {"hessian_approximation":
            "limited-memory"}}``.
        znw_result: An existing ZNW solution of the same motion (with trajectory) to warm-start
            from instead of solving ZNW again.
        velocity_limits: Impose the velocity limits (default; see :func:`build_problem`). Either way
            :attr:`EmtcResult.peak_velocity_ratio` reports max |q̇|/limit.
        check_invariants: Check a verified result against the invariants of :mod:`ocp.invariants`
            (EMTC t_f <= the verified ZNW t_f when the ZNW motion is feasible for this problem;
            <= the TOPP-RA straight-path time when ``toppra`` is installed); on a failure add
            starts (seeded with the straight-path motion), and if it remains return
            ``local_optimum``. :attr:`EmtcResult.invariants` lists the checks.
        audit: On the fast path, audit its extremal (:mod:`ocp.global_audit`: coarse direct solves
            from random starts, up to :data:`ocp.global_audit.AUDIT_MAX_JOINTS` moving joints); when a
            start reaches a lower t_f, the direct multi-start runs instead. :attr:`EmtcResult.audit`.

    Returns:
        An :class:`EmtcResult`.
    """
    t_start = time.perf_counter()
    if int(nodes) < 4:
        raise OcpError(f"nodes: need at least 4 mesh intervals, got {nodes}")
    if starts is not None and int(starts) < 1:
        raise OcpError(f"starts: need at least 1, got {starts}")
    q0a = arm.as_configuration(q0, "q0")
    qfa = np.zeros(arm.n) if qf is None else arm.as_configuration(qf, "qf")
    common = dict(joint_names=tuple(arm.joint_names), arm=arm.name, q0=q0a, qf=qfa,
                  effort_limit=np.asarray(arm.effort_limit, dtype=float).copy(), units=tuple(arm.units()),
                  velocity_limits=bool(velocity_limits))
    if np.all(qfa == q0a):
        return _at_rest(arm, q0a, common, time.perf_counter() - t_start)
    problem = build_problem(arm, q0a, qfa, velocity_limits=velocity_limits)
    fast_note = ""
    planned: list[Any] | None = None  # the planner's verified answers, where the fast path ran it
    if starts is None and refine and velocity_binds(problem):
        vel = _velocity_path(arm, problem, common, q0a, qfa, znw_result, znw_warm_start, t_start, check_invariants)
        if isinstance(vel, EmtcResult):
            return vel
        fast_note = vel
    if starts is None and refine:
        fast = _fast_path(arm, problem, common, q0a, qfa, znw_result, znw_warm_start, velocity_limits, t_start,
                          check_invariants, audit=audit, seed=seed)
        if isinstance(fast, EmtcResult):
            return fast
        fast, cruise, planned = fast
        fast_note = (fast_note + "; " if fast_note else "") + fast
        if cruise and not velocity_binds(problem):
            # a verified plan cruised at a limit: the limits bind through the coupling (e.g. on a joint
            # that does not move); the velocity path, returned only for a verified refined extremal with
            # boundary arcs
            vel = _velocity_path(arm, problem, common, q0a, qfa, znw_result, znw_warm_start, t_start,
                                 check_invariants)
            if (isinstance(vel, EmtcResult) and vel.status == EmtcStatus.SOLVED and vel.refined is not None
                    and any(set(k) & set("ck") for k in vel.refined.phase_kinds)):
                vel.message += "; tried first: " + fast_note.replace("multi-start run because ", "")
                return vel
            if isinstance(vel, EmtcResult):
                fast_note += f"; velocity-limited path gave {vel.status} ({vel.message[:200]})"
        if (not velocity_binds(problem) and arm.n >= DIRECT_PATH_JOINTS
                and not any(all(set(p) <= set("+-") for p in m.patterns) for m in (planned or []))):
            # no bang-bang plan to refine on an arm whose multi-start takes minutes: the direct path (TOPP-RA
            # seed, lifted direct 40 -> 80 intervals, refinement, the direct value polished and verified)
            direct = _velocity_path(arm, problem, common, q0a, qfa, znw_result, znw_warm_start, t_start,
                                    check_invariants)
            if isinstance(direct, EmtcResult) and direct.found:
                direct.message += (f"; the direct path instead of the {DEFAULT_STARTS}-start direct multi-start (no "
                                   f"bang-bang plan to refine, {arm.n} joints: it takes minutes there; starts="
                                   f"{DEFAULT_STARTS} runs it): " + fast_note.replace("multi-start run because ", ""))
                return direct
            fast_note += ("; direct path gave " + (f"{direct.status} ({direct.message[:200]})"
                                                   if isinstance(direct, EmtcResult) else direct))
        starts = DEFAULT_STARTS
    elif starts is None:
        starts = DEFAULT_STARTS
    guesses: list[Guess | None] = []
    znw_tf = float("nan")
    zr_used: Any = znw_result
    if znw_warm_start:
        try:
            zr = znw_result if znw_result is not None else solve_znw(arm, q0a, qfa, trajectory=True)
            zr_used = zr
            znw_tf = float(zr.tf) if zr.found else float("nan")
            if zr.found and zr.trajectory is not None:
                g = _znw_guess(zr.trajectory, zr.tf)
                if g is not None:
                    guesses.append(g)
        except Exception as exc:  # noqa: BLE001 - the warm start is optional
            logger.info("emtc: ZNW warm start failed: %s", exc)
    guesses.append(default_guess(problem, int(nodes)))
    rng = np.random.default_rng(seed)
    while len(guesses) < int(starts):
        guesses.append(_perturbed_guess(problem, int(nodes), rng))
    guesses = guesses[: max(int(starts), 1)]

    res = solve(problem, int(nodes), guesses, refine=refine, ipopt_options=ipopt_options,
                refine_options=refine_options)
    result = _finish(arm, problem, res, guesses, int(nodes), common, q0a, qfa, znw_tf, t_start)
    if fast_note:
        result.message = (result.message + "; " if result.message else "") + fast_note
    if refine and result.status == EmtcStatus.DIRECT_ONLY:
        # no refined extremal (e.g. a joint riding its position limit): the direct path, whose direct value is
        # polished and verified as a feasible motion (its limits moved inward where it bulges past them)
        direct = _velocity_path(arm, problem, common, q0a, qfa, zr_used, znw_warm_start, t_start, check_invariants)
        if isinstance(direct, EmtcResult) and direct.found:
            direct.local_optima = _merged_optima(direct.local_optima, result.local_optima)
            direct.message += (f"; the direct path after the {int(starts)}-start direct multi-start, whose best value "
                               f"{result.tf:.9g} s is mesh-limited only: " + result.message)
            return _not_extremal(direct)
        result.message += "; the direct path gave " + (f"{direct.status} ({direct.message[:200]})"
                                                       if isinstance(direct, EmtcResult) else direct)
    if not check_invariants or result.status != EmtcStatus.SOLVED:
        return _not_extremal(result)
    toppra_traj = _toppra_motion(arm, problem, q0a, qfa)
    # the planner's motion: the fastest the fast path verified (it ran the planner from two seeds), else
    # the planner's answer now
    planner = min(planned, key=lambda p: p.tf, default=None) if planned is not None else \
        _planner_motion(arm, q0a, qfa, velocity_limits)
    invs = _invariants(arm, problem, result, zr_used, q0a, qfa, toppra_traj, planner)
    if refine and any(c.passed is False and c.name == "planner" for c in invs):
        # the planner's verified motion is faster: its plans refined by sensitivities (the fast path; the
        # multi-start above stands as its global audit)
        fast = _fast_path(arm, problem, common, q0a, qfa, zr_used, znw_warm_start, velocity_limits, t_start,
                          check_invariants, audit=False, seed=seed, skipped_note=False)
        if isinstance(fast, EmtcResult) and fast.status == EmtcStatus.SOLVED and fast.tf < result.tf:
            fast.local_optima = _merged_optima(fast.local_optima, result.local_optima)
            fast.message = (f"the {int(starts)}-start direct multi-start's best extremal ({result.tf:.9g} s) is slower "
                            f"than the planner's verified motion ({planner.tf:.9g} s): " + fast.message)
            result = fast
            invs = _invariants(arm, problem, result, zr_used, q0a, qfa, toppra_traj, planner)
    if any(c.passed is False for c in invs):
        logger.warning("emtc: invariant failed (%s); adding starts",
                       "; ".join(c.message for c in invs if c.passed is False))
        extra: list[Guess | None] = []
        for c in invs:
            if c.passed is False and c.name == "toppra" and toppra_traj is not None:
                extra.append(_trajectory_guess(toppra_traj, int(nodes)))
            if c.passed is False and c.name == "znw" and getattr(zr_used, "trajectory", None) is not None:
                g = _znw_guess(zr_used.trajectory, zr_used.tf)
                if g is not None:
                    extra.append(g)
            if c.passed is False and c.name == "planner":
                g = _planner_guess(arm, planner)
                if g is not None:
                    extra.append(g)
        rng2 = np.random.default_rng(seed + 7919)
        while len(extra) < max(2, int(starts)):
            extra.append(_perturbed_guess(problem, int(nodes), rng2))
        res2 = solve(problem, int(nodes), extra, refine=refine, ipopt_options=ipopt_options,
                     refine_options=refine_options)
        r2 = _finish(arm, problem, res2, extra, int(nodes), common, q0a, qfa, znw_tf, t_start)
        optima_all = _merged_optima(result.local_optima, r2.local_optima)
        if r2.status == EmtcStatus.SOLVED and r2.tf < result.tf:
            result = r2
        result.local_optima = optima_all
        invs = _invariants(arm, problem, result, zr_used, q0a, qfa, toppra_traj, planner)
        failed = [c for c in invs if c.passed is False]
        if failed:
            result.status = EmtcStatus.LOCAL_OPTIMUM
            result.message = ("local optimum, not the minimum: " + "; ".join(c.message for c in failed)
                              + (f" ({result.message})" if result.message else ""))
    result.invariants = invs
    _apply_velocity_bound(result, problem)
    if fast_note and fast_note not in result.message:
        result.message = (result.message + "; " if result.message else "") + fast_note
    result.solve_time_s = time.perf_counter() - t_start
    return _not_extremal(result)


def _not_extremal(result: EmtcResult) -> EmtcResult:
    """A multi-start answer whose refined motion fails the Pontryagin check is no extremal, so it is not
    reported ``solved``: ``local_optimum`` (verified, ``found``; not certified as the minimum), the check
    first in its message. (The fast path returns only extremals that pass it.)"""
    if result.status == EmtcStatus.SOLVED and result.pmp_ok is False:
        result.status = EmtcStatus.LOCAL_OPTIMUM
        result.found = True
        result.message = ("not an extremal, not certified as the minimum (a verified motion: t_f is an upper "
                          "bound of the minimum): " + result.message)
    return result


def _fast_path(arm: Arm, problem: TimeOptimalProblem, common: dict[str, Any], q0a: np.ndarray, qfa: np.ndarray,
               znw_result: Any, znw_warm_start: bool, velocity_limits: bool, t_start: float,
               check_invariants: bool, audit: bool = True, seed: int = 0,
               skipped_note: bool = True) -> "EmtcResult | tuple[str, bool, list[Any]]":
    """The fast path of :mod:`ocp.fast_path`, verified like a multi-start answer: the result, or a note
    on why the multi-start runs instead with whether a plan cruised at a velocity limit and the
    planner's verified answers (``skipped_note``: the result's message says that the direct multi-start
    was skipped)."""
    from .fast_path import fast_refined, plan_summary

    fp = fast_refined(arm, problem, velocity_limits=velocity_limits)
    cruise = fp.cruise
    if fp.result is None:
        return f"multi-start run because the fast path did not apply: {fp.reason}", cruise, fp.plans
    zr: Any = znw_result
    znw_tf = float("nan")
    if znw_warm_start or znw_result is not None:
        try:
            if zr is None:
                zr = solve_znw(arm, q0a, qfa, trajectory=problem.v_max is not None)
            znw_tf = float(zr.tf) if zr.found else float("nan")
        except Exception as exc:  # noqa: BLE001 - the ZNW invariant is then not applicable
            logger.info("emtc: ZNW (invariant) failed: %s", exc)
            zr = None
    result = _finish(arm, problem, fp.result, [], 0, common, q0a, qfa, znw_tf, t_start)
    if result.status != EmtcStatus.SOLVED or result.pmp_ok is not True:
        why = result.message or f"status {result.status}, Pontryagin {result.pmp_ok}"
        return f"multi-start run because the fast path's extremal was rejected: {why}", cruise, fp.plans
    if check_invariants:
        invs = _invariants(arm, problem, result, zr, q0a, qfa, _toppra_motion(arm, problem, q0a, qfa))
        failed = [c for c in invs if c.passed is False]
        if failed:
            return ("multi-start run because the fast path's extremal fails an invariant: "
                    + "; ".join(c.message for c in failed)), cruise, fp.plans
        result.invariants = invs
        _apply_velocity_bound(result, problem)
    audit_note = ""
    if audit:
        if arm.n <= AUDIT_MAX_JOINTS:
            rng = np.random.default_rng(seed)
            # the multi-start's straight line, then its random starts (perturbed straight lines)
            guesses = [default_guess(problem, AUDIT_NODES)] + [_perturbed_guess(problem, AUDIT_NODES, rng)
                                                               for _ in range(AUDIT_STARTS)]
            au = audit_extremal(problem, float(result.tf), guesses)
            result.audit = au
            if au.passed is False:
                return f"multi-start run because the fast path's extremal is a local one: {au.message}", cruise, fp.plans
            audit_note = f"; {au.message}"
        else:
            audit_note = (f"; no global audit on {arm.n} moving joints (a coarse direct solve costs several times the "
                          f"fast path there)")
    result.message = (f"fast path: {plan_summary(fp)}; verified (independent re-simulation, Pontryagin check"
                      + (", invariants" if check_invariants else "") + ")" + audit_note)
    if skipped_note:
        result.message += (", so the direct multi-start was skipped (local_optima lists only this extremal; "
                           "starts=N forces the multi-start)")
    result.solve_time_s = time.perf_counter() - t_start
    return result


#: A boundary-arc answer is re-simulated open loop (its piecewise-constant boundary torques): between
#: RK4 nodes the boundary joint's velocity may exceed its limit by O(h^2); up to this fraction of the
#: limit it is accepted (and reported as ``peak_velocity_ratio``), beyond it the answer is not verified.
VELOCITY_EXCESS_TOL = 1e-3

#: A velocity-limited ``direct_only`` value stands as a mesh-limited approximation of the minimum only
#: while its piecewise-constant torques, replayed open loop on ``pinocchio.aba``, end within this
#: distance of the target (rad or m; 1000x :data:`ocp.verification.VERIFY_POSITION_TOL`) ...
DIRECT_REPLAY_POSITION_TOL = 1e-3
#: ... and within this relative excess of the velocity limits; past either, the mesh does not resolve
#: the arm's dynamics (measured on random Panda-7 moves: local RK4 defects up to 2e-2 of a velocity
#: limit per interval, the replay ending 0.3-33 rad off the target): ``resimulation_failed``.
DIRECT_REPLAY_VELOCITY_EXCESS = 5e-2
#: A direct value whose replay passes a velocity limit by the factor ``p`` (above
#: :data:`VELOCITY_EXCESS_TOL`) is run ``p`` times each of these slower, in turn, before its polish with
#: the limits (:func:`_verified_direct`); the first that verifies is returned.
DIRECT_SCALES = (1.0 + 1e-4, 1.0 + 1e-3)


def _motion_peaks(arm: Arm, ref: RefinedSolution, motion: PhaseMotion, samples: int = 12,
                  vl: np.ndarray | None = None) -> tuple[float, float, float]:
    """``(peak |tau|/effort_limit, peak |v|/velocity limit, position excess)`` of a re-simulated motion
    (dense samples): the excess is how far it passes a joint's position limit at most, rad or m
    (negative: the least distance to one; -inf without limits). ``vl``: the velocity limits of the
    problem (default the arm's; inf where none, so 0 without any)."""
    n = arm.n
    vl = velocity_limit(arm) if vl is None else np.asarray(vl, float)
    pt = float(np.max(np.abs(ref.tau) / arm.effort_limit)) if np.size(ref.tau) else 0.0
    pv = 0.0
    below, above = _limit_passes(arm, motion, samples)
    with np.errstate(invalid="ignore"):
        excess = float(np.nanmax(np.concatenate([below, above, [-np.inf]])))
    law = motion.law(ref)
    for p, dense in motion.dense.items():
        tp = np.linspace(motion.bounds[p], motion.bounds[p + 1], samples)
        ys = sample_dense(dense, tp)
        for c, t in enumerate(tp):
            pv = max(pv, float(np.max(np.abs(ys[n:, c]) / vl)))
            pt = max(pt, float(np.max(np.abs(law(p, t)) / arm.effort_limit)))
    return pt, pv, excess


def _limit_passes(arm: Arm, motion: PhaseMotion, samples: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, how far a re-simulated motion passes its lower and its upper position limit at most (dense
    samples of every phase), rad or m: ``(below, above)``, negative where it keeps clear of the limit (the least
    distance to it; nan where the joint has no such limit)."""
    n = arm.n
    lo, hi = np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float)
    below, above = np.full(n, -np.inf), np.full(n, -np.inf)
    for p, dense in motion.dense.items():
        q = sample_dense(dense, np.linspace(motion.bounds[p], motion.bounds[p + 1], samples))[:n].T
        with np.errstate(invalid="ignore"):
            below = np.fmax(below, np.max(lo - q, axis=0))
            above = np.fmax(above, np.max(q - hi, axis=0))
    return np.where(np.isfinite(lo), below, np.nan), np.where(np.isfinite(hi), above, np.nan)


def _problem_vlimits(arm: Arm, problem: TimeOptimalProblem) -> np.ndarray:
    """The velocity limits the problem imposes, rad/s or m/s (inf everywhere on a torque-only problem)."""
    return np.full(arm.n, np.inf) if problem.v_max is None else np.asarray(problem.v_max, float)


def _velocity_path(arm: Arm, problem: TimeOptimalProblem, common: dict[str, Any], q0a: np.ndarray, qfa: np.ndarray,
                   znw_result: Any, znw_warm_start: bool, t_start: float,
                   check_invariants: bool) -> "EmtcResult | str":
    """The velocity-limited path of :mod:`ocp.velocity_emtc` with its verification: a ``solved`` result
    (refined boundary-arc extremal, verified), a ``direct_verified`` one (the direct value's motion,
    polished and verified; where it bulges past a position limit between the nodes, the path's answer with
    that limit moved inward, :func:`_position_backoff`), a ``direct_only`` one (the direct value, re-simulated), a
    ``resimulation_failed`` one (the direct value's mesh does not resolve the dynamics), a
    ``local_optimum`` (an invariant fails after the extra start), or a note on why the fast path and the
    multi-start run instead."""
    import dataclasses

    from znw_pin.casadi_dynamics import inverse_dynamics

    pr = dataclasses.replace(problem, inverse_dynamics=inverse_dynamics(arm.model))
    toppra_traj = _toppra_motion(arm, problem, q0a, qfa)
    plan = solve_velocity_limited(pr, toppra_traj)
    if plan.direct is None:
        return f"velocity-limited path failed ({plan.reason})"
    zr: Any = znw_result
    znw_tf = float("nan")
    if znw_warm_start or znw_result is not None:
        try:
            if zr is None:
                zr = solve_znw(arm, q0a, qfa, trajectory=True)
            znw_tf = float(zr.tf) if zr.found else float("nan")
        except Exception as exc:  # noqa: BLE001 - the ZNW invariant is then not applicable
            logger.info("emtc: ZNW (invariant) failed: %s", exc)
            zr = None
    result = _velocity_result(arm, problem, plan, common, q0a, qfa, znw_tf, t_start)
    if result.status == EmtcStatus.DIRECT_ONLY:
        result = _position_backoff(arm, pr, problem, plan, toppra_traj, result, common, q0a, qfa, znw_tf, t_start)
    if check_invariants:
        invs = _invariants(arm, problem, result, zr, q0a, qfa, toppra_traj)
        if any(c.passed is False for c in invs):
            logger.warning("emtc: invariant failed on the velocity path (%s); adding the straight-line start",
                           "; ".join(c.message for c in invs if c.passed is False))
            plan2 = solve_velocity_limited(pr, None) if toppra_traj is not None else None
            if plan2 is not None and plan2.direct is not None:
                r2 = _velocity_result(arm, problem, plan2, common, q0a, qfa, znw_tf, t_start)
                if (r2.found, -r2.tf) > (result.found, -result.tf):
                    result = r2
                result.local_optima = _merged_optima(result.local_optima, r2.local_optima)
            invs = _invariants(arm, problem, result, zr, q0a, qfa, toppra_traj)
        # the planner's verified motion (velocity limits, cruise and coast arcs): where it is faster, the
        # direct solve once more seeded from it (on random UR5-6 moves the direct value's verified motion
        # was slower than the planner's on 3 of 10)
        # (not where the direct value's re-simulation failed: its t_f is no time of a motion, so the check
        # compares nothing, and on random Panda-7 moves the planner takes 2-20 s)
        if result.status == EmtcStatus.RESIMULATION_FAILED:
            planner = None
            invs = [*invs, InvariantCheck("planner", None, result.tf, float("nan"), _planner_rtol(result),
                                          "not checked: the direct value's re-simulation failed (its t_f is no "
                                          "time of a motion)")]
        else:
            planner = _planner_motion(arm, q0a, qfa, problem.v_max is not None)
            invs = [*invs, check_planner(_optimizer_tf(result), planner, _planner_rtol(result))]
        if invs[-1].passed is False:
            logger.warning("emtc: the planner's verified motion is faster (%s); seeding the direct solve from it",
                           invs[-1].message)
            g = _planner_guess(arm, planner)
            plan3 = solve_velocity_limited(pr, None, guess=g, seed_name="planner") if g is not None else None
            if plan3 is not None and plan3.direct is not None:
                r3 = _velocity_result(arm, problem, plan3, common, q0a, qfa, znw_tf, t_start)
                optima = _merged_optima(result.local_optima, r3.local_optima)
                if (r3.found, -r3.tf) > (result.found, -result.tf * (1.0 - 1e-9)):
                    r3.message = (f"the direct solve seeded from the planner's verified motion ({planner.tf:.9g} s; the "
                                  f"first one gave {result.tf:.9g} s): " + r3.message)
                    result = r3
                result.local_optima = optima
            invs = _invariants(arm, problem, result, zr, q0a, qfa, toppra_traj, planner, _planner_rtol(result))
        failed = [c for c in invs if c.passed is False]
        if result.status == EmtcStatus.DIRECT_VERIFIED and result.tf > _optimizer_tf(result):
            # a motion run slower than its mesh value (the velocity bulge's price) can be slower than the
            # feasible references even where the mesh value passes every invariant: said, not hidden
            faster = [f"{c.name} {c.bound_tf:.9g} s" for c in invs if c.name in ("znw", "toppra", "planner")
                      and c.passed is not None and math.isfinite(c.bound_tf) and c.bound_tf < result.tf]
            if faster:
                result.message += (f"; this verified motion ({result.tf:.9g} s) is slower than the feasible motions of "
                                   + ", ".join(faster) + f": they, and the mesh value {_optimizer_tf(result):.9g} s as "
                                   "an estimate, are nearer the minimum")
        if failed and result.status in (EmtcStatus.SOLVED, EmtcStatus.DIRECT_VERIFIED):
            result.status = EmtcStatus.LOCAL_OPTIMUM
        if failed:
            result.message = ("local optimum, not the minimum: " + "; ".join(c.message for c in failed)
                              + f" ({result.message})")
        result.invariants = invs
        _apply_velocity_bound(result, problem)
    result.solve_time_s = time.perf_counter() - t_start
    return result


#: A direct value whose motion passes a position limit between the nodes (a joint that rides the limit: the
#: direct solve bounds the positions at the nodes only, and between them the piecewise-constant torques
#: bulge past it; three random RP moves of ``benchmarks/near_min_time.py``: by 0.07-0.13 mm) is solved
#: again with that limit moved inward by each of these multiples of the bulge in turn
#: (:func:`_position_backoff`); the first verified motion is returned.
POSITION_BACKOFFS = (2.0, 4.0)


def _position_backoff(arm: Arm, pr: TimeOptimalProblem, problem: TimeOptimalProblem, plan: VelocityPlan,
                      toppra_traj: Any, result: "EmtcResult", common: dict[str, Any], q0a: np.ndarray,
                      qfa: np.ndarray, znw_tf: float, t_start: float) -> "EmtcResult":
    """A ``direct_only`` ``result`` whose direct value's motion passes a position limit: the velocity-limited path
    once more on ``pr`` with each limit it passes moved inward by :data:`POSITION_BACKOFFS` × the excess, its
    answer verified against the arm's own limits. Its motion keeps the limits, so its t_f (above the first mesh
    value) is the time of a feasible motion. Returns the first verified result, else ``result`` with what was
    tried added to its message."""
    import dataclasses

    try:
        below, above = _limit_passes(arm, simulate_phases(arm.model, direct_as_refined(plan.direct), q0a))
    except OcpError:
        return result
    below, above = np.nan_to_num(below, nan=-np.inf), np.nan_to_num(above, nan=-np.inf)
    tol = VERIFY_POSITION_EXCESS_TOL
    if max(float(np.max(below)), float(np.max(above))) <= tol:
        return result
    lo0, hi0 = np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float)
    passes = ", ".join([f"{arm.joint_names[j]}'s lower limit by {below[j]:.2g}" for j in np.flatnonzero(below > tol)]
                       + [f"{arm.joint_names[j]}'s upper limit by {above[j]:.2g}" for j in np.flatnonzero(above > tol)])
    tried = []
    for f in POSITION_BACKOFFS:
        lo = np.where(below > tol, lo0 + f * below, lo0)
        hi = np.where(above > tol, hi0 - f * above, hi0)
        if np.any(np.minimum(q0a, qfa) < lo) or np.any(np.maximum(q0a, qfa) > hi):
            tried.append(f"{f:g} x: the start or the target is within that distance of the limit")
            break
        try:
            plan_b = solve_velocity_limited(dataclasses.replace(pr, q_lower=lo, q_upper=hi), toppra_traj)
        except OcpError as exc:
            tried.append(f"{f:g} x: {exc}")
            continue
        if plan_b.direct is None:
            tried.append(f"{f:g} x: {plan_b.reason}")
            continue
        r = _velocity_result(arm, problem, plan_b, common, q0a, qfa, znw_tf, t_start)
        if r.found:
            r.message = (f"the direct value's motion ({float(plan.direct.tf):.9g} s) passes {passes} between the "
                         f"nodes, so the path ran again with {'that limit' if ',' not in passes else 'those limits'} "
                         f"moved inward by {f:g} x the excess: " + r.message)
            return r
        tried.append(f"{f:g} x: {r.status}")
    result.message = (f"its motion passes {passes} between the nodes, and with the limits moved inward the path gave "
                      f"no verified motion ({'; '.join(tried) or 'no back-off tried'}): " + result.message)
    return result


def _verified_direct(arm: Arm, direct: Any, dref: RefinedSolution, te: TerminalError, peak_t: float, peak_v: float,
                     excess: float, q0a: np.ndarray, qfa: np.ndarray, vl: np.ndarray | None = None
                     ) -> tuple[RefinedSolution, TerminalError, float, float, str] | str:
    """The direct value's motion as a verified feasible motion, or why not (a string).

    ``te``, ``peak_t``, ``peak_v``, ``excess``: the terminal error, peak |tau|/limit, peak |v|/limit and
    position excess (:func:`_motion_peaks`) of its
    piecewise-constant torques replayed open loop (``dref``'s independent re-simulation). Within the
    velocity tolerance (:data:`VELOCITY_EXCESS_TOL`): the torques as they are when that replay ends
    within the verification tolerances, else polished on the terminal state
    (:func:`ocp.direct_polish.polish_direct`). Above it (the replay passes a limit between the nodes):
    the motion run :data:`DIRECT_SCALES` × ``peak_v`` slower (:func:`ocp.direct_polish.time_scaled`) and
    polished with the velocity limits imposed on the nodes and inside every interval. Every candidate is
    re-simulated independently again, and must keep the position limits to
    :data:`ocp.verification.VERIFY_POSITION_EXCESS_TOL`.
    ``vl``: the problem's velocity limits (default the arm's). Returns ``(solution, terminal error, peak |tau|/limit, peak |v|/limit, how)``;
    the solution's t_f is the motion's (the mesh value times the scale)."""
    import dataclasses

    vl = velocity_limit(arm) if vl is None else np.asarray(vl, float)

    if peak_v <= 1.0 + VELOCITY_EXCESS_TOL and te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL:
        if excess > VERIFY_POSITION_EXCESS_TOL:
            return f"its replay passes a position limit by {excess:.2g}"
        return dref, te, peak_t, peak_v, "its torques replayed open loop as they are"
    t = np.asarray(direct.t, float)
    tau = np.asarray(direct.tau, float)
    lim = np.asarray(arm.effort_limit, float)
    tries = [(1.0, None)] if peak_v <= 1.0 + VELOCITY_EXCESS_TOL else \
        [(peak_v * f, vl) for f in DIRECT_SCALES]
    why = ""
    for scale, vmax in tries:
        ts, taus = (t, tau) if scale == 1.0 else time_scaled(arm.model, t, tau, np.asarray(direct.q, float), scale, lim)
        try:
            pol = polish_direct(arm.model, ts, taus, q0a, qfa, lim, v_max=vmax)
        except OcpError as exc:
            why = f"the direct polish failed: {exc}"
            continue
        if not pol.converged:
            why = f"the direct polish did not converge{f' at {scale:.6f} x its t_f' if scale != 1.0 else ''}: {pol.message}"
            continue
        ref = direct_as_refined(dataclasses.replace(direct, t=ts, tf=float(ts[-1]), tau=pol.tau, q=pol.q, v=pol.v))
        ref.status = "direct (mesh-limited), torques polished" + (f", {scale:.6f} x slower" if scale != 1.0 else "")
        try:
            motion = simulate_phases(arm.model, ref, q0a)
            te_p = resimulate(arm, ref, q0a, qfa, motion)
            pt, pv, excess_p = _motion_peaks(arm, ref, motion, vl=vl)
        except OcpError as exc:
            why = f"the polished torques' independent re-simulation failed: {exc}"
            continue
        if not (te_p.position <= VERIFY_POSITION_TOL and te_p.velocity <= VERIFY_VELOCITY_TOL):
            why = (f"the polished torques' independent re-simulation ends {te_p.position:.1e} / {te_p.velocity:.1e} "
                   "from rest at the target")
            continue
        if not (pv <= 1.0 + VELOCITY_EXCESS_TOL and pt <= 1.0 + 1e-9 and excess_p <= VERIFY_POSITION_EXCESS_TOL):
            why = (f"the polished torques leave the limits (peak |v|/limit {pv:.6f}, peak |tau|/limit {pt:.6f}, "
                   f"position limits passed by {max(excess_p, 0.0):.2g})")
            continue
        polished = f"torques polished so that the exact motion ends at rest at the target ({pol.message}, {pol.time_s:.2f} s)"
        how = f"its {polished}" if scale == 1.0 else (
            f"its replay passes a velocity limit between the nodes ({peak_v:.6f} x), so the motion is run "
            f"{scale:.6f} x slower than the mesh value {float(direct.tf):.9g} s (gravity torque kept, the rest "
            f"scaled by 1/{scale:.6f}^2) and its {polished}, with the velocity limits imposed")
        return ref, te_p, pt, pv, how
    return why


#: A motion verified in closed loop (:func:`_continuity_verified`) may need at most this feedback, as a
#: fraction of a torque bound: far below any margin a real drive keeps, so the feedback only absorbs the
#: integration's own errors, and the feedforward torques are the motion's control.
TRACKING_FEEDBACK_TOL = 1e-6


def _continuity_verified(arm: Arm, direct: Any, q0a: np.ndarray, qfa: np.ndarray, vl: np.ndarray
                         ) -> tuple[RefinedSolution, TerminalError, float, float, str] | str:
    """The direct value's motion as a verified feasible motion after the continuity polish, or why not.

    For a direct value that :func:`_verified_direct` does not verify, typically one whose open loop
    amplifies its local defects so much that the replay of its torques ends far from the target (random
    Panda-7 moves: 1e-2 to 3 rad). Its node states and torques are polished so that every interval's
    exact motion ends on the next node (:func:`ocp.continuity_polish.polish_continuity`). The polished
    torques are then replayed open loop. Where that replay still misses the verification tolerances,
    because the open loop amplifies the replay's own errors, the arm is re-simulated under a tracking
    feedback around the polished motion (:func:`ocp.tracking_check.track_motion`). That check passes when
    the feedback stays within :data:`TRACKING_FEEDBACK_TOL` of a bound.
    Where the verified motion passes a velocity limit between the nodes by more than
    :data:`VELOCITY_EXCESS_TOL`, it is run :data:`DIRECT_SCALES` × its peak slower
    (:func:`ocp.direct_polish.time_scaled`), polished and checked again. Returns what
    :func:`_verified_direct` returns."""
    import dataclasses

    lim = np.asarray(arm.effort_limit, float)
    t0, tau0 = np.asarray(direct.t, float), np.asarray(direct.tau, float)
    q0n, v0n = np.asarray(direct.q, float), np.asarray(direct.v, float)
    scales = [1.0]
    why = "the continuity polish did not run"
    peak = float("nan")
    base = None  # the polish at the mesh value's t_f (the slower runs start from it)
    while scales:
        scale = scales.pop(0)
        if base is None:
            t, tau, qn, vn = t0, tau0, q0n, v0n
        else:
            t, tau = time_scaled(arm.model, t0, base.tau, base.q, scale, lim)
            qn, vn = base.q, base.v / scale
        try:
            pc = polish_continuity(arm.model, t, tau, qn, vn, q0a, qfa, lim)
        except (OcpError, ValueError, RuntimeError, np.linalg.LinAlgError) as exc:  # (Pinocchio raises the builtins)
            why = f"the continuity polish failed: {exc}"
            continue
        slower = f" at {scale:.6f} x its t_f" if scale != 1.0 else ""
        if not pc.converged:
            why = f"the continuity polish{slower} did not converge: {pc.message}"
            continue
        if scale == 1.0:
            base = pc
        ref = direct_as_refined(dataclasses.replace(direct, t=t, tf=float(t[-1]), tau=pc.tau, q=pc.q, v=pc.v))
        ref.status = "direct (mesh-limited), node states and torques polished to continuity" + (
            f", {scale:.6f} x slower" if scale != 1.0 else "")
        polished = (f"its node states and torques polished so that every interval's exact motion joins the next "
                    f"({pc.message}, {pc.time_s:.2f} s)")
        if scale != 1.0:
            polished = (f"its motion passes a velocity limit between the nodes ({peak:.6f} x), so it is run "
                        f"{scale:.6f} x slower than the mesh value {float(direct.tf):.9g} s (gravity torque kept, "
                        f"the rest scaled by 1/{scale:.6f}^2) and " + polished)
        try:
            motion = simulate_phases(arm.model, ref, q0a)
            te = resimulate(arm, ref, q0a, qfa, motion)
            pt, pv, excess = _motion_peaks(arm, ref, motion, vl=vl)
            open_ok = te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL
        except OcpError as exc:
            open_ok, te, pt, pv, excess = False, None, float("nan"), float("nan"), float("nan")
            replay = f"its replay failed ({exc})"
        if open_ok:
            how = f"{polished}; its torques replayed open loop"
        else:
            if te is not None:
                replay = f"its replay ends {te.position:.1e} / {te.velocity:.1e} from rest at the target"
            try:
                tr = track_motion(arm.model, t, pc.tau, pc.q, pc.v, q0a, qfa, lim, v_max=vl, q_lower=arm.q_lower,
                                  q_upper=arm.q_upper)
            except (OcpError, ValueError, RuntimeError) as exc:
                why = f"{polished}, but {replay}, and its tracked re-simulation failed: {exc}"
                continue
            te, pt, pv, excess = tr.terminal_error, tr.peak_torque_ratio, tr.peak_velocity_ratio, tr.position_excess
            if not (te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL
                    and tr.peak_feedback_ratio <= TRACKING_FEEDBACK_TOL):
                why = (f"{polished}, but {replay}, and under a tracking feedback ({tr.bandwidth:g} rad/s) it ends "
                       f"{te.position:.1e} / {te.velocity:.1e} from rest with corrections up to "
                       f"{tr.peak_feedback_ratio:.1e} of a bound")
                continue
            how = (f"{polished}; its open loop amplifies errors ({replay}), so it is re-simulated under a tracking "
                   f"feedback around the polished motion (computed torque at {tr.bandwidth:g} rad/s, applied torques "
                   f"clipped to the bounds{', which they reached' if tr.clipped else ''}): corrections at most "
                   f"{tr.peak_feedback_ratio:.1e} of a bound")
        if excess > VERIFY_POSITION_EXCESS_TOL:
            why = f"{polished}, but the motion passes a position limit by {excess:.2g}"
            continue
        if pv > 1.0 + VELOCITY_EXCESS_TOL:
            why = f"{polished}, but the motion passes a velocity limit between the nodes ({pv:.6f} x)"
            if scale == 1.0:
                peak = pv
                scales = [pv * f for f in DIRECT_SCALES]
            continue
        if not pt <= 1.0 + 1e-9:
            why = f"{polished}, but its torques leave the bounds ({pt:.6f} x)"
            continue
        return ref, te, pt, pv, how
    return why


def _velocity_result(arm: Arm, problem: TimeOptimalProblem, plan: VelocityPlan, common: dict[str, Any],
                     q0a: np.ndarray, qfa: np.ndarray, znw_tf: float, t_start: float) -> "EmtcResult":
    """The :class:`EmtcResult` of a velocity plan, re-simulated independently (open loop, DOP853 on
    ``pinocchio.aba``): ``solved`` for a refined extremal that ends at rest at the target within the
    limits (velocity up to :data:`VELOCITY_EXCESS_TOL`), else ``direct_verified`` when the direct value's
    torques give a verified motion (:func:`_verified_direct`), else ``direct_only`` with the direct value's
    own re-simulation and local defects (:func:`ocp.phase_simulation.interval_defects`), or
    ``resimulation_failed`` when that re-simulation shows the mesh does not resolve the arm's dynamics
    (:data:`DIRECT_REPLAY_POSITION_TOL`, :data:`DIRECT_REPLAY_VELOCITY_EXCESS`)."""
    timing = ", ".join(f"{k} {v:.2f} s" for k, v in plan.timings.items())
    refined_mesh = plan.direct is not None and plan.direct.mesh is not None
    vl = _problem_vlimits(arm, problem)
    head = (f"{'velocity-limited' if problem.v_max is not None else 'direct'} path ({plan.seed} seed, lifted direct 40 -> "
            f"{plan.direct.nodes if plan.direct else '?'} "
            f"intervals{' (refined mesh)' if refined_mesh else ''}, boundary-arc refinement; {timing})")
    why = plan.reason
    mesh = [{"intervals": int(k), "tf": float(tf), "status": st, "converged": ok} for k, tf, st, ok in plan.mesh]

    def refined_result(ref: RefinedSolution, note: str = "") -> tuple["EmtcResult | None", str, PontryaginCheck | None]:
        # the refined extremal re-simulated independently, within the limits and Pontryagin-checked: its
        # result, else why not (and its check, when it ran)
        try:
            motion = simulate_phases(arm.model, ref, q0a)
            te = resimulate(arm, ref, q0a, qfa, motion)
            peak_t, peak_v, excess = _motion_peaks(arm, ref, motion, vl=vl)
        except OcpError as exc:
            return None, f"the refined control's independent re-simulation failed{note}: {exc}", None
        ok_end = te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL
        ok_lim = peak_v <= 1.0 + VELOCITY_EXCESS_TOL and peak_t <= 1.0 + 1e-9 and excess <= VERIFY_POSITION_EXCESS_TOL
        if not (ok_end and ok_lim):
            return None, (f"the refined extremal {'/'.join(ref.patterns)}{note} is not verified: re-simulation ends "
                          f"{te.position:.2e} / {te.velocity:.2e} from rest at the target, peak |v|/limit "
                          f"{peak_v:.6f}, peak |tau|/limit {peak_t:.6f}, position limits passed by "
                          f"{max(excess, 0.0):.2g}"), None
        pmp = check_pontryagin(arm.model, ref, q0a, arm.effort_limit, q_lower=arm.q_lower,
                               q_upper=arm.q_upper, v_max=problem.v_max, motion=motion)
        if pmp.passed is False:
            return None, f"the refined extremal {'/'.join(ref.patterns)}{note} fails the Pontryagin check: {pmp.message}", pmp
        msg = (f"{head}: refined extremal {'/'.join(ref.patterns)}{note} verified (independent re-simulation "
               f"{te.position:.1e} / {te.velocity:.1e} from rest at the target, peak |v|/limit "
               f"{peak_v:.6f}, peak |tau|/limit {peak_t:.6f}); Pontryagin: {pmp.message}")
        return EmtcResult(
            status=EmtcStatus.SOLVED, found=True, message=msg, tf=float(ref.tf),
            switch_times=[[float(t) for t in sw] for sw in ref.switching_times],
            patterns=list(ref.patterns), local_optima=[LocalOptimum(float(ref.tf), tuple(ref.patterns))],
            terminal_error=te, peak_torque_ratio=peak_t, peak_velocity_ratio=peak_v,
            pmp_ok=pmp.passed, solve_time_s=time.perf_counter() - t_start, znw_tf=znw_tf, refined=ref,
            pmp=pmp, direct_mesh=mesh, **common), "", pmp

    if plan.refined is not None:
        res, why, pmp = refined_result(plan.refined)
        if res is not None:
            return res
        if pmp is not None and any(sw for *_c, sw in pmp.contacts):
            # a point contact with the limit at a joint's own switch, and the minimum principle fails: once more
            # with a short boundary arc there (ocp.velocity_emtc.contact_refinement)
            ref2 = contact_refinement(problem, plan, pmp.contacts)
            if ref2 is not None:
                res, why2, _pmp2 = refined_result(ref2, note=" (with a boundary arc where the first one touched the "
                                                              f"limit at a switch, {'/'.join(plan.refined.patterns)} "
                                                              f"at {plan.refined.tf:.9g} s)")
                if res is not None:
                    return res
                why += f"; with a boundary arc at that contact: {why2}"
    direct = plan.direct
    assert direct is not None
    dref = direct_as_refined(direct)
    te_d: TerminalError | None = None
    peak_t = peak_v = excess_d = float("nan")
    try:
        motion_d = simulate_phases(arm.model, dref, q0a)
        te_d = resimulate(arm, dref, q0a, qfa, motion_d)
        peak_t, peak_v, excess_d = _motion_peaks(arm, dref, motion_d, vl=vl)
        resim = (f"its piecewise-constant torques re-simulated independently end {te_d.position:.1e} / "
                 f"{te_d.velocity:.1e} from rest at the target, peak |v|/limit {peak_v:.6f}, peak |tau|/limit "
                 f"{peak_t:.6f}")
    except OcpError as exc:
        resim = f"its independent re-simulation failed: {exc}"
    defect = ""
    try:
        dq, dv = interval_defects(arm.model, dref)
        rel = dv / np.where(np.isfinite(vl), vl, 1.0)
        k, j = np.unravel_index(int(np.argmax(rel)), rel.shape)
        defect = (f"; its largest local defect (one interval re-simulated from the solution's own state) "
                  f"{dv[k, j]:.1e} rad/s{f' ({rel[k, j]:.1e} of the limit)' if np.isfinite(vl[j]) else ''} on "
                  f"{arm.joint_names[j]} at "
                  f"t = {direct.t[k]:.4f} s, {float(np.max(dq)):.1e} in position")
    except OcpError as exc:
        defect = f"; its local defects could not be computed: {exc}"
    spread = ""
    others = [m for m in mesh if m["converged"] and m["intervals"] != direct.nodes and math.isfinite(m["tf"])]
    if others:
        a = others[-1]
        spread = (f"; the {a['intervals']}-interval value is {a['tf']:.9g} s ({100 * (a['tf'] / direct.tf - 1):+.2g} %"
                  f" of the {direct.nodes}-interval one: the mesh error is of that order)")
    structure = plan.structure
    resolved = (te_d is not None and te_d.position <= DIRECT_REPLAY_POSITION_TOL
                and peak_v <= 1.0 + DIRECT_REPLAY_VELOCITY_EXCESS)
    common_out = dict(switch_times=[[float(a.t_end) for a in arcs[:-1]] for arcs in structure],
                      patterns=list(plan.structure_patterns),
                      local_optima=[LocalOptimum(float(direct.tf), tuple(plan.structure_patterns))])
    ver: tuple | str | None = None
    if resolved and te_d is not None and peak_t <= 1.0 + 1e-9:
        ver = _verified_direct(arm, direct, dref, te_d, peak_t, peak_v, excess_d, q0a, qfa, vl)
        if not isinstance(ver, tuple):
            why = f"{why}; {ver}"
    if not isinstance(ver, tuple):
        # (a replay that misses, or a polish from it that fails: the intervals polished to continuity)
        ver = _continuity_verified(arm, direct, q0a, qfa, vl)
        if isinstance(ver, tuple) and te_d is not None and not (te_d.position <= VERIFY_POSITION_TOL
                                                                and te_d.velocity <= VERIFY_VELOCITY_TOL):
            ver = (*ver[:4], f"its mesh torques, replayed open loop, end {te_d.position:.1e} / {te_d.velocity:.1e} "
                             f"from rest at the target; {ver[4]}")
        if not isinstance(ver, tuple):
            why = f"{why}; {ver}"
    if isinstance(ver, tuple):
        ref_p, te_p, pt_p, pv_p, how = ver
        msg = (f"feasible motion from the mesh value ({direct.nodes} intervals), verified: {how}; its independent "
               f"re-simulation ends {te_p.position:.1e} / {te_p.velocity:.1e} from rest at the target, peak "
               f"|v|/limit {pv_p:.6f}, peak |tau|/limit {pt_p:.6f}; not an exact extremal (no Pontryagin "
               f"check): {why}{defect}{spread}; {head}")
        scale = float(ref_p.tf) / float(direct.tf)  # 1 unless the motion runs slower than the mesh value
        verified_out = {**common_out, "switch_times": [[scale * t for t in sw] for sw in common_out["switch_times"]]}
        return EmtcResult(
            status=EmtcStatus.DIRECT_VERIFIED, found=True, message=msg, tf=float(ref_p.tf),
            terminal_error=te_p, peak_torque_ratio=pt_p, peak_velocity_ratio=pv_p, pmp_ok=None,
            solve_time_s=time.perf_counter() - t_start, znw_tf=znw_tf, refined=ref_p, direct_mesh=mesh,
            **verified_out, **common)
    if resolved:
        status = EmtcStatus.DIRECT_ONLY
        msg = (f"mesh-limited direct value only ({direct.nodes} intervals), not an exact extremal: {why}; {resim}"
               f"{defect}{spread}; {head}")
    else:
        status = EmtcStatus.RESIMULATION_FAILED
        msg = (f"the direct solution ({direct.nodes} intervals) does not resolve the arm's dynamics, so its t_f "
               f"{direct.tf:.9g} s is the optimum of the discretized model, not a time of the arm: {resim} "
               f"(a mesh-limited value needs at most {DIRECT_REPLAY_POSITION_TOL:g} from the target and "
               f"{1.0 + DIRECT_REPLAY_VELOCITY_EXCESS:g} x the velocity limits){defect}{_gain_note(arm, dref)}; "
               f"{why}; {head}")
    return EmtcResult(
        status=status, found=False, message=msg, tf=float(direct.tf), **common_out,
        terminal_error=te_d, peak_torque_ratio=peak_t, peak_velocity_ratio=peak_v, pmp_ok=None,
        solve_time_s=time.perf_counter() - t_start, znw_tf=znw_tf, direct_mesh=mesh, **common)


def _gain_note(arm: Arm, ref: Any) -> str:
    """How much the motion's open loop amplifies state errors (:func:`ocp.direct_polish.open_loop_gain`), and
    what that means for an open-loop check, as a message fragment (or why it could not be computed)."""
    try:
        gain = open_loop_gain(arm.model, ref.t, ref.tau, ref.q, ref.v)
    except OcpError as exc:
        return f"; its open-loop gain could not be computed: {exc}"
    note = (f"; its open loop through the nodes amplifies a state error by up to {gain:.1e} (largest singular "
            f"value of the state-transition matrix from start to end)")
    if gain * RESIM_RTOL > VERIFY_POSITION_TOL:
        note += (f": errors of the re-simulation's own tolerance ({RESIM_RTOL:g}) can grow to "
                 f"{gain * RESIM_RTOL:.0e}, above the {VERIFY_POSITION_TOL:g} an open-loop replay must meet: no "
                 f"replay of this motion can be relied on to verify it (it needs feedback)")
    return note


def _toppra_motion(arm: Arm, problem: TimeOptimalProblem, q0: np.ndarray, qf: np.ndarray) -> Any:
    from .toppra_bound import straight_path_motion, toppra_available

    if not toppra_available():
        return None
    try:
        return straight_path_motion(arm.model, q0, qf, problem.u_max, problem.v_max)
    except Exception as exc:  # noqa: BLE001 - the bound is optional
        logger.info("emtc: TOPP-RA failed: %s", exc)
        return None


def _trajectory_guess(traj: Any, nodes: int) -> Guess:
    """A toppra trajectory sampled as a :class:`Guess` (torques by inverse dynamics)."""
    t = np.linspace(0.0, float(traj.duration), nodes + 1)
    return Guess(tf=float(traj.duration), t=t, q=np.asarray(traj(t)), v=np.asarray(traj(t, 1)))


def _planner_motion(arm: Arm, q0: np.ndarray, qf: np.ndarray, velocity_limits: bool) -> Any:
    """The planner's answer (:func:`ocp.near_min_time.solve_multi`, no Pontryagin check) for the
    ``planner`` invariant, None when it raises."""
    from .near_min_time import solve_multi  # noqa: PLC0415 - the planner imports this module's tolerances

    try:
        return solve_multi(arm, q0, qf, velocity_limits=velocity_limits, pmp_check=False)
    except Exception as exc:  # noqa: BLE001 - the invariant is then not applicable
        logger.info("emtc: planner (invariant) failed: %s", exc)
        return None


def _planner_guess(arm: Arm, planner: Any, samples: int = 201) -> Guess | None:
    """The planner's verified motion, re-simulated (:func:`ocp.near_min_time.simulate_plan`) and
    sampled at ``samples`` instants, as a :class:`Guess` (torques by inverse dynamics)."""
    from .near_min_time.planner import simulate_plan  # noqa: PLC0415 - see _planner_motion

    plan = planner.plan() if planner is not None else None
    if plan is None or not plan.tf > 0:
        return None
    try:
        motion = simulate_plan(arm, plan, np.asarray(planner.q0, float))
    except OcpError as exc:
        logger.info("emtc: planner motion not re-simulated: %s", exc)
        return None
    t = np.linspace(0.0, float(plan.tf), samples)
    x = np.full((samples, 2 * arm.n), np.nan)
    for p, dense in motion.dense.items():  # the phases of positive duration cover [0, t_f]
        sel = (t >= motion.bounds[p]) & (t <= motion.bounds[p + 1])
        if sel.any():
            x[sel] = sample_dense(dense, t[sel]).T
    if not np.all(np.isfinite(x)):
        return None
    return Guess(tf=float(plan.tf), t=t, q=x[:, :arm.n], v=x[:, arm.n:])


def _merged_optima(*lists: list[LocalOptimum]) -> list[LocalOptimum]:
    """The distinct local optima of ``lists`` (by t_f and patterns), sorted by t_f."""
    return sorted({(o.tf, o.patterns): o for lst in lists for o in lst}.values(), key=lambda o: o.tf)


def _planner_rtol(result: EmtcResult) -> float:
    """The planner invariant's relative tolerance on a velocity-path result: :data:`ocp.invariants.PLANNER_RTOL`
    for a refined extremal; for a direct value (mesh-limited), the mesh refinement's own resolution of t_f,
    :data:`ocp.velocity_emtc.MESH_TOL` (on the UR5-3 move (0.2, -0.1, 0.15) -> 0 the planner's exact
    switches are 2.4e-5 faster than the 80-interval value's verified motion: the mesh, not a wrong optimum)."""
    return PLANNER_RTOL if result.status == EmtcStatus.SOLVED else MESH_TOL


def _invariants(arm: Arm, problem: TimeOptimalProblem, result: EmtcResult, znw: Any, q0: np.ndarray,
                qf: np.ndarray, toppra_traj: Any, planner: Any = None,
                planner_rtol: float | None = None) -> list[InvariantCheck]:
    """The invariants of :mod:`ocp.invariants` on a verified result (``planner``: also the planner's,
    where it was run, within ``planner_rtol``, default :data:`ocp.invariants.PLANNER_RTOL`)."""
    lo, hi = problem.q_bounds
    tf = _optimizer_tf(result)
    checks = [check_znw(tf, znw, problem.v_max, lo, hi)]
    if toppra_traj is None:
        from .toppra_bound import toppra_available

        msg = "TOPP-RA found no straight-path motion" if toppra_available() else \
            "toppra is not installed (extra 'peers')"
        checks.append(InvariantCheck("toppra", None, tf, float("nan"), 0.0, msg))
    else:
        checks.append(check_toppra(tf, arm.model, q0, qf, problem.u_max, problem.v_max,
                                   bound=float(traj_duration(toppra_traj))))
    if planner is not None:
        checks.append(check_planner(tf, planner, PLANNER_RTOL if planner_rtol is None else planner_rtol))
    return checks


def _optimizer_tf(result: EmtcResult) -> float:
    """The t_f the invariants test, s: the optimizer's answer. That is ``result.tf`` except for a
    ``direct_verified`` motion run slower than its direct value (its replay passed a velocity limit
    between the nodes; :func:`_verified_direct`), whose mesh value (the fastest of ``local_optima``) is
    what the optimizer found: the invariants catch a wrong optimum, not the price of the bulge (on a
    random UR5-6 move the planner-seeded direct value is 0.898630 s, below the planner's 0.899057 s, and
    its verified motion 0.901082 s)."""
    if result.status == EmtcStatus.DIRECT_VERIFIED and result.local_optima:
        return min(float(result.tf), min(o.tf for o in result.local_optima))
    return float(result.tf)


def _apply_velocity_bound(result: EmtcResult, problem: TimeOptimalProblem) -> None:
    """Append the lower-bound invariant (:func:`ocp.invariants.check_velocity_bound`) to ``result``'s
    invariants where the velocity limits are imposed; when it fails, the answer is no motion within
    the limits: ``resimulation_failed``, ``found`` false, the message says so."""
    if problem.v_max is None or not math.isfinite(result.tf):
        return
    chk = check_velocity_bound(result.tf, problem.q0, problem.qf, problem.v_max)
    result.invariants = [c for c in result.invariants if c.name != chk.name] + [chk]
    if chk.passed is False and result.status in (EmtcStatus.SOLVED, EmtcStatus.LOCAL_OPTIMUM,
                                                  EmtcStatus.DIRECT_ONLY, EmtcStatus.DIRECT_VERIFIED):
        result.status = EmtcStatus.RESIMULATION_FAILED
        result.found = False
        result.message = f"{chk.message} ({result.message})" if result.message else chk.message
    elif chk.passed is False and chk.message not in result.message:
        result.message = f"{chk.message}; {result.message}" if result.message else chk.message


def traj_duration(traj: Any) -> float:
    """Duration of a toppra trajectory, s."""
    return float(traj.duration)


def _finish(arm: Arm, problem: TimeOptimalProblem, res: Any, guesses: list[Any], nodes: int,
            common: dict[str, Any], q0a: np.ndarray, qfa: np.ndarray, znw_tf: float,
            t_start: float) -> EmtcResult:
    """The :class:`EmtcResult` of one multi-start ``res``: re-simulation and Pontryagin check."""
    optima = [LocalOptimum(float(o.tf), tuple(o.patterns)) for o in res.local_optima]
    te: TerminalError | None = None
    pmp: PontryaginCheck | None = None
    peak_v = float("nan")
    ref = res.refined
    message = ""
    if not res.found:
        status = EmtcStatus.NOT_CONVERGED
        message = f"no direct solve converged ({len(guesses)} starts, {int(nodes)} intervals)"
        switch_times: list[list[float]] = []
        peak = float("nan")
    elif ref is not None and res.exact:
        status = EmtcStatus.SOLVED
        switch_times = [[float(t) for t in s] for s in ref.switching_times]
        peak = float(np.max(np.abs(ref.tau) / arm.effort_limit))
        peak_v = float(np.max(np.abs(ref.v) / velocity_limit(arm)))
        motion: PhaseMotion | None = None
        try:
            motion = simulate_phases(arm.model, ref, q0a)
            te = resimulate(arm, ref, q0a, qfa, motion)
        except OcpError as exc:
            logger.warning("emtc: %s", exc)
            status, message = EmtcStatus.RESIMULATION_FAILED, f"independent re-simulation failed: {exc}"
        if te is not None and not (te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL):
            status = EmtcStatus.RESIMULATION_FAILED
            message = (f"independent re-simulation ends {te.position:.2e} from the target at {te.velocity:.2e} "
                       f"velocity (tolerances {VERIFY_POSITION_TOL:g}, {VERIFY_VELOCITY_TOL:g})")
        pmp = check_pontryagin(arm.model, ref, q0a, arm.effort_limit, q_lower=arm.q_lower, q_upper=arm.q_upper,
                               v_max=problem.v_max, motion=motion)
        if status == EmtcStatus.SOLVED and pmp.passed is False:
            message = f"refined extremal fails the Pontryagin check: {pmp.message}"
    else:
        status = EmtcStatus.DIRECT_ONLY
        tried = sorted({str(r.status) for r in res.refined_optima if not r.found})
        contacts = _limit_contacts(arm, res.direct, problem.v_max)
        message = ("mesh-limited direct value only: the switching-time refinement gave no accepted extremal"
                   + (f" ({', '.join(tried)})" if tried else "")
                   + ("; the direct optimum has state-constrained arcs, which it does not handle: " + "; ".join(contacts)
                      if contacts else "; the direct optimum has no joint at a position or velocity limit"))
        switch_times = [[float(a.t_end) for a in arcs[:-1]] for arcs in res.structure]
        peak = float(np.max(np.abs(res.direct.tau) / arm.effort_limit)) if res.direct is not None else float("nan")
    elapsed = time.perf_counter() - t_start
    logger.info("emtc: %s tf=%.10g patterns=%s (%d optima) in %.2f s", status, res.tf, res.patterns,
                len(optima), elapsed)
    return EmtcResult(
        status=status,
        found=status == EmtcStatus.SOLVED,
        message=message,
        tf=float(res.tf),
        switch_times=switch_times,
        patterns=list(res.patterns),
        local_optima=optima,
        terminal_error=te,
        peak_torque_ratio=peak,
        peak_velocity_ratio=peak_v,
        pmp_ok=pmp.passed if pmp is not None else None,
        solve_time_s=elapsed,
        znw_tf=znw_tf,
        refined=ref,
        pmp=pmp,
        **common,
    )


def _limit_contacts(arm: Arm, direct: Any, v_max: np.ndarray | None) -> list[str]:
    """Where the direct solution ``direct`` sits at a joint's position limit or velocity limit (within
    1e-6 of it, relative to max(1, |limit|), on its nodes): per joint and limit, ``"<joint> at its
    lower position limit (-0.54 m) at 2 nodes, t = 1.482-1.529 s"``; empty when none (or no solution)."""
    if direct is None:
        return []
    t = np.asarray(direct.t, float)
    q, v = np.asarray(direct.q, float), np.asarray(direct.v, float)
    units = arm.units()
    out = []
    checks = [("lower position limit", np.asarray(arm.q_lower, float), q, -1.0, ""),
              ("upper position limit", np.asarray(arm.q_upper, float), q, 1.0, "")]
    if v_max is not None:
        checks.append(("velocity limit", np.asarray(v_max, float), np.abs(v), 1.0, "/s"))
    for name, lim, x, sign, per in checks:
        for j in range(arm.n):
            if not np.isfinite(lim[j]):
                continue
            at = np.flatnonzero(sign * (x[:, j] - lim[j]) >= -1e-6 * max(1.0, abs(float(lim[j]))))
            if at.size:
                span = f"t = {t[at[0]]:.3f} s" if at.size == 1 else f"t = {t[at[0]]:.3f}-{t[at[-1]]:.3f} s"
                out.append(f"{arm.joint_names[j]} at its {name} ({lim[j]:.6g} {units[j]}{per}) at {at.size} "
                           f"node{'s' if at.size > 1 else ''}, {span}")
    return out


def _at_rest(arm: Arm, q0: np.ndarray, common: dict[str, Any], elapsed: float) -> EmtcResult:
    """q0 = qf: the minimum time is zero, solved, with the holding torque's peak ratio."""
    n = arm.n
    tau = holding_torque(arm.model, arm.new_data(), q0, np.zeros(n), np.ones(n, dtype=bool), np.zeros(n))
    ratio = np.abs(tau) / arm.effort_limit
    if np.any(ratio >= 1.0):
        j = int(np.argmax(ratio))
        raise ConfigurationError(
            f"q0: joint {arm.joint_names[j]} needs {abs(tau[j]):.4g} {arm.effort_units()[j]} just to hold still "
            f"against gravity, at or above its bound {arm.effort_limit[j]:.4g} (raise --effort or change the "
            "configuration)")
    te = TerminalError.from_state(q0, np.zeros(n), q0, "none (at rest at the target)", 0.0)
    return EmtcResult(status=EmtcStatus.SOLVED, found=True, message="q0 = qf: at rest at the target, t_f = 0",
                      tf=0.0, switch_times=[[] for _ in range(n)], patterns=["" for _ in range(n)], local_optima=[],
                      terminal_error=te, peak_torque_ratio=float(np.max(np.abs(tau) / arm.effort_limit)),
                      peak_velocity_ratio=0.0, pmp_ok=None, solve_time_s=elapsed, znw_tf=0.0, **common)
