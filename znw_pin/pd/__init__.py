"""Saturated-PD-controller baseline (thesis Sec. 6.3.2 / 6.4, listing A.11) with a stated settling criterion.

Per joint, u_i = −kp_i·(q_i − qf_i) − kd_i·q̇_i (+ g_i(q) optionally), tau_i = clip(u_i, ±limit_i);
the closed loop is integrated one saturation pattern per segment with the kinks as integrator events,
and the settling (arrival) time is read under a stated criterion (default: stay within 1e-4 rad and
1e-3 rad/s of the target, the thesis' own ZNW arrival test, held to the end of the simulation).

Modules, one concept each:

* :mod:`~znw_pin.pd.law`: the saturated PD law, one pattern's dynamics and switch events.
* :mod:`~znw_pin.pd.integrate`: piecewise integration with the saturation kinks as events.
* :mod:`~znw_pin.pd.motion`: the simulated motion (piecewise dense output, crossing grid).
* :mod:`~znw_pin.pd.settling`: the settling criterion (:func:`evaluate_settling`, :class:`SettlingTimes`).
* :mod:`~znw_pin.pd.result`: :class:`PdResult`, :class:`PdStatus`, :class:`SaturationEvent`.
* :mod:`~znw_pin.pd.simulator`: :func:`simulate_pd` (horizon, integration, statistics, message).
* :mod:`~znw_pin.pd.inputs`: per-joint inputs and unit labels.

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, kp N·m/rad or N/m,
kd N·m·s/rad or N·s/m, times s.
"""

from __future__ import annotations

from .result import PdResult, PdStatus, SaturationEvent
from .settling import DEFAULT_SETTLE_TOL, DEFAULT_SETTLE_VEL_TOL, SETTLE_MODES, SettlingTimes, evaluate_settling
from .simulator import simulate_pd

__all__ = [
    "simulate_pd",
    "evaluate_settling",
    "PdResult",
    "PdStatus",
    "SettlingTimes",
    "SaturationEvent",
    "DEFAULT_SETTLE_TOL",
    "DEFAULT_SETTLE_VEL_TOL",
    "SETTLE_MODES",
]
