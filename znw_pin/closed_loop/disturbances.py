"""Torque disturbances added to the applied torque: step, impulse or a random process.

Magnitudes are fractions of each joint's torque bound (0.1 = 10 % of τmax_i, same sign on every
joint unless a per-joint vector is given). A disturbance is sampled once per controller sample and
held over it.

Spec strings (command line ``--disturbance``):

* ``step:T:A``: from time T (s) on, A·τmax;
* ``impulse:T:A[:W]``: A·τmax during [T, T + W) (W default 0.01 s);
* ``random:A[:TC]``: a first-order Gauss-Markov process of stationary σ = A·τmax and correlation
  time TC (default 0.05 s), drawn per run.

Units: times s, torques N·m or N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..exceptions import ConfigurationError

__all__ = ["Disturbance", "NoDisturbance", "StepDisturbance", "ImpulseDisturbance", "RandomDisturbance",
           "parse_disturbance"]


class Disturbance:
    """A torque disturbance d(t), N·m or N; ``reset`` draws a new realisation."""

    def reset(self, rng: np.random.Generator, limit: np.ndarray, dt: float) -> None:
        """Prepare a run (limit: the torque bounds; dt: the sample period, s)."""
        self.limit = np.asarray(limit, dtype=float)
        self.dt = dt
        self.rng = rng

    def torque(self, t: float) -> np.ndarray:
        """The disturbance at time t, s."""
        return np.zeros(self.limit.size)

    def describe(self) -> str:
        """One-line description."""
        return "none"


class NoDisturbance(Disturbance):
    """No disturbance."""


@dataclass
class StepDisturbance(Disturbance):
    """A·τmax from time ``start`` on."""

    start: float
    amplitude: float

    def torque(self, t: float) -> np.ndarray:
        return self.amplitude * self.limit if t >= self.start else np.zeros(self.limit.size)

    def describe(self) -> str:
        return f"step {self.amplitude:g}·τmax from t = {self.start:g} s"


@dataclass
class ImpulseDisturbance(Disturbance):
    """A·τmax during [start, start + width)."""

    start: float
    amplitude: float
    width: float = 0.01

    def torque(self, t: float) -> np.ndarray:
        on = self.start <= t < self.start + self.width
        return self.amplitude * self.limit if on else np.zeros(self.limit.size)

    def describe(self) -> str:
        return f"impulse {self.amplitude:g}·τmax for {self.width:g} s at t = {self.start:g} s"


@dataclass
class RandomDisturbance(Disturbance):
    """Gauss-Markov torque noise of stationary σ = A·τmax and correlation time ``tc`` (s)."""

    amplitude: float
    tc: float = 0.05

    def reset(self, rng: np.random.Generator, limit: np.ndarray, dt: float) -> None:
        super().reset(rng, limit, dt)
        self._phi = float(np.exp(-dt / self.tc))
        self._x = rng.normal(0.0, 1.0, self.limit.size)
        self._t = -np.inf

    def torque(self, t: float) -> np.ndarray:
        if t > self._t:
            self._x = self._phi * self._x + np.sqrt(1.0 - self._phi**2) * self.rng.normal(0.0, 1.0, self._x.size)
            self._t = t
        return self.amplitude * self.limit * self._x

    def describe(self) -> str:
        return f"random σ = {self.amplitude:g}·τmax, correlation {self.tc:g} s"


def parse_disturbance(spec: str | None) -> Disturbance:
    """A disturbance from its spec string (see the module docstring); None or "none": no disturbance.

    Raises:
        ConfigurationError: an unknown kind or bad numbers.
    """
    if spec is None or spec.strip().lower() in ("", "none"):
        return NoDisturbance()
    parts = spec.strip().split(":")
    kind = parts[0].lower()
    try:
        nums = [float(x) for x in parts[1:]]
    except ValueError as exc:
        raise ConfigurationError(f"disturbance: {spec!r}: expected numbers after the kind, e.g. step:0.3:0.1") from exc
    if not all(np.isfinite(nums)):
        raise ConfigurationError(f"disturbance: {spec!r}: numbers must be finite")
    if kind == "step" and len(nums) == 2:
        return StepDisturbance(nums[0], nums[1])
    if kind == "impulse" and len(nums) in (2, 3):
        if len(nums) == 3 and nums[2] <= 0:
            raise ConfigurationError(f"disturbance: {spec!r}: the impulse width must be > 0 s")
        return ImpulseDisturbance(*nums)
    if kind == "random" and len(nums) in (1, 2):
        if nums[0] < 0 or (len(nums) == 2 and nums[1] <= 0):
            raise ConfigurationError(f"disturbance: {spec!r}: need amplitude >= 0 and correlation time > 0 s")
        return RandomDisturbance(*nums)
    raise ConfigurationError(f"disturbance: {spec!r} is not step:T:A, impulse:T:A[:W] or random:A[:TC] "
                             "(A a fraction of the torque bound, times in s)")
