"""Terminal capture of the held joints of the re-planning controller: a stabilising law on the model.

A joint the ZNW law holds (arrived, or stopped short / past its target under model error) is
driven by the commanded acceleration

    q̈_des,i = −ω²·(q_i − qf_i) − 2ω·q̇_i                     (critically damped)

near the target (far from it, a proximate time-optimal approach: :func:`capture_acceleration`) on top of its holding torque. With the moving joints' torques τ_F given, the rows of
M(q)·q̈ + h = τ give the held joints' torque as τ_H = τ_hold,H + S·q̈_des,H with the Schur
complement S = M_HH − M_HF·M_FF⁻¹·M_FH (the inertia the held joints see while the others move
under their own torques); τ_hold is :func:`znw_pin.holding_torque` (q̈_H = 0). The controller divides
the model torque by the authority ρ and subtracts its disturbance-observer estimate (gravity and
inertia error of the plant), so the law is a computed-torque PD with disturbance observer; the sum
is clipped to the torque bounds.

Units: ω rad/s, accelerations rad/s² or m/s², torques N·m or N.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..mass_matrix import mass_matrix

__all__ = ["held_inertia", "capture_acceleration", "CAPTURE_BANDWIDTH", "CAPTURE_AUTHORITY"]

#: ω of the capture law, rad/s (critically damped: an error decays 50-fold in about 5.6/ω = 70 ms).
CAPTURE_BANDWIDTH = 80.0
#: Fraction α of the joint's acceleration authority the capture's far-field approach decelerates with.
CAPTURE_AUTHORITY = 0.5


def held_inertia(model: pin.Model, data: pin.Data, q: np.ndarray, held: np.ndarray) -> np.ndarray:
    """S = M_HH − M_HF·M_FF⁻¹·M_FH at q (kg·m² or kg; shape (|H|, |H|)): the held joints' inertia while
    the free joints' torques are fixed."""
    held = np.asarray(held, dtype=bool)
    M = mass_matrix(model, data, q)
    H, F = held, ~held
    S = M[np.ix_(H, H)]
    if F.any():
        S = S - M[np.ix_(H, F)] @ np.linalg.solve(M[np.ix_(F, F)], M[np.ix_(F, H)])
    return S


def capture_acceleration(q: np.ndarray, v: np.ndarray, qf: np.ndarray, omega: float = CAPTURE_BANDWIDTH,
                         a_max: np.ndarray | None = None) -> np.ndarray:
    """q̈_des = −2ω·(q̇ − q̇_ref), rad/s² or m/s² (per joint), with the approach velocity
    q̇_ref = −sign(e)·min(ω|e|/2, √(2·α·a_max·|e|)), e = q − qf, α = :data:`CAPTURE_AUTHORITY`:
    near the target the critically damped PD −ω²e − 2ωq̇; far from it (large error, where the PD
    would saturate the torque and overshoot) the proximate time-optimal approach at a deceleration
    α·a_max (``a_max``: the joint's acceleration authority, rad/s²; None: the PD everywhere)."""
    e = np.asarray(q) - qf
    lin = 0.5 * omega * np.abs(e)
    if a_max is not None:
        lin = np.minimum(lin, np.sqrt(2.0 * CAPTURE_AUTHORITY * np.asarray(a_max) * np.abs(e)))
    return -2.0 * omega * (np.asarray(v) + np.sign(e) * lin)
