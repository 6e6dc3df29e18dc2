"""Online estimate of each joint's torque *authority* ρ_i (plant vs the controller's model).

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

__all__ = ["AuthorityEstimator"]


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
