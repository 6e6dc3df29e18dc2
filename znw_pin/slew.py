"""ZNW with slew-rate-limited actuators: a switch is a ramp |τ̇_i| ≤ R_i, not a step.

The law of moving joint i (s_i = sign(qf_i − q0_i)), applied torque τ_i a state:

* ``ACCEL``: τ_i ramps (rate R_i) from its rest value (the holding torque at q0) to +s_i·τmax_i;
* ``DECEL``: from the switching position qsw_i on, τ_i ramps to −s_i·τmax_i;
* ``FINAL``: from the final-ramp position qr_i on, τ_i ramps toward the holding torque (which keeps
  q̈_i = 0 given the others' torques), reached at rest at the target;
* ``HELD``: the holding torque (joints with q0_i = qf_i are held from the start; their holding torque
  is not rate limited, its peak rate is reported).

Unknowns per moving joint: qsw_i and qr_i; equations: q_i − qf_i = 0 and q̇_i = 0 when τ_i reaches the
holding torque. Solved by MINPACK (``scipy.optimize.root``, hybr) on an event-located DOP853 rollout
(``pin.aba``), from the step-switch ZNW answer; verified by re-simulating with Radau (independent
integrator). With R → ∞ it tends to the step-switch ZNW.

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

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        f = lambda a: [None if not np.isfinite(x) else float(x) for x in np.atleast_1d(a)]  # noqa: E731
        return {"status": self.status, "found": self.found, "tf": self.tf, "tf_step": self.tf_step,
                "tf_increase_percent": 100 * (self.tf / self.tf_step - 1), "rate": f(self.rate),
                "switch_position": f(self.switch_position), "final_ramp_position": f(self.final_ramp_position),
                "terminal_error": self.terminal_error, "verify_error": self.verify_error,
                "verify_velocity": self.verify_velocity, "solve_time_s": self.solve_time_s}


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


def solve_slew_znw(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None, rate: float | Sequence[float]) -> SlewZnwResult:
    """Switching and final-ramp positions of the slew-rate ZNW law (module docstring).

    Raises:
        ConfigurationError: a rate that is not a finite positive number per joint (N·m/s or N/s).
    """
    t_start = time.perf_counter()
    q0a = arm.as_configuration(q0, "q0")
    qfa = arm.as_configuration(np.zeros(arm.n) if qf is None else qf, "qf")
    r = np.asarray(rate, dtype=float).reshape(-1)
    r = np.full(arm.n, float(r[0])) if r.size == 1 else r
    if r.size != arm.n or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ConfigurationError(f"rate: expected 1 or {arm.n} slew-rate bounds > 0 (N·m/s or N/s), got {rate!r}")
    step = solve_znw(arm, q0a, qfa, velocity_limits=False, trajectory=False)
    moving = np.abs(qfa - q0a) > 1e-12
    s = np.sign(qfa - q0a)
    data = arm.new_data()
    M = np.array(pin.crba(arm.model, data, qfa))
    acc = arm.effort_limit / np.diag(M)
    T = arm.effort_limit / r
    qsw0 = np.where(moving, step.switch_position, qfa)
    qr0 = qfa - s * acc * T**2 / 6.0
    t_max = 4.0 * step.tf + 4.0 * float(np.max(T)) + 1.0
    scale = max(step.tf, 1e-3)

    def unpack(x):
        qsw, qr = qfa.copy(), qfa.copy()
        m = int(moving.sum())
        qsw[moving], qr[moving] = x[:m], x[m:]
        return qsw, qr

    def G(x):
        qsw, qr = unpack(x)
        ro = simulate_slew_policy(arm, q0a, qfa, qsw, qr, r, t_max)
        if ro.status != "arrived":
            return np.concatenate([np.full(int(moving.sum()), 1.0), np.full(int(moving.sum()), 1.0)])
        return np.concatenate([(ro.q - qfa)[moving], (ro.v * scale)[moving]])

    x0 = np.concatenate([qsw0[moving], qr0[moving]])
    sol = root(G, x0, method="hybr", options={"xtol": 1e-13})
    qsw, qr = unpack(sol.x)
    ro = simulate_slew_policy(arm, q0a, qfa, qsw, qr, r, t_max)
    vr = simulate_slew_policy(arm, q0a, qfa, qsw, qr, r, t_max, method="Radau", rtol=1e-10, atol=1e-12)
    err = float(np.max(np.abs(ro.q - qfa)))
    verr, vvel = float(np.max(np.abs(vr.q - qfa))), float(np.max(np.abs(vr.v)))
    found = ro.status == "arrived" and err < 1e-8 and verr < 1e-6 and vvel < 1e-5
    return SlewZnwResult("solved" if found else "not_converged", found, ro.tf, step.tf, r,
                         np.where(moving, qsw, np.nan), np.where(moving, qr, np.nan), err,
                         float(np.max(np.abs(ro.v))), verr, vvel, time.perf_counter() - t_start)
