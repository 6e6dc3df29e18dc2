"""The saturated PD law (thesis listing A.11) and its closed loop, one saturation pattern at a time.

Per joint i (listing A.11: ``control(i) = -kp*Q(i) - kd*Qdot(i)``, the thesis' target is qf = 0;
here any qf)::

    u_i   = −kp_i·(q_i − qf_i) − kd_i·q̇_i  [+ g_i(q) with ``gravity_compensation=True``]
    tau_i = clip(u_i, −limit_i, +limit_i)

Saturation makes the closed loop continuous but not smooth, so it is integrated one *saturation
pattern* at a time (mode_i = 0: tau_i = u_i; mode_i = ±1: tau_i = ±limit_i), each a smooth
right-hand side (:class:`PatternDynamics`). The pattern changes where u_i − b·limit_i crosses 0
(b = ±1): :class:`SwitchEvent` is that function, a terminal ``solve_ivp`` event.

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, kp N·m/rad or N/m,
kd N·m·s/rad or N·s/m, times s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..arm import Arm
from ..mass_matrix import mass_matrix

__all__ = ["SaturatedPd", "PatternDynamics", "SwitchEvent", "SwitchKey", "closed_loop_eigenvalues"]

#: An event: (joint i, bound b = ±1, direction d = ±1): u_i − b·limit_i crosses 0 upward (d = +1) or downward.
SwitchKey = tuple[int, int, int]


@dataclass
class SaturatedPd:
    """The saturated PD law on one arm.

    Attributes:
        model: Pinocchio model of the arm.
        data: Pinocchio data (scratch) for it.
        qf: Target, rad or m.
        kp: Proportional gains, N·m/rad or N/m.
        kd: Derivative gains, N·m·s/rad or N·s/m.
        limit: Torque bounds, N·m or N.
        gravity_compensation: Add g(q) to the command before saturation.
        n_rhs: Right-hand-side evaluations so far (all patterns).
    """

    model: Any
    data: Any
    qf: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    limit: np.ndarray
    gravity_compensation: bool
    n_rhs: int = field(default=0)

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.qf.size)

    def command(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The unsaturated PD command u(q, q̇), N·m or N; shape (n,)."""
        u = -self.kp * (q - self.qf) - self.kd * v
        if self.gravity_compensation:
            u = u + np.array(pin.computeGeneralizedGravity(self.model, self.data, q))
        return u

    def commands(self, y: np.ndarray) -> np.ndarray:
        """The command at states y (2n, K), shape (K, n)."""
        n = self.n
        if self.gravity_compensation:
            return np.array([self.command(y[:n, j], y[n:, j]) for j in range(y.shape[1])])
        return (-self.kp[:, None] * (y[:n] - self.qf[:, None]) - self.kd[:, None] * y[n:]).T

    def applied(self, u: np.ndarray, modes: np.ndarray) -> np.ndarray:
        """The applied torque for commands u (K, n) under patterns ``modes`` (K, n)."""
        return np.where(modes != 0, modes * self.limit, u)

    def initial_mode(self, q0: np.ndarray) -> np.ndarray:
        """The saturation pattern at rest at q0: the sign of u where |u| exceeds its bound, else 0."""
        u0 = self.command(q0, np.zeros(self.n))
        return np.where(np.abs(u0) > self.limit, np.sign(u0), 0.0).astype(int)

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Forward dynamics q̈ = aba(q, q̇, tau), rad/s² or m/s²."""
        return np.array(pin.aba(self.model, self.data, q, v, tau))

    def switch_keys(self, mode: np.ndarray) -> list[SwitchKey]:
        """The events a pattern watches: a joint in mode 0 both bounds being entered, a saturated joint its
        bound being left."""
        keys: list[SwitchKey] = []
        for i in range(self.n):
            if mode[i] == 0:
                keys += [(i, 1, 1), (i, -1, -1)]
            else:
                keys.append((i, int(mode[i]), -int(mode[i])))
        return keys

    def switch_value(self, y: np.ndarray, joint: int, bound: int) -> float:
        """u_joint − bound·limit_joint at state y (2n,)."""
        n = self.n
        return float(self.command(y[:n], y[n:])[joint] - bound * self.limit[joint])


class PatternDynamics:
    """Smooth right-hand side ẏ = f(t, y) of one saturation pattern: tau_i = u_i (mode 0) or mode_i·limit_i."""

    def __init__(self, law: SaturatedPd, mode: np.ndarray) -> None:
        self.law = law
        self.saturated = mode != 0
        self.tau_saturated = mode * law.limit

    def __call__(self, _t: float, y: np.ndarray) -> np.ndarray:
        law = self.law
        law.n_rhs += 1
        n = law.n
        q = y[:n]
        v = y[n:]
        u = law.command(q, v)
        tau = np.where(self.saturated, self.tau_saturated, u) if self.saturated.any() else u
        return np.concatenate([v, pin.aba(law.model, law.data, q, v, tau)])


class SwitchEvent:
    """Terminal ``solve_ivp`` event u_i − b·limit_i = 0 crossed in direction d (:data:`SwitchKey`).

    ``forced``: the value returned at the segment start ``t0`` (a tiny number on the side the last
    crossing went to), so the crossing a segment starts from is not found again.
    """

    terminal = True

    def __init__(self, law: SaturatedPd, key: SwitchKey, t0: float, forced: float | None) -> None:
        self.law = law
        self.joint, self.bound, direction = key
        self.direction = float(direction)
        self.t0 = t0
        self.forced = forced

    def __call__(self, t: float, y: np.ndarray) -> float:
        if self.forced is not None and t == self.t0:
            return self.forced
        return self.law.switch_value(y, self.joint, self.bound)


def closed_loop_eigenvalues(arm: Arm, qf: np.ndarray, kp: np.ndarray, kd: np.ndarray, gcomp: bool) -> np.ndarray:
    """Eigenvalues (1/s) of the unsaturated closed loop linearised at (qf, 0):
    M ë + Kd ė + (Kp + (1−c) ∂g/∂q) e = 0, c = 1 with gravity compensation."""
    n = arm.n
    data = arm.new_data()
    M = mass_matrix(arm.model, data, qf)
    dg = np.zeros((n, n))
    if not gcomp:
        h = 1e-6
        for j in range(n):
            e = np.zeros(n)
            e[j] = h
            dg[:, j] = (np.array(pin.computeGeneralizedGravity(arm.model, data, qf + e))
                        - np.array(pin.computeGeneralizedGravity(arm.model, data, qf - e))) / (2 * h)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ (np.diag(kp) + dg), -Minv @ np.diag(kd)]])
    return np.linalg.eigvals(A)
