"""The ZNW law run by a sampled controller (zero-order hold) on the measured state.

Per joint i (s_i = sign(qf_i − q_i) when the plan is set): ``ACCEL`` τ_i = +s_i·τmax_i until the
joint passes its switching position, ``DECEL`` τ_i = −s_i·τmax_i until it comes to rest
(s_i·q̇_i ≤ 0), then ``HELD``: the holding torque of :func:`znw_pin.holding_torque` (q̈_i = 0 on the
controller's model). A joint at its target when the plan is set is held.

Held joints get the holding torque at the predicted mid-sample state (the ZOH mean of the
continuous holding torque, given the other joints' torques of that sample).

**Sub-sample switching** (so that a 1 kHz ZOH reproduces the continuous law): a transition that the
model predicts inside the coming sample (switch crossing from q + q̇·t + ½q̈·t², or the stop
t = q̇/|q̈|) is applied as the sample's *impulse-matched* torque f·τ_before + (1 − f)·τ_after,
f = (predicted instant)/dt; the mode changes from the next sample on. Without it the switch and the
stop are up to one sample late and the landing misses by ~|q̇|·dt (1e-3 rad on the 2R arm).

**Terminal guidance** (``guidance=True``, the re-planning controller; off for the thesis scheme):
the last moving joint i, decelerating, with remaining distance d_i = s_i·(qf_i − q_i) > 0 and speed w_i = s_i·q̇_i > 0
needs the constant deceleration a_req = w_i²/(2·d_i) to stop *at* its target; where the full bang
torque would decelerate harder (predicted on the model with the applied torque scaled by the
authority ``authority`` ρ, see :mod:`~znw_pin.closed_loop.estimation`), the decelerating torque is
reduced to give a_req (one linear correction through (M⁻¹)_ii·ρ_i). Where a_req exceeds the bang
deceleration nothing can be done (the torque stays at its bound): the re-planner therefore plans the
deceleration with a small authority margin. With ``guide_latest`` the guidance also acts once every
moving joint decelerates (none accelerates any more), on the one that stops last. ``decel_fraction`` reports a_req/a_full per joint (1:
not guided).

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, times s.
"""

from __future__ import annotations

import enum

import numpy as np
import pinocchio as pin

from ..arm import Arm
from ..holding import holding_torque
from ..mass_matrix import mass_matrix

__all__ = ["LawMode", "SampledZnwLaw"]


class LawMode(enum.IntEnum):
    """Phase of one joint of the sampled ZNW law."""

    ACCEL = 0
    DECEL = 1
    HELD = 2


#: The modes as plain ints (an enum attribute lookup per use costs more than the law's arithmetic).
_ACCEL, _DECEL, _HELD = int(LawMode.ACCEL), int(LawMode.DECEL), int(LawMode.HELD)


def _crossing_time(d: float, w: float, b: float) -> float:
    """Smallest t > 0 with w·t + ½·b·t² = d (d > 0), inf if none."""
    if abs(b) < 1e-12:
        return d / w if w > 0 else np.inf
    disc = w * w + 2.0 * b * d
    if disc < 0:
        return np.inf
    r = np.sqrt(disc)
    roots = [x for x in ((-w + r) / b, (-w - r) / b) if x > 0]
    return min(roots) if roots else np.inf


class SampledZnwLaw:
    """The ZNW law of one plan, evaluated once per sample on the measured state.

    Args:
        arm: The controller's model of the arm.
        dt: Sample period, s.
        hold_gain: Per joint factor on the holding torque of held joints (1: the model's).
    """

    def __init__(self, arm: Arm, dt: float, *, guidance: bool = False, guide_latest: bool = False) -> None:
        self.arm = arm
        self.guidance = bool(guidance)
        self.guide_latest = bool(guide_latest)
        self.dt = float(dt)
        self.data = arm.new_data()
        n = arm.n
        self.modes = np.full(n, _HELD)
        self.direction = np.zeros(n)
        self.qf = np.zeros(n)
        self.switch_position = np.full(n, np.nan)
        self.hold_scale = np.ones(n)
        self.authority = np.ones(n)
        #: Model-equivalent torque offset of the plant (N·m or N; e.g. its gravity error): the law predicts
        #: with the model torque authority·τ + bias and holds with (holding torque − bias)·hold_scale.
        self.bias = np.zeros(n)
        self.decel_fraction = np.ones(n)
        self.transitions: list[tuple[float, int, str]] = []
        self.all_held_time = np.nan

    def set_plan(self, q: np.ndarray, qf: np.ndarray, switch_position: np.ndarray, held: np.ndarray | None = None) -> None:
        """(Re)start the law at measured position ``q`` toward ``qf`` with these switching positions;
        ``held`` joints (default: those at their target) are held."""
        self.qf = np.asarray(qf, dtype=float).copy()
        dq = self.qf - q
        s = np.sign(dq)
        hold = (np.abs(dq) <= 1e-12) if held is None else np.asarray(held, dtype=bool)
        s[hold] = 0.0
        self.direction = s
        self.switch_position = np.asarray(switch_position, dtype=float).copy()
        for i in range(q.size):
            if s[i] == 0:
                self.modes[i] = _HELD
            elif np.isfinite(self.switch_position[i]) and s[i] * (self.switch_position[i] - q[i]) > 0:
                self.modes[i] = _ACCEL
            else:
                self.modes[i] = _DECEL
        self.all_held_time = np.nan if np.any(self.modes != _HELD) else self.all_held_time

    def update_switches(self, switch_position: np.ndarray) -> None:
        """New switching positions for the joints still accelerating (finite entries only)."""
        for i in np.flatnonzero(self.modes == _ACCEL):
            if np.isfinite(switch_position[i]):
                self.switch_position[i] = switch_position[i]

    def _torque(self, q: np.ndarray, v: np.ndarray, modes: np.ndarray) -> np.ndarray:
        tau = np.zeros(self.arm.n)
        lim = self.arm.effort_limit
        tau[modes == _ACCEL] = (self.direction * lim)[modes == _ACCEL]
        tau[modes == _DECEL] = (-self.direction * lim)[modes == _DECEL]
        held = modes == _HELD
        if held.any():
            full = holding_torque(self.arm.model, self.data, q, v, held, self.authority * tau + self.bias)
            tau[held] = (full[held] - self.bias[held]) * self.hold_scale[held]
        return tau

    def _guide(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Terminal guidance of the decelerating joints (module docstring); returns (τ, predicted q̈)."""
        s = self.direction
        dec = np.flatnonzero(self.modes == _DECEL)
        if dec.size == 0 or np.any(self.modes == _ACCEL):
            # while others still switch, the coupling changes the bang deceleration ahead and a
            # constant-deceleration cut made now can make the joint overshoot later
            return tau, a
        if dec.size > 1:
            if not self.guide_latest:
                return tau, a
            # every moving joint decelerates: only the one that stops last (the longest w/|q̈|)
            w_all = s[dec] * v[dec]
            b_all = np.maximum(-s[dec] * a[dec], 1e-12)
            dec = dec[[int(np.argmax(w_all / b_all))]]
        d = s * (self.qf - q)
        w = s * v
        minv_diag = None
        changed = False
        for i in dec:
            a_full = -s[i] * a[i]
            if d[i] <= 0 or w[i] <= 0 or a_full <= 0:
                continue
            a_req = w[i] * w[i] / (2.0 * d[i])
            if a_req >= a_full:
                continue
            if minv_diag is None:
                M = mass_matrix(self.arm.model, self.data, q)
                minv_diag = np.diag(np.linalg.inv(M))
            # q̈_i changes by (M⁻¹)_ii·ρ_i per unit of τ_i: bring the deceleration down to a_req
            dtau = s[i] * (a_full - a_req) / (minv_diag[i] * self.authority[i])
            lim = self.arm.effort_limit[i]
            tau[i] = float(np.clip(tau[i] + dtau, -lim, lim))
            self.decel_fraction[i] = a_req / a_full
            changed = True
        if changed:
            a = np.array(pin.aba(self.arm.model, self.data, q, v, self.authority * tau + self.bias))
        return tau, a

    def command(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The torque to hold over the coming sample, N·m or N (modes advance as a side effect)."""
        s = self.direction
        for i in range(q.size):  # transitions already passed (late by less than a sample)
            if self.modes[i] == _ACCEL and s[i] * (q[i] - self.switch_position[i]) >= 0:
                self.modes[i] = _DECEL
                self.transitions.append((t, i, "switch"))
            if self.modes[i] == _DECEL and s[i] * v[i] <= 0:
                self.modes[i] = _HELD
                self.transitions.append((t, i, "stop"))
        tau = self._torque(q, v, self.modes)
        if np.all(self.modes == _HELD):
            if not np.isfinite(self.all_held_time):
                self.all_held_time = t
            return tau
        a = np.array(pin.aba(self.arm.model, self.data, q, v, self.authority * tau + self.bias))
        self.decel_fraction[:] = 1.0
        if self.guidance:
            tau, a = self._guide(q, v, tau, a)
        after = self.modes.copy()
        frac = np.ones(q.size)
        for i in range(q.size):
            w, b = s[i] * v[i], s[i] * a[i]
            if self.modes[i] == _ACCEL:
                tc = _crossing_time(s[i] * (self.switch_position[i] - q[i]), w, b)
                if tc < self.dt:
                    after[i], frac[i] = _DECEL, tc / self.dt
            elif self.modes[i] == _DECEL and b < 0:
                ts = w / (-b)
                if ts < self.dt:
                    after[i], frac[i] = _HELD, ts / self.dt
        changed = after != self.modes
        if changed.any():
            tau_after = self._torque(q, v, after)
            tau = np.where(changed, frac * tau + (1.0 - frac) * tau_after, tau)
        held = self.modes == _HELD
        if held.any():  # held joints: the holding torque at the predicted mid-sample state (ZOH mean)
            a = np.array(pin.aba(self.arm.model, self.data, q, v, self.authority * tau + self.bias))
            h = 0.5 * self.dt
            qm, vm = q + h * v + 0.5 * h * h * a, v + h * a
            full = holding_torque(self.arm.model, self.data, qm, vm, held, self.authority * tau + self.bias)
            tau[held] = (full[held] - self.bias[held]) * self.hold_scale[held]
        if changed.any():
            for i in np.flatnonzero(changed):
                self.transitions.append((t + frac[i] * self.dt, int(i), "switch" if after[i] == _DECEL else "stop"))
            self.modes = after
            if np.all(self.modes == _HELD):
                self.all_held_time = t + float(np.max(frac[changed])) * self.dt
        return tau
