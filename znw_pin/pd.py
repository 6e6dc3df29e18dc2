"""Saturated PD-controller baseline (thesis Sec. 6.3.2 / 6.4, listing A.11) with a stated settling criterion.

Control law, per joint i (listing A.11: ``control(i) = -kp*Q(i) - kd*Qdot(i)``, the thesis' target
is qf = 0; here any qf)::

    u_i   = −kp_i·(q_i − qf_i) − kd_i·q̇_i  [+ g_i(q) with ``gravity_compensation=True``]
    tau_i = clip(u_i, −limit_i, +limit_i)

Forward dynamics by ``pin.aba``, integrated by scipy's ``solve_ivp`` (DOP853, rtol = atol = 1e-12 by
default). Saturation makes the closed loop continuous but not smooth: its derivative jumps where
|u_i| crosses limit_i. The motion is therefore integrated **piecewise, one saturation pattern per
segment**: in a segment each joint applies either u_i (unsaturated) or ±limit_i (saturated), a smooth
right-hand side, and the instants where an unsaturated |u_i| reaches its bound, or a saturated u_i
comes back inside it, are terminal integrator **events** (root finding on the dense output, to about
1e-15 s). Integration restarts from each one with the new pattern, so no step straddles a kink and
DOP853 keeps its accuracy; a clipped right-hand side would make the straddling step, and the event
location read from it, ~1e-10 wrong. A grid check inside every segment (spacing below) catches a
switch the event finder cannot see (two crossings inside one step) and splits the segment there, so
the applied torque stays within limit_i·(1 + 1e-12). ``max_step`` (default t_end/1000) is a further
guard against stepping over short saturation episodes.

Settling criterion (default; see :data:`DEFAULT_SETTLE_TOL`, :data:`DEFAULT_SETTLE_VEL_TOL`):
``mode="stay"``: joint i has *arrived* at the last time t_i after which, up to the end of the
simulation, |q_i − qf_i| ≤ settle_tol (rad or m) **and** |q̇_i| ≤ settle_vel_tol (rad/s or m/s);
t_f = max_i t_i (the last time any joint is outside its band). A PD loop approaches its target only
asymptotically, and it overshoots, so a "first entry" time under-reports: with the thesis gains link 1
first enters the 1e-4 rad band at 3.897 s, overshoots to −7e-4 rad and is back for good at 6.28 s.
"Stays" can only be checked up to t_end, so the band must also hold for at least ``min_hold`` seconds
at the end (default 3 slowest closed-loop time constants of the linearisation at qf); with the default
automatic horizon the simulation is extended (doubled, up to 8 times the first estimate) until it does.
``mode="first"`` reports first entries instead (per joint, and for t_f the first instant at which
every joint is inside its band at once: the stop rule of the thesis' Simulink switch, listing A.10).

The default tolerances: 1e-4 rad is the thesis' own ZNW arrival test (``error=0.0001`` in A.10,
``Xerror`` in A.7; :class:`znw_pin.solver.ThesisSearchOptions`), so t_f(PD) compares like with like
against t_f(ZNW); 1e-3 rad/s makes "arrived" mean "at rest" (a joint drifting at that speed needs
0.1 s to drift through the 1e-4 rad tolerance), as the ZNW motions arrive at rest.

Band crossings are found on a grid of the dense output (spacing ≤ t_end/20000 and ≤ 0.1 of the
fastest closed-loop time constant, but at most 2e6 points) and refined by Brent's method to 1e-12 s; an excursion out of
(or into) a band shorter than the grid spacing can be missed.

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, kp N·m/rad or N/m,
kd N·m·s/rad or N·s/m, times s.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .arm import Arm
from .exceptions import ConfigurationError
from .result import TerminalError, Trajectory, json_float, jsonable
from .solver import estimate_motion_time

__all__ = [
    "simulate_pd",
    "evaluate_settling",
    "PdResult",
    "SettlingTimes",
    "SaturationEvent",
    "DEFAULT_SETTLE_TOL",
    "DEFAULT_SETTLE_VEL_TOL",
    "SETTLE_MODES",
]

logger = logging.getLogger(__name__)

#: Default position band, rad or m: the thesis' ZNW arrival test (listing A.10 ``error=0.0001``).
DEFAULT_SETTLE_TOL = 1e-4
#: Default velocity band, rad/s or m/s ("at rest"); None in a call means position only.
DEFAULT_SETTLE_VEL_TOL = 1e-3
#: Settling modes: "stay" (last exit from the band) and "first" (first entry into it).
SETTLE_MODES = ("stay", "first")

_GRID_POINTS = 20000  # settling grid: at least this many points over [0, t_end]
_MAX_GRID_POINTS = 2_000_000
_MAX_EVENTS = 100000  # saturation kinks; more means something is badly wrong (chattering)
_EXTENSIONS = 3  # automatic horizon: up to 3 doublings (8 x the first estimate)
_FORCED = 1e-300  # event value forced at a segment start, on the side the crossing went to


@dataclass(frozen=True)
class SaturationEvent:
    """One saturation kink: joint ``joint`` enters (``entering``) or leaves the bound ``bound``·limit at ``t`` (s)."""

    t: float
    joint: int
    bound: int  # +1: upper bound +limit, -1: lower bound -limit
    entering: bool

    def to_dict(self, joint_names: Sequence[str] | None = None) -> dict[str, Any]:
        name = joint_names[self.joint] if joint_names is not None else self.joint
        return {"t": json_float(self.t), "joint": name, "bound": "+limit" if self.bound > 0 else "-limit",
                "entering": self.entering}


@dataclass(frozen=True)
class SettlingTimes:
    """Settling (arrival) times of a PD simulation under one criterion.

    Attributes:
        settled: Every joint met the criterion (and, in "stay" mode, held it for ``min_hold`` s at the end).
        tf: Overall settling time, s ("stay": max_i arrival_time; "first": first instant every joint is
            inside its band at once); nan when not settled.
        arrival_time: Per joint, s; nan for a joint that does not meet the criterion. In "stay" mode
            0.0 means the joint never left its band (e.g. a joint that starts at its target and is
            barely disturbed).
        criterion: Human-readable statement of the criterion.
        mode: "stay" or "first".
        position_tol: Position band per joint, rad or m.
        velocity_tol: Velocity band per joint, rad/s or m/s; None when velocities are not tested.
        min_hold: "stay" mode: required time in band at the end of the simulation, s.
        t_end: End of the simulation the times were read from, s.
        reason: Why not settled ("" when settled).
    """

    settled: bool
    tf: float
    arrival_time: np.ndarray
    criterion: str
    mode: str
    position_tol: np.ndarray
    velocity_tol: np.ndarray | None
    min_hold: float
    t_end: float
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "settled": self.settled,
            "tf": json_float(self.tf),
            "arrival_time": [json_float(x) for x in self.arrival_time],
            "criterion": self.criterion,
            "mode": self.mode,
            "position_tol": [json_float(x) for x in self.position_tol],
            "velocity_tol": None if self.velocity_tol is None else [json_float(x) for x in self.velocity_tol],
            "min_hold": json_float(self.min_hold),
            "t_end": json_float(self.t_end),
            "reason": self.reason or None,
        }


@dataclass
class PdResult:
    """Outcome of a saturated-PD simulation (see the module docstring for the law and the criterion).

    ``status`` is "settled" (``found`` True), "not_settled" or "integration_failed"; ``message`` says
    why. Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, times s.

    Attributes:
        tf: Overall settling time under ``criterion``, s; nan when not settled.
        arrival_time: Per-joint settling (arrival) time, s (nan: that joint did not settle).
        criterion: Statement of the settling criterion used.
        settling: The same, as a :class:`SettlingTimes` (tolerances, mode, hold time).
        kp, kd: Gains per joint (N·m/rad or N/m; N·m·s/rad or N·s/m).
        final_position_error: |q_i(t_end) − qf_i| per joint.
        final_velocity: |q̇_i(t_end)| per joint.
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
        details: Closed-loop eigenvalues at qf, horizon, integrator settings, counters.
    """

    status: str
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
    _segments: list[tuple[float, float, Any]] = field(default_factory=list, repr=False)
    _grid: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)  # settling grid (t, y)

    def state(self, t: float | Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) at time(s) t in [0, t_end], from the integrator's dense output; shapes (n,) or (K, n)."""
        tt = np.asarray(t, dtype=float)
        y = _eval_segments(self._segments, np.atleast_1d(tt))
        n = len(self.joint_names)
        if tt.ndim == 0:
            return y[:n, 0].copy(), y[n:, 0].copy()
        return y[:n].T.copy(), y[n:].T.copy()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (nan -> None); no trajectory arrays."""
        joints = []
        for i, name in enumerate(self.joint_names):
            joints.append(
                {
                    "name": name,
                    "q0": json_float(self.q0[i]),
                    "qf": json_float(self.qf[i]),
                    "kp": json_float(self.kp[i]),
                    "kd": json_float(self.kd[i]),
                    "effort_limit": json_float(self.effort_limit[i]),
                    "arrival_time": json_float(self.arrival_time[i]),
                    "final_position_error": json_float(self.final_position_error[i]),
                    "final_velocity": json_float(self.final_velocity[i]),
                    "peak_torque_ratio": json_float(self.peak_torque_ratio_per_joint[i]),
                    "peak_command_ratio": json_float(self.peak_command_ratio[i]),
                    "saturated_time": json_float(self.saturated_time[i]),
                    "saturated_fraction": json_float(self.saturated_fraction[i]),
                }
            )
        return {
            "status": self.status,
            "found": self.found,
            "message": self.message,
            "method": "pd",
            "arm": self.arm,
            "tf": json_float(self.tf),
            "criterion": self.criterion,
            "settling": self.settling.to_dict(),
            "gravity_compensation": self.gravity_compensation,
            "joints": joints,
            "terminal_error": self.terminal_error.to_dict(),
            "peak_torque_ratio": json_float(self.peak_torque_ratio),
            "n_saturation_events": len(self.saturation_events),
            "saturation_events": [e.to_dict(self.joint_names) for e in self.saturation_events[:20]],
            "t_end": json_float(self.t_end),
            "solve_time_s": self.solve_time_s,
            "details": jsonable(self.details),
        }


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------


def _per_joint(value: Any, name: str, joint_names: Sequence[str], unit: str, allow_zero: bool = False) -> np.ndarray:
    """A positive finite scalar (broadcast) or one value per joint."""
    n = len(joint_names)
    if value is None:
        raise ConfigurationError(
            f"{name}: required; give one value for all joints or {n} (one per joint {list(joint_names)}), in {unit}"
        )
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{name}: expected a number or {n} numbers ({unit}), got {value!r}") from exc
    if a.size == 1:
        a = np.full(n, float(a[0]))
    elif a.size != n:
        raise ConfigurationError(f"{name}: expected 1 value or {n} (one per joint {list(joint_names)}), got {a.size}")
    for i, jn in enumerate(joint_names):
        ok = np.isfinite(a[i]) and (a[i] >= 0.0 if allow_zero else a[i] > 0.0)
        if not ok:
            need = ">= 0" if allow_zero else "> 0"
            raise ConfigurationError(f"{name}[{jn}] = {a[i]:g}: must be finite and {need} ({unit})")
    return a


def _units(joint_kinds: Sequence[str]) -> tuple[str, str, str, str]:
    """(position, velocity, kp, kd) unit labels; 'rad or m' style when the joint kinds are mixed."""
    kinds = set(joint_kinds)
    if kinds == {"revolute"}:
        return "rad", "rad/s", "N·m/rad", "N·m·s/rad"
    if kinds == {"prismatic"}:
        return "m", "m/s", "N/m", "N·s/m"
    return "rad or m", "rad/s or m/s", "N·m/rad or N/m", "N·m·s/rad or N·s/m"


# ---------------------------------------------------------------------------------------------
# dense output over segments
# ---------------------------------------------------------------------------------------------


def _eval_segments(segments: list[tuple[float, float, Any]], t: np.ndarray) -> np.ndarray:
    """State y = (q, q̇) at times t (1-D array) from piecewise dense outputs; shape (2n, K)."""
    if not segments:
        raise ValueError("no simulated segment to evaluate")
    starts = np.array([s[0] for s in segments])
    t_end = segments[-1][1]
    if np.any(t < -1e-12) or np.any(t > t_end + 1e-9 * max(1.0, t_end)):
        raise ValueError(f"t outside the simulated interval [0, {t_end:g}] s")
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segments) - 1)
    first = segments[0][2](np.atleast_1d(t[:1]))
    out = np.empty((first.shape[0], t.size))
    for k in np.unique(idx):
        sel = idx == k
        t0, t1, sol = segments[k]
        out[:, sel] = sol(np.clip(t[sel], t0, t1))
    return out


def _grid(segments: list[tuple[float, float, Any]], dt: float) -> np.ndarray:
    """A grid over the simulation with spacing ≤ dt that contains every segment boundary."""
    pieces = []
    for t0, t1, _ in segments:
        k = max(1, int(math.ceil((t1 - t0) / dt)))
        pieces.append(np.linspace(t0, t1, k + 1)[:-1])
    pieces.append(np.array([segments[-1][1]]))
    return np.concatenate(pieces)


# ---------------------------------------------------------------------------------------------
# settling
# ---------------------------------------------------------------------------------------------


def _criterion_text(mode: str, ptol: np.ndarray, vtol: np.ndarray | None, min_hold: float, units: tuple[str, ...]) -> str:
    pu, vu = units[0], units[1]

    def fmt(a: np.ndarray) -> str:
        return f"{a[0]:g}" if np.all(a == a[0]) else "(" + ", ".join(f"{x:g}" for x in a) + ")"

    band = f"|q_i - qf_i| <= {fmt(ptol)} {pu}"
    if vtol is not None:
        band += f" and |qdot_i| <= {fmt(vtol)} {vu}"
    if mode == "stay":
        return (f"stay: per joint, the last time after which {band} holds to the end of the simulation; "
                f"t_f = max over joints; the band must hold for >= {min_hold:.3g} s at the end")
    return f"first: per joint, the first time {band}; t_f = the first time every joint is inside its band at once"


def evaluate_settling(
    result: PdResult,
    settle_tol: float | Sequence[float] = DEFAULT_SETTLE_TOL,
    settle_vel_tol: float | Sequence[float] | None = DEFAULT_SETTLE_VEL_TOL,
    settle_mode: str = "stay",
    min_hold: float | None = None,
) -> SettlingTimes:
    """Settling times of an existing simulation under another criterion (no re-simulation).

    Args:
        result: A :func:`simulate_pd` result (it keeps the integrator's dense output).
        settle_tol: Position band, rad or m (one value or one per joint), > 0.
        settle_vel_tol: Velocity band, rad/s or m/s (one value or one per joint), > 0; None: positions only.
        settle_mode: "stay" (last exit, the default) or "first" (first entry).
        min_hold: "stay": required time in band at the end of the simulation, s; default: the
            result's (3 slowest closed-loop time constants).

    Raises:
        ConfigurationError: a bad tolerance or mode.
    """
    units = _units(result.details["joint_kinds"])
    ptol = _per_joint(settle_tol, "settle_tol", result.joint_names, units[0])
    vtol = None if settle_vel_tol is None else _per_joint(settle_vel_tol, "settle_vel_tol", result.joint_names, units[1])
    if settle_mode not in SETTLE_MODES:
        raise ConfigurationError(f"settle_mode: {settle_mode!r} is not one of {', '.join(map(repr, SETTLE_MODES))}")
    hold = float(result.details["min_hold"]) if min_hold is None else float(min_hold)
    if not (math.isfinite(hold) and hold >= 0.0):
        raise ConfigurationError(f"min_hold: {min_hold!r} must be a finite time >= 0 s")
    if not result._segments:
        raise ConfigurationError("result: it holds no simulated motion (status integration_failed); simulate again")
    return _settling(result._segments, result.qf, ptol, vtol, settle_mode, hold, float(result.details["grid_dt"]), units,
                     result.joint_names, result._grid)


def _settling(
    segments: list[tuple[float, float, Any]],
    qf: np.ndarray,
    ptol: np.ndarray,
    vtol: np.ndarray | None,
    mode: str,
    min_hold: float,
    dt: float,
    units: tuple[str, ...],
    joint_names: Sequence[str],
    grid: tuple[np.ndarray, np.ndarray] | None = None,
) -> SettlingTimes:
    n = qf.size
    t_end = segments[-1][1]
    text = _criterion_text(mode, ptol, vtol, min_hold, units)
    if grid is None:
        tg = _grid(segments, dt)
        y = _eval_segments(segments, tg)
    else:
        tg, y = grid

    def viol(yy: np.ndarray) -> np.ndarray:
        """Per-joint band violation (n, K): <= 0 inside the band."""
        g = np.abs(yy[:n] - qf[:, None]) / ptol[:, None]
        if vtol is not None:
            g = np.maximum(g, np.abs(yy[n:]) / vtol[:, None])
        return g - 1.0

    G = viol(y)

    def g_at(t: float, i: int | None) -> float:
        gi = viol(_eval_segments(segments, np.array([t])))[:, 0]
        return float(gi.max() if i is None else gi[i])

    def refine(a: float, b: float, i: int | None) -> float:
        ga, gb = g_at(a, i), g_at(b, i)
        if ga * gb > 0:  # grid values and re-evaluations disagree only at round-off level
            return b
        return float(brentq(lambda t: g_at(t, i), a, b, xtol=1e-12, rtol=4 * np.finfo(float).eps, maxiter=200))

    arrival = np.full(n, np.nan)
    reason = ""
    if mode == "stay":
        for i in range(n):
            if G[i, -1] > 0:
                continue
            out = np.flatnonzero(G[i] > 0)
            arrival[i] = 0.0 if out.size == 0 else refine(float(tg[out[-1]]), float(tg[out[-1] + 1]), i)
        if np.all(np.isfinite(arrival)):
            tf = float(arrival.max())
            if t_end - tf + 1e-12 < min_hold:
                reason = (f"in band only for the last {t_end - tf:.3g} s of the simulation (t_end = {t_end:.4g} s), "
                          f"less than min_hold = {min_hold:.3g} s; raise t_max")
        else:
            tf = float("nan")
            names = [joint_names[i] for i in range(n) if not np.isfinite(arrival[i])]
            reason = f"joint(s) {', '.join(names)} outside the band at t_end = {t_end:.4g} s"
        settled = not reason
    else:
        for i in range(n):
            inside = np.flatnonzero(G[i] <= 0)
            if inside.size:
                k = int(inside[0])
                arrival[i] = 0.0 if k == 0 else refine(float(tg[k - 1]), float(tg[k]), i)
        allin = np.flatnonzero(G.max(axis=0) <= 0)
        if allin.size:
            k = int(allin[0])
            tf = 0.0 if k == 0 else refine(float(tg[k - 1]), float(tg[k]), None)
            settled = True
        else:
            tf = float("nan")
            settled = False
            reason = f"the joints are never inside their bands at the same time up to t_end = {t_end:.4g} s"
    return SettlingTimes(settled=settled, tf=tf if settled else float("nan"), arrival_time=arrival, criterion=text, mode=mode,
                         position_tol=ptol, velocity_tol=vtol, min_hold=min_hold, t_end=t_end, reason=reason)


# ---------------------------------------------------------------------------------------------
# simulation
# ---------------------------------------------------------------------------------------------


def _linearisation(arm: Arm, qf: np.ndarray, kp: np.ndarray, kd: np.ndarray, gcomp: bool) -> np.ndarray:
    """Eigenvalues of the unsaturated closed loop linearised at (qf, 0): M ë + Kd ė + (Kp + (1−c) ∂g/∂q) e = 0."""
    n = arm.n
    data = arm.new_data()
    M = np.array(pin.crba(arm.model, data, qf))
    M = np.triu(M) + np.triu(M, 1).T
    dg = np.zeros((n, n))
    if not gcomp:
        h = 1e-6
        for j in range(n):
            e = np.zeros(n)
            e[j] = h
            dg[:, j] = (np.array(pin.computeGeneralizedGravity(arm.model, data, qf + e))
                        - np.array(pin.computeGeneralizedGravity(arm.model, data, qf - e))) / (2 * h)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ (np.diag(kp) + dg), -Minv @ np.diag(kd)]])
    return np.linalg.eigvals(A)


def simulate_pd(
    arm: Arm,
    q0: Sequence[float] | np.ndarray,
    qf: Sequence[float] | np.ndarray | None = None,
    kp: float | Sequence[float] | None = None,
    kd: float | Sequence[float] | None = None,
    *,
    settle_tol: float | Sequence[float] = DEFAULT_SETTLE_TOL,
    settle_vel_tol: float | Sequence[float] | None = DEFAULT_SETTLE_VEL_TOL,
    settle_mode: str = "stay",
    t_max: float | None = None,
    min_hold: float | None = None,
    gravity_compensation: bool = False,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    max_step: float | None = None,
    trajectory: bool = True,
    samples: int = 400,
) -> PdResult:
    """Simulate the saturated PD law from rest at q0 toward qf and measure its settling time.

    Args:
        arm: The arm (see :func:`znw_pin.load_arm`).
        q0: Start configuration (at rest), rad or m; within the joint limits.
        qf: Target configuration, rad or m; default zeros.
        kp: Proportional gains, N·m/rad or N/m: one value for all joints or one per joint, > 0. Required.
        kd: Derivative gains, N·m·s/rad or N·s/m: one value or one per joint, > 0. Required.
        settle_tol: Position band of the settling criterion, rad or m (one or per joint); default 1e-4.
        settle_vel_tol: Velocity band, rad/s or m/s (one or per joint); default 1e-3; None tests positions only.
        settle_mode: "stay" (default: last exit from the band) or "first" (first entry). See the module docstring.
        t_max: Simulation horizon, s. Default: automatic, 2x a bang-bang motion-time estimate plus
            (ln(max|q0 − qf| / settle_tol) + 10) slowest time constants, doubled (up to 3 times) while
            the criterion is not met. A given t_max is used as is.
        min_hold: "stay" mode: the band must hold for at least this long at the end of the
            simulation, s; default 3 slowest time constants of the linearised closed loop at qf.
        gravity_compensation: Add the gravity torque g(q) to the PD command (before saturation).
            Off by default: the thesis arms move in a horizontal plane (g = 0). Without it, an arm
            with g(qf) ≠ 0 settles off target (by about g/kp) and is reported "not_settled".
        rtol, atol: DOP853 tolerances. Keep them tight: a loose integration of a stiff loop (large kd
            on a light link) oscillates numerically about a bound and reports spurious switches.
        max_step: Largest integrator step, s; default t_end/1000 (see the module docstring).
        trajectory: Sample the trajectory for plotting.
        samples: Approximate number of trajectory samples.

    Returns:
        A :class:`PdResult`; a motion that does not settle comes back as ``status="not_settled"``
        with the reason, not as an exception.

    Raises:
        ConfigurationError: wrong lengths, non-positive or non-finite gains or tolerances, q0/qf
            outside the joint limits, an unknown settle_mode, a target that cannot be held at rest.
    """
    t_start = time.perf_counter()
    n = arm.n
    pu, vu, kpu, kdu = _units(arm.joint_kinds)
    q0a = arm.as_configuration(q0, "q0")
    qfa = arm.as_configuration(np.zeros(n) if qf is None else qf, "qf")
    kpa = _per_joint(kp, "kp", arm.joint_names, kpu)
    kda = _per_joint(kd, "kd", arm.joint_names, kdu)
    ptol = _per_joint(settle_tol, "settle_tol", arm.joint_names, pu)
    vtol = None if settle_vel_tol is None else _per_joint(settle_vel_tol, "settle_vel_tol", arm.joint_names, vu)
    if settle_mode not in SETTLE_MODES:
        raise ConfigurationError(f"settle_mode: {settle_mode!r} is not one of {', '.join(map(repr, SETTLE_MODES))}")
    if t_max is not None and not (math.isfinite(t_max) and t_max > 0):
        raise ConfigurationError(f"t_max: {t_max!r} must be a finite time > 0 s (or None for automatic)")
    if min_hold is not None and not (math.isfinite(min_hold) and min_hold >= 0):
        raise ConfigurationError(f"min_hold: {min_hold!r} must be a finite time >= 0 s (or None for automatic)")
    if max_step is not None and not (math.isfinite(max_step) and max_step > 0):
        raise ConfigurationError(f"max_step: {max_step!r} must be a finite time > 0 s (or None for t_end/1000)")
    if not (rtol > 0 and atol > 0):
        raise ConfigurationError(f"rtol, atol: must be > 0, got {rtol!r}, {atol!r}")
    if int(samples) < 2:
        raise ConfigurationError(f"samples: {samples!r} must be >= 2")
    lim = np.asarray(arm.effort_limit, dtype=float)
    model = arm.model
    data = arm.new_data()
    gq_f = np.array(pin.computeGeneralizedGravity(model, data, qfa))
    for i, name in enumerate(arm.joint_names):
        if abs(gq_f[i]) >= lim[i]:
            raise ConfigurationError(
                f"qf: joint {name} needs {abs(gq_f[i]):.4g} {arm.effort_units()[i]} to hold still against gravity at the "
                f"target, at or above its bound {lim[i]:.4g}; no controller can hold it there (change qf or raise --effort)"
            )

    # closed-loop time scales
    lam = _linearisation(arm, qfa, kpa, kda, gravity_compensation)
    sigma = float(np.min(-lam.real))
    fastest = float(np.max(np.abs(lam)))
    stable = sigma > 1e-9
    sigma_eff = sigma if stable else 1.0 / 60.0
    hold = (3.0 / sigma_eff) if min_hold is None else float(min_hold)
    dq = float(np.max(np.abs(qfa - q0a)))
    t_auto = 2.0 * estimate_motion_time(arm, q0a, qfa) + (math.log(max(dq / float(ptol.min()), 1.0)) + 10.0) / sigma_eff
    t_auto = max(t_auto, hold + 1e-3)
    auto = t_max is None
    t_end = t_auto if auto else float(t_max)
    t_longest = t_end * 2.0**_EXTENSIONS if auto else t_end
    grid_dt = max(min(t_end / _GRID_POINTS, 0.1 / max(fastest, 1e-12)), t_longest / _MAX_GRID_POINTS)

    # dynamics
    def command(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        u = -kpa * (q - qfa) - kda * v
        if gravity_compensation:
            u = u + np.array(pin.computeGeneralizedGravity(model, data, q))
        return u

    counter = {"rhs": 0}

    def make_rhs(mode: np.ndarray) -> Callable[[float, np.ndarray], np.ndarray]:
        """Smooth right-hand side of one saturation pattern: tau_i = u_i (mode 0) or mode_i·limit_i."""
        sat = mode != 0
        tau_sat = mode * lim

        def rhs(_t: float, y: np.ndarray) -> np.ndarray:
            counter["rhs"] += 1
            q = y[:n]
            v = y[n:]
            tau = np.where(sat, tau_sat, command(q, v)) if sat.any() else command(q, v)
            return np.concatenate([v, pin.aba(model, data, q, v, tau)])

        return rhs

    # events (joint i, bound b = ±1, direction d = ±1): u_i − b·limit_i crosses 0 upward (d = +1) or downward.
    # A joint in mode 0 watches both bounds being entered, a saturated joint its bound being left.
    def mode_keys(mode: np.ndarray) -> list[tuple[int, int, int]]:
        keys = []
        for i in range(n):
            if mode[i] == 0:
                keys += [(i, 1, 1), (i, -1, -1)]
            else:
                keys.append((i, int(mode[i]), -int(mode[i])))
        return keys

    def make_events(keys: list[tuple[int, int, int]], t0: float, forced: dict[tuple[int, int], float]) -> list[Callable[[float, np.ndarray], float]]:
        evs = []
        for i, b, d in keys:
            f0 = forced.get((i, b))

            def ev(t: float, y: np.ndarray, i: int = i, b: int = b, f0: float | None = f0) -> float:
                if f0 is not None and t == t0:
                    return f0  # the side the last crossing went to, so the same crossing is not found again
                return float(command(y[:n], y[n:])[i] - b * lim[i])

            ev.terminal = True  # type: ignore[attr-defined]
            ev.direction = float(d)  # type: ignore[attr-defined]
            evs.append(ev)
        return evs

    def first_inconsistency(sol: Any, t0: float, t1: float, mode: np.ndarray) -> tuple[float, int, int, bool] | None:
        """A saturation change the event finder missed (two crossings inside one step): (t, joint, bound, entering)."""
        k = max(2, int(math.ceil((t1 - t0) / grid_dt)) + 1)
        tt = np.linspace(t0, t1, k)[1:-1]
        if tt.size == 0:
            return None
        yy = sol(tt)
        uu = np.array([command(yy[:n, j], yy[n:, j]) for j in range(tt.size)]) if gravity_compensation else (
            (-kpa[:, None] * (yy[:n] - qfa[:, None]) - kda[:, None] * yy[n:]).T)
        slack = 1e-12 * lim
        bad = ((mode == 0) & (np.abs(uu) > lim + slack)) | ((mode != 0) & (mode * uu < lim - slack))
        rows = np.flatnonzero(bad.any(axis=1))
        if rows.size == 0:
            return None
        j = int(rows[0])
        i = int(np.flatnonzero(bad[j])[0])
        b = int(np.sign(uu[j, i])) if mode[i] == 0 else int(mode[i])
        ta = t0 if j == 0 else float(tt[j - 1])

        def h(t: float) -> float:
            yt = sol(t)
            return float(command(yt[:n], yt[n:])[i] - b * lim[i])

        try:
            tc = float(brentq(h, ta, float(tt[j]), xtol=1e-15, rtol=4 * np.finfo(float).eps))
        except ValueError:
            tc = ta
        return tc, i, b, bool(mode[i] == 0)

    segments: list[tuple[float, float, Any]] = []
    seg_modes: list[np.ndarray] = []
    sat_events: list[SaturationEvent] = []
    y = np.concatenate([q0a, np.zeros(n)])
    t = 0.0
    u0 = command(q0a, np.zeros(n))
    mode = np.where(np.abs(u0) > lim, np.sign(u0), 0.0).astype(int)
    forced: dict[tuple[int, int], float] = {}
    status = "ok"
    fail_msg = ""
    extensions = 0
    repairs = 0
    settling: SettlingTimes | None = None
    tg: np.ndarray | None = None
    yg: np.ndarray | None = None
    while True:
        ms = max_step if max_step is not None else t_end / 1000.0
        while t < t_end:
            keys = mode_keys(mode)
            try:
                sol = solve_ivp(make_rhs(mode), (t, t_end), y, method="DOP853", rtol=rtol, atol=atol,
                                events=make_events(keys, t, forced), dense_output=True, max_step=ms)
            except Exception as exc:  # noqa: BLE001 - integrator failure is reported, not raised
                status, fail_msg = "integration_failed", f"integrator raised {type(exc).__name__}: {exc}"
                break
            if sol.status == -1:
                status, fail_msg = "integration_failed", f"integrator failed at t = {t:.6g} s: {sol.message}"
                break
            t1 = float(sol.t[-1])
            switches: list[tuple[int, int, bool]] = []
            if sol.status == 1:
                t_ev = min(float(te[0]) for te in sol.t_events if te.size)
                for k, te in enumerate(sol.t_events):
                    if te.size and abs(float(te[0]) - t_ev) <= 1e-14 * max(1.0, t_ev):
                        i, b, d = keys[k]
                        switches.append((i, b, d == b))  # entering the upper bound = upward crossing of u − lim
            missed = first_inconsistency(sol.sol, t, t1, mode) if t1 > t else None
            if missed is not None:
                t1 = missed[0]
                switches = [missed[1:]]
                repairs += 1
            if t1 > t:
                segments.append((t, t1, sol.sol))
                seg_modes.append(mode.copy())
            y = sol.sol(t1) if missed is not None else sol.y[:, -1].copy()
            if not switches:
                t = t_end
                break
            forced = {}
            mode = mode.copy()
            for i, b, entering in switches:
                entering = bool(entering)
                mode[i] = b if entering else 0
                forced[(i, b)] = (b if entering else -b) * _FORCED
                prev = next((e for e in reversed(sat_events) if e.joint == i), None)
                if (prev is not None and prev.bound == b and prev.entering != entering
                        and t1 - prev.t <= 1e-12 * max(1.0, t1)):
                    sat_events.remove(prev)  # a touch of the bound undone at once (tangency): no switch
                else:
                    sat_events.append(SaturationEvent(t1, i, b, entering=entering))
            t = t1
            if len(sat_events) > _MAX_EVENTS:
                status, fail_msg = "integration_failed", f"more than {_MAX_EVENTS} saturation switches (chattering?)"
                break
        if status != "ok" or not segments:
            if not segments:
                status, fail_msg = "integration_failed", fail_msg or "no integration step was taken"
            break
        tg = _grid(segments, grid_dt)
        yg = _eval_segments(segments, tg)
        settling = _settling(segments, qfa, ptol, vtol, settle_mode, hold, grid_dt, (pu, vu), arm.joint_names, (tg, yg))
        if settling.settled or not auto or extensions >= _EXTENSIONS:
            break
        extensions += 1
        t_end *= 2.0
        forced = {}
        logger.debug("pd: not settled by %.4g s (%s); extending the horizon to %.4g s", t, settling.reason, t_end)

    t_end = segments[-1][1] if segments else 0.0
    if segments and (tg is None or tg[-1] != t_end):  # integration stopped early: grid of what was simulated
        tg = _grid(segments, grid_dt)
        yg = _eval_segments(segments, tg)
    if settling is None:
        settling = SettlingTimes(False, float("nan"), np.full(n, np.nan), _criterion_text(settle_mode, ptol, vtol, hold, (pu, vu)),
                                 settle_mode, ptol, vtol, hold, t_end, fail_msg)

    # torques, saturation
    def applied(tt: np.ndarray, yy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(PD command u, applied torque tau), shapes (K, n), at times tt with states yy (2n, K)."""
        uu = np.array([command(yy[:n, k], yy[n:, k]) for k in range(tt.size)]) if gravity_compensation else (
            (-kpa[:, None] * (yy[:n] - qfa[:, None]) - kda[:, None] * yy[n:]).T)
        starts = np.array([sg[0] for sg in segments])
        idx = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(segments) - 1)
        md = np.array(seg_modes)[idx]
        return uu, np.where(md != 0, md * lim, uu)

    if segments and tg is not None and yg is not None:
        ug, taug = applied(tg, yg)
        peak_cmd = np.max(np.abs(ug), axis=0) / lim
        peak_tau = np.max(np.abs(taug), axis=0) / lim
        sat_time = np.zeros(n)
        for (t0s, t1s, _), md in zip(segments, seg_modes):
            sat_time += (md != 0) * (t1s - t0s)
        yend = _eval_segments(segments, np.array([t_end]))[:, 0]
    else:
        peak_cmd = peak_tau = sat_time = np.full(n, np.nan)
        yend = np.concatenate([q0a, np.zeros(n)])
    horizon = settling.tf if settling.settled and settling.tf > 0 else t_end
    sat_frac = sat_time / horizon if horizon > 0 else np.zeros(n)
    dp = np.abs(yend[:n] - qfa)
    dv = np.abs(yend[n:])
    term = TerminalError(float(dp.max()), float(dv.max()), dp, dv, f"DOP853 rtol={rtol:g} atol={atol:g}, saturation switches as events", t_end)

    traj = None
    if trajectory and segments:
        ts = np.union1d(np.linspace(0.0, t_end, int(samples)), [e.t for e in sat_events])
        ys = _eval_segments(segments, ts)
        qs, vs = ys[:n].T.copy(), ys[n:].T.copy()
        taus = applied(ts, ys)[1]
        accs = np.array([np.array(pin.aba(model, data, qs[k], vs[k], taus[k])) for k in range(ts.size)])
        traj = Trajectory(t=ts, q=qs, v=vs, a=accs, tau=taus)

    # status and message
    names = arm.joint_names
    if status == "integration_failed":
        final_status, message = "integration_failed", fail_msg
    elif settling.settled:
        final_status = "settled"
        last = names[int(np.nanargmax(settling.arrival_time))]
        sat_txt = ("never saturated" if not np.any(sat_time > 0) else
                   f"saturated up to {float(np.max(sat_frac)):.2%} of the time ({len(sat_events)} saturation kink(s))")
        message = (f"settled at t_f = {settling.tf:.6g} s ({settle_mode}, last joint {last}); peak |tau|/limit = "
                   f"{float(np.nanmax(peak_tau)):.4g}, {sat_txt}")
    else:
        final_status = "not_settled"
        worst = int(np.argmax(dp / ptol))
        message = (f"not settled: {settling.reason}; at t_end = {t_end:.4g} s joint {names[worst]} is {dp[worst]:.3g} {pu} "
                   f"from its target at {dv[worst]:.3g} {vu}")
        if not stable:
            message += "; the closed loop linearised at qf is not asymptotically stable (raise kp/kd)"
        if not gravity_compensation and np.any(np.abs(gq_f) > 1e-12):
            j = int(np.argmax(np.abs(gq_f) / kpa))
            message += (f"; gravity needs {abs(gq_f[j]):.3g} {arm.effort_units()[j]} at qf and PD without gravity "
                        f"compensation settles about {abs(gq_f[j]) / kpa[j]:.3g} {pu} off target: set gravity_compensation=True")
    elapsed = time.perf_counter() - t_start
    details: dict[str, Any] = {
        "closed_loop_eigenvalues_real": lam.real,
        "closed_loop_eigenvalues_imag": lam.imag,
        "slowest_decay_rate": sigma,
        "min_hold": hold,
        "grid_dt": grid_dt,
        "t_auto": t_auto,
        "horizon_extensions": extensions,
        "max_step": max_step if max_step is not None else t_end / 1000.0,
        "rtol": rtol,
        "atol": atol,
        "n_rhs": counter["rhs"],
        "n_segments": len(segments),
        "missed_switch_repairs": repairs,
        "joint_kinds": arm.joint_kinds,
        "gravity_at_qf": gq_f,
    }
    logger.info("pd on %s: %s tf=%.6g s (%s) in %.3f s", arm.name, final_status, settling.tf, settle_mode, elapsed)
    return PdResult(
        status=final_status,
        found=final_status == "settled",
        message=message,
        arm=arm.name,
        joint_names=arm.joint_names,
        q0=q0a,
        qf=qfa,
        kp=kpa,
        kd=kda,
        effort_limit=lim.copy(),
        gravity_compensation=bool(gravity_compensation),
        tf=settling.tf,
        arrival_time=settling.arrival_time,
        criterion=settling.criterion,
        settling=settling,
        final_position_error=dp,
        final_velocity=dv,
        terminal_error=term,
        peak_torque_ratio=float(np.nanmax(peak_tau)) if np.any(np.isfinite(peak_tau)) else float("nan"),
        peak_torque_ratio_per_joint=peak_tau,
        peak_command_ratio=peak_cmd,
        saturated_time=sat_time,
        saturated_fraction=sat_frac,
        saturation_events=sat_events,
        t_end=t_end,
        trajectory=traj,
        solve_time_s=elapsed,
        details=details,
        _segments=segments,
        _grid=(tg, yg) if tg is not None and yg is not None else None,
    )
