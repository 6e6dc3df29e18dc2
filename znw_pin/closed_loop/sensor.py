"""The sensor: Gaussian position and velocity noise and a measurement delay of whole samples.

Units: noise standard deviations in rad (or m) and rad/s (or m/s); the delay in samples.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..exceptions import ConfigurationError

__all__ = ["Sensor"]


class Sensor:
    """Measures (q, q̇) with additive white Gaussian noise, ``delay`` samples late.

    Args:
        position_noise: σ of the position noise, rad or m.
        velocity_noise: σ of the velocity noise, rad/s or m/s.
        delay: Measurement delay, whole samples (0: the current state).
        rng: Random generator of the noise.
    """

    def __init__(self, position_noise: float, velocity_noise: float, delay: int, rng: np.random.Generator) -> None:
        for name, value in (("position_noise", position_noise), ("velocity_noise", velocity_noise)):
            if not (np.isfinite(value) and value >= 0):
                raise ConfigurationError(f"{name}: {value!r} must be a standard deviation >= 0")
        if int(delay) != delay or delay < 0:
            raise ConfigurationError(f"delay: {delay!r} must be a whole number of samples >= 0")
        self.position_noise = float(position_noise)
        self.velocity_noise = float(velocity_noise)
        self.delay = int(delay)
        self.rng = rng
        self._buffer: deque = deque()

    def measure(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measurement available now of the state sampled ``delay`` samples ago (the first
        sample is repeated until the buffer fills)."""
        n = q.size
        qm = q + (self.rng.normal(0.0, self.position_noise, n) if self.position_noise > 0 else 0.0)
        vm = v + (self.rng.normal(0.0, self.velocity_noise, n) if self.velocity_noise > 0 else 0.0)
        self._buffer.append((qm, vm))
        while len(self._buffer) > self.delay + 1:
            self._buffer.popleft()
        return self._buffer[0]
