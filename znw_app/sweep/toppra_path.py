"""TOPP-RA on the straight joint-space path, under the same torque (and velocity) limits as ZNW/EMTC.

The peer method of the sweep (``--methods toppra``) and of ``benchmarks/peers.py``: the path
``q(s) = q0 + s (qf - q0)``, ``s`` in [0, 1], is time-parametrized by TOPP-RA (``toppra`` on PyPI,
the optional extra ``.[peers]``) with its joint-torque constraint on an inverse-dynamics function
from ``pinocchio.rnea`` (gravity included, no friction) and, unless torque bounds only are asked,
its joint-velocity constraint at the arm's velocity limits. The answer is checked by sampling the
trajectory and recomputing the torques with ``pin.rnea``.

The motion time is the minimum over *this path* only: ZNW and EMTC choose their own paths, so
TOPP-RA's t_f is an upper bound of the free-path minimum time (equal when the limits make the
straight line optimal, e.g. velocity-limited moves of decoupled joints).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from znw_pin import Arm, arm_velocity_limit
from znw_pin.exceptions import ConfigurationError
from znw_pin.result import TerminalError, joint_record, result_envelope

from ..exceptions import ArgumentError

__all__ = ["solve_toppra", "toppra_available", "REGIME_TOL"]

#: A motion is "velocity-limited" when some joint reaches this fraction of its velocity limit.
REGIME_TOL = 0.995


def toppra_available() -> bool:
    """Whether ``toppra`` imports (the optional extra ``.[peers]``)."""
    try:
        import toppra  # noqa: F401, PLC0415
    except ImportError:
        return False
    return True


def _import_toppra() -> Any:
    try:
        import toppra  # noqa: PLC0415 - optional extra
        import toppra.algorithm  # noqa: F401, PLC0415
        import toppra.constraint  # noqa: F401, PLC0415
    except ImportError as exc:
        raise ArgumentError("--methods toppra: the toppra package is not installed; "
                            "install the extra with `pip install '.[peers]'`") from exc
    logging.getLogger("toppra").setLevel(logging.WARNING)
    return toppra


def solve_toppra(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None = None, *, velocity_limits: bool = True,
                 gridpoints: int = 200, samples: int = 400, return_samples: bool = False) -> Any:
    """Time-optimal parametrization of the straight path ``q0 -> qf``; a result dict in the common shape.

    Args:
        arm: The arm (its ``model`` gravity and effort/velocity limits are used).
        q0, qf: Start and target configurations, rad or m (qf default zeros).
        velocity_limits: Also impose the velocity limits (:func:`znw_pin.arm_velocity_limit`).
        gridpoints: TOPP-RA grid intervals along the path.
        samples: Samples of the checking pass (torque ratio, velocity ratio, end state).
        return_samples: Also return the sampled motion ``(t, q, q̇, τ)`` (None when infeasible).

    Returns:
        (with ``return_samples``: a pair of it and the samples) a ``result_envelope`` dict with ``method = "toppra"``; its ``toppra`` block holds
        ``peak_velocity_ratio``, ``regime`` ("torque" or "velocity"), ``velocity_limits``, ``gridpoints``.

    Raises:
        ConfigurationError: q0/qf of the wrong length or outside the joint limits.
    """
    ta = _import_toppra()
    import pinocchio as pin  # noqa: PLC0415

    q0a = np.asarray(q0, float)
    qfa = np.zeros(arm.n) if qf is None else np.asarray(qf, float)
    if q0a.shape != (arm.n,) or qfa.shape != (arm.n,):
        raise ConfigurationError(f"q0/qf: expected {arm.n} values each (joints {', '.join(arm.joint_names)}), "
                                 f"got {q0a.size} and {qfa.size}")
    lo, hi = np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float)
    for what, q in (("q0", q0a), ("qf", qfa)):
        bad = np.flatnonzero((q < lo - 1e-12) | (q > hi + 1e-12))
        if bad.size:
            i = int(bad[0])
            raise ConfigurationError(f"{what}[{arm.joint_names[i]}] = {q[i]:g} is outside the joint limits "
                                     f"[{lo[i]:g}, {hi[i]:g}]; choose a configuration inside them")
    model = arm.model
    data = model.createData()
    tau_max = np.asarray(arm.effort_limit, float)
    vmax = np.asarray(arm_velocity_limit(arm), float)

    def inv_dyn(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return pin.rnea(model, data, np.asarray(q, float), np.asarray(qd, float), np.asarray(qdd, float)).copy()

    t0 = time.perf_counter()
    if np.allclose(q0a, qfa, atol=0.0, rtol=0.0):
        status, tf, msg, traj = "solved", 0.0, "q0 = qf", None
    else:
        path = ta.SplineInterpolator([0.0, 1.0], np.vstack([q0a, qfa]))
        cons = [ta.constraint.JointTorqueConstraint(inv_dyn, np.vstack([-tau_max, tau_max]).T, np.zeros(arm.n),
                                                    discretization_scheme=ta.constraint.DiscretizationType.Interpolation)]
        if velocity_limits and np.all(np.isfinite(vmax)):
            cons.append(ta.constraint.JointVelocityConstraint(np.vstack([-vmax, vmax]).T))
        elif velocity_limits:
            lim = np.where(np.isfinite(vmax), vmax, 1e6)
            cons.append(ta.constraint.JointVelocityConstraint(np.vstack([-lim, lim]).T))
        inst = ta.algorithm.TOPPRA(cons, path, gridpoints=np.linspace(0.0, 1.0, gridpoints + 1),
                                   parametrizer="ParametrizeConstAccel")
        traj = inst.compute_trajectory(0.0, 0.0)
        if traj is None:
            status, tf, msg = "infeasible", float("nan"), ("TOPP-RA found no feasible parametrization (a limit cannot "
                                                            "be met on the straight path, e.g. gravity beyond the torque bounds)")
        else:
            status, tf, msg = "solved", float(traj.duration), ""
    solve_time = time.perf_counter() - t0

    peak_tau = peak_vel = float("nan")
    te = None
    sampled = None
    if traj is not None:
        ts = np.linspace(0.0, tf, samples)
        q, qd, qdd = traj(ts), traj(ts, 1), traj(ts, 2)
        tau = np.array([inv_dyn(q[k], qd[k], qdd[k]) for k in range(ts.size)])
        peak_tau = float(np.max(np.abs(tau) / tau_max))
        fin = np.isfinite(vmax)
        peak_vel = float(np.max(np.abs(qd[:, fin]) / vmax[fin])) if fin.any() else 0.0
        sampled = (ts, q, qd, tau)
        end_q, end_v = np.abs(q[-1] - qfa), np.abs(qd[-1])
        te = TerminalError(position=float(end_q.max()), velocity=float(end_v.max()), per_joint_position=end_q,
                           per_joint_velocity=end_v, integrator=f"toppra spline sampled ({samples}), pin.rnea",
                           tf=tf)
        if peak_tau > 1.0 + 1e-3:
            status = "torque_limit_exceeded"
            msg = f"sampled torques reach {peak_tau:.4f} x the bound (TOPP-RA grid {gridpoints} too coarse)"
    elif status == "solved":
        peak_tau, peak_vel = 0.0, 0.0
    regime = "velocity" if velocity_limits and np.isfinite(peak_vel) and peak_vel >= REGIME_TOL else ("torque" if traj is not None else "")
    units = arm.units()
    joints = [joint_record(name, units[i], q0a[i], qfa[i], tau_max[i], switch_times=[], switch_positions=None,
                           pattern=None, velocity_limit=vmax[i]) for i, name in enumerate(arm.joint_names)]
    res = result_envelope(method="toppra", arm=arm.name, status=status, found=status == "solved", message=msg, tf=tf,
                           solve_time_s=solve_time, terminal_error=te, peak_torque_ratio=peak_tau, joints=joints,
                           specific={"toppra": {"peak_velocity_ratio": peak_vel, "regime": regime,
                                                "velocity_limits": bool(velocity_limits), "gridpoints": gridpoints,
                                                "path": "straight joint-space line"}})
    return (res, sampled) if return_samples else res
