"""Closed-loop re-simulation of a piecewise-constant-torque motion under a tracking feedback
(:func:`track_motion`).

A motion that the arm's open loop amplifies errors on (fast 7-joint motions: the state-transition matrix
from start to end has singular values of 1e5–1e8) cannot be verified by replaying its torques: the
replay's own integration errors, 1e-11, grow past the 1e-6 a replay must meet. A feedback can hold the
arm on it. This module re-simulates the arm under

    τ = clip(u_k + M(q)·(ω²·(q_r − q) + 2ω·(v_r − v)), −τ_max, τ_max)   on [t_k, t_{k+1}],

a computed-torque tracking law of bandwidth ω (rad/s, critically damped) around the reference
``(q_r, v_r)``: the exact motion of ``u_k`` from the node state ``X_k``, integrated alongside. Both are
integrated with SciPy DOP853 (rtol 1e-11) on ``pinocchio.aba``, independently of the solver that made the
motion. The applied torque never leaves the bounds (clipped); what the check measures is how much
feedback the arm needed (``peak_feedback_ratio``) and where it ends. Where the nodes join (a motion
polished by :func:`ocp.continuity_polish.polish_continuity`) the feedback only absorbs the integration's
own errors: on Panda-7 move 6 of ``benchmarks/near_min_time.py`` (open-loop replay 2.4e-6 rad and 5.4e-5
rad/s from rest at the target) it stays below 4e-13 of a bound and the arm ends 4e-14 rad and 7e-13 rad/s
from rest.

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from znw_pin.mass_matrix import mass_matrix
from znw_pin.result import TerminalError

from .continuity_polish import mesh_arrays
from .exceptions import OcpError

__all__ = ["TrackedMotion", "track_motion", "TRACKING_BANDWIDTH", "RTOL", "ATOL"]

#: Bandwidth ω of the tracking law, rad/s: above the growth rate of the arms' open loops (a gain of 1e7 over
#: 1.65 s on a Panda-7 move is about 10 /s).
TRACKING_BANDWIDTH = 30.0
#: DOP853 tolerances (those of the independent re-simulation, :func:`ocp.core.resimulation.dop853_flow`).
RTOL = 1e-11
ATOL = 1e-12


@dataclass
class TrackedMotion:
    """Outcome of :func:`track_motion`.

    Attributes:
        terminal_error: Where the tracked arm ends, against rest at the target.
        peak_feedback_ratio: max |τ_fb,i| / τ_max,i of the feedback part (before the clip) over the samples.
        peak_torque_ratio: max |τ_i| / τ_max,i of the applied torque (at most 1: clipped).
        clipped: Some sample's demanded torque exceeded a bound (the applied one was clipped there).
        peak_velocity_ratio: max |v_i| / v_max,i over the samples (0 without velocity limits).
        position_excess: How far the motion passes a position limit at most, rad or m (negative: its least
            distance to one; -inf without limits).
        bandwidth: The tracking law's ω, rad/s.
        time_s: Wall time, s.
        integrator: What integrated it, for :class:`~znw_pin.result.TerminalError`.
    """

    terminal_error: TerminalError
    peak_feedback_ratio: float
    peak_torque_ratio: float
    clipped: bool
    peak_velocity_ratio: float
    position_excess: float
    bandwidth: float
    time_s: float
    integrator: str


def track_motion(model: pin.Model, t: np.ndarray, tau: np.ndarray, q: np.ndarray, v: np.ndarray,
                 q0: np.ndarray, qf: np.ndarray, effort_limit: np.ndarray, *, v_max: np.ndarray | None = None,
                 q_lower: np.ndarray | None = None, q_upper: np.ndarray | None = None,
                 bandwidth: float = TRACKING_BANDWIDTH, samples: int = 8) -> TrackedMotion:
    """Re-simulate the arm from rest at ``q0`` under the tracking law around the motion ``(t, tau, q, v)``
    (see the module docstring).

    Args:
        model: The arm's Pinocchio model.
        t: Mesh nodes, s, shape ``(N + 1,)``.
        tau: Feedforward torques, shape ``(N, n)``.
        q, v: The motion's node states, shape ``(N + 1, n)`` each (the reference restarts from them).
        q0, qf: Start and target (rest), rad or m.
        effort_limit: Torque bounds, N·m or N, shape ``(n,)``.
        v_max: Velocity limits for ``peak_velocity_ratio`` (inf or None: none).
        q_lower, q_upper: Position limits for ``position_excess`` (None: none).
        bandwidth: ω, rad/s (positive).
        samples: Instants per interval (ends included) where the torques and states are sampled.

    Raises:
        OcpError: Bad shapes or bandwidth, or an interval's integration fails.
    """
    t_start = time.perf_counter()
    t, tau, N, n = mesh_arrays("tracking check", t, tau, q, v)
    m = 2 * n
    if not bandwidth > 0.0:
        raise OcpError(f"tracking check: bandwidth must be positive, got {bandwidth}")
    umax = np.asarray(effort_limit, float)
    vl = np.full(n, np.inf) if v_max is None else np.asarray(v_max, float)
    lo = np.full(n, -np.inf) if q_lower is None else np.asarray(q_lower, float)
    hi = np.full(n, np.inf) if q_upper is None else np.asarray(q_upper, float)
    kp, kd = bandwidth ** 2, 2.0 * bandwidth
    data = model.createData()
    X = np.concatenate([np.asarray(q, float), np.asarray(v, float)], axis=1)

    def demanded(xr: np.ndarray, x: np.ndarray) -> np.ndarray:
        return mass_matrix(model, data, x[:n]) @ (kp * (xr[:n] - x[:n]) + kd * (xr[n:] - x[n:]))

    def rhs_of(u: np.ndarray):
        def rhs(_t: float, y: np.ndarray) -> np.ndarray:
            xr, x = y[:m], y[m:]
            a_r = pin.aba(model, data, xr[:n], xr[n:], u).copy()
            tq = np.clip(u + demanded(xr, x), -umax, umax)
            return np.concatenate([xr[n:], a_r, x[n:], pin.aba(model, data, x[:n], x[n:], tq)])
        return rhs

    x = np.concatenate([np.asarray(q0, float), np.zeros(n)])
    fb = pt = pv = 0.0
    excess = -np.inf
    clipped = False
    finite_v = np.isfinite(vl)
    for k in range(N):
        if not t[k + 1] > t[k]:
            continue
        sol = solve_ivp(rhs_of(tau[k]), (float(t[k]), float(t[k + 1])), np.concatenate([X[k], x]), method="DOP853",
                        rtol=RTOL, atol=ATOL, dense_output=True)
        if not sol.success or not np.all(np.isfinite(sol.y[:, -1])):
            raise OcpError(f"tracking check: interval {k} failed ({sol.message})")
        Y = sol.sol(np.linspace(float(t[k]), float(t[k + 1]), max(int(samples), 2)))
        for c in range(Y.shape[1]):
            xr, xs = Y[:m, c], Y[m:, c]
            f = demanded(xr, xs)
            fb = max(fb, float(np.max(np.abs(f) / umax)))
            want = tau[k] + f
            clipped |= bool(np.any(np.abs(want) > umax))
            pt = max(pt, float(np.max(np.abs(np.clip(want, -umax, umax)) / umax)))
            if finite_v.any():
                pv = max(pv, float(np.max(np.abs(xs[n:][finite_v]) / vl[finite_v])))
            excess = max(excess, float(np.max(np.maximum(xs[:n] - hi, lo - xs[:n]))))
        x = sol.y[m:, -1]
    integrator = (f"scipy DOP853 rtol={RTOL:g} on pinocchio.aba, closed loop (computed-torque tracking of the "
                  f"motion at {bandwidth:g} rad/s)")
    te = TerminalError.from_state(x[:n], x[n:], np.asarray(qf, float), integrator, float(t[-1]))
    return TrackedMotion(te, fb, pt, clipped, pv, excess, float(bandwidth), time.perf_counter() - t_start, integrator)
