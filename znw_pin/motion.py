"""The ZNW motion of given switching positions: its simulation, sampling and inputs.

Shared by the solvers (:mod:`znw_pin.solver`, :mod:`znw_pin.fast_solve`): the validation of a
rest-to-rest motion (q0, qf holdable against gravity), the velocity limits the law applies, a rough
motion-time estimate, the rollout of the law with the event-located verifier
(:func:`znw_pin.rollout.rollout`) and the sampling of its trajectory (states, torques, per-link
work). Units: rad or m, s, N·m or N.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .arm import Arm
from .exceptions import ConfigurationError
from .holding import holding_torque
from .result import TerminalError, Trajectory
from .rollout import Mode, Rollout, ZnwPolicy, policy_torque, rollout
from .work import link_work

__all__ = ["estimate_motion_time", "arm_velocity_limit", "simulate_policy", "sample_trajectory", "validate_motion"]


def estimate_motion_time(arm: Arm, q0: np.ndarray, qf: np.ndarray, velocity_limit: np.ndarray | None = None) -> float:
    """Rough motion time, s: the slowest joint as a double integrator with its diagonal inertia at q0
    (with a cruise at its velocity limit, rad/s or m/s, where the bang-bang peak speed exceeds it)."""
    data = arm.new_data()
    M = pin.crba(arm.model, data, q0)
    dq = np.abs(qf - q0)
    inertia = np.maximum(np.diag(M), 1e-12)
    t = 2.0 * np.sqrt(dq * inertia / arm.effort_limit)
    if velocity_limit is not None:
        vmax = np.asarray(velocity_limit, float)
        vpk = np.sqrt(dq * arm.effort_limit / inertia)
        with np.errstate(invalid="ignore", divide="ignore"):
            tc = dq / vmax + vmax * inertia / arm.effort_limit
        t = np.where(np.isfinite(vmax) & (vpk > vmax), tc, t)
    return float(np.max(t)) if t.size else 0.0


def arm_velocity_limit(arm: Arm) -> np.ndarray:
    """The arm's velocity limits, rad/s or m/s (inf where none): ``arm.velocity_limit``, or the
    model's ``velocityLimit`` (0 or negative: none)."""
    v = getattr(arm, "velocity_limit", None)
    if v is None:
        v = np.asarray(arm.model.velocityLimit, float)
        v = np.where(v > 0, v, np.inf)
    v = np.asarray(v, float).copy()
    v[~(v > 0)] = np.inf
    return v


def _validate(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None) -> tuple[np.ndarray, np.ndarray]:
    q0a = arm.as_configuration(q0, "q0")
    qfa = arm.as_configuration(np.zeros(arm.n) if qf is None else qf, "qf")
    # A joint that must be held must be holdable at the start (all joints at rest).
    data = arm.new_data()
    g0 = pin.computeGeneralizedGravity(arm.model, data, q0a)
    gf = pin.computeGeneralizedGravity(arm.model, data, qfa)
    for i, name in enumerate(arm.joint_names):
        for label, g in (("q0", g0), ("qf", gf)):
            if abs(g[i]) >= arm.effort_limit[i]:
                raise ConfigurationError(
                    f"{label}: joint {name} needs {abs(g[i]):.4g} {arm.effort_units()[i]} just to hold still against gravity, "
                    f"at or above its bound {arm.effort_limit[i]:.4g}; the target is unreachable at rest "
                    f"(raise --effort or change the configuration)"
                )
    return q0a, qfa


def _terminal(r: Rollout, qf: np.ndarray, integrator: str) -> TerminalError:
    dp = np.abs(r.final_q - qf)
    dv = np.abs(r.final_v)
    return TerminalError(float(dp.max()), float(dv.max()), dp, dv, integrator, r.tf)


def simulate_policy(
    arm: Arm,
    q0: np.ndarray,
    qf: np.ndarray,
    switch_position: np.ndarray,
    t_max: float | None = None,
    method: str = "DOP853",
    rtol: float = 1e-12,
    atol: float = 1e-12,
    dense: bool = False,
    arrival_tol: float = 0.0,
    velocity_limit: np.ndarray | None = None,
    v0: np.ndarray | None = None,
) -> Rollout:
    """Roll out the ZNW law with given switching positions (rad or m).

    ``velocity_limit`` (rad/s or m/s per joint, inf: none) adds the cruise arcs; ``v0`` starts from a
    moving state.
    """
    t_est = max(estimate_motion_time(arm, np.asarray(q0, float), np.asarray(qf, float), velocity_limit), 1e-3)
    if t_max is None:
        t_max = 20.0 * t_est + 1.0
    policy = ZnwPolicy(np.asarray(q0, float), np.asarray(qf, float), np.asarray(switch_position, float), arm.effort_limit,
                       None if velocity_limit is None else np.asarray(velocity_limit, float))
    # With an arrival tolerance the joint can enter and leave the arrival band within one long step
    # (it turns back near its rest point), so bound the step; with arrival_tol = 0 a step over the
    # target and back is caught by the rest event (q̇ = 0), whose residual s·(q − qf) is then correct.
    # (t_est/20: a rest-to-rest arc of a joint spans several steps; measured: the same t_f to 1e-14 as
    # t_max/1000 on the thesis arms at half the right-hand-side evaluations.)
    max_step = t_est / 200.0 if arrival_tol > 0 else max(t_max / 1000.0, t_est / 20.0)
    return rollout(arm, policy, t_max, method=method, rtol=rtol, atol=atol, dense=dense, arrival_tol=arrival_tol, max_step=max_step,
                   v0=v0)


def sample_trajectory(arm: Arm, q0: np.ndarray, qf: np.ndarray, r: Rollout, switch_position: np.ndarray, samples: int = 400,
                      velocity_limit: np.ndarray | None = None) -> Trajectory:
    """Sample a dense rollout: states, accelerations, torques and per-link work. Held and cruising
    joints have q̈ = 0 and their locking torque from RNEA."""
    vl = None if velocity_limit is None else np.asarray(velocity_limit, float)
    policy = ZnwPolicy(q0, qf, switch_position, arm.effort_limit, vl)
    data = arm.new_data()
    n = arm.n
    ts, qs, vs, as_, taus = [], [], [], [], []
    tf = max(r.tf, 1e-9) if np.isfinite(r.tf) else max(seg.t1 for seg in r.segments)
    for seg in r.segments:
        if seg.sol is None or seg.t1 <= seg.t0:
            continue
        k = max(8, int(np.ceil(samples * (seg.t1 - seg.t0) / tf)))
        tt = np.linspace(seg.t0, seg.t1, k + 1)
        yy = seg.sol(tt)
        for j, tj in enumerate(tt):
            q = yy[:n, j]
            v = yy[n:, j]
            tau = policy_torque(arm, data, policy, seg.modes, q, v)
            a = np.array(pin.aba(arm.model, data, q, v, tau))
            a[[m in (Mode.HELD, Mode.CRUISE) for m in seg.modes]] = 0.0  # locked: q̈ = 0 by construction
            ts.append(tj)
            qs.append(q)
            vs.append(v)
            as_.append(a)
            taus.append(tau)
    if not ts:
        ts, qs, vs, as_, taus = [0.0], [q0], [np.zeros(n)], [np.zeros(n)], [holding_torque(arm.model, data, q0, np.zeros(n), np.ones(n, bool), np.zeros(n))]
    # final held state
    held_all = np.ones(n, dtype=bool)
    tau_end = holding_torque(arm.model, data, r.final_q, r.final_v, held_all, np.zeros(n))
    ts.append(tf)
    qs.append(r.final_q)
    vs.append(r.final_v)
    as_.append(np.zeros(n))
    taus.append(tau_end)
    t = np.asarray(ts)
    q = np.asarray(qs)
    v = np.asarray(vs)
    a = np.asarray(as_)
    tau = np.asarray(taus)
    work = link_work(arm.model, t, q, v, a)
    return Trajectory(t=t, q=q, v=v, a=a, tau=tau, work=work)


#: Public name of the motion validation.
validate_motion = _validate
