"""The simulated plant: a Pinocchio model that may differ from the controller's, with friction.

The plant is built from the same :class:`znw_pin.Arm` (same URDF, same reduced model) as the
controller; :func:`perturbed_plant` scales each link's (body of the reduced model) mass, centre of
mass offset and rotational inertia about the centre of mass by factors drawn uniformly in
[1 − mismatch, 1 + mismatch]. Armature (N·m·s²/rad on the joint), viscous friction (N·m·s/rad) and
Coulomb friction (N·m) come from the URDF ``<dynamics>`` (``model.armature``, ``model.damping``,
``model.friction``) unless given.

Dynamics: M(q) q̈ + h(q, q̇) = τ − d∘q̇ − c∘tanh(q̇/ε) (ε = :data:`COULOMB_SMOOTHING`), q̈ by
``pin.aba`` (which includes ``model.armature``); one sample is integrated by RK4 substeps with the
applied torque linear in time over each substep (exact for a slew-rate ramp, constant under ZOH).

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, times s.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..arm import Arm
from ..exceptions import ConfigurationError

__all__ = ["Plant", "PlantScales", "perturbed_plant", "nominal_plant", "COULOMB_SMOOTHING"]

#: Velocity scale of the smoothed Coulomb friction c·tanh(q̇/ε), rad/s or m/s.
COULOMB_SMOOTHING = 1e-3


@dataclass(frozen=True)
class PlantScales:
    """Per-link scale factors of the plant relative to the controller's model (1 = nominal)."""

    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-ready dict."""
        return {"mass": [float(x) for x in self.mass], "com": [float(x) for x in self.com],
                "inertia": [float(x) for x in self.inertia]}


@dataclass
class Plant:
    """The true arm: its own model, friction and torque bounds.

    Attributes:
        arm: An :class:`Arm` whose ``model`` is the plant's (same joints and bounds as the controller's).
        damping: Viscous friction per joint, N·m·s/rad or N·s/m.
        coulomb: Coulomb friction per joint, N·m or N.
        scales: The link scale factors that made it (all ones for the nominal plant).
    """

    arm: Arm
    damping: np.ndarray
    coulomb: np.ndarray
    scales: PlantScales

    def __post_init__(self) -> None:
        self._data = self.arm.model.createData()
        self._model = self.arm.model
        self._frictionless = not (np.any(self.damping) or np.any(self.coulomb))

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.arm.n

    @property
    def effort_limit(self) -> np.ndarray:
        """Torque bounds at which the applied torque saturates, N·m or N."""
        return self.arm.effort_limit

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈, rad/s² or m/s², under applied torque ``tau`` (friction subtracted)."""
        if self._frictionless:
            return pin.aba(self._model, self._data, q, v, tau)
        f = self.damping * v + self.coulomb * np.tanh(v / COULOMB_SMOOTHING)
        return pin.aba(self._model, self._data, q, v, tau - f)

    def step(self, q: np.ndarray, v: np.ndarray, tau0: np.ndarray, tau1: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """One RK4 step of length h (s), applied torque linear from tau0 to tau1 over it."""
        tm = 0.5 * (tau0 + tau1)
        a1 = self.acceleration(q, v, tau0)
        q2, v2 = q + 0.5 * h * v, v + 0.5 * h * a1
        a2 = self.acceleration(q2, v2, tm)
        q3, v3 = q + 0.5 * h * v2, v + 0.5 * h * a2
        a3 = self.acceleration(q3, v3, tm)
        q4, v4 = q + h * v3, v + h * a3
        a4 = self.acceleration(q4, v4, tau1)
        return (q + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4),
                v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))

    def step_constant(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, h: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """``steps`` RK4 steps of length h (s) under the constant applied torque ``tau`` (the same
        arithmetic as :meth:`step` with tau0 = tau1)."""
        acc = self.acceleration
        hh, h6 = 0.5 * h, h / 6.0
        for _ in range(steps):
            a1 = acc(q, v, tau)
            v2 = v + hh * a1
            a2 = acc(q + hh * v, v2, tau)
            v3 = v + hh * a2
            a3 = acc(q + hh * v2, v3, tau)
            v4 = v + h * a3
            a4 = acc(q + h * v3, v4, tau)
            q, v = q + h6 * (v + 2.0 * v2 + 2.0 * v3 + v4), v + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q, v


def _per_joint(value: float | np.ndarray | None, default: np.ndarray, name: str, n: int) -> np.ndarray:
    if value is None:
        return np.asarray(default, dtype=float).copy()
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.size == 1:
        a = np.full(n, float(a[0]))
    if a.size != n or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ConfigurationError(f"{name}: expected 1 or {n} finite values >= 0, got {value!r}")
    return a


def _build(arm: Arm, scales: PlantScales, damping, coulomb, armature) -> Plant:
    model = arm.model.copy()
    for k in range(1, model.njoints):
        inertia = model.inertias[k]
        j = k - 1
        model.inertias[k] = pin.Inertia(float(inertia.mass * scales.mass[j]), np.array(inertia.lever) * scales.com[j],
                                        np.array(inertia.inertia) * scales.inertia[j])
    n = arm.n
    model.armature = _per_joint(armature, np.asarray(arm.model.armature), "armature", n)
    damp = _per_joint(damping, np.asarray(arm.model.damping), "damping", n)
    coul = _per_joint(coulomb, np.asarray(arm.model.friction), "coulomb", n)
    return Plant(dataclasses.replace(arm, model=model), damp, coul, scales)


def nominal_plant(arm: Arm, *, damping=None, coulomb=None, armature=None) -> Plant:
    """The plant equal to the controller's model (friction from the URDF unless given)."""
    one = np.ones(arm.model.njoints - 1)
    return _build(arm, PlantScales(one, one.copy(), one.copy()), damping, coulomb, armature)


def perturbed_plant(arm: Arm, mismatch: float, rng: np.random.Generator, *, com: bool = True,
                    damping=None, coulomb=None, armature=None) -> Plant:
    """A plant whose link masses, centre-of-mass offsets (if ``com``) and inertias are the model's
    scaled by independent factors uniform in [1 − mismatch, 1 + mismatch].

    Raises:
        ConfigurationError: mismatch outside [0, 0.9].
    """
    if not (np.isfinite(mismatch) and 0.0 <= mismatch <= 0.9):
        raise ConfigurationError(f"mismatch: {mismatch!r} must be a fraction in [0, 0.9] (0.2 = ±20 % per link)")
    nb = arm.model.njoints - 1
    draw = lambda: rng.uniform(1.0 - mismatch, 1.0 + mismatch, nb)  # noqa: E731
    scales = PlantScales(draw(), draw() if com else np.ones(nb), draw())
    return _build(arm, scales, damping, coulomb, armature)
