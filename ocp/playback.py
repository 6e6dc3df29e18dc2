"""Open-loop playback of the EMTC torques in the closed loop (:mod:`znw_pin.closed_loop`).

:func:`emtc_torque_schedule` turns the refined EMTC control (``EmtcResult.refined.control(t)``) into
sample means over each ZOH interval (``MEAN_POINTS`` midpoints per sample), then the holding torque
at the target after t_f; :func:`emtc_playback_spec` is the Monte Carlo controller
``open-loop-emtc``.

Units: torques N·m or N, times s.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from znw_pin import Arm, holding_torque
from znw_pin.closed_loop import ControllerSpec, OpenLoopController
from znw_pin.exceptions import ConfigurationError

from .emtc import EmtcResult, solve_emtc

__all__ = ["emtc_torque_schedule", "emtc_playback_spec", "MEAN_POINTS"]

#: Midpoints per sample of the sample means of the EMTC control.
MEAN_POINTS = 32


def emtc_torque_schedule(arm: Arm, result: EmtcResult) -> Callable[[float, float], np.ndarray]:
    """Sample means of the refined EMTC control, then the holding torque at qf.

    Raises:
        ConfigurationError: the EMTC result has no refined control.
    """
    ref = result.refined
    if ref is None or not np.isfinite(result.tf):
        raise ConfigurationError(f"open-loop-emtc: EMTC gave no refined control ({result.status}: {result.message})")
    tf = float(result.tf)
    hold = holding_torque(arm.model, arm.new_data(), result.qf, np.zeros(arm.n), np.ones(arm.n, bool), np.zeros(arm.n))

    bounds = np.concatenate([[0.0], np.cumsum(ref.phase_durations)])
    durations = np.asarray(ref.phase_durations, dtype=float)
    last = len(durations) - 1
    phase_nodes = [[np.asarray(nodes, dtype=float).reshape(-1) for nodes in ctrl] for ctrl in ref._phase_controls]

    def controls(ts: np.ndarray) -> np.ndarray:
        """``ref.control(t)`` at every ``t`` of ``ts`` (the same arithmetic, vectorized), N·m or N."""
        p = np.clip(np.searchsorted(bounds, ts, side="right") - 1, 0, last)
        d = durations[p]
        s = np.where(d > 0, np.clip((ts - bounds[p]) / np.where(d > 0, d, 1.0), 0.0, 1.0), 0.0)
        out = np.empty((ts.size, arm.n))
        for k in np.unique(p):
            sel = p == k
            for j, nodes in enumerate(phase_nodes[k]):
                out[sel, j] = nodes[0] if nodes.size == 1 else np.interp(s[sel], np.linspace(0.0, 1.0, nodes.size), nodes)
        return out

    def schedule(t0: float, t1: float) -> np.ndarray:
        ts = t0 + (np.arange(MEAN_POINTS) + 0.5) * (t1 - t0) / MEAN_POINTS
        tau = controls(ts)
        tau[ts >= tf] = hold
        return np.mean(tau, axis=0)

    return schedule


def emtc_playback_spec(arm: Arm, q0, qf, result: EmtcResult | None = None, **emtc_options) -> ControllerSpec:
    """The ``open-loop-emtc`` controller: EMTC solved once on the controller's model (unless given)."""
    r = result if result is not None else solve_emtc(arm, q0, qf, velocity_limits=False, **emtc_options)
    schedule = emtc_torque_schedule(arm, r)
    return ControllerSpec("open-loop-emtc", lambda c: OpenLoopController("open-loop-emtc", schedule, c.dt), open_loop=True)
