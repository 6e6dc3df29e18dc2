"""The settling criterion of the PD baseline: when has a joint "arrived"?

``mode="stay"`` (default): joint i has *arrived* at the last time t_i after which, up to the end of
the simulation, |q_i − qf_i| ≤ settle_tol (rad or m) **and** |q̇_i| ≤ settle_vel_tol (rad/s or m/s);
t_f = max_i t_i (the last time any joint is outside its band). A PD loop approaches its target only
asymptotically, and it overshoots, so a "first entry" time under-reports: with the thesis gains link 1
first enters the 1e-4 rad band at 3.897 s, overshoots to −7e-4 rad and is back for good at 6.28 s.
"Stays" can only be checked up to t_end, so the band must also hold for at least ``min_hold`` seconds
at the end (:func:`znw_pin.pd.simulate_pd` defaults it to 3 slowest closed-loop time constants of the
linearisation at qf, and extends its automatic horizon until it holds).
``mode="first"`` reports first entries instead (per joint, and for t_f the first instant at which
every joint is inside its band at once: the stop rule of the thesis' Simulink switch, listing A.10).

The default tolerances (:data:`DEFAULT_SETTLE_TOL`, :data:`DEFAULT_SETTLE_VEL_TOL`): 1e-4 rad is the
thesis' own ZNW arrival test (``error=0.0001`` in A.10, ``Xerror`` in A.7;
:class:`znw_pin.solver.ThesisSearchOptions`), so t_f(PD) compares like with like against t_f(ZNW);
1e-3 rad/s makes "arrived" mean "at rest" (a joint drifting at that speed needs 0.1 s to drift
through the 1e-4 rad tolerance), as the ZNW motions arrive at rest.

Band crossings are found on the motion's grid (:attr:`PiecewiseMotion.grid_t`) and refined by
Brent's method to 1e-12 s; an excursion out of (or into) a band shorter than the grid spacing can be
missed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import brentq

from ..exceptions import ConfigurationError
from ..result import json_float
from .inputs import UnitLabels, per_joint, unit_labels
from .motion import PiecewiseMotion

if TYPE_CHECKING:
    from .result import PdResult

__all__ = [
    "DEFAULT_SETTLE_TOL",
    "DEFAULT_SETTLE_VEL_TOL",
    "SETTLE_MODES",
    "SettlingTimes",
    "evaluate_settling",
    "settling_times",
    "criterion_text",
    "check_settle_mode",
]

#: Default position band, rad or m: the thesis' ZNW arrival test (listing A.10 ``error=0.0001``).
DEFAULT_SETTLE_TOL = 1e-4
#: Default velocity band, rad/s or m/s ("at rest"); None in a call means position only.
DEFAULT_SETTLE_VEL_TOL = 1e-3
#: Settling modes: "stay" (last exit from the band) and "first" (first entry into it).
SETTLE_MODES = ("stay", "first")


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
        """JSON-ready dict (nan -> None)."""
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


def check_settle_mode(settle_mode: str) -> None:
    """Raise :class:`ConfigurationError` unless ``settle_mode`` is one of :data:`SETTLE_MODES`."""
    if settle_mode not in SETTLE_MODES:
        raise ConfigurationError(f"settle_mode: {settle_mode!r} is not one of {', '.join(map(repr, SETTLE_MODES))}")


def _format_tol(a: np.ndarray) -> str:
    return f"{a[0]:g}" if np.all(a == a[0]) else "(" + ", ".join(f"{x:g}" for x in a) + ")"


def criterion_text(mode: str, ptol: np.ndarray, vtol: np.ndarray | None, min_hold: float, labels: UnitLabels) -> str:
    """Statement of the criterion: bands ``ptol`` (rad or m), ``vtol`` (rad/s or m/s), hold ``min_hold`` s."""
    band = f"|q_i - qf_i| <= {_format_tol(ptol)} {labels.position}"
    if vtol is not None:
        band += f" and |qdot_i| <= {_format_tol(vtol)} {labels.velocity}"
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
        result: A :func:`~znw_pin.pd.simulate_pd` result (its :attr:`~PdResult.motion` is the
            integrator's dense output).
        settle_tol: Position band, rad or m (one value or one per joint), > 0.
        settle_vel_tol: Velocity band, rad/s or m/s (one value or one per joint), > 0; None: positions only.
        settle_mode: "stay" (last exit, the default) or "first" (first entry).
        min_hold: "stay": required time in band at the end of the simulation, s; default: the
            result's (``result.settling.min_hold``, 3 slowest closed-loop time constants).

    Raises:
        ConfigurationError: a bad tolerance or mode, or a result without a simulated motion.
    """
    labels = unit_labels(result.units)
    ptol = per_joint(settle_tol, "settle_tol", result.joint_names, labels.position)
    vtol = None if settle_vel_tol is None else per_joint(settle_vel_tol, "settle_vel_tol", result.joint_names,
                                                         labels.velocity)
    check_settle_mode(settle_mode)
    hold = float(result.settling.min_hold) if min_hold is None else float(min_hold)
    if not (math.isfinite(hold) and hold >= 0.0):
        raise ConfigurationError(f"min_hold: {min_hold!r} must be a finite time >= 0 s")
    if result.motion is None:
        raise ConfigurationError("result: it holds no simulated motion (status integration_failed); simulate again")
    return settling_times(result.motion, result.qf, ptol, vtol, settle_mode, hold, labels, result.joint_names)


class _Bands:
    """Band violation of a motion: per joint max(|q_i − qf_i|/ptol_i, |q̇_i|/vtol_i) − 1, ≤ 0 inside."""

    def __init__(self, motion: PiecewiseMotion, qf: np.ndarray, ptol: np.ndarray, vtol: np.ndarray | None) -> None:
        self.motion = motion
        self.qf = qf
        self.ptol = ptol
        self.vtol = vtol

    def violation(self, y: np.ndarray) -> np.ndarray:
        """Per-joint violation (n, K) of states y (2n, K)."""
        n = self.qf.size
        g = np.abs(y[:n] - self.qf[:, None]) / self.ptol[:, None]
        if self.vtol is not None:
            g = np.maximum(g, np.abs(y[n:]) / self.vtol[:, None])
        return g - 1.0

    def at(self, t: float, joint: int | None) -> float:
        """Violation of one joint (or the worst joint, ``joint=None``) at time t, s."""
        gi = self.violation(self.motion.evaluate(np.array([t])))[:, 0]
        return float(gi.max() if joint is None else gi[joint])

    def crossing(self, a: float, b: float, joint: int | None) -> float:
        """The band crossing in [a, b] s (grid neighbours), by Brent's method to 1e-12 s."""
        ga, gb = self.at(a, joint), self.at(b, joint)
        if ga * gb > 0:  # grid values and re-evaluations disagree only at round-off level
            return b
        return float(brentq(self.at, a, b, args=(joint,), xtol=1e-12, rtol=4 * np.finfo(float).eps, maxiter=200))


def settling_times(
    motion: PiecewiseMotion,
    qf: np.ndarray,
    ptol: np.ndarray,
    vtol: np.ndarray | None,
    mode: str,
    min_hold: float,
    labels: UnitLabels,
    joint_names: Sequence[str],
) -> SettlingTimes:
    """Settling times of ``motion`` toward ``qf`` (rad or m) under one criterion (see the module docstring).

    Args:
        motion: The simulated motion.
        qf: Target, rad or m.
        ptol, vtol: Position (rad or m) and velocity (rad/s or m/s, or None) bands per joint.
        mode: "stay" or "first".
        min_hold: "stay": required time in band at the end, s.
        labels: Unit labels for the criterion text.
        joint_names: For the reason text.
    """
    bands = _Bands(motion, qf, ptol, vtol)
    G = bands.violation(motion.grid_y)
    tg = motion.grid_t
    text = criterion_text(mode, ptol, vtol, min_hold, labels)
    if mode == "stay":
        arrival, tf, reason = _last_exits(bands, G, tg, min_hold, motion.t_end, joint_names)
    else:
        arrival, tf, reason = _first_entries(bands, G, tg, motion.t_end)
    settled = not reason
    return SettlingTimes(settled=settled, tf=tf if settled else float("nan"), arrival_time=arrival, criterion=text,
                         mode=mode, position_tol=ptol, velocity_tol=vtol, min_hold=min_hold, t_end=motion.t_end,
                         reason=reason)


def _last_exits(bands: _Bands, G: np.ndarray, tg: np.ndarray, min_hold: float, t_end: float,
                joint_names: Sequence[str]) -> tuple[np.ndarray, float, str]:
    """"stay": per joint the last exit from the band (s), t_f (s), and why not settled ("" if settled)."""
    n = G.shape[0]
    arrival = np.full(n, np.nan)
    for i in range(n):
        if G[i, -1] > 0:
            continue
        out = np.flatnonzero(G[i] > 0)
        arrival[i] = 0.0 if out.size == 0 else bands.crossing(float(tg[out[-1]]), float(tg[out[-1] + 1]), i)
    if not np.all(np.isfinite(arrival)):
        names = [joint_names[i] for i in range(n) if not np.isfinite(arrival[i])]
        return arrival, float("nan"), f"joint(s) {', '.join(names)} outside the band at t_end = {t_end:.4g} s"
    tf = float(arrival.max())
    reason = ""
    if t_end - tf + 1e-12 < min_hold:
        reason = (f"in band only for the last {t_end - tf:.3g} s of the simulation (t_end = {t_end:.4g} s), "
                  f"less than min_hold = {min_hold:.3g} s; raise t_max")
    return arrival, tf, reason


def _first_entries(bands: _Bands, G: np.ndarray, tg: np.ndarray, t_end: float) -> tuple[np.ndarray, float, str]:
    """"first": per joint the first entry into the band (s), t_f (s), and why not settled ("" if settled)."""
    n = G.shape[0]
    arrival = np.full(n, np.nan)
    for i in range(n):
        inside = np.flatnonzero(G[i] <= 0)
        if inside.size:
            k = int(inside[0])
            arrival[i] = 0.0 if k == 0 else bands.crossing(float(tg[k - 1]), float(tg[k]), i)
    allin = np.flatnonzero(G.max(axis=0) <= 0)
    if not allin.size:
        return arrival, float("nan"), f"the joints are never inside their bands at the same time up to t_end = {t_end:.4g} s"
    k = int(allin[0])
    return arrival, (0.0 if k == 0 else bands.crossing(float(tg[k - 1]), float(tg[k]), None)), ""
