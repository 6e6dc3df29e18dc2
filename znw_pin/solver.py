"""Switching-position search: find the ZNW switching positions of every moving joint.

Two methods:

* ``"root"`` (default): unknowns are the switch fractions α_i ∈ (0, 1] along each joint's path
  (qsw_i = q0_i + α_i·(qf_i − q0_i)); the equations are the arrival residuals of
  :func:`znw_pin.rollout.rollout` (rad or m). They are solved with Brent's method (one moving joint)
  or a damped Newton iteration with a finite-difference Jacobian (several joints), falling back to
  MINPACK's hybrid method and Gauss-Seidel sweeps of 1-D Brent solves. The target is to come to rest
  a hair (``margin``, default 1e-10) *short* of each target, so that the arrival is at rest (q̇ = 0 at
  the stop event) rather than a crossing at a speed that grows like sqrt(2·|q̈|·overshoot).
* ``"thesis"``: the search of listing A.7 / Fig. 6.4, faithfully: switching positions on a fixed grid
  starting at the target (step 0.01), joint 1 swept fastest, the step halved when the whole grid
  fails; a rollout is accepted when every joint comes within 1e-4 of its target and every link's
  net work (= its kinetic energy, by the work-energy principle) is below ``work_tol`` (1e-4 J in A.7,
  3e-4 J in A.4). Its rollouts stop at the 1e-4 arrival, so its t_f is the 1e-4-arrival time.

Every answer is re-simulated with an independent integrator (implicit Radau vs the explicit DOP853
of the search), and the result reports the re-simulation's terminal error and peak |τ|/limit.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq, root

from .arm import Arm
from .exceptions import ConfigurationError
from .result import Trajectory, ZnwResult
from .rollout import HOLD_TOL, Rollout
from .motion import (
    _terminal,
    _validate,
    arm_velocity_limit,
    estimate_motion_time,
    sample_trajectory,
    simulate_policy,
)

__all__ = ["solve_znw", "ThesisSearchOptions", "simulate_policy", "estimate_motion_time", "arm_velocity_limit"]

logger = logging.getLogger(__name__)

ALPHA_MIN = 1e-9


@dataclass(frozen=True)
class ThesisSearchOptions:
    """Parameters of the thesis' grid search (listing A.7; A.4 uses work_tol = 3e-4).

    Attributes:
        arrival_tol: Arrival test |q − qf| < arrival_tol, rad or m (Xerror).
        work_tol: Accept when every link's |net work| < work_tol, J (Werror).
        step: Initial grid step of the switching positions, rad or m (Xsw0step).
        max_halvings: Give up after this many step halvings.
        max_rollouts: Give up after this many rollouts.
    """

    arrival_tol: float = 1e-4
    work_tol: float = 1e-4
    step: float = 0.01
    max_halvings: int = 12
    max_rollouts: int = 20000


def solve_znw(
    arm: Arm,
    q0: Sequence[float],
    qf: Sequence[float] | None = None,
    method: str = "root",
    *,
    margin: float = 1e-10,
    thesis: ThesisSearchOptions | None = None,
    resimulate: bool = True,
    trajectory: bool = True,
    samples: int = 400,
    max_iterations: int = 60,
    velocity_limits: bool | Sequence[float] = True,
    v0: Sequence[float] | None = None,
    warm: ZnwResult | None = None,
    engine: str = "fast",
    steps: int = 60,
    all_roots: bool = False,
) -> ZnwResult:
    """Find the ZNW switching positions that bring every joint to rest at its target.

    Args:
        arm: The arm (see :func:`znw_pin.load_arm`).
        q0: Start configuration, rad or m (at rest unless ``v0`` is given).
        qf: Target configuration (rest), rad or m; default zeros.
        method: "root" (default) or "thesis".
        margin: "root": come to rest this far short of each target, rad or m.
        thesis: Options of the "thesis" search.
        resimulate: Re-simulate the answer with the independent event-located scipy rollout
            (:mod:`znw_pin.rollout`, DOP853 rtol 1e-12 on ``pin.aba``); timed as ``verify_time_s``.
        trajectory: Sample the trajectory (t, q, q̇, τ, per-link work) from that re-simulation.
        samples: Approximate number of trajectory samples.
        max_iterations: Iterations of the "root" search.
        velocity_limits: True (default): the law cruises at the arm's velocity limits
            (:func:`arm_velocity_limit`: URDF limits, inf where none); False: torque bounds only
            (the thesis' problem); or one limit per joint, rad/s or m/s.
        v0: Start velocity, rad/s or m/s (re-planning from a moving state; see :func:`znw_pin.replan`).
        warm: A previous result to start from (its switch fractions and Jacobian); with ``v0``,
            the joints already past the previous result's switching position keep decelerating
            and only the others' switches are unknowns.
        engine: "fast" (default; compiled fixed-step engine, :mod:`znw_pin.fast_rollout`) or "scipy"
            (the former root finder on the scipy rollout; torque bounds only, from rest).
        steps: Fixed steps of the fast engine per estimated motion time.
        all_roots: Also look for other switching-position sets on arms with more than three moving
            joints (a sampled census: a Halton multi-start after the first root, ~24·(m+1) more
            rollouts; up to three joints the box is always scanned). ``details["root_search"]["uniqueness"]``
            says which search ran; ``details["n_roots"]`` how many sets it found.

    Returns:
        A :class:`ZnwResult`; failures come back as a status with a reason, not as exceptions.

    Raises:
        ConfigurationError: bad q0/qf (shape, limits, not holdable against gravity), unknown method.
    """
    if method not in ("root", "thesis"):
        raise ConfigurationError(f"method: {method!r} is not one of 'root', 'thesis'")
    if engine not in ("fast", "scipy"):
        raise ConfigurationError(f"engine: {engine!r} is not one of 'fast', 'scipy'")
    if method == "thesis" or engine == "scipy":
        if v0 is not None:
            raise ConfigurationError("v0: re-planning from a moving state needs method='root', engine='fast'")
        return _solve_znw_scipy(arm, q0, qf, method, margin=margin, thesis=thesis, resimulate=resimulate,
                                trajectory=trajectory, samples=samples, max_iterations=max_iterations)
    from .fast_solve import solve_fast  # noqa: PLC0415 - the engine loads CasADi/compiles lazily

    return solve_fast(arm, q0, qf, margin=margin, resimulate=resimulate, trajectory=trajectory, samples=samples,
                      max_iterations=max_iterations, velocity_limits=velocity_limits, v0=v0, warm=warm, steps=steps,
                      all_roots=all_roots)


def _solve_znw_scipy(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None, method: str, *, margin: float,
                     thesis: ThesisSearchOptions | None, resimulate: bool, trajectory: bool, samples: int,
                     max_iterations: int) -> ZnwResult:
    """:func:`solve_znw` with ``method="thesis"`` or ``engine="scipy"`` (arguments as there; the method already checked):
    rollouts by the scipy DOP853 integrator, the answer re-simulated with Radau (rtol 1e-12)."""
    t_start = time.perf_counter()
    q0a, qfa = _validate(arm, q0, qf)
    dq = qfa - q0a
    moving = np.abs(dq) > HOLD_TOL
    t_max = 20.0 * estimate_motion_time(arm, q0a, qfa) + 1.0
    counter = {"n": 0}

    def qsw_of(alpha: np.ndarray) -> np.ndarray:
        qsw = qfa.copy()
        qsw[moving] = q0a[moving] + alpha * dq[moving]
        return qsw

    details: dict = {}
    if method == "root":
        best: dict = {"alpha": None, "G": np.inf}

        def G(alpha: np.ndarray) -> np.ndarray:
            counter["n"] += 1
            r = simulate_policy(arm, q0a, qfa, qsw_of(np.clip(alpha, ALPHA_MIN, 1.0)), t_max=t_max)
            res = r.residual[moving]
            if r.status != "arrived" or not np.all(np.isfinite(res)):
                res = np.where(np.isfinite(res), res, np.abs(dq[moving]))
            g = res + margin
            nrm = float(np.max(np.abs(g)))
            if nrm < best["G"]:
                best["G"], best["alpha"] = nrm, np.array(alpha, dtype=float)
            return g

        alpha, converged, how = _solve_alpha(G, int(moving.sum()), margin, max_iterations)
        details["root_method"] = how
        status_msg = "" if converged else f"root finder did not converge (best max|residual + margin| = {best['G']:.3g})"
        if not converged and best["alpha"] is not None:
            alpha = best["alpha"]
        qsw = qsw_of(np.clip(alpha, ALPHA_MIN, 1.0)) if moving.any() else qfa.copy()
        final = simulate_policy(arm, q0a, qfa, qsw, t_max=t_max, dense=trajectory)
        counter["n"] += 1
        arrival_tol = 0.0
    else:
        opts = thesis or ThesisSearchOptions()
        qsw, final, converged, status_msg, tdetails = _thesis_search(arm, q0a, qfa, moving, t_max, opts, counter, trajectory)
        details.update(tdetails)
        arrival_tol = opts.arrival_tol

    # Switch positions of joints that never switched (held from start) are reported as nan.
    sw_pos = np.where(moving & np.isfinite(final.switch_time), qsw, np.nan)
    status, message = _status(arm, final, moving, converged, status_msg, method)

    traj = None
    if trajectory and final.segments and final.segments[0].sol is not None:
        traj = sample_trajectory(arm, q0a, qfa, final, qsw, samples=samples)
    peak = _peak_ratio(arm, traj, final)
    rollout_err = _terminal(final, qfa, "DOP853 rtol=1e-12")
    resim_err = None
    if resimulate and status == "solved":
        rs = simulate_policy(arm, q0a, qfa, qsw, t_max=t_max, method="Radau", rtol=1e-12, atol=1e-13, arrival_tol=arrival_tol)
        resim_err = _terminal(rs, qfa, "Radau rtol=1e-12")
        details["resim_tf"] = rs.tf
        details["resim_switch_time"] = rs.switch_time
        if rs.peak_hold_ratio > 1.0 + 1e-9:
            status, message = "holding_torque_exceeded", f"re-simulation: holding torque reaches {rs.peak_hold_ratio:.4f} x bound"
        elif method == "root" and (resim_err.position > 1e-8 or resim_err.velocity > 1e-6 or rs.status != "arrived"):
            status, message = "resimulation_failed", (
                f"independent re-simulation ends {resim_err.position:.2e} from the target at "
                f"{resim_err.velocity:.2e} velocity ({rs.status})"
            )
    if method == "thesis" and status == "solved":
        message = message or "thesis search accepted a grid point (1e-4 arrival and work tests)"
    elapsed = time.perf_counter() - t_start
    logger.info("znw %s on %s: %s tf=%.6g s in %.3f s (%d rollouts)", method, arm.name, status, final.tf, elapsed, counter["n"])
    return ZnwResult(
        status=status,
        found=status == "solved",
        message=message,
        method=method,
        arm=arm.name,
        joint_names=arm.joint_names,
        q0=q0a,
        qf=qfa,
        effort_limit=arm.effort_limit.copy(),
        switch_position=sw_pos,
        switch_time=np.where(moving, final.switch_time, np.nan),
        arrival_time=final.arrival_time,
        arrival_kind=final.arrival_kind,
        tf=final.tf,
        peak_torque_ratio=peak,
        residual=final.residual,
        terminal_error=resim_err,
        rollout_terminal_error=rollout_err,
        trajectory=traj,
        solve_time_s=elapsed,
        n_rollouts=counter["n"],
        details=details,
        units=tuple(arm.units()),
    )


def _peak_ratio(arm: Arm, traj: Trajectory | None, r: Rollout) -> float:
    peak = 1.0 if any(k in ("target", "stopped", "stalled") for k in r.arrival_kind) else 0.0
    if traj is not None:
        peak = max(peak, float(np.max(np.abs(traj.tau) / arm.effort_limit)))
    return max(peak, r.peak_hold_ratio)


def _status(arm: Arm, r: Rollout, moving: np.ndarray, converged: bool, msg: str, method: str) -> tuple[str, str]:
    names = arm.joint_names
    if r.status != "arrived":
        bad = [names[i] for i in range(arm.n) if not r.arrival_kind[i]]
        return "cannot_arrive", f"joint(s) {', '.join(bad)} did not arrive ({r.status})"
    stalled = [names[i] for i in range(arm.n) if r.arrival_kind[i] == "stalled"]
    if stalled:
        return "cannot_arrive", f"joint(s) {', '.join(stalled)} stalled before their switch: full torque cannot drive them to the target"
    if r.peak_hold_ratio > 1.0 + 1e-9:
        j = names[r.peak_hold_joint] if r.peak_hold_joint >= 0 else "?"
        return "holding_torque_exceeded", f"holding torque of {j} reaches {r.peak_hold_ratio:.4f} x its bound (not clipped)"
    if not converged:
        return ("no_solution" if method == "thesis" else "not_converged"), msg
    return "solved", msg


def _solve_alpha(G, m: int, margin: float, max_iterations: int) -> tuple[np.ndarray, bool, str]:
    """Solve G(alpha) = 0 for the switch fractions; converged when max|G| <= margin/2."""
    tol = 0.5 * margin
    if m == 0:
        return np.zeros(0), True, "none"
    if m == 1:
        g_hi = G(np.array([1.0]))[0]
        g_lo = G(np.array([ALPHA_MIN]))[0]
        if not (g_lo < 0 < g_hi):
            return np.array([0.5]), False, "brentq (no bracket)"
        a = brentq(lambda x: G(np.array([x]))[0], ALPHA_MIN, 1.0, xtol=1e-16, rtol=4 * np.finfo(float).eps, maxiter=200)
        ok = abs(G(np.array([a]))[0]) <= tol
        return np.array([a]), ok, "brentq"
    alpha = np.full(m, 0.5)
    alpha, ok = _newton(G, alpha, tol, max_iterations)
    if ok:
        return alpha, True, "newton"
    sol = root(G, alpha, method="hybr", options={"xtol": 1e-14, "maxfev": 400})
    alpha2 = np.clip(sol.x, ALPHA_MIN, 1.0)
    alpha2, ok = _newton(G, alpha2, tol, max_iterations)
    if ok:
        return alpha2, True, "hybr+newton"
    # Gauss-Seidel sweeps of 1-D Brent solves, then Newton.
    alpha3 = np.full(m, 0.5)
    for _ in range(30):
        prev = alpha3.copy()
        for i in range(m):
            def gi(x, i=i):
                a = alpha3.copy()
                a[i] = x
                return G(a)[i]
            lo, hi = gi(ALPHA_MIN), gi(1.0)
            if lo < 0 < hi:
                alpha3[i] = brentq(gi, ALPHA_MIN, 1.0, xtol=1e-14)
        if np.max(np.abs(alpha3 - prev)) < 1e-12:
            break
    alpha3, ok = _newton(G, alpha3, tol, max_iterations)
    return alpha3, ok, "gauss-seidel+newton"


def _newton(G, alpha: np.ndarray, tol: float, max_iterations: int) -> tuple[np.ndarray, bool]:
    alpha = np.clip(np.array(alpha, dtype=float), ALPHA_MIN, 1.0)
    g = G(alpha)
    for _ in range(max_iterations):
        if np.max(np.abs(g)) <= tol:
            return alpha, True
        m = alpha.size
        J = np.zeros((m, m))
        h = 1e-7 if np.max(np.abs(g)) < 1e-6 else 1e-6
        for j in range(m):
            e = np.zeros(m)
            step = h if alpha[j] + h <= 1.0 else -h
            e[j] = step
            J[:, j] = (G(alpha + e) - g) / step
        try:
            d = -np.linalg.solve(J, g)
        except np.linalg.LinAlgError:
            d = -np.linalg.lstsq(J, g, rcond=None)[0]
        lam = 1.0
        improved = False
        for _ls in range(20):
            trial = np.clip(alpha + lam * d, ALPHA_MIN, 1.0)
            gt = G(trial)
            if np.max(np.abs(gt)) < np.max(np.abs(g)):
                alpha, g = trial, gt
                improved = True
                break
            lam *= 0.5
        if not improved:
            return alpha, bool(np.max(np.abs(g)) <= tol)
    return alpha, bool(np.max(np.abs(g)) <= tol)


def _link_kinetic_energy(arm: Arm, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    data = arm.new_data()
    pin.forwardKinematics(arm.model, data, q, v)
    return np.array([0.5 * data.v[i].vector @ (arm.model.inertias[i].matrix() @ data.v[i].vector) for i in range(1, arm.model.njoints)])


def _thesis_search(arm, q0, qf, moving, t_max, opts: ThesisSearchOptions, counter, want_dense,
                   simulate=simulate_policy):
    """Grid search of listing A.7 (Fig. 6.4). Returns (qsw, rollout, accepted, message, details).

    ``simulate(arm, q0, qf, qsw, t_max=, arrival_tol=, dense=)`` is the rollout of one grid point:
    the event-located law by default, the sampled decision loop in :mod:`znw_pin.thesis_loop`."""
    n = arm.n
    s = np.sign(qf - q0)
    s[~moving] = 0.0
    step = opts.step
    halvings = 0
    passes = []
    last = None
    while True:
        k = np.zeros(n, dtype=int)  # grid index per joint: qsw_i = qf_i - s_i * k_i * step
        tried = 0
        while True:
            qsw = qf - s * k * step
            r = simulate(arm, q0, qf, qsw, t_max=t_max, arrival_tol=opts.arrival_tol)
            counter["n"] += 1
            tried += 1
            last = (qsw, r)
            if r.status == "arrived":
                pos_ok = np.all(np.abs(r.final_q - qf) < opts.arrival_tol + 1e-15)
                ke = _link_kinetic_energy(arm, r.final_q, r.final_v)
                if pos_ok and np.all(np.abs(ke) < opts.work_tol):
                    passes.append({"step": step, "rollouts": tried})
                    rd = simulate(arm, q0, qf, qsw, t_max=t_max, arrival_tol=opts.arrival_tol, dense=want_dense) if want_dense else r
                    return qsw, rd, True, "", {"thesis_step": step, "thesis_halvings": halvings, "thesis_passes": passes,
                                               "thesis_final_link_kinetic_energy": ke, "thesis_options": opts.__dict__}
            if counter["n"] >= opts.max_rollouts:
                passes.append({"step": step, "rollouts": tried})
                return last[0], last[1], False, f"thesis search: no grid point accepted within {opts.max_rollouts} rollouts (step {step:g})", {
                    "thesis_step": step, "thesis_halvings": halvings, "thesis_passes": passes, "thesis_options": opts.__dict__}
            # advance the odometer: joint 1 fastest; a joint's grid ends when it passes its start position
            advanced = False
            for i in range(n):
                if not moving[i]:
                    continue
                if (k[i] + 1) * step < abs(qf[i] - q0[i]) + 1e-15:
                    k[i] += 1
                    k[:i] = 0
                    advanced = True
                    break
            if not advanced:
                break
        passes.append({"step": step, "rollouts": tried})
        halvings += 1
        if halvings > opts.max_halvings:
            return last[0], last[1], False, f"thesis search: no grid point accepted after {opts.max_halvings} step halvings", {
                "thesis_step": step, "thesis_halvings": halvings - 1, "thesis_passes": passes, "thesis_options": opts.__dict__}
        step *= 0.5
