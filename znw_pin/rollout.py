"""ZNW rollouts: bang-bang torques with one switch per joint at a switching *position*.

Joint i moves from q0_i toward qf_i (direction s_i = sign(qf_i − q0_i)):

* ``ACCEL``: τ_i = +s_i·τmax_i until s_i·(q_i − qsw_i) ≥ 0 (it passes its switching position);
* ``DECEL``: τ_i = −s_i·τmax_i until it reaches its target (s_i·(q_i − qf_i) ≥ 0) or comes to rest
  short of it (s_i·q̇_i ≤ 0);
* ``HELD``: the holding torque keeps q̈_i = 0 (see :mod:`znw_pin.holding`). A joint with q0_i = qf_i is
  held from t = 0.
* ``CRUISE`` (only with a velocity limit ``policy.velocity_limit``): an accelerating joint that
  reaches s_i·q̇_i = vmax_i cruises there, with the torque that keeps q̈_i = 0 (as held, but
  moving), until it passes its switching position; that torque is checked against the bound and
  reported (``peak_cruise_ratio``), never clipped.

This event-located scipy rollout is the *independent verifier* of the fast engine
(:mod:`znw_pin.fast_rollout`): different integrator (adaptive DOP853), different dynamics code
(``pin.aba`` vs generated C), and the exact law (a joint stops at its target).

Forward dynamics by ``pin.aba``; events are located by the integrator's root finder on its dense
output, not to the nearest step. Each joint's *arrival residual* (rad or m) measures how far from
its target it would come to rest: ``+q̇²/(2|q̈|)`` beyond the target when it crosses it with speed,
``−distance`` when it stops short. A ZNW solution has every residual ≈ 0.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from .arm import Arm
from .holding import holding_torque

__all__ = ["Mode", "Segment", "Rollout", "ZnwPolicy", "rollout", "policy_torque"]

HOLD_TOL = 1e-12  # rad or m: |qf - q0| below this -> joint held from t = 0


class Mode(enum.IntEnum):
    """Control phase of one joint."""

    ACCEL = 0
    DECEL = 1
    HELD = 2
    CRUISE = 3


@dataclass(frozen=True)
class ZnwPolicy:
    """The ZNW control law: targets, directions and switching positions (rad or m)."""

    q0: np.ndarray
    qf: np.ndarray
    switch_position: np.ndarray
    effort_limit: np.ndarray
    velocity_limit: np.ndarray | None = None  # rad/s or m/s per joint (inf: none); None: no limits

    @property
    def direction(self) -> np.ndarray:
        d = np.sign(self.qf - self.q0)
        d[np.abs(self.qf - self.q0) <= HOLD_TOL] = 0.0
        return d


@dataclass
class Segment:
    """A time interval with constant joint modes; ``sol`` is the integrator's dense output."""

    t0: float
    t1: float
    modes: tuple[Mode, ...]
    sol: object | None = None


@dataclass
class Rollout:
    """Outcome of one simulated ZNW motion.

    Times in s; positions rad or m; residuals rad or m (see module docstring).
    """

    status: str  # "arrived" | "timeout" | "integration_failed"
    switch_time: np.ndarray
    arrival_time: np.ndarray
    arrival_kind: list[str]  # per joint: "start" (held from t=0), "target", "stopped", "stalled", "" (never)
    residual: np.ndarray
    q_arrival: np.ndarray
    v_arrival: np.ndarray
    final_q: np.ndarray
    final_v: np.ndarray
    tf: float
    segments: list[Segment] = field(default_factory=list)
    peak_hold_ratio: float = 0.0
    peak_hold_joint: int = -1
    n_rhs: int = 0
    cruise: list = field(default_factory=list)  # per joint [t_enter, t_leave] or None
    peak_cruise_ratio: float = 0.0
    peak_cruise_joint: int = -1
    peak_hold_time: float = float("nan")
    peak_cruise_time: float = float("nan")


def policy_torque(arm: Arm, data: pin.Data, policy: ZnwPolicy, modes: tuple[Mode, ...], q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Torque (N·m or N) the ZNW law applies in the given modes at state (q, v), holding torques included."""
    s = policy.direction
    tau = np.zeros(arm.n)
    held = np.zeros(arm.n, dtype=bool)
    for i, m in enumerate(modes):
        if m == Mode.ACCEL:
            tau[i] = s[i] * policy.effort_limit[i]
        elif m == Mode.DECEL:
            tau[i] = -s[i] * policy.effort_limit[i]
        else:
            held[i] = True  # HELD or CRUISE: q̈_i = 0
    return holding_torque(arm.model, data, q, v, held, tau)


def rollout(
    arm: Arm,
    policy: ZnwPolicy,
    t_max: float,
    method: str = "DOP853",
    rtol: float = 1e-12,
    atol: float = 1e-12,
    dense: bool = False,
    arrival_tol: float = 0.0,
    max_step: float | None = None,
    v0: np.ndarray | None = None,
) -> Rollout:
    """Simulate the ZNW law from rest at ``policy.q0`` until every joint has arrived (or ``t_max``, s).

    ``arrival_tol`` (rad or m) declares a joint arrived when it comes within that distance of its
    target (the thesis' listings use 1e-4); the default 0 means exactly at the target.
    ``max_step`` (s) bounds the integrator step so that no event is stepped over (an adaptive
    high-order method can take one step across a whole parabolic arc); default ``t_max/1000``.
    ``v0`` (rad/s or m/s) starts the motion from a moving state at ``policy.q0`` (re-planning): a
    joint at or past its switching position decelerates from t = 0, one at its velocity limit cruises.
    """
    n = arm.n
    model = arm.model
    data = model.createData()
    s = policy.direction
    qsw = np.asarray(policy.switch_position, dtype=float)
    qf = policy.qf
    tau_max = policy.effort_limit
    vmax = np.full(n, np.inf) if policy.velocity_limit is None else np.asarray(policy.velocity_limit, dtype=float)
    cruise: list = [None] * n
    peak_cruise = [0.0, -1, float("nan")]

    modes = [Mode.HELD if s[i] == 0 else Mode.ACCEL for i in range(n)]
    # A switching position at (or behind) the start means decelerating from t = 0.
    for i in range(n):
        if modes[i] == Mode.ACCEL and s[i] * (policy.q0[i] - qsw[i]) >= 0:
            modes[i] = Mode.DECEL
    switch_time = np.full(n, np.nan)
    arrival_time = np.full(n, np.nan)
    arrival_kind = ["" for _ in range(n)]
    residual = np.full(n, np.nan)
    q_arr = np.full(n, np.nan)
    v_arr = np.full(n, np.nan)
    for i in range(n):
        if modes[i] == Mode.HELD:
            arrival_time[i] = 0.0
            arrival_kind[i] = "start"
            residual[i] = 0.0
            q_arr[i] = policy.q0[i]
            v_arr[i] = 0.0
        elif modes[i] == Mode.DECEL:
            switch_time[i] = 0.0

    v_start = np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)
    for i in range(n):
        if modes[i] == Mode.ACCEL and np.isfinite(vmax[i]) and s[i] * v_start[i] >= vmax[i]:
            modes[i] = Mode.CRUISE
            cruise[i] = [0.0, float("nan")]
    y = np.concatenate([policy.q0, v_start])
    t = 0.0
    segments: list[Segment] = []
    counter = {"rhs": 0}
    peak_hold = [0.0, -1]
    peak_hold_t = [float("nan")]
    status = "arrived"

    def make_rhs(md: tuple[Mode, ...]):
        held = np.array([m in (Mode.HELD, Mode.CRUISE) for m in md])
        bang = np.zeros(n)
        for i, m in enumerate(md):
            if m == Mode.ACCEL:
                bang[i] = s[i] * tau_max[i]
            elif m == Mode.DECEL:
                bang[i] = -s[i] * tau_max[i]

        hold = _Holding(model, data, held, bang)

        def rhs(_t: float, yy: np.ndarray) -> np.ndarray:
            counter["rhs"] += 1
            q = yy[:n]
            v = yy[n:]
            tau = hold(q, v)
            a = pin.aba(model, data, q, v, tau)
            if hold.any:
                a = np.array(a)
                a[held] = 0.0  # exact by construction; remove round-off drift
            return np.concatenate([v, a])

        return rhs, held, bang, hold

    while any(m != Mode.HELD for m in modes):
        md = tuple(modes)
        rhs, held, bang, hold = make_rhs(md)
        events = []
        owners: list[tuple[int, str]] = []
        for i, m in enumerate(md):
            if m in (Mode.ACCEL, Mode.CRUISE):
                def ev_sw(_t, yy, i=i):
                    return s[i] * (yy[i] - qsw[i])
                ev_sw.terminal, ev_sw.direction = True, 1.0
                events.append(ev_sw)
                owners.append((i, "switch"))
                if m == Mode.ACCEL and np.isfinite(vmax[i]):
                    def ev_cr(_t, yy, i=i):
                        return s[i] * yy[n + i] - vmax[i]
                    ev_cr.terminal, ev_cr.direction = True, 1.0
                    events.append(ev_cr)
                    owners.append((i, "cruise"))
                # No stall event: coupling may push a joint backwards for a while before it goes on.
            elif m == Mode.DECEL:
                def ev_arr(_t, yy, i=i):
                    return s[i] * (yy[i] - qf[i]) + arrival_tol
                ev_arr.terminal, ev_arr.direction = True, 1.0
                events.append(ev_arr)
                owners.append((i, "target"))

                def ev_stop(_t, yy, i=i):
                    return s[i] * yy[n + i]
                ev_stop.terminal, ev_stop.direction = True, -1.0
                events.append(ev_stop)
                owners.append((i, "stopped"))
        # A joint entering DECEL already at rest (or moving backwards) stops at once.
        immediate = [i for i, m in enumerate(md) if m == Mode.DECEL and s[i] * y[n + i] <= 0.0 and (t > 0.0 or v0 is not None)]
        if immediate:
            for i in immediate:
                _mark_arrival(i, "stopped", t, y, n, s, qf, modes, arrival_time, arrival_kind, residual, q_arr, v_arr, None)
            continue
        try:
            sol = solve_ivp(
                rhs, (t, t_max), y, method=method, rtol=rtol, atol=atol, events=events, dense_output=dense,
                max_step=max_step if max_step is not None else t_max / 1000.0,
            )
        except Exception:  # noqa: BLE001 - integrator failure is reported, not raised
            status = "integration_failed"
            break
        # Held-joint torque bound check at the accepted steps.
        if held.any():
            is_cruise = np.array([m == Mode.CRUISE for m in md])
            for k in range(sol.t.size):
                q = sol.y[:n, k]
                v = sol.y[n:, k]
                tau = hold(q, v)
                ratio = np.abs(tau) / tau_max
                for j in np.flatnonzero(held):
                    tgt = peak_cruise if is_cruise[j] else peak_hold
                    if ratio[j] > tgt[0]:
                        tgt[0], tgt[1] = float(ratio[j]), int(j)
                        if tgt is peak_cruise:
                            tgt[2] = float(sol.t[k])
                        else:
                            peak_hold_t[0] = float(sol.t[k])
        segments.append(Segment(t, float(sol.t[-1]), md, sol.sol if dense else None))
        if sol.status == -1:
            status = "integration_failed"
            break
        if sol.status == 0:  # reached t_max without all joints arriving
            t = float(sol.t[-1])
            y = sol.y[:, -1].copy()
            status = "timeout"
            break
        # Earliest terminal event(s).
        t_ev = min(float(te[0]) for te in sol.t_events if te.size)
        y = sol.y[:, -1].copy()
        t = t_ev
        fired = [k for k, te in enumerate(sol.t_events) if te.size and abs(float(te[0]) - t_ev) <= 1e-14 * max(1.0, t_ev)]
        for k in fired:
            i, kind = owners[k]
            if kind == "switch":
                if modes[i] == Mode.CRUISE and cruise[i] is not None:
                    cruise[i][1] = t
                modes[i] = Mode.DECEL
                switch_time[i] = t
            elif kind == "cruise":
                modes[i] = Mode.CRUISE
                cruise[i] = [t, float("nan")]
                y[n + i] = s[i] * vmax[i]
            else:
                a_dec = None
                if kind == "target":
                    a_dec = rhs(t, y)[n + i]  # deceleration of the segment's (DECEL) modes at arrival
                _mark_arrival(i, kind, t, y, n, s, qf, modes, arrival_time, arrival_kind, residual, q_arr, v_arr, a_dec)
                if kind in ("stopped", "stalled"):
                    y[n + i] = 0.0  # at rest by the event definition; remove the event-location round-off

    tf = float(np.nanmax(arrival_time)) if np.all(np.isfinite(arrival_time)) else float("nan")
    if status == "arrived" and not np.isfinite(tf):
        status = "timeout"
    return Rollout(
        status=status,
        switch_time=switch_time,
        arrival_time=arrival_time,
        arrival_kind=arrival_kind,
        residual=residual,
        q_arrival=q_arr,
        v_arrival=v_arr,
        final_q=y[:n].copy(),
        final_v=y[n:].copy(),
        tf=tf,
        segments=segments,
        peak_hold_ratio=peak_hold[0],
        peak_hold_joint=peak_hold[1],
        n_rhs=counter["rhs"],
        cruise=cruise,
        peak_cruise_ratio=peak_cruise[0],
        peak_cruise_joint=peak_cruise[1],
        peak_hold_time=peak_hold_t[0],
        peak_cruise_time=peak_cruise[2],
    )


class _Holding:
    """:func:`znw_pin.holding.holding_torque` for one fixed held/moving split, with the index sets
    precomputed (the verifier's right-hand side calls it at every stage)."""

    def __init__(self, model: pin.Model, data: pin.Data, held: np.ndarray, bang: np.ndarray) -> None:
        self.model, self.data = model, data
        self.held = np.asarray(held, bool)
        self.bang = np.asarray(bang, float)
        self.any = bool(self.held.any())
        self.all = bool(self.held.all())
        F = np.flatnonzero(~self.held)
        H = np.flatnonzero(self.held)
        self.F, self.H = F, H
        self.FF = np.ix_(F, F)
        self.HF = np.ix_(H, F)
        n = self.held.size
        self.upper = np.triu(np.ones((n, n), bool))

    def __call__(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        if not self.any:
            return self.bang
        h = pin.nonLinearEffects(self.model, self.data, q, v)
        out = self.bang.copy()
        if self.all:
            out[:] = h
            return out
        M = pin.crba(self.model, self.data, q)
        M = np.where(self.upper, M, M.T)
        F = self.F
        rhs = out[F] - h[F]
        if F.size == 1:
            qdd_F = rhs / M[F[0], F[0]]
        else:
            qdd_F = np.linalg.solve(M[self.FF], rhs)
        out[self.H] = M[self.HF] @ qdd_F + h[self.H]
        return out


def _mark_arrival(i, kind, t, y, n, s, qf, modes, arrival_time, arrival_kind, residual, q_arr, v_arr, a_dec):
    modes[i] = Mode.HELD
    arrival_time[i] = t
    q = y[i]
    v = y[n + i]
    q_arr[i] = q
    v_arr[i] = v
    if kind == "target":
        arrival_kind[i] = "target"
        decel = abs(a_dec) if a_dec is not None and abs(a_dec) > 1e-300 else 1e-300
        residual[i] = s[i] * v * abs(v) / (2.0 * decel) + s[i] * (q - qf[i])
    else:
        arrival_kind[i] = "stalled" if kind == "stall" else "stopped"
        residual[i] = s[i] * (q - qf[i])  # negative: short of the target
