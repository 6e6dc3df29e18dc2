"""Online estimate of each joint's torque *authority* ρ_i (plant vs the controller's model), and on
arms with gravity its relative gravity error γ_i (:class:`GravityAuthorityEstimator`).

At every sample where joint i was under a full bang torque (no sub-sample transition), the
measured acceleration a ≈ (q̇_k − q̇_{k−1})/dt gives the torque the *model* would need for that
motion, τ_eq = RNEA_model(q, q̇, a); if the plant were the model with its inertial parameters scaled
by k (gravity included), τ_eq = (τ_applied − friction)/k. The per-joint least-squares ratio

    ρ_i = (Σ τ_eq,i·τ_i + w0·τmax_i²) / (Σ τ_i² + w0·τmax_i²),  τ = τ_applied − friction     (prior ρ = 1, weight w0 samples)

is that 1/k; the re-planner then plans on the model with bounds ρ_i·τmax_i (the plant's response to
±τmax_i) and held joints get their model holding torque divided by ρ_i. ρ is clipped to [0.5, 2].

Units: torques N·m or N, times s.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..arm import Arm
from .plant import COULOMB_SMOOTHING

__all__ = ["AuthorityEstimator", "GravityAuthorityEstimator"]


class GravityAuthorityEstimator:
    """Per joint i, the model-equivalent torque of the plant τ_eq,i = ρ_i·(τ_i − friction_i) + γ_i·g_i(q)
    (g: the model's gravity torque; ρ the torque authority, γ the relative gravity error), by Bayesian
    least squares: prior ρ ~ (1, ``sigma_rho``), γ ~ (0, ``sigma_gamma``); data: the full-bang samples
    (as :class:`AuthorityEstimator`, residual σ = ``sigma_torque``·τmax_i) and the torque that held the
    arm at rest before the move (:meth:`at_rest`: τ_eq = g(q0), weight ``rest_weight`` samples), which
    separates ρ from γ. The decelerating authority of a joint moving toward s_i = ±1 is then
    ρ_i·τmax_i − s_i·γ_i·g_i(q).

    Args:
        arm: The controller's model.
        dt: Sample period, s.
    """

    def __init__(self, arm: Arm, dt: float, sigma_rho: float = 0.2, sigma_gamma: float = 0.3,
                 sigma_torque: float = 0.02, rest_weight: float = 50.0) -> None:
        self.arm = arm
        self.dt = dt
        self.data = arm.new_data()
        n = arm.n
        self.rest_weight = float(rest_weight)
        self._w = 1.0 / (sigma_torque * arm.effort_limit) ** 2
        self._A = np.zeros((n, 2, 2))
        self._A[:, 0, 0] = 1.0 / sigma_rho**2
        self._A[:, 1, 1] = 1.0 / sigma_gamma**2
        self._b = np.zeros((n, 2))
        self._b[:, 0] = 1.0 / sigma_rho**2
        self._theta = np.tile([1.0, 0.0], (n, 1))
        self._prev: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def rho(self) -> np.ndarray:
        """ρ per joint (clipped to [0.5, 2])."""
        return np.clip(self._theta[:, 0], 0.5, 2.0)

    @property
    def gamma(self) -> np.ndarray:
        """γ per joint (clipped to [−1, 1])."""
        return np.clip(self._theta[:, 1], -1.0, 1.0)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """The model's gravity torque g(q), N·m or N."""
        return np.array(pin.computeGeneralizedGravity(self.arm.model, self.data, q))

    def _add(self, i: int, x: np.ndarray, y: float, weight: float) -> None:
        A, b = self._A[i], self._b[i]
        A += weight * np.outer(x, x)
        b += weight * y * x
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]  # > 0: the prior makes A positive definite
        self._theta[i] = ((A[1, 1] * b[0] - A[0, 1] * b[1]) / det, (A[0, 0] * b[1] - A[1, 0] * b[0]) / det)

    def at_rest(self, q: np.ndarray, tau: np.ndarray) -> None:
        """The torque ``tau`` (N·m or N) held the arm at rest at ``q``."""
        g = self.gravity(q)
        for i in np.flatnonzero(np.abs(g) > 1e-9):
            self._add(int(i), np.array([tau[i], g[i]]), g[i], self.rest_weight * self._w[i])

    def update(self, q: np.ndarray, v: np.ndarray, tau_last: np.ndarray | None, bang_last: np.ndarray | None) -> None:
        """As :meth:`AuthorityEstimator.update`."""
        if self._prev is not None and tau_last is not None and bang_last is not None and bang_last.any():
            q0, v0 = self._prev
            a = (v - v0) / self.dt
            qm, vm = 0.5 * (q + q0), 0.5 * (v + v0)
            model = self.arm.model
            tau_eq = np.array(pin.rnea(model, self.data, qm, vm, a))
            g = self.gravity(qm)
            tau = tau_last - np.asarray(model.damping) * vm - np.asarray(model.friction) * np.tanh(vm / COULOMB_SMOOTHING)
            for i in np.flatnonzero(bang_last):
                self._add(int(i), np.array([tau[i], g[i]]), tau_eq[i], self._w[i])
        self._prev = (q.copy(), v.copy())


class AuthorityEstimator:
    """Least-squares torque-authority ratios ρ (see module docstring).

    Args:
        arm: The controller's model.
        dt: Sample period, s.
        prior_weight: w0, in samples at full torque.
    """

    def __init__(self, arm: Arm, dt: float, prior_weight: float = 20.0) -> None:
        self.arm = arm
        self.dt = dt
        self.data = arm.new_data()
        lim2 = arm.effort_limit**2
        self._sxy = prior_weight * lim2
        self._sxx = prior_weight * lim2.copy()
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def rho(self) -> np.ndarray:
        """Current estimate, per joint."""
        return np.clip(self._sxy / self._sxx, 0.5, 2.0)

    def update(self, q: np.ndarray, v: np.ndarray, tau_last: np.ndarray | None, bang_last: np.ndarray | None) -> None:
        """Feed the measurement now, the torque applied over the last sample and which joints were under a
        full bang torque during all of it."""
        if self._prev is not None and tau_last is not None and bang_last is not None and bang_last.any():
            q0, v0 = self._prev[0], self._prev[1]
            a = (v - v0) / self.dt
            qm, vm = 0.5 * (q + q0), 0.5 * (v + v0)
            model = self.arm.model
            tau_eq = np.array(pin.rnea(model, self.data, qm, vm, a))
            tau = tau_last - np.asarray(model.damping) * vm - np.asarray(model.friction) * np.tanh(vm / COULOMB_SMOOTHING)
            self._sxy = self._sxy + np.where(bang_last, tau_eq * tau, 0.0)
            self._sxx = self._sxx + np.where(bang_last, tau * tau, 0.0)
        self._prev = (q.copy(), v.copy(), np.zeros(0), np.zeros(0))
