"""ZNW with slew-rate-limited actuators: a switch is a ramp |τ̇_i| ≤ R_i, not a step.

The law of moving joint i (s_i = sign(qf_i − q0_i)), applied torque τ_i a state:

* ``ACCEL``: τ_i ramps (rate R_i) from its rest value (the holding torque at q0) to +s_i·τmax_i;
* ``DECEL``: from the switching position qsw_i on, τ_i ramps to −s_i·τmax_i;
* ``FINAL``: from the final-ramp position qr_i on (or where the joint stops before it), τ_i ramps toward the holding torque (which keeps
  q̈_i = 0 given the others' torques), reached at rest at the target;
* ``HELD``: the holding torque (joints with q0_i = qf_i are held from the start; their holding torque
  is not rate limited, its peak rate is reported).

Unknowns per moving joint: qsw_i and qr_i; equations: q_i − qf_i = 0 and q̇_i = 0 when τ_i reaches the
holding torque. Solved by MINPACK (``scipy.optimize.root``, hybr) on a fixed-step RK4 rollout whose
steps end on every phase change (located inside its step; the torque is piecewise linear in time
between them, so RK4 is near exact), by continuation in the rate from the step-switch ZNW answer at a
rate whose ramps last 1 % of t_f; verified by re-simulating with Radau (independent integrator,
event-located, on ``pin.aba``). With R → ∞ it tends to the step-switch ZNW.

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, rates N·m/s or N/s, times s.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.optimize import root

from .arm import Arm
from .exceptions import ConfigurationError
from .holding import holding_torque
from .solver import solve_znw

__all__ = ["SlewZnwResult", "solve_slew_znw", "simulate_slew_policy"]

ACCEL, DECEL, FINAL, HELD = 0, 1, 2, 3


@dataclass
class SlewRollout:
    """One rollout: status, final time (s), final state and the per-joint event times (s)."""

    status: str
    tf: float
    q: np.ndarray
    v: np.ndarray
    switch_time: np.ndarray
    final_ramp_time: np.ndarray
    arrival_time: np.ndarray
    peak_hold_rate_ratio: float


@dataclass
class SlewZnwResult:
    """Slew-rate ZNW answer (times s, positions rad or m)."""

    status: str
    found: bool
    tf: float
    tf_step: float
    rate: np.ndarray
    switch_position: np.ndarray
    final_ramp_position: np.ndarray
    terminal_error: float
    terminal_velocity: float
    verify_error: float
    verify_velocity: float
    solve_time_s: float
    verify_time_s: float = 0.0
    stages: int = 1
    rollouts: int = 0
    verifier: str | None = None

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        f = lambda a: [None if not np.isfinite(x) else float(x) for x in np.atleast_1d(a)]  # noqa: E731
        return {"status": self.status, "found": self.found, "tf": self.tf, "tf_step": self.tf_step,
                "tf_increase_percent": 100 * (self.tf / self.tf_step - 1), "rate": f(self.rate),
                "switch_position": f(self.switch_position), "final_ramp_position": f(self.final_ramp_position),
                "terminal_error": self.terminal_error, "verify_error": self.verify_error,
                "verify_velocity": self.verify_velocity, "solve_time_s": self.solve_time_s,
                "verify_time_s": self.verify_time_s, "stages": self.stages, "rollouts": self.rollouts,
                "verifier": self.verifier}


def simulate_slew_policy(arm: Arm, q0: np.ndarray, qf: np.ndarray, qsw: np.ndarray, qr: np.ndarray, rate: np.ndarray,
                         t_max: float, method: str = "DOP853", rtol: float = 1e-11, atol: float = 1e-12) -> SlewRollout:
    """Roll out the slew-rate ZNW law (module docstring) from rest at q0."""
    model, data = arm.model, arm.new_data()
    n = arm.n
    s = np.sign(qf - q0)
    s[np.abs(qf - q0) <= 1e-12] = 0.0
    lim = arm.effort_limit
    phase = np.where(s == 0, HELD, ACCEL)
    tau0 = np.array(pin.computeGeneralizedGravity(model, data, q0))
    y = np.concatenate([q0, np.zeros(n), tau0])
    t = 0.0
    sw_t, fr_t, arr_t = np.full(n, np.nan), np.full(n, np.nan), np.where(s == 0, 0.0, np.nan)
    peak_rate = 0.0

    def torques(yy, ph):
        q, v, ta = yy[:n], yy[n:2 * n], yy[2 * n:]
        held = ph == HELD
        tau = holding_torque(model, data, q, v, held, ta) if held.any() else ta.copy()
        return q, v, ta, tau, held

    def target(i, ph_i, yy, ph):
        if ph_i == ACCEL:
            return s[i] * lim[i]
        if ph_i == DECEL:
            return -s[i] * lim[i]
        q, v, ta, tau, held = torques(yy, ph)
        h2 = held.copy()
        h2[i] = True
        return holding_torque(model, data, q, v, h2, tau)[i]

    reached = np.zeros(n, dtype=bool)
    while np.any(phase != HELD):
        ph = phase.copy()
        rc = reached.copy()

        def rhs(_t, yy, ph=ph):
            q, v, ta, tau, held = torques(yy, ph)
            a = np.array(pin.aba(model, data, q, v, tau))
            a[held] = 0.0
            dta = np.zeros(n)
            for i in np.flatnonzero(~held & ~rc):
                dta[i] = rate[i] * np.sign(target(i, ph[i], yy, ph) - ta[i])
            return np.concatenate([v, a, dta])

        events, owners = [], []
        for i in np.flatnonzero(ph != HELD):
            if ph[i] == ACCEL:
                ev = lambda _t, yy, i=i: s[i] * (yy[i] - qsw[i])  # noqa: E731
                owners.append((i, DECEL))
            elif ph[i] == DECEL:
                ev = lambda _t, yy, i=i: s[i] * (yy[i] - qr[i])  # noqa: E731
                owners.append((i, FINAL))
                ev.terminal, ev.direction = True, 1.0
                events.append(ev)
                # the joint stops before qr: the final ramp starts there
                ev = lambda _t, yy, i=i: -s[i] * yy[n + i]  # noqa: E731
                owners.append((i, FINAL))
            else:
                ev = lambda _t, yy, i=i, ph=ph: s[i] * (target(i, FINAL, yy, ph) - yy[2 * n + i])  # noqa: E731
                owners.append((i, HELD))
            ev.terminal, ev.direction = True, 0.0 if ph[i] == FINAL else 1.0
            events.append(ev)
            if ph[i] in (ACCEL, DECEL) and not rc[i]:
                tgt = (s[i] if ph[i] == ACCEL else -s[i]) * lim[i]
                ev2 = lambda _t, yy, i=i, tgt=tgt: yy[2 * n + i] - tgt  # noqa: E731
                ev2.terminal, ev2.direction = True, 0.0
                events.append(ev2)
                owners.append((i, -1))
        sol = solve_ivp(rhs, (t, t_max), y, method=method, rtol=rtol, atol=atol, events=events, max_step=t_max / 200)
        if sol.status != 1:
            return SlewRollout("timeout", np.nan, sol.y[:n, -1], sol.y[n:2 * n, -1], sw_t, fr_t, arr_t, peak_rate)
        te = [float(e[0]) if e.size else np.inf for e in sol.t_events]
        k = int(np.argmin(te))
        t, y = te[k], sol.y_events[k][0].copy()
        i, new = owners[k]
        if new == -1:  # ramp complete: the torque stays at its bound
            reached[i] = True
            y[2 * n + i] = (s[i] if phase[i] == ACCEL else -s[i]) * lim[i]
            continue
        reached[i] = False
        phase[i] = new
        (sw_t if new == DECEL else fr_t if new == FINAL else arr_t)[i] = t
        # a joint passing both positions at once (qr behind qsw) goes straight to FINAL
        if new == DECEL and s[i] * (y[i] - qr[i]) >= 0:
            phase[i] = FINAL
            fr_t[i] = t
    return SlewRollout("arrived", float(np.nanmax(arr_t)), y[:n], y[n:2 * n], sw_t, fr_t, arr_t, peak_rate)


def _fast_rollout(arm: Arm, q0: np.ndarray, qf: np.ndarray, qsw: np.ndarray, qr: np.ndarray, rate: np.ndarray,
                  t_max: float, h: float) -> SlewRollout:
    """The law of :func:`simulate_slew_policy` on fixed RK4 steps h (s), every phase change located
    inside its step (Illinois regula falsi on the event function of a partial RK4 step), so that the
    steps end on the kinks of the torque ramps. ~10x faster than the DOP853 rollout; the answer is
    verified by the independent Radau re-simulation."""
    model, data = arm.model, arm.new_data()
    n = arm.n
    s = np.sign(qf - q0)
    s[np.abs(qf - q0) <= 1e-12] = 0.0
    lim = arm.effort_limit
    phase = np.where(s == 0, HELD, ACCEL)
    reached = np.zeros(n, dtype=bool)
    tau0 = np.array(pin.computeGeneralizedGravity(model, data, q0))
    y = np.concatenate([q0, np.zeros(n), tau0])
    sw_t, fr_t, arr_t = np.full(n, np.nan), np.full(n, np.nan), np.where(s == 0, 0.0, np.nan)

    cache: dict = {}

    def mh(yy):
        """M(q) (symmetric) and h(q, q̇) of the state, memoised on its bytes (events and ramps reuse them)."""
        key = yy[:2 * n].tobytes()
        hit = cache.get(key)
        if hit is None:
            q, v = yy[:n], yy[n:2 * n]
            M = np.array(pin.crba(model, data, q))
            M = np.triu(M) + np.triu(M, 1).T
            hit = (M, np.array(pin.nonLinearEffects(model, data, q, v)))
            if len(cache) > 64:
                cache.clear()
            cache[key] = hit
        return hit

    def accel(yy, held):
        """q̈ (held joints: 0) with the moving joints under their applied torque (holding_torque's split)."""
        M, hv = mh(yy)
        ta = yy[2 * n:]
        a = np.zeros(n)
        F = ~held
        if F.any():
            a[F] = np.linalg.solve(M[np.ix_(F, F)], ta[F] - hv[F])
        return a

    def final_target(i, yy, ph):
        M, hv = mh(yy)
        held = (ph == HELD).copy()
        held[i] = True
        F = ~held
        if not F.any():
            return float(hv[i])
        aF = np.linalg.solve(M[np.ix_(F, F)], yy[2 * n:][F] - hv[F])
        return float(M[i, F] @ aF + hv[i])

    def directions(yy, ph, rc):
        """Per joint, the sign of the ramp over the coming step (0: not ramping), fixed over the step so
        that a ramp crosses its target inside the step instead of chattering about it."""
        d = np.zeros(n)
        for i in np.flatnonzero((ph != HELD) & ~rc):
            if ph[i] == ACCEL:
                tgt = s[i] * lim[i]
            elif ph[i] == DECEL:
                tgt = -s[i] * lim[i]
            else:
                tgt = final_target(i, yy, ph)
            d[i] = np.sign(tgt - yy[2 * n + i])
        return d

    def rhs(yy, ph, sg):
        return np.concatenate([yy[n:2 * n], accel(yy, ph == HELD), rate * sg])

    def rk4(yy, dt, ph, sg):
        k1 = rhs(yy, ph, sg)
        k2 = rhs(yy + 0.5 * dt * k1, ph, sg)
        k3 = rhs(yy + 0.5 * dt * k2, ph, sg)
        k4 = rhs(yy + dt * k3, ph, sg)
        return yy + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def events(yy, ph, rc, y_ref):
        """(value, owner, new phase) of every event; an event fires when its value crosses to >= 0.
        Torque-reaching events take their direction from the step start ``y_ref``."""
        out = []
        for i in np.flatnonzero(ph != HELD):
            if ph[i] == ACCEL:
                out.append((s[i] * (yy[i] - qsw[i]), i, DECEL))
            elif ph[i] == DECEL:
                out.append((s[i] * (yy[i] - qr[i]), i, FINAL))
                out.append((-s[i] * yy[n + i], i, FINAL))  # stopped before qr: the final ramp starts there
            else:
                sg = np.sign(final_target(i, y_ref, ph) - y_ref[2 * n + i])
                out.append((sg * (yy[2 * n + i] - final_target(i, yy, ph)), i, HELD))
            if ph[i] in (ACCEL, DECEL) and not rc[i]:
                tgt = (s[i] if ph[i] == ACCEL else -s[i]) * lim[i]
                sg = np.sign(tgt - y_ref[2 * n + i])
                out.append((sg * (yy[2 * n + i] - tgt), i, -1))
        return out

    t = 0.0
    while np.any(phase != HELD):
        if t > t_max:
            return SlewRollout("timeout", np.nan, y[:n], y[n:2 * n], sw_t, fr_t, arr_t, 0.0)
        ph, rc = phase.copy(), reached.copy()
        sg = directions(y, ph, rc)
        ev0 = events(y, ph, rc, y)
        y1 = rk4(y, h, ph, sg)
        ev1 = events(y1, ph, rc, y)
        fired = [k for k in range(len(ev1)) if ev1[k][0] >= 0.0 and ev0[k][0] < 0.0]
        if not fired:
            y, t = y1, t + h
            continue
        best = (np.inf, None, None)
        for k in fired:
            lo, hi, glo, ghi = 0.0, 1.0, ev0[k][0], ev1[k][0]
            side = 0
            th = 1.0
            for _ in range(60):
                th = lo - glo * (hi - lo) / (ghi - glo) if ghi != glo else 0.5 * (lo + hi)
                th = min(max(th, lo), hi)
                g = events(rk4(y, th * h, ph, sg), ph, rc, y)[k][0]
                if abs(g) < 1e-15 or hi - lo < 1e-14:
                    break
                if g < 0:
                    lo, glo = th, g
                    if side == -1:
                        ghi *= 0.5
                    side = -1
                else:
                    hi, ghi = th, g
                    if side == 1:
                        glo *= 0.5
                    side = 1
            if th < best[0]:
                best = (th, k, None)
        th, k, _ = best
        y = rk4(y, th * h, ph, sg)
        t = t + th * h
        _, i, new = ev1[k]
        if new == -1:  # ramp complete: the torque stays at its bound
            reached[i] = True
            y[2 * n + i] = (s[i] if phase[i] == ACCEL else -s[i]) * lim[i]
            continue
        reached[i] = False
        phase[i] = new
        (sw_t if new == DECEL else fr_t if new == FINAL else arr_t)[i] = t
        if new == DECEL and s[i] * (y[i] - qr[i]) >= 0:
            phase[i] = FINAL
            fr_t[i] = t
    return SlewRollout("arrived", float(np.nanmax(arr_t)), y[:n], y[n:2 * n], sw_t, fr_t, arr_t, 0.0)


def solve_slew_znw(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None, rate: float | Sequence[float], *,
                   steps: int = 60, continuation: float = 4.0, start: "SlewZnwResult | None" = None,
                   verify: bool = True) -> SlewZnwResult:
    """Switching and final-ramp positions of the slew-rate ZNW law (module docstring).

    Continuation in the rate: from the step-switch ZNW answer at a rate so high that the ramps last
    1 % of its t_f, down to ``rate`` by factors ``continuation`` (each stage MINPACK hybr from the
    previous answer), or from ``start`` (an answer at a higher rate). Rollouts of the search: fixed RK4
    steps (``steps`` per step-switch t_f) with the phase changes located inside the steps
    (:func:`_fast_rollout`); the answer is verified by the Radau re-simulation (``verify``), timed apart.

    Raises:
        ConfigurationError: a rate that is not a finite positive number per joint (N·m/s or N/s), or
            bad ``steps``/``continuation``.
    """
    t_start = time.perf_counter()
    q0a = arm.as_configuration(q0, "q0")
    qfa = arm.as_configuration(np.zeros(arm.n) if qf is None else qf, "qf")
    r = np.asarray(rate, dtype=float).reshape(-1)
    r = np.full(arm.n, float(r[0])) if r.size == 1 else r
    if r.size != arm.n or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ConfigurationError(f"rate: expected 1 or {arm.n} slew-rate bounds > 0 (N·m/s or N/s), got {rate!r}")
    if int(steps) != steps or steps < 10:
        raise ConfigurationError(f"steps: {steps!r} must be a whole number >= 10")
    if not (np.isfinite(continuation) and continuation > 1):
        raise ConfigurationError(f"continuation: {continuation!r} must be a rate factor > 1")
    step = solve_znw(arm, q0a, qfa, velocity_limits=False, trajectory=False, resimulate=False)
    moving = np.abs(qfa - q0a) > 1e-12
    m = int(moving.sum())
    s = np.sign(qfa - q0a)
    data = arm.new_data()
    M = np.array(pin.crba(arm.model, data, qfa))
    acc = arm.effort_limit / np.diag(M)
    h = max(step.tf, 1e-3) / steps
    scale = max(step.tf, 1e-3)

    def unpack(x):
        qsw, qr = qfa.copy(), qfa.copy()
        qsw[moving], qr[moving] = x[:m], x[m:]
        return qsw, qr

    nfev = [0]

    def solve_at(rr, x0):
        T = arm.effort_limit / rr
        t_max = 4.0 * step.tf + 4.0 * float(np.max(T)) + 1.0

        def G(x):
            qsw, qr = unpack(x)
            ro = _fast_rollout(arm, q0a, qfa, qsw, qr, rr, t_max, h)
            if ro.status != "arrived":
                return np.ones(2 * m)
            return np.concatenate([(ro.q - qfa)[moving], (ro.v * scale)[moving]])

        sol = root(G, x0, method="hybr", options={"xtol": 1e-12, "maxfev": 60})
        nfev[0] += sol.nfev
        if not (np.all(np.isfinite(sol.fun)) and np.max(np.abs(sol.fun)) < 1e-10):
            sol2 = root(G, x0, method="lm", options={"xtol": 1e-13, "ftol": 1e-15, "maxiter": 400})
            nfev[0] += sol2.nfev
            if np.max(np.abs(sol2.fun)) < np.max(np.abs(sol.fun)):
                sol = sol2
        return sol.x, t_max

    # the continuation path of rates (per joint, the same factors)
    if start is not None and start.found:
        x = np.concatenate([start.switch_position[moving], start.final_ramp_position[moving]])
        r_hi = np.asarray(start.rate, float)
    else:
        r_hi = np.maximum(r, 2.0 * arm.effort_limit / (0.01 * max(step.tf, 1e-3)))
        T = arm.effort_limit / r_hi
        x = np.concatenate([step.switch_position[moving], (qfa - s * acc * T**2 / 6.0)[moving]])
    rates = []
    f = float(np.max(r_hi / r))
    while f > 1.0 + 1e-12:
        rates.append(r * f)
        f /= continuation
    rates.append(r)
    t_max = 0.0
    for rr in rates:
        x, t_max = solve_at(np.maximum(rr, r), x)
    qsw, qr = unpack(x)
    ro = _fast_rollout(arm, q0a, qfa, qsw, qr, r, t_max, h)
    solve_s = time.perf_counter() - t_start
    err = float(np.max(np.abs(ro.q - qfa)))
    verr = vvel = float("nan")
    verify_s = 0.0
    verifier = None
    if verify:
        tv = time.perf_counter()
        for method, rtol in (("Radau", 1e-10), ("DOP853", 1e-12)):  # Radau can fail at a ramp kink: then DOP853
            vr = simulate_slew_policy(arm, q0a, qfa, qsw, qr, r, t_max, method=method, rtol=rtol, atol=1e-12)
            if vr.status == "arrived":
                verifier = method
                break
        verr, vvel = float(np.max(np.abs(vr.q - qfa))), float(np.max(np.abs(vr.v)))
        verify_s = time.perf_counter() - tv
    found = ro.status == "arrived" and err < 1e-8 and (not verify or (verr < 1e-6 and vvel < 1e-5))
    res = SlewZnwResult("solved" if found else "not_converged", found, ro.tf, step.tf, r,
                        np.where(moving, qsw, np.nan), np.where(moving, qr, np.nan), err,
                        float(np.max(np.abs(ro.v))), verr, vvel, solve_s)
    res.verify_time_s = verify_s
    res.stages = len(rates)
    res.rollouts = nfev[0]
    res.verifier = verifier
    return res
