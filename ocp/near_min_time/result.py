"""The result of :func:`ocp.near_min_time.solve_multi`: :class:`MultiStatus`, :class:`MultiResult`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from znw_pin.result import StrEnum, TerminalError, joint_record, result_envelope

__all__ = ["MultiStatus", "MultiResult"]


class MultiStatus(StrEnum):
    """Status of :func:`ocp.near_min_time.solve_multi`.

    * ``solved``: a bang-bang motion, re-simulated independently (adaptive DOP853 on
      ``pinocchio.aba``) to rest at the target, torques at their bounds and within the velocity and
      position limits (``found`` is True).
    * ``infeasible``: no structure tried met the terminal conditions within the limits.
    * ``resimulation_failed``: the best plan, re-simulated independently, misses the target or
      leaves a limit.
    * ``torque_limit_exceeded``: the re-simulated motion is at rest at the target within the limits,
      but a locked arc (cruise, coast or hold) needs more than the torque bound to hold its joint's
      speed (reported, never clipped; ``peak_torque_ratio`` > 1).
    """

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    RESIMULATION_FAILED = "resimulation_failed"
    TORQUE_LIMIT_EXCEEDED = "torque_limit_exceeded"


@dataclass
class MultiResult:
    """Outcome of :func:`ocp.near_min_time.solve_multi`.

    Attributes:
        status: A :class:`MultiStatus`; ``found`` is True only for ``solved``.
        message: Why (empty when there is nothing to add).
        arm: Arm name.
        joint_names, units: Moving joints and their position units.
        q0, qf: Start and target (rest), rad or m.
        effort_limit: Torque bounds, N·m or N.
        tf: Motion time, s.
        switch_times: Per joint, its switching instants, s.
        switch_positions: Per joint, its positions at those instants, rad or m (re-simulated).
        patterns: Per joint, its arcs: torque signs, ``c`` for a cruise arc at ±v_max, ``s`` for a
            coast (locked below the limit), ``h`` for a hold, ``x`` for a mixed arc, ``v`` for a level arc
            (a constant interior torque), ``a`` for an acceleration arc (a prescribed constant acceleration)
            (e.g. ``"+-+"``, ``"+c-"``, ``"-+s-"``, ``"+cvsvc-"``); a cruise arc's or coast's entry and exit
            are both in ``switch_times``, a level or acceleration arc's start, level instant and end (its
            level ``α = 2(m − a)/(b − a) − 1``: of the bound, or of ``accel_scale``).
        terminal_error: The independent re-simulation's end-state error.
        peak_torque_ratio: max_i max_t |τ_i|/limit_i of the re-simulation (1 for a bang-bang motion;
            above 1 when a cruise arc needs more than the bound).
        peak_velocity_ratio: max_i max_t |q̇_i|/v_max,i of the re-simulation (0 without limits).
        solve_time_s: Wall time of the plan (seeds, NLPs, structure updates), s.
        verify_time_s: Wall time of the independent re-simulation, s.
        compile_time_s: The part of the solve spent generating and compiling this arm's C engine, a
            one-time cost (cached on disk; 0 when it was), s (:func:`znw_pin.compiled.compile_seconds`).
        znw_status, znw_tf: The ZNW seed's status and t_f (s; nan when ZNW gave no t_f).
        n_rollouts: Compiled rollouts spent.
        structures: Per structure tried: patterns, tf, feasible, how it was made.
        pmp: Pontryagin verdict on the answer (:func:`ocp.pontryagin.check_pontryagin` summary; on a plan whose
            only locked arcs are cruise arcs that of the state-constrained minimum principle,
            :func:`ocp.near_min_time.planner.cruise_switching_functions`; ``passed`` None with a hold, coast or
            rest; None when not checked).
    """

    status: MultiStatus
    found: bool
    message: str
    arm: str
    joint_names: tuple[str, ...]
    units: tuple[str, ...]
    q0: np.ndarray
    qf: np.ndarray
    effort_limit: np.ndarray
    tf: float
    switch_times: list[list[float]]
    switch_positions: list[list[float]]
    patterns: list[str]
    terminal_error: TerminalError | None
    peak_torque_ratio: float
    peak_velocity_ratio: float
    solve_time_s: float
    verify_time_s: float
    znw_status: str
    znw_tf: float
    n_rollouts: int
    structures: list[dict[str, Any]] = field(default_factory=list)
    pmp: dict[str, Any] | None = None
    method: str = "multi"
    #: Per joint, the first torque sign (±1) and the kinds of its events (``"s"`` switch, ``"c"``/``"k"``
    #: cruise arc flipping/keeping the sign, ``"l"``/``"m"`` coast flipping/keeping it, ``"r"`` rest (at
    #: rest at a position limit, keeping it), ``"h"`` hold, ``"x"`` mixed arc, ``"v"`` level arc, ``"a"``
    #: acceleration arc (both three instants); upper case: glued to the previous event, one instant less);
    #: see :class:`ocp.near_min_time.BangBangPlan`.
    first_sign: list[float] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    #: Per joint, per mixed arc in time order, ``[partner joint, sign of its torque]`` (empty lists without).
    partners: list[list[list[float]]] = field(default_factory=list)
    #: When the answer has locked arcs (cruise or hold): the best purely bang-bang plan the planner
    #: met (``tf``, ``patterns``, ``switch_times``, ``first_sign``; its own rollouts only, not re-simulated),
    #: e.g. for a switching-time refinement that handles bang arcs only; else None.
    bang_bang: dict[str, Any] | None = None
    compile_time_s: float = 0.0
    #: Per joint, the acceleration of its acceleration arcs at level 1 (rad/s² or m/s²); None without them.
    accel_scale: list[float] | None = None

    def plan(self):
        """The answer as a :class:`ocp.near_min_time.BangBangPlan` (None without one)."""
        from .plan import BangBangPlan

        if not self.first_sign or not math.isfinite(self.tf):
            return None
        return BangBangPlan(np.asarray(self.first_sign, float), [np.asarray(s, float) for s in self.switch_times],
                            float(self.tf), events=list(self.events),
                            partners=[[(int(b), float(sg)) for b, sg in pj] for pj in self.partners]
                            if any(self.partners) else None,
                            accel_scale=None if self.accel_scale is None else np.asarray(self.accel_scale, float))

    def __post_init__(self) -> None:
        self.status = MultiStatus(self.status)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict in the common result shape; planner fields under ``"multi"``."""
        joints = [joint_record(name, self.units[i] if self.units else None, self.q0[i], self.qf[i],
                               self.effort_limit[i], switch_times=self.switch_times[i],
                               switch_positions=self.switch_positions[i], pattern=self.patterns[i])
                  for i, name in enumerate(self.joint_names)]
        return result_envelope(
            method=self.method, arm=self.arm, status=self.status, found=self.found, message=self.message,
            tf=self.tf, solve_time_s=self.solve_time_s, terminal_error=self.terminal_error,
            peak_torque_ratio=self.peak_torque_ratio, joints=joints,
            specific={"multi": {
                "verify_time_s": self.verify_time_s,
                "peak_velocity_ratio": self.peak_velocity_ratio,
                "znw_status": self.znw_status,
                "znw_tf": self.znw_tf if math.isfinite(self.znw_tf) else None,
                "n_rollouts": self.n_rollouts,
                "structures": self.structures,
                "pmp": self.pmp,
                "first_sign": list(self.first_sign),
                "events": list(self.events),
                "partners": [list(map(list, pj)) for pj in self.partners],
                "bang_bang": self.bang_bang,
                "compile_time_s": self.compile_time_s,
                "accel_scale": self.accel_scale,
            }},
        )
