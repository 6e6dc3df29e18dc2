"""The result of a saturated-PD simulation: :class:`PdResult`, its :class:`PdStatus` and saturation kinks.

:meth:`PdResult.to_dict` serializes to the common result shape (:func:`znw_pin.result.result_envelope`,
method ``"pd"``), the PD-specific fields nested under ``"pd"``.

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, kp N·m/rad or N/m,
kd N·m·s/rad or N·s/m, times s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..result import StrEnum, TerminalError, Trajectory, joint_record, json_float, result_envelope
from .motion import PiecewiseMotion
from .settling import SettlingTimes

__all__ = ["PdStatus", "SaturationEvent", "PdResult", "N_SATURATION_EVENTS_IN_DICT"]

#: Saturation kinks listed in :meth:`PdResult.to_dict` (the count is given in full).
N_SATURATION_EVENTS_IN_DICT = 20


class PdStatus(StrEnum):
    """Status of a PD simulation (:func:`znw_pin.pd.simulate_pd`).

    * ``settled``: every joint meets the settling criterion (``found`` is True).
    * ``not_settled``: the simulation ran, but the criterion is not met by its end (the message says
      which joint, and whether gravity or an unstable linearisation is to blame).
    * ``integration_failed``: the integrator raised, failed, or saw more than
      :data:`~znw_pin.pd.integrate.MAX_SATURATION_EVENTS` saturation switches.
    """

    SETTLED = "settled"
    NOT_SETTLED = "not_settled"
    INTEGRATION_FAILED = "integration_failed"


@dataclass(frozen=True)
class SaturationEvent:
    """One saturation kink: joint ``joint`` enters (``entering``) or leaves the bound ``bound``·limit at ``t`` (s)."""

    t: float
    joint: int
    bound: int  # +1: upper bound +limit, -1: lower bound -limit
    entering: bool

    def to_dict(self, joint_names: Sequence[str] | None = None) -> dict[str, Any]:
        """JSON-ready dict; ``joint`` is the joint's name when ``joint_names`` is given, else its index."""
        name = joint_names[self.joint] if joint_names is not None else self.joint
        return {"t": json_float(self.t), "joint": name, "bound": "+limit" if self.bound > 0 else "-limit",
                "entering": self.entering}


@dataclass
class PdResult:
    """Outcome of a saturated-PD simulation (:mod:`znw_pin.pd.law` for the law,
    :mod:`znw_pin.pd.settling` for the criterion).

    ``status`` is a :class:`PdStatus`; ``found`` is True exactly when it is ``settled`` (settled under
    the stated criterion); ``message`` says why.

    Attributes:
        tf: Overall settling time under ``criterion``, s; nan when not settled.
        arrival_time: Per-joint settling (arrival) time, s (nan: that joint did not settle).
        criterion: Statement of the settling criterion used.
        settling: The same, as a :class:`SettlingTimes` (tolerances, mode, hold time ``min_hold``).
        kp, kd: Gains per joint (N·m/rad or N/m; N·m·s/rad or N·s/m).
        final_position_error: |q_i(t_end) − qf_i| per joint, rad or m.
        final_velocity: |q̇_i(t_end)| per joint, rad/s or m/s.
        terminal_error: The same as a :class:`~znw_pin.result.TerminalError` (its ``tf`` is t_end).
        peak_torque_ratio: max over joints and time of |tau_i|/limit_i (≤ 1 by construction).
        peak_torque_ratio_per_joint: The same per joint.
        peak_command_ratio: max over time of |u_i|/limit_i per joint, the *unsaturated* PD command
            (> 1 means the joint saturated).
        saturated_time: Time each joint spends at a bound, s.
        saturated_fraction: saturated_time / t_f (or / t_end when not settled).
        saturation_events: Every kink, in time order.
        t_end: End of the simulation, s (the settling claim is checked up to here).
        trajectory: Samples (t, q, q̇, q̈, tau) over [0, t_end] for plotting, or None.
        solve_time_s: Wall-clock time of the call, s.
        details: Closed-loop eigenvalues at qf, horizon, integrator settings, counters (informative).
        units: Position unit per joint, "rad" or "m" (:meth:`znw_pin.Arm.units`).
        motion: The integrator's dense output over [0, t_end] (None when nothing was integrated);
            :meth:`state` reads it, :func:`~znw_pin.pd.evaluate_settling` re-reads it under other criteria.
    """

    status: PdStatus
    found: bool
    message: str
    arm: str
    joint_names: tuple[str, ...]
    q0: np.ndarray
    qf: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    effort_limit: np.ndarray
    gravity_compensation: bool
    tf: float
    arrival_time: np.ndarray
    criterion: str
    settling: SettlingTimes
    final_position_error: np.ndarray
    final_velocity: np.ndarray
    terminal_error: TerminalError
    peak_torque_ratio: float
    peak_torque_ratio_per_joint: np.ndarray
    peak_command_ratio: np.ndarray
    saturated_time: np.ndarray
    saturated_fraction: np.ndarray
    saturation_events: list[SaturationEvent]
    t_end: float
    trajectory: Trajectory | None
    solve_time_s: float
    details: dict[str, Any] = field(default_factory=dict)
    units: tuple[str, ...] = ()
    motion: PiecewiseMotion | None = field(default=None, repr=False)

    def state(self, t: float | Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) at time(s) t in [0, t_end] s, from the integrator's dense output; shapes (n,) or (K, n).

        Raises:
            ValueError: no simulated motion, or t outside [0, t_end].
        """
        if self.motion is None:
            raise ValueError("no simulated segment to evaluate")
        return self.motion.state(t)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict in the common result shape (:func:`~znw_pin.result.result_envelope`); no
        trajectory arrays. PD-specific fields are under ``"pd"``."""
        joints = [
            joint_record(
                name, self.units[i] if self.units else None, self.q0[i], self.qf[i], self.effort_limit[i],
                switch_times=[], switch_positions=None, pattern=None,
                kp=self.kp[i],
                kd=self.kd[i],
                arrival_time=self.arrival_time[i],
                final_position_error=self.final_position_error[i],
                final_velocity=self.final_velocity[i],
                peak_torque_ratio=self.peak_torque_ratio_per_joint[i],
                peak_command_ratio=self.peak_command_ratio[i],
                saturated_time=self.saturated_time[i],
                saturated_fraction=self.saturated_fraction[i],
            )
            for i, name in enumerate(self.joint_names)
        ]
        events = self.saturation_events[:N_SATURATION_EVENTS_IN_DICT]
        return result_envelope(
            method="pd", arm=self.arm, status=self.status, found=self.found, message=self.message, tf=self.tf,
            solve_time_s=self.solve_time_s, terminal_error=self.terminal_error,
            peak_torque_ratio=self.peak_torque_ratio, joints=joints,
            specific={"pd": {
                "criterion": self.criterion,
                "settling": self.settling.to_dict(),
                "gravity_compensation": self.gravity_compensation,
                "n_saturation_events": len(self.saturation_events),
                "saturation_events": [e.to_dict(self.joint_names) for e in events],
                "t_end": self.t_end,
                "details": self.details,
            }},
        )
