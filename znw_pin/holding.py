"""Holding torques: the torques that keep arrived joints still while the others move.

With the joints split into moving (F, bang-bang torque given) and held (H, acceleration zero),
the rows of M(q)·q̈ + h(q, q̇) = τ give

    q̈_F = M_FF⁻¹ (τ_F − h_F),       τ_H = M_HF q̈_F + h_H,

where h = C(q, q̇)·q̇ + g(q) is Pinocchio's nonlinear-effects vector (RNEA with q̈ = 0).
On the thesis arms this reduces to eq. 5.68/5.70 (RP arm) and 6.53/6.55 (2R arm).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .mass_matrix import mass_matrix

__all__ = ["holding_torque"]


def holding_torque(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    held: np.ndarray,
    tau: np.ndarray,
) -> np.ndarray:
    """Full torque vector with the held joints' entries replaced by their holding torques.

    Args:
        model, data: Pinocchio model and data.
        q: Configuration, rad or m, shape (n,).
        v: Velocity, rad/s or m/s, shape (n,).
        held: Boolean mask, shape (n,): True where the joint is held (q̈ = 0).
        tau: Torques, N·m or N, shape (n,); the entries of moving joints are used as given.

    Returns:
        Torque vector, N·m or N, shape (n,); held entries are the holding torques (not clipped).
    """
    held = np.asarray(held, dtype=bool)
    out = np.array(tau, dtype=float, copy=True)
    if not held.any():
        return out
    h = pin.nonLinearEffects(model, data, q, v)
    if held.all():
        out[:] = h
        return out
    M = mass_matrix(model, data, q)
    F = np.flatnonzero(~held)
    H = np.flatnonzero(held)
    qdd_F = np.linalg.solve(M[F[:, None], F], out[F] - h[F])
    out[H] = M[H[:, None], F] @ qdd_F + h[H]
    return out
