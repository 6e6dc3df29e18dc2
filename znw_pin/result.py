"""Result types of the ZNW solver (dataclasses, never bare tuples)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .work import LinkWork

__all__ = ["TerminalError", "Trajectory", "ZnwResult", "json_float", "jsonable"]


@dataclass(frozen=True)
class TerminalError:
    """Distance from the target at the end of a (re-)simulation.

    Attributes:
        position: max_i |q_i(t_f) − qf_i|, rad or m.
        velocity: max_i |q̇_i(t_f)|, rad/s or m/s.
        per_joint_position: |q_i(t_f) − qf_i| per joint.
        per_joint_velocity: |q̇_i(t_f)| per joint.
        integrator: Integrator that produced the end state.
        tf: Final time of that simulation, s.
    """

    position: float
    velocity: float
    per_joint_position: np.ndarray
    per_joint_velocity: np.ndarray
    integrator: str
    tf: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "position": _f(self.position),
            "velocity": _f(self.velocity),
            "per_joint_position": [_f(x) for x in self.per_joint_position],
            "per_joint_velocity": [_f(x) for x in self.per_joint_velocity],
            "integrator": self.integrator,
            "tf": _f(self.tf),
        }


@dataclass(frozen=True)
class Trajectory:
    """Sampled motion. Shapes: t (K,), q/v/a/tau (K, n). Event instants appear twice (before/after)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    work: LinkWork | None = None


@dataclass
class ZnwResult:
    """Outcome of a ZNW solve.

    ``found`` is True only when every joint arrives at rest at its target, the holding torques stay
    within the bounds and the independent re-simulation confirms it. ``status`` is one of
    "solved", "no_solution", "holding_torque_exceeded", "cannot_arrive", "not_converged",
    "resimulation_failed" and ``message`` says why.

    Units: positions rad or m (per joint kind), times s, torques N·m or N.
    """

    status: str
    found: bool
    message: str
    method: str
    arm: str
    joint_names: tuple[str, ...]
    q0: np.ndarray
    qf: np.ndarray
    effort_limit: np.ndarray
    switch_position: np.ndarray  # nan where a joint has no switch
    switch_time: np.ndarray
    arrival_time: np.ndarray
    arrival_kind: list[str]
    tf: float
    peak_torque_ratio: float
    residual: np.ndarray
    terminal_error: TerminalError | None
    rollout_terminal_error: TerminalError | None
    trajectory: Trajectory | None
    solve_time_s: float
    n_rollouts: int
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: the public keys of ``znw solve --json``."""
        joints = []
        for i, name in enumerate(self.joint_names):
            joints.append(
                {
                    "name": name,
                    "q0": _f(self.q0[i]),
                    "qf": _f(self.qf[i]),
                    "effort_limit": _f(self.effort_limit[i]),
                    "switch_position": _f(self.switch_position[i]),
                    "switch_time": _f(self.switch_time[i]),
                    "arrival_time": _f(self.arrival_time[i]),
                    "arrival": self.arrival_kind[i] or None,
                    "residual": _f(self.residual[i]),
                }
            )
        return {
            "status": self.status,
            "found": self.found,
            "message": self.message,
            "method": self.method,
            "arm": self.arm,
            "tf": _f(self.tf),
            "joints": joints,
            "terminal_error": self.terminal_error.to_dict() if self.terminal_error else None,
            "rollout_terminal_error": self.rollout_terminal_error.to_dict() if self.rollout_terminal_error else None,
            "peak_torque_ratio": _f(self.peak_torque_ratio),
            "solve_time_s": self.solve_time_s,
            "n_rollouts": self.n_rollouts,
            "details": jsonable(self.details),
        }


def json_float(x: Any) -> float | None:
    """float, or None for nan/inf/non-numbers (JSON has no nan)."""
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return None
    return xf if math.isfinite(xf) else None


_f = json_float


def jsonable(obj: Any) -> Any:
    """Nested dicts/lists/tuples/arrays of numbers as JSON-ready Python values (nan/inf -> None)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _f(obj)
    return obj
