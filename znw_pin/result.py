"""The result shape shared by every solver, and the ZNW result.

Every solver's result (:class:`ZnwResult`, :class:`ocp.emtc.EmtcResult`,
:class:`ocp.seeded.SeededExtremal`, :class:`znw_pin.pd.PdResult`) serializes through
:func:`result_envelope` to one JSON shape (schema version :data:`SCHEMA_VERSION`)::

    {"schema_version": 2, "method": ..., "arm": ..., "status": ..., "found": ..., "message": ...,
     "tf": ..., "solve_time_s": ..., "terminal_error": {...} | null, "peak_torque_ratio": ...,
     "joints": [{"name": ..., "unit": ..., "q0": ..., "qf": ..., "effort_limit": ..., ...}, ...],
     "<method family>": {...solver-specific fields...}}

``found`` has one meaning everywhere: the answer was verified (independently re-simulated to rest
at the target, torques within the bounds). ``status`` is the solver's own :class:`StrEnum`; its
values are documented on each enum. Times are in s, positions in rad or m, torques in N·m or N.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .work import LinkWork

__all__ = [
    "SCHEMA_VERSION",
    "StrEnum",
    "ZnwStatus",
    "TerminalError",
    "Trajectory",
    "ZnwResult",
    "result_envelope",
    "joint_record",
    "json_float",
    "jsonable",
]

#: Version of the JSON result shape (1: per-solver shapes; 2: one envelope for every solver).
SCHEMA_VERSION = 2

try:  # Python >= 3.11
    from enum import StrEnum
except ImportError:  # pragma: no cover - Python 3.10

    class StrEnum(str, enum.Enum):  # type: ignore[no-redef]
        """A str-valued enum whose ``str()`` is its value (enum.StrEnum before 3.11)."""

        def __str__(self) -> str:
            return str(self.value)


class ZnwStatus(StrEnum):
    """Status of a ZNW solve (:func:`znw_pin.solve_znw`).

    * ``solved``: every joint arrives at rest at its target, verified by an independent
      re-simulation, with the torques within their bounds.
    * ``no_solution``: the thesis' grid search accepted no grid point.
    * ``holding_torque_exceeded``: the switching positions bring every joint to rest, but a held
      joint needs more than its bound (never clipped).
    * ``cannot_arrive``: one switch cannot bring a joint to rest at its target (e.g. it stalls at
      full torque).
    * ``not_converged``: the root finder stopped without bringing every joint to rest.
    * ``resimulation_failed``: the independent re-simulation does not confirm the answer.
    * ``cruise_torque_exceeded``: the switching positions bring every joint to rest, but a joint
      cruising at its velocity limit needs more than its bound to keep q̈ = 0 (never clipped).
    * ``position_limit_exceeded``: the switching positions bring every joint to rest, but the
      motion leaves a joint's position limits (``details["violation"]``: joint, time, amount).
    * ``velocity_limit_exceeded``: the switching positions bring every joint to rest, but a joint
      not cruising (e.g. pushed by the coupling while decelerating) exceeds its velocity limit.
    * ``search_budget_exhausted``: the root search spent its rollout budget (6-7 joints) without
      finding switching positions or an obstruction: unresolved, not proven impossible;
      ``details["violation"]`` says what was searched and the best residual.
    """

    SOLVED = "solved"
    NO_SOLUTION = "no_solution"
    HOLDING_TORQUE_EXCEEDED = "holding_torque_exceeded"
    CANNOT_ARRIVE = "cannot_arrive"
    NOT_CONVERGED = "not_converged"
    RESIMULATION_FAILED = "resimulation_failed"
    CRUISE_TORQUE_EXCEEDED = "cruise_torque_exceeded"
    POSITION_LIMIT_EXCEEDED = "position_limit_exceeded"
    VELOCITY_LIMIT_EXCEEDED = "velocity_limit_exceeded"
    SEARCH_BUDGET_EXHAUSTED = "search_budget_exhausted"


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

    @classmethod
    def from_state(cls, q: np.ndarray, v: np.ndarray, qf: np.ndarray, integrator: str, tf: float) -> TerminalError:
        """The error of the end state (q, q̇) against the target ``qf`` (rest)."""
        dp = np.abs(np.asarray(q, dtype=float) - np.asarray(qf, dtype=float))
        dv = np.abs(np.asarray(v, dtype=float))
        return cls(float(dp.max()) if dp.size else 0.0, float(dv.max()) if dv.size else 0.0, dp, dv,
                   integrator, float(tf))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (nan/inf -> None)."""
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
    within the bounds and the independent re-simulation confirms it. ``status`` is a
    :class:`ZnwStatus` and ``message`` says why.

    Units: positions rad or m (per joint kind), times s, torques N·m or N.
    """

    status: ZnwStatus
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
    units: tuple[str, ...] = ()
    #: Per joint velocity limit applied by the law, rad/s or m/s (None: none / not applied).
    velocity_limit: list[float | None] = field(default_factory=list)
    #: Per joint cruise interval [t_start, t_end] at the velocity limit, s (None: never cruises).
    cruise: list[list[float] | None] = field(default_factory=list)
    #: Wall time of the independent re-simulation (not part of solve_time_s), s.
    verify_time_s: float = 0.0
    #: Start velocity (re-planning from a moving state), rad/s or m/s; None: at rest.
    v0: np.ndarray | None = None
    #: Search state for warm re-planning (switch fractions, Jacobian); opaque.
    warm_state: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        self.status = ZnwStatus(self.status)

    def patterns(self) -> list[str]:
        """Per joint, the torque-sign pattern: ``"+-"`` (toward +), ``"-+"``, ``"-"``/``"+"`` (decelerates
        from the start) or ``""`` (held)."""
        out = []
        for i in range(len(self.joint_names)):
            s = np.sign(self.qf[i] - self.q0[i])
            if s == 0 or not self.arrival_kind[i] or self.arrival_kind[i] == "start":
                out.append("")
                continue
            first, second = ("+", "-") if s > 0 else ("-", "+")
            out.append(first + second if np.isfinite(self.switch_time[i]) and self.switch_time[i] > 0 else second)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict in the common result shape (see :func:`result_envelope`)."""
        pats = self.patterns()
        joints = []
        for i, name in enumerate(self.joint_names):
            has_sw = bool(np.isfinite(self.switch_time[i]))
            joints.append(joint_record(
                name, self.units[i] if self.units else None, self.q0[i], self.qf[i], self.effort_limit[i],
                switch_times=[self.switch_time[i]] if has_sw else [],
                switch_positions=[self.switch_position[i]] if has_sw and np.isfinite(self.switch_position[i]) else [],
                pattern=pats[i],
                arrival_time=_f(self.arrival_time[i]),
                arrival=self.arrival_kind[i] or None,
                residual=_f(self.residual[i]),
                velocity_limit=self.velocity_limit[i] if self.velocity_limit else None,
                cruise=self.cruise[i] if self.cruise else None,
            ))
        return result_envelope(
            method=self.method, arm=self.arm, status=self.status, found=self.found, message=self.message,
            tf=self.tf, solve_time_s=self.solve_time_s, terminal_error=self.terminal_error,
            peak_torque_ratio=self.peak_torque_ratio, joints=joints,
            specific={"znw": {
                "n_rollouts": self.n_rollouts,
                "verify_time_s": self.verify_time_s,
                "v0": self.v0,
                "rollout_terminal_error": self.rollout_terminal_error.to_dict() if self.rollout_terminal_error else None,
                "details": jsonable(self.details),
            }},
        )


def joint_record(name: str, unit: str | None, q0: float, qf: float, effort_limit: float, *,
                 switch_times: Sequence[float] = (), switch_positions: Sequence[float] | None = None,
                 pattern: str | None = None, **extra: Any) -> dict[str, Any]:
    """One entry of a result's ``joints`` list: the keys every solver shares, then ``extra``.

    Args:
        name: Joint name.
        unit: Position unit, "rad" or "m".
        q0, qf: Start and target positions, rad or m.
        effort_limit: Torque/force bound, N·m or N.
        switch_times: Instants at which the torque switches sign, s.
        switch_positions: The joint's positions at those instants, rad or m (None: not known).
        pattern: Torque-sign pattern, e.g. ``"+-"``, ``"-+-"``; ``s`` marks an unsaturated arc.
        extra: Solver-specific per-joint keys.
    """
    rec: dict[str, Any] = {"name": name, "unit": unit, "q0": _f(q0), "qf": _f(qf), "effort_limit": _f(effort_limit),
                           "switch_times": [_f(t) for t in switch_times],
                           "switch_positions": None if switch_positions is None else [_f(x) for x in switch_positions],
                           "pattern": pattern}
    rec.update(jsonable(extra))
    return rec


def result_envelope(*, method: str, arm: str, status: str, found: bool, message: str, tf: float,
                    solve_time_s: float, terminal_error: TerminalError | None, peak_torque_ratio: float,
                    joints: list[dict[str, Any]], specific: dict[str, Any] | None = None) -> dict[str, Any]:
    """The common JSON shape of every solver's result.

    Args:
        method: Solver, e.g. ``"root"``, ``"thesis"`` (ZNW), ``"emtc"``, ``"seeded"``, ``"pd"``.
        arm: Arm name.
        status: The solver's status (a :class:`StrEnum` member).
        found: The answer is verified.
        message: Why (empty when there is nothing to add).
        tf: Motion time, s (None in JSON when not finite).
        solve_time_s: Wall time of the solve, s.
        terminal_error: Independent re-simulation's end-state error (None when not re-simulated).
        peak_torque_ratio: max_i max_t |τ_i|/limit_i.
        joints: Per-joint records (:func:`joint_record`).
        specific: Solver-specific fields, nested under the solver family's key (``"znw"``, ``"emtc"``...).
    """
    out: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "method": method,
        "arm": arm,
        "status": str(status),
        "found": bool(found),
        "message": message,
        "tf": _f(tf),
        "solve_time_s": _f(solve_time_s),
        "terminal_error": terminal_error.to_dict() if terminal_error is not None else None,
        "peak_torque_ratio": _f(peak_torque_ratio),
        "joints": joints,
    }
    for key, value in (specific or {}).items():
        out[key] = jsonable(value)
    return out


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
    if isinstance(obj, enum.Enum):
        return jsonable(obj.value)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _f(obj)
    return obj
