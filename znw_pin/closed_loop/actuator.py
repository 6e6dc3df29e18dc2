"""The actuator: torque saturation, an optional slew-rate limit |τ̇_i| ≤ rate_i and first-order lag.

Per joint, with commanded torque u (held constant over a sample by the ZOH) and applied torque τ::

    lag T > 0:  τ̇ = clip((u − τ)/T, −rate, +rate)
    no lag:     τ̇ = clip((u − τ)/h, −rate, +rate) over each substep h (τ reaches u as fast as allowed)

and τ is clipped to the plant's bounds. Without a rate and lag τ = clip(u). The applied torque is
advanced substep by substep (:meth:`Actuator.advance`) and is linear in time within a substep.

Units: torques N·m or N, rates N·m/s or N/s, time constants s.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ConfigurationError

__all__ = ["Actuator"]


class Actuator:
    """Saturating, optionally slew-rate-limited and lagged, actuator of every joint.

    Args:
        limit: Torque bounds, N·m or N, shape (n,).
        rate: Slew-rate bounds, N·m/s or N/s: one for all joints or one per joint; None: no limit.
        lag: First-order time constant, s; None or 0: none.
    """

    def __init__(self, limit: np.ndarray, rate: float | np.ndarray | None = None, lag: float | None = None) -> None:
        self.limit = np.asarray(limit, dtype=float)
        n = self.limit.size
        if rate is None:
            self.rate = None
        else:
            r = np.asarray(rate, dtype=float).reshape(-1)
            r = np.full(n, float(r[0])) if r.size == 1 else r
            if r.size != n or not np.all(np.isfinite(r)) or np.any(r <= 0):
                raise ConfigurationError(f"rate_limit: expected 1 or {n} finite rates > 0 (N·m/s), got {rate!r}")
            self.rate = r
        if lag is not None and not (np.isfinite(lag) and lag >= 0):
            raise ConfigurationError(f"lag: {lag!r} must be a time constant >= 0 s")
        self.lag = float(lag) if lag else 0.0
        self.tau = np.zeros(n)
        self.peak_rate_ratio = 0.0

    def reset(self, tau0: np.ndarray) -> None:
        """Start with applied torque ``tau0`` (e.g. the holding torque at rest)."""
        self.tau = np.clip(np.asarray(tau0, dtype=float), -self.limit, self.limit)

    def advance(self, command: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance by a substep h (s) under ``command``; returns the applied torque at its start and end."""
        u = np.clip(command, -self.limit, self.limit)
        t0 = self.tau
        if self.rate is None and self.lag == 0.0:
            self.tau = u
            return u, u
        if self.lag > 0.0:
            d = (u - t0) * (1.0 - np.exp(-h / self.lag))
        else:
            d = u - t0
        if self.rate is not None:
            d = np.clip(d, -self.rate * h, self.rate * h)
        self.tau = np.clip(t0 + d, -self.limit, self.limit)
        start = t0 if self.rate is not None or self.lag > 0 else self.tau
        return start, self.tau
