"""ZNW solve on the fast engine: search, admissibility checks, independent verification.

Route (the README's "fast engine"):

1. :mod:`znw_pin.compiled` — locked-joint ABA as CasADi SX, one fixed-step DOP853 step, compiled
   to C with an event-located rollout driver (:mod:`znw_pin.rollout_c`), cached on disk by model
   hash; CasADi's VM and the Python driver (:mod:`znw_pin.fast_rollout`) without a compiler.
2. :mod:`znw_pin.switch_search` — Levenberg–Marquardt on the switch fractions with a
   forward-difference Jacobian (m + 1 rollouts in C), Gauss–Seidel/Brent fallback, warm chord steps.
3. Admissibility, from the converged fast rollout (torques from RNEA at every step and event):
   holding torque, cruise torque, position limits, velocity limits — each a status naming the joint,
   the time and the amount, with the switching positions that bring every joint to rest.
4. Verification — the event-located scipy DOP853 rollout of :mod:`znw_pin.rollout` on
   ``pin.aba`` (independent integrator and dynamics code), timed separately (``verify_time_s``).
5. Polish on the verifier, when that run ends more than ``POLISH_ABOVE`` from the target (an
   ill-conditioned root — a link passing near the top amplifies the engine's fixed-step error):
   the engine's root on a 4× finer step, then Newton/Broyden steps whose residual is the verifier's
   (DOP853 rtol=atol=1e-12) and whose Jacobian is the engine's; the answer (switching positions,
   engine times and bounds, re-classified) moves to the polished root (``details["verifier_polish"]``;
   its time counts as solve time). The verdict then comes from a *fresh* run at rtol=atol=1e-13
   (other steps and event locations than the runs the polish drove to zero), not from the polish.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .arm import Arm
from .compiled import compile_seconds, compiled_dynamics
from .exceptions import ConfigurationError
from .fast_rollout import FastMode
from .result import TerminalError, ZnwResult
from .rollout import HOLD_TOL
from .switch_search import (ALPHA_MIN, SCAN_MAX_DIM, SearchProblem, engine_jacobian, refine_on_finer_step, search_switches,
                            start_modes)
from .motion import _validate, arm_velocity_limit, estimate_motion_time, sample_trajectory, simulate_policy

__all__ = ["solve_fast"]

logger = logging.getLogger(__name__)

#: Relative slack of the bound checks (round-off of the event location and RNEA).
BOUND_SLACK = 1e-9
#: The verification's end state farther than this from the target (rad or m) triggers the polish on
#: the verifier (10·margin: the engine's root is margin short of the target).
POLISH_ABOVE = 1e-9
#: The polish stops when the verifier's rest positions are within this of margin short of the target.
POLISH_TOL = 2e-11
#: Newton/Broyden steps of the polish at most (one verifier run each).
POLISH_ITERS = 4
#: The verifier the polish drives (its residual) and the independent final check (a fresh run at
#: another tolerance: other steps, other event locations; it must agree to the 1e-8 acceptance).
POLISH_RTOL = 1e-12
CHECK_RTOL = 1e-13
#: Acceptance of the independent check: its rest positions within this of the target (rad or m).
ARRIVAL_TOL = 1e-8


def _velocity_limits(arm: Arm, velocity_limits) -> np.ndarray:
    if velocity_limits is True:
        return arm_velocity_limit(arm)
    if velocity_limits is False or velocity_limits is None:
        return np.full(arm.n, np.inf)
    v = np.asarray(velocity_limits, float).reshape(-1)
    if v.size != arm.n:
        raise ConfigurationError(f"velocity_limits: give {arm.n} limits (one per joint), got {v.size}")
    return np.where(v > 0, v, np.inf)


def solve_fast(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None, *, margin: float = 1e-10,
               resimulate: bool = True, trajectory: bool = True, samples: int = 400, max_iterations: int = 60,
               velocity_limits=True, v0: Sequence[float] | None = None, warm: ZnwResult | None = None,
               steps: int = 60, scan: bool = True, all_roots: bool = False) -> ZnwResult:
    """See :func:`znw_pin.solve_znw` (method "root", engine "fast"). ``scan``: run the global stage of
    the switch search (:mod:`znw_pin.switch_scan`; uniqueness) even when the local search converged.
    ``all_roots``: with more than ``SCAN_MAX_DIM`` unknowns, also a sampled census of the roots
    (:func:`znw_pin.switch_search.search_switches`)."""
    t_start = time.perf_counter()
    n = arm.n
    if v0 is None:
        q0a, qfa = _validate(arm, q0, qf)
        v0a = np.zeros(n)
    else:
        q0a = np.asarray(q0, float).reshape(-1)
        qfa = arm.as_configuration(np.zeros(n) if qf is None else qf, "qf")
        v0a = np.asarray(v0, float).reshape(-1)
        if q0a.size != n or v0a.size != n:
            raise ConfigurationError(f"q0, v0: give {n} values each")
    vmax = _velocity_limits(arm, velocity_limits)
    c0 = compile_seconds()
    eng = compiled_dynamics(arm.model)
    # compile_time_s: what this solve paid (0 when the engine was built earlier in this process or is
    # cached on disk); engine_compile_time_s: the engine's own one-time cost in this process
    details: dict = {"engine": eng.backend, "compile_time_s": 0.0, "engine_compile_time_s": eng.compile_time_s,
                     "engine_build_time_s": eng.build_time_s, "engine_library": eng.library}
    qf_req = qfa
    if v0 is None:
        # a joint closer to its target than the arrival margin cannot come to rest `margin` short of
        # it: it is already there (within 10·margin, far inside the verification's 1e-8)
        near = (np.abs(qfa - q0a) > HOLD_TOL) & (np.abs(qfa - q0a) <= 10.0 * margin)
        if near.any():
            qfa = np.where(near, q0a, qfa)
            details["at_target_within_margin"] = [arm.joint_names[i] for i in np.flatnonzero(near)]
    dq = qfa - q0a
    s = np.sign(dq)
    s[np.abs(dq) <= HOLD_TOL] = 0.0
    moving = s != 0
    # a joint that must stay put but is moving (re-planning): it decelerates toward rest (direction of its velocity)
    t_est = max(estimate_motion_time(arm, q0a, qfa, vmax), 1e-3)
    h = t_est / steps
    t_max = 10.0 * t_est + 0.5
    # Which joints still have their switch ahead: from rest, all moving joints; when re-planning,
    # those not yet past the previous answer's switching position.
    free = moving.copy()
    fixed_switch = qfa.copy()
    modes0 = None
    if v0 is not None:
        prev_sw = None
        if warm is not None and warm.switch_position is not None:
            prev_sw = np.asarray(warm.switch_position, float)
        for i in range(n):
            if not moving[i]:
                continue
            past = prev_sw is not None and np.isfinite(prev_sw[i]) and s[i] * (q0a[i] - prev_sw[i]) >= 0
            if past:
                free[i] = False
                fixed_switch[i] = q0a[i]  # at or behind: decelerate from now
        modes0 = start_modes(q0a, v0a, s, np.where(free, qfa, fixed_switch), vmax)
        for i in range(n):
            if free[i] and modes0[i] == FastMode.DECEL:
                modes0[i] = FastMode.ACCEL
            if not moving[i] and abs(v0a[i]) > 0:
                modes0[i] = FastMode.HELD  # direction 0 joints are locked (q̈ = 0) at their current speed
    prob = SearchProblem(eng, q0a, v0a, qfa, s, arm.effort_limit, vmax, h, t_max, free, fixed_switch, modes0, 0.0, margin)
    alpha0 = None
    jac0 = None
    if warm is not None and warm.warm_state is not None:
        ws = warm.warm_state
        if v0 is None:
            a_prev = np.asarray(ws.get("alpha_full", []), float)
            if a_prev.size == n:
                alpha0 = a_prev[free]
        else:
            # the previous switching positions, as fractions of the remaining path
            sw = np.asarray(warm.switch_position, float)
            with np.errstate(invalid="ignore", divide="ignore"):
                a = (sw - q0a) / np.where(dq == 0, 1.0, dq)
            a = np.where(np.isfinite(a), a, 0.5)
            alpha0 = np.clip(a[free], ALPHA_MIN, 1.0)
        J = ws.get("jacobian_qsw")  # d(residual)/d(switch position): independent of the start
        free_prev = ws.get("free")
        if J is not None and free_prev is not None:
            fp = np.asarray(free_prev, bool)
            keep = free[fp]  # previous unknowns that are still unknowns
            if np.all(fp[free]):
                Jq = np.asarray(J, float)[np.ix_(keep, keep)]
                jac0 = Jq * dq[free][None, :]
    sr = search_switches(prob, alpha0, jac0, max_iterations=max_iterations, scan=scan and warm is None,
                         names=arm.joint_names, all_roots=all_roots and warm is None)
    graded = []
    if sr.converged and len(sr.roots) > 1:
        # several switching-position sets bring every joint to rest: the fastest admissible one
        for rt in sr.roots:
            st_, _m, _v = _classify_root(arm, rt.rollout, vmax)
            graded.append((st_ != "solved", float(rt.rollout.tf), rt, st_))
        graded.sort(key=lambda x: (x[0], x[1]))
        best = graded[0][2]
        if best is not sr.roots[0]:
            sr.alpha, sr.rollout, sr.residual_norm, sr.jacobian = best.alpha, best.rollout, best.residual_norm, None
    r = sr.rollout
    qsw = prob.qsw(sr.alpha) if free.any() else fixed_switch.copy()
    details.update({"root_method": sr.how, "residual_norm": sr.residual_norm, "h": h, "steps_per_motion": steps,
                    "n_steps_last": r.n_steps})
    status, message, violation = _classify(arm, prob, sr, qfa, vmax, moving)
    if violation:
        details["violation"] = violation
    details["n_roots"] = len(sr.roots) if free.any() else (1 if sr.converged else 0)
    m_free = int(free.sum())
    if not (scan and warm is None) or m_free == 0:
        uniqueness = "not searched"
    elif m_free <= SCAN_MAX_DIM:
        uniqueness = "grid scan"
    else:
        uniqueness = "sampled census" if sr.coverage.get("all_roots") else "not searched"
    details["root_search"] = dict(sr.coverage, uniqueness_searched=uniqueness != "not searched", uniqueness=uniqueness)
    if graded:
        details["roots"] = [{"switch_position": prob.qsw(x[2].alpha).tolist(), "tf": x[1], "status": x[3]} for x in graded]
        note = (f"{len(graded)} sets of switching positions bring every joint to rest; the fastest admissible one "
                f"(t_f = {r.tf:.6g} s) is returned" if not graded[0][0] else
                f"{len(graded)} sets of switching positions bring every joint to rest, none admissible; the fastest is returned")
        message = f"{message} ({note})" if message else note
    elapsed = time.perf_counter() - t_start
    # verification (independent rollout), timed on its own
    tv = time.perf_counter()
    resim_err = None
    traj = None
    final = None
    if resimulate or trajectory:
        final = simulate_policy(arm, q0a, qfa, qsw, t_max=t_max + 1.0, method="DOP853", rtol=1e-12, atol=1e-12,
                                dense=trajectory, velocity_limit=vmax if np.isfinite(vmax).any() else None,
                                v0=v0a if v0 is not None else None)
        integ = "DOP853 rtol=1e-12 (pin.aba)"
        if sr.converged and resimulate and free.any() and final.status == "arrived":
            e0 = TerminalError.from_state(final.final_q, final.final_v, qf_req, integ, final.tf)
            if e0.position > POLISH_ABOVE or e0.velocity > 1e-6:
                # ill-conditioned root (e.g. a link passing near the top): the engine's fixed-step error is
                # amplified in the rest positions. Newton/Broyden on the verifier's residual, the Jacobian
                # from the engine; then an independent fresh check at another tolerance.
                tp = time.perf_counter()

                def sim(qs, rtol=POLISH_RTOL, dense=False):
                    return simulate_policy(arm, q0a, qfa, qs, t_max=t_max + 1.0, method="DOP853", rtol=rtol, atol=rtol,
                                           dense=dense, velocity_limit=vmax if np.isfinite(vmax).any() else None,
                                           v0=v0a if v0 is not None else None)

                a_pol, info = _polish_on_verifier(prob, sr, final, sim)
                info["position_error_before"] = e0.position
                info["polish_time_s"] = time.perf_counter() - tp
                if info["accepted"]:
                    sr.alpha = a_pol
                    qsw = prob.qsw(a_pol)
                    r = prob.rollout(a_pol)  # the engine at the polished switches: times, bounds (re-checked)
                    sr.rollout = r
                    sr.n_rollouts += 1
                    status, message, viol2 = _classify_root(arm, r, vmax)
                    details.pop("violation", None)
                    if viol2:
                        details["violation"] = viol2
                    info["engine_residual_at_polished"] = float(np.max(np.abs(r.residual[free] + margin)))
                elapsed += info["polish_time_s"]  # the polish changes the answer: it is solve time
                tv = time.perf_counter()
                final = sim(qsw, rtol=CHECK_RTOL, dense=trajectory)
                integ = f"DOP853 rtol=atol={CHECK_RTOL:g} (pin.aba), fresh run after a polish on rtol={POLISH_RTOL:g}"
                info["check"] = integ
                details["verifier_polish"] = info
        resim_err = TerminalError.from_state(final.final_q, final.final_v, qf_req, integ, final.tf)
        details["resim_tf"] = final.tf
        details["resim_switch_time"] = final.switch_time
        t_verified = time.perf_counter()
        if trajectory and final.segments and final.segments[0].sol is not None:
            try:
                traj = sample_trajectory(arm, q0a, qfa, final, qsw, samples=samples, velocity_limit=vmax)
            except Exception as exc:  # noqa: BLE001 - sampling is an extra, never a failure of the solve
                logger.warning("trajectory sampling failed: %s", exc)
        details["trajectory_time_s"] = time.perf_counter() - t_verified
        pol = details.get("verifier_polish")
        if pol is not None and not pol.get("converged") and status != "solved":
            # a bound-violation status claims switching positions that bring every joint to rest: where
            # the accurate integrator disagrees, that claim is not verified
            status, message = "resimulation_failed", (
                f"{message.split(' — ')[0]}, but the root is not confirmed: the accurate re-simulation ends "
                f"{resim_err.position:.2e} from the target (an ill-conditioned root; the polish on it reached "
                f"{min(pol['residual_history']):.2e})")
        if status == "solved" and resimulate:
            ok_arrive = final.status == "arrived" and resim_err.position <= ARRIVAL_TOL and resim_err.velocity <= 1e-6
            if not ok_arrive:
                status, message = "resimulation_failed", (
                    f"independent re-simulation ends {resim_err.position:.2e} from the target at "
                    f"{resim_err.velocity:.2e} velocity ({final.status})")
            elif final.peak_hold_ratio > 1.0 + 1e-7 or final.peak_cruise_ratio > 1.0 + 1e-7:
                status, message = "resimulation_failed", (
                    f"re-simulation: locked-joint torque reaches {max(final.peak_hold_ratio, final.peak_cruise_ratio):.6f} x bound")
    # the independent re-simulation only (trajectory sampling: details["trajectory_time_s"])
    verify_time = t_verified - tv if (resimulate or trajectory) else 0.0
    res_report = r.residual
    pol = details.get("verifier_polish", {})
    if pol.get("converged") and final is not None and final.status == "arrived":
        res_report = np.asarray(final.residual, float)  # the accurate integrator's (the engine's is off on this root)
        details["residual_from"] = "verifier check run (after the polish)"
    sw_pos = np.where(moving & np.isfinite(r.switch_time), qsw, np.nan)
    arrival_kind = []
    for i in range(n):
        if not moving[i]:
            arrival_kind.append("start")
        elif np.isfinite(r.stop_time[i]):
            arrival_kind.append("stopped")
        else:
            arrival_kind.append("")
    peak = 1.0 if moving.any() else 0.0
    peak = max(peak, float(np.max(r.peak_locked_ratio)) if n else 0.0)
    rollout_err = TerminalError.from_state(r.final_x[:n], r.final_x[n:], qf_req, f"fixed-step DOP853 h={h:.3g} s ({eng.backend})", r.tf)
    alpha_full = np.full(n, np.nan)
    alpha_full[free] = sr.alpha
    jq = None if sr.jacobian is None else np.asarray(sr.jacobian) / dq[free][None, :]
    warm_state = {"alpha_full": alpha_full, "jacobian_qsw": jq, "free": free.copy()}
    logger.info("znw fast on %s: %s tf=%.6g s in %.4f s (%d rollouts), verify %.4f s", arm.name, status, r.tf, elapsed,
                sr.n_rollouts, verify_time)
    details["compile_time_s"] = compile_seconds() - c0
    return ZnwResult(
        status=status, found=status == "solved", message=message, method="root", arm=arm.name,
        joint_names=arm.joint_names, q0=q0a, qf=qf_req, effort_limit=arm.effort_limit.copy(),
        switch_position=sw_pos, switch_time=np.where(moving, r.switch_time, np.nan),
        arrival_time=np.where(moving, r.stop_time, 0.0), arrival_kind=arrival_kind, tf=r.tf,
        peak_torque_ratio=peak, residual=np.where(moving, res_report, 0.0), terminal_error=resim_err,
        rollout_terminal_error=rollout_err, trajectory=traj, solve_time_s=elapsed, n_rollouts=sr.n_rollouts,
        details=details, units=tuple(arm.units()),
        velocity_limit=[float(x) if np.isfinite(x) else None for x in vmax],
        cruise=[c if c is None else [float(c[0]), float(c[1])] for c in r.cruise],
        verify_time_s=verify_time, v0=None if v0 is None else v0a, warm_state=warm_state,
    )


def _polish_on_verifier(prob: SearchProblem, sr, final, sim) -> tuple[np.ndarray, dict]:
    """Newton/Broyden on the verifier's residual g_v(α) = s·(q_rest − qf) + margin of the free joints
    (``sim(qsw)`` -> its rollout), starting from the engine's root with the engine's Jacobian.
    Returns the best α (smallest max|g_v|) and a record; ``accepted`` when it improved on the start."""
    free = prob.free
    margin = prob.margin
    alpha = np.asarray(sr.alpha, float).copy()
    n_eng = 0
    J = None if sr.jacobian is None else np.array(sr.jacobian, float)
    g = final.residual[free] + margin
    hist = [float(np.max(np.abs(g)))]
    best = (hist[0], alpha.copy())
    runs = 0
    refined = False
    if hist[0] > 1e3 * POLISH_TOL:
        # first the engine's root on a 4x finer step (its error shrinks ~4^8): a better start and Jacobian
        a_f, J_f, ok_f, n_f = refine_on_finer_step(prob, alpha)
        n_eng += n_f
        if ok_f:
            f2 = sim(prob.qsw(a_f))
            runs += 1
            if f2.status == "arrived":
                g2 = f2.residual[free] + margin
                hist.append(float(np.max(np.abs(g2))))
                if hist[-1] < best[0]:
                    best = (hist[-1], a_f.copy())
                    alpha, g, J, refined = a_f, g2, J_f, True
    if J is None or J.shape != (alpha.size, alpha.size):
        J, n_j = engine_jacobian(prob, alpha)
        n_eng += n_j
    for _ in range(POLISH_ITERS):
        if best[0] <= POLISH_TOL:
            break
        try:
            d = -np.linalg.solve(J, g)
        except np.linalg.LinAlgError:
            d = -np.linalg.lstsq(J, g, rcond=None)[0]
        a2 = np.clip(alpha + d, ALPHA_MIN, 1.0)
        f2 = sim(prob.qsw(a2))
        runs += 1
        if f2.status != "arrived":
            break
        g2 = f2.residual[free] + margin
        step = a2 - alpha
        if step @ step > 0:
            J = J + np.outer(g2 - g - J @ step, step) / (step @ step)
        hist.append(float(np.max(np.abs(g2))))
        if hist[-1] < best[0]:
            best = (hist[-1], a2.copy())
        alpha, g = a2, g2
    return best[1], {"iterations": runs, "residual_history": hist, "engine_rollouts": n_eng, "finer_step_start": refined,
                     "accepted": bool(best[0] < hist[0]), "converged": bool(best[0] <= POLISH_TOL),
                     "switch_fraction_change": float(np.max(np.abs(best[1] - sr.alpha)))}


def _classify(arm: Arm, prob: SearchProblem, sr, qf: np.ndarray, vmax: np.ndarray, moving: np.ndarray):
    """Status, message and the violation record of a search result (no root: the evidence)."""
    names = arm.joint_names
    r = sr.rollout
    if sr.converged:
        return _classify_root(arm, r, vmax)
    cov = dict(sr.coverage, rollouts=sr.n_rollouts, best_residual=sr.residual_norm)
    ev = list(sr.evidence)
    fixed = [i for i in range(arm.n) if moving[i] and not prob.free[i] and abs(r.residual[i] + prob.margin) > prob.margin]
    for i in fixed:
        ev.append({"joint": names[i], "kind": "decelerating_joint_misses", "residual": float(r.residual[i])})
    if r.status != "arrived" and not ev:
        bad = [names[i] for i in range(arm.n) if moving[i] and not np.isfinite(r.stop_time[i])]
        ev = [{"joint": j, "kind": "never_stops"} for j in bad]
    exhaustive = int(prob.free.sum()) <= SCAN_MAX_DIM and not cov.get("budget_exhausted") and not cov.get("evidence_budget_exhausted")
    if not ev and not exhaustive:
        # a sampled search (Halton starts) or a budget ran out, and the slices through the best point
        # show no obstruction: unresolved — not claimed impossible
        a_full = np.full(arm.n, np.nan)
        a_full[prob.free] = sr.alpha
        rec = {"kind": "search_budget_exhausted", "joint": None, "search": cov, "best_residual": sr.residual_norm,
               "best_switch_position": prob.qsw(sr.alpha).tolist(),
               "evidence": [{"joint": None, "kind": "search_budget_exhausted", "best_residual": sr.residual_norm}]}
        what = (f"local search, {cov.get('scan_points', 0)} Halton points, {cov.get('local_starts', 1)} local searches"
                if int(prob.free.sum()) > SCAN_MAX_DIM else
                f"{cov.get('scan_points', 0)} scan points, {cov.get('local_starts', 1)} local searches")
        return "search_budget_exhausted", (f"no switching positions found within the rollout budget ({sr.n_rollouts} rollouts: {what}, "
                               f"{cov.get('evidence_slices', 0)} evidence slices): best max|residual| {sr.residual_norm:.3g} "
                               "rad or m; unresolved — not proven impossible"), rec
    if not ev:
        # no obstruction on the slices through the best point: report what the search covered
        ev = [{"joint": None, "kind": "no_root_found", "best_residual": sr.residual_norm}]
    words = {
        "short_at_full_torque": lambda e: f"{e['joint']} stops {e['stops_short_by']:.3g} short even switching at its target",
        "overshoots_decelerating_from_start": lambda e: f"{e['joint']} passes its target by {e['overshoot']:.3g} even decelerating from the start",
        "never_stops": lambda e: f"{e['joint']} never comes to rest",
        "rest_position_jumps": lambda e: (f"{e['joint']}'s rest position jumps over its target (from {e['stops_short_by']:.3g} short to "
                                          f"{e['overshoot']:.3g} beyond at switch fraction {e['at_fraction']:.12g})"),
        "decelerating_joint_misses": lambda e: f"{e['joint']} (already decelerating) misses its target by {e['residual']:.3g}",
        "no_root_found": lambda e: f"no root found (best max|residual| {e['best_residual']:.3g})",
    }
    msg = "; ".join(words[e["kind"]](e) for e in ev)
    return "cannot_arrive", (f"one switch per joint cannot bring every joint to rest at its target: {msg} "
                             f"[{cov.get('scan_points', 0)} scan points, {cov.get('local_starts', 1)} local searches]"), {
        "kind": ev[0]["kind"], "joint": ev[0].get("joint"), "evidence": ev, "search": cov}


def _classify_root(arm: Arm, r, vmax: np.ndarray):
    """Status, message, violation of a rollout that brings every joint to rest (bounds checked)."""
    names = arm.joint_names
    viol = []
    for i in range(arm.n):
        if r.peak_locked_ratio[i] > 1.0 + BOUND_SLACK:
            kind = "holding_torque_exceeded" if r.peak_locked_kind[i] == "hold" else "cruise_torque_exceeded"
            viol.append((float(r.peak_locked_time[i]), kind, {"joint": names[i], "time": float(r.peak_locked_time[i]),
                                                               "ratio": float(r.peak_locked_ratio[i]),
                                                               "torque": float(r.peak_locked_ratio[i] * arm.effort_limit[i]),
                                                               "bound": float(arm.effort_limit[i])}))
        lo, hi = arm.q_lower[i], arm.q_upper[i]
        if np.isfinite(lo) and r.q_min[i] < lo - 1e-12:
            viol.append((float(r.t_q_min[i]), "position_limit_exceeded", {"joint": names[i], "time": float(r.t_q_min[i]),
                         "position": float(r.q_min[i]), "limit": float(lo), "by": float(lo - r.q_min[i]), "side": "lower"}))
        if np.isfinite(hi) and r.q_max[i] > hi + 1e-12:
            viol.append((float(r.t_q_max[i]), "position_limit_exceeded", {"joint": names[i], "time": float(r.t_q_max[i]),
                         "position": float(r.q_max[i]), "limit": float(hi), "by": float(r.q_max[i] - hi), "side": "upper"}))
        if np.isfinite(vmax[i]) and r.v_peak[i] > vmax[i] * (1.0 + 1e-7):
            viol.append((np.inf, "velocity_limit_exceeded", {"joint": names[i], "peak_velocity": float(r.v_peak[i]),
                                                            "limit": float(vmax[i])}))
    if not viol:
        return "solved", "", None
    viol.sort(key=lambda v: v[0])
    _, kind, rec = viol[0]
    what = {
        "holding_torque_exceeded": lambda d: f"holding torque of {d['joint']} reaches {d['ratio']:.4f} x its bound at t = {d['time']:.6f} s (not clipped)",
        "cruise_torque_exceeded": lambda d: f"cruise torque of {d['joint']} reaches {d['ratio']:.4f} x its bound at t = {d['time']:.6f} s (not clipped)",
        "position_limit_exceeded": lambda d: f"{d['joint']} leaves its {d['side']} position limit {d['limit']:.6g} by {d['by']:.4g} at t = {d['time']:.6f} s",
        "velocity_limit_exceeded": lambda d: f"{d['joint']} reaches |v| = {d['peak_velocity']:.6g}, above its limit {d['limit']:.6g}",
    }[kind](rec)
    rec = dict(rec, kind=kind, all=[dict(v[2], kind=v[1]) for v in viol])
    return kind, what + " — the returned switching positions bring every joint to rest", rec


# keep pin imported for type checkers of callers
_ = pin
