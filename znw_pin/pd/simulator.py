"""simulate_pd: the saturated PD law from rest at q0 toward qf, and its settling time.

The steps, each a function below: validate the inputs (:func:`_validated_setup`); choose the horizon
and the crossing-search grid from the closed-loop time scales (:func:`_horizon`); integrate
piecewise (:class:`~znw_pin.pd.integrate.PiecewiseIntegrator`) and read the settling times
(:func:`~znw_pin.pd.settling.settling_times`), doubling an automatic horizon until the criterion holds
(:func:`_integrate_until_settled`); then the torque statistics, the sampled trajectory, the status and
its message.

Horizon: default 2x a bang-bang motion-time estimate plus (ln(max|q0 − qf| / settle_tol) + 10)
slowest closed-loop time constants (at least ``min_hold`` + 1 ms), doubled up to
:data:`_EXTENSIONS` times (8 x the first estimate) while the criterion is not met. Crossing grid:
spacing ≤ t_end/20000 and ≤ 0.1 of the fastest closed-loop time constant, but at most 2e6 points
over the longest horizon. ``max_step`` defaults to t_end/1000.

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, kp N·m/rad or N/m,
kd N·m·s/rad or N·s/m, times s.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ..arm import Arm
from ..exceptions import ConfigurationError
from ..result import TerminalError, Trajectory
from ..motion import estimate_motion_time
from .inputs import UnitLabels, per_joint, unit_labels
from .integrate import PiecewiseIntegrator
from .law import SaturatedPd, closed_loop_eigenvalues
from .motion import PiecewiseMotion
from .result import PdResult, PdStatus, SaturationEvent
from .settling import (
    DEFAULT_SETTLE_TOL,
    DEFAULT_SETTLE_VEL_TOL,
    SettlingTimes,
    check_settle_mode,
    criterion_text,
    settling_times,
)

__all__ = ["simulate_pd"]

logger = logging.getLogger(__name__)

_GRID_POINTS = 20000  # crossing grid: at least this many points over [0, t_end]
_MAX_GRID_POINTS = 2_000_000
_EXTENSIONS = 3  # automatic horizon: up to 3 doublings (8 x the first estimate)


@dataclass(frozen=True)
class _Setup:
    """Validated inputs: positions rad or m, gains, bands per joint, torques N·m or N."""

    q0: np.ndarray
    qf: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    position_tol: np.ndarray
    velocity_tol: np.ndarray | None
    labels: UnitLabels
    limit: np.ndarray
    gravity_at_qf: np.ndarray
    data: Any


@dataclass(frozen=True)
class _Horizon:
    """Closed-loop time scales and the simulation horizon they set (times s, rates 1/s)."""

    eigenvalues: np.ndarray
    slowest_decay_rate: float
    stable: bool
    min_hold: float
    t_auto: float
    t_end: float
    automatic: bool
    grid_dt: float


@dataclass
class _Run:
    """What the horizon loop produced."""

    integrator: PiecewiseIntegrator
    motion: PiecewiseMotion | None
    settling: SettlingTimes | None
    extensions: int


def _validated_setup(arm: Arm, q0: Any, qf: Any, kp: Any, kd: Any, settle_tol: Any, settle_vel_tol: Any,
                     settle_mode: str, t_max: float | None, min_hold: float | None, max_step: float | None,
                     rtol: float, atol: float, samples: int) -> _Setup:
    """The inputs of :func:`simulate_pd`, checked and per joint (raises :class:`ConfigurationError`)."""
    n = arm.n
    labels = unit_labels(arm.units())
    q0a = arm.as_configuration(q0, "q0")
    qfa = arm.as_configuration(np.zeros(n) if qf is None else qf, "qf")
    kpa = per_joint(kp, "kp", arm.joint_names, labels.kp)
    kda = per_joint(kd, "kd", arm.joint_names, labels.kd)
    ptol = per_joint(settle_tol, "settle_tol", arm.joint_names, labels.position)
    vtol = None if settle_vel_tol is None else per_joint(settle_vel_tol, "settle_vel_tol", arm.joint_names,
                                                         labels.velocity)
    check_settle_mode(settle_mode)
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
    data = arm.new_data()
    gq_f = np.array(pin.computeGeneralizedGravity(arm.model, data, qfa))
    for i, name in enumerate(arm.joint_names):
        if abs(gq_f[i]) >= lim[i]:
            raise ConfigurationError(
                f"qf: joint {name} needs {abs(gq_f[i]):.4g} {arm.effort_units()[i]} to hold still against gravity at the "
                f"target, at or above its bound {lim[i]:.4g}; no controller can hold it there (change qf or raise --effort)"
            )
    return _Setup(q0a, qfa, kpa, kda, ptol, vtol, labels, lim, gq_f, data)


def _horizon(arm: Arm, setup: _Setup, gravity_compensation: bool, t_max: float | None,
             min_hold: float | None) -> _Horizon:
    """Time scales of the closed loop linearised at qf, and the horizon and grid they set."""
    lam = closed_loop_eigenvalues(arm, setup.qf, setup.kp, setup.kd, gravity_compensation)
    sigma = float(np.min(-lam.real))
    fastest = float(np.max(np.abs(lam)))
    stable = sigma > 1e-9
    sigma_eff = sigma if stable else 1.0 / 60.0
    hold = (3.0 / sigma_eff) if min_hold is None else float(min_hold)
    dq = float(np.max(np.abs(setup.qf - setup.q0)))
    t_auto = (2.0 * estimate_motion_time(arm, setup.q0, setup.qf)
              + (math.log(max(dq / float(setup.position_tol.min()), 1.0)) + 10.0) / sigma_eff)
    t_auto = max(t_auto, hold + 1e-3)
    auto = t_max is None
    t_end = t_auto if auto else float(t_max)
    t_longest = t_end * 2.0**_EXTENSIONS if auto else t_end
    grid_dt = max(min(t_end / _GRID_POINTS, 0.1 / max(fastest, 1e-12)), t_longest / _MAX_GRID_POINTS)
    return _Horizon(lam, sigma, stable, hold, t_auto, t_end, auto, grid_dt)


def _integrate_until_settled(law: SaturatedPd, setup: _Setup, horizon: _Horizon, settle_mode: str,
                             max_step: float | None, rtol: float, atol: float,
                             joint_names: Sequence[str]) -> _Run:
    """Integrate to the horizon and read the settling times; double an automatic horizon while unsettled."""
    integ = PiecewiseIntegrator(law, setup.q0, rtol, atol, horizon.grid_dt)
    t_end = horizon.t_end
    motion: PiecewiseMotion | None = None
    settling: SettlingTimes | None = None
    extensions = 0
    while True:
        ok = integ.run(t_end, max_step if max_step is not None else t_end / 1000.0)
        if not ok or not integ.segments:
            if not integ.segments:
                integ.failure = integ.failure or "no integration step was taken"
            break
        motion = PiecewiseMotion(tuple(integ.segments), horizon.grid_dt)
        settling = settling_times(motion, setup.qf, setup.position_tol, setup.velocity_tol, settle_mode,
                                  horizon.min_hold, setup.labels, joint_names)
        if settling.settled or not horizon.automatic or extensions >= _EXTENSIONS:
            break
        extensions += 1
        t_end *= 2.0
        logger.debug("pd: not settled by %.4g s (%s); extending the horizon to %.4g s", integ.t, settling.reason, t_end)
    if integ.segments and (motion is None or len(motion.segments) != len(integ.segments)):
        motion = PiecewiseMotion(tuple(integ.segments), horizon.grid_dt)  # integration stopped early
    return _Run(integ, motion, settling, extensions)


def _torque_statistics(law: SaturatedPd, motion: PiecewiseMotion) -> tuple[np.ndarray, np.ndarray]:
    """(peak |u_i|/limit_i, peak |tau_i|/limit_i) per joint over the crossing grid."""
    u = law.commands(motion.grid_y)
    tau = law.applied(u, motion.modes_at(motion.grid_t))
    return np.max(np.abs(u), axis=0) / law.limit, np.max(np.abs(tau), axis=0) / law.limit


def _sampled_trajectory(law: SaturatedPd, motion: PiecewiseMotion, events: Sequence[SaturationEvent],
                        samples: int) -> Trajectory:
    """``samples`` even samples over [0, t_end] plus every saturation kink."""
    ts = np.union1d(np.linspace(0.0, motion.t_end, int(samples)), [e.t for e in events])
    ys = motion.evaluate(ts)
    n = law.n
    qs, vs = ys[:n].T.copy(), ys[n:].T.copy()
    taus = law.applied(law.commands(ys), motion.modes_at(ts))
    accs = np.array([law.acceleration(qs[k], vs[k], taus[k]) for k in range(ts.size)])
    return Trajectory(t=ts, q=qs, v=vs, a=accs, tau=taus)


def _settled_message(settling: SettlingTimes, joint_names: Sequence[str], peak_tau: np.ndarray,
                     sat_time: np.ndarray, sat_frac: np.ndarray, n_events: int) -> str:
    last = joint_names[int(np.nanargmax(settling.arrival_time))]
    sat_txt = ("never saturated" if not np.any(sat_time > 0) else
               f"saturated up to {float(np.max(sat_frac)):.2%} of the time ({n_events} saturation kink(s))")
    return (f"settled at t_f = {settling.tf:.6g} s ({settling.mode}, last joint {last}); peak |tau|/limit = "
            f"{float(np.nanmax(peak_tau)):.4g}, {sat_txt}")


def _not_settled_message(arm: Arm, setup: _Setup, horizon: _Horizon, settling: SettlingTimes,
                         term: TerminalError, gravity_compensation: bool) -> str:
    dp, dv, pu = term.per_joint_position, term.per_joint_velocity, setup.labels.position
    worst = int(np.argmax(dp / setup.position_tol))
    message = (f"not settled: {settling.reason}; at t_end = {term.tf:.4g} s joint {arm.joint_names[worst]} is "
               f"{dp[worst]:.3g} {pu} from its target at {dv[worst]:.3g} {setup.labels.velocity}")
    if not horizon.stable:
        message += "; the closed loop linearised at qf is not asymptotically stable (raise kp/kd)"
    gq_f = setup.gravity_at_qf
    if not gravity_compensation and np.any(np.abs(gq_f) > 1e-12):
        j = int(np.argmax(np.abs(gq_f) / setup.kp))
        message += (f"; gravity needs {abs(gq_f[j]):.3g} {arm.effort_units()[j]} at qf and PD without gravity "
                    f"compensation settles about {abs(gq_f[j]) / setup.kp[j]:.3g} {pu} off target: "
                    f"set gravity_compensation=True")
    return message


def _details(arm: Arm, horizon: _Horizon, law: SaturatedPd, run: _Run, max_step: float | None, rtol: float,
             atol: float, t_end: float, gravity_at_qf: np.ndarray) -> dict[str, Any]:
    """:attr:`PdResult.details`: time scales (1/s, s), integrator settings and counters."""
    return {
        "closed_loop_eigenvalues_real": horizon.eigenvalues.real,
        "closed_loop_eigenvalues_imag": horizon.eigenvalues.imag,
        "slowest_decay_rate": horizon.slowest_decay_rate,
        "min_hold": horizon.min_hold,
        "grid_dt": horizon.grid_dt,
        "t_auto": horizon.t_auto,
        "horizon_extensions": run.extensions,
        "max_step": max_step if max_step is not None else t_end / 1000.0,
        "rtol": rtol,
        "atol": atol,
        "n_rhs": law.n_rhs,
        "n_segments": len(run.integrator.segments),
        "missed_switch_repairs": run.integrator.repairs,
        "joint_kinds": arm.joint_kinds,
        "gravity_at_qf": gravity_at_qf,
    }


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
        settle_mode: "stay" (default: last exit from the band) or "first" (first entry). See
            :mod:`znw_pin.pd.settling`.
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
        max_step: Largest integrator step, s; default t_end/1000 (see :mod:`znw_pin.pd.integrate`).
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
    setup = _validated_setup(arm, q0, qf, kp, kd, settle_tol, settle_vel_tol, settle_mode, t_max, min_hold, max_step,
                             rtol, atol, samples)
    horizon = _horizon(arm, setup, gravity_compensation, t_max, min_hold)
    law = SaturatedPd(arm.model, setup.data, setup.qf, setup.kp, setup.kd, setup.limit, bool(gravity_compensation))
    run = _integrate_until_settled(law, setup, horizon, settle_mode, max_step, rtol, atol, arm.joint_names)
    integ, motion = run.integrator, run.motion
    t_end = motion.t_end if motion is not None else 0.0
    settling = run.settling
    if settling is None:
        settling = SettlingTimes(False, float("nan"), np.full(n, np.nan),
                                 criterion_text(settle_mode, setup.position_tol, setup.velocity_tol, horizon.min_hold,
                                                setup.labels),
                                 settle_mode, setup.position_tol, setup.velocity_tol, horizon.min_hold, t_end,
                                 integ.failure)

    if motion is not None:
        peak_cmd, peak_tau = _torque_statistics(law, motion)
        sat_time = motion.saturated_time()
        yend = motion.evaluate(np.array([t_end]))[:, 0]
    else:
        peak_cmd = peak_tau = sat_time = np.full(n, np.nan)
        yend = np.concatenate([setup.q0, np.zeros(n)])
    horizon_s = settling.tf if settling.settled and settling.tf > 0 else t_end
    sat_frac = sat_time / horizon_s if horizon_s > 0 else np.zeros(n)
    term = TerminalError.from_state(yend[:n], yend[n:], setup.qf,
                                    f"DOP853 rtol={rtol:g} atol={atol:g}, saturation switches as events", t_end)
    traj = _sampled_trajectory(law, motion, integ.events, samples) if trajectory and motion is not None else None

    if integ.failure:
        status, message = PdStatus.INTEGRATION_FAILED, integ.failure
    elif settling.settled:
        status = PdStatus.SETTLED
        message = _settled_message(settling, arm.joint_names, peak_tau, sat_time, sat_frac, len(integ.events))
    else:
        status = PdStatus.NOT_SETTLED
        message = _not_settled_message(arm, setup, horizon, settling, term, gravity_compensation)
    elapsed = time.perf_counter() - t_start
    details = _details(arm, horizon, law, run, max_step, rtol, atol, t_end, setup.gravity_at_qf)
    logger.info("pd on %s: %s tf=%.6g s (%s) in %.3f s", arm.name, status, settling.tf, settle_mode, elapsed)
    return PdResult(
        status=status,
        found=status is PdStatus.SETTLED,
        message=message,
        arm=arm.name,
        joint_names=arm.joint_names,
        q0=setup.q0,
        qf=setup.qf,
        kp=setup.kp,
        kd=setup.kd,
        effort_limit=setup.limit.copy(),
        gravity_compensation=bool(gravity_compensation),
        tf=settling.tf,
        arrival_time=settling.arrival_time,
        criterion=settling.criterion,
        settling=settling,
        final_position_error=term.per_joint_position,
        final_velocity=term.per_joint_velocity,
        terminal_error=term,
        peak_torque_ratio=float(np.nanmax(peak_tau)) if np.any(np.isfinite(peak_tau)) else float("nan"),
        peak_torque_ratio_per_joint=peak_tau,
        peak_command_ratio=peak_cmd,
        saturated_time=sat_time,
        saturated_fraction=sat_frac,
        saturation_events=integ.events,
        t_end=t_end,
        trajectory=traj,
        solve_time_s=elapsed,
        details=details,
        units=arm.units(),
        motion=motion,
    )
