"""The sampled closed loop: plant, sensor, controller, actuator and disturbance, one sample at a time.

Before the first sample the arm rests at q0 held by its (plant) gravity torque, which the controller is
told (:meth:`~znw_pin.closed_loop.controllers.Controller.at_rest`: the measured holding torque).
Per sample k (period dt = 1/rate): the sensor measures the plant state (noise, delay); the
controller returns a torque command, held over the sample (zero-order hold); the actuator turns it
into the applied torque (saturation at the plant's bounds, optional slew-rate limit and lag); the
disturbance is added; the plant is integrated over the sample by ``substeps`` RK4 steps on
``pin.aba``. The run stops at ``t_end`` or, once the landing criterion has held for
``criterion.hold``, early (``stop_when_settled``).

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, times s, rates Hz.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..exceptions import ConfigurationError
from .actuator import Actuator
from .controllers import Controller
from .disturbances import Disturbance, NoDisturbance
from .landing import Landing, LandingCriterion, evaluate_landing
from .plant import Plant
from .sensor import Sensor

__all__ = ["LoopSettings", "LoopRun", "simulate_loop"]


@dataclass(frozen=True)
class LoopSettings:
    """Settings of one closed-loop run.

    Attributes:
        rate: Sample rate, Hz (default 1 kHz).
        substeps: RK4 steps per sample.
        t_end: Horizon, s.
        position_noise: σ, rad or m.
        velocity_noise: σ, rad/s or m/s.
        delay: Measurement delay, samples.
        rate_limit: Actuator slew-rate bound, N·m/s (None: none); one value or one per joint.
        lag: Actuator first-order lag, s (None: none).
        criterion: The landing criterion.
        stop_when_settled: End the run once landed (saves time; the final error is then taken there).
    """

    rate: float = 1000.0
    substeps: int = 4
    t_end: float = 3.0
    position_noise: float = 0.0
    velocity_noise: float = 0.0
    delay: int = 0
    rate_limit: float | tuple[float, ...] | None = None
    lag: float | None = None
    criterion: LandingCriterion = field(default_factory=LandingCriterion)
    stop_when_settled: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise ConfigurationError(f"rate: {self.rate!r} must be a sample rate > 0 Hz")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ConfigurationError(f"substeps: {self.substeps!r} must be a whole number >= 1")
        if not (np.isfinite(self.t_end) and self.t_end > 0):
            raise ConfigurationError(f"t_end: {self.t_end!r} must be a horizon > 0 s")

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate


@dataclass
class LoopRun:
    """One closed-loop run: sampled true state, command and applied torque, and its landing.

    Shapes: t (K,), q/v (K, n) at the sample instants; tau_command/tau_applied (K−1, n) over each sample.
    """

    controller: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau_command: np.ndarray
    tau_applied: np.ndarray
    landing: Landing
    peak_torque_ratio: float
    peak_rate_ratio: float
    takeover_time: float
    znw_end_time: float
    wall_time_s: float
    info: dict


def simulate_loop(plant: Plant, controller: Controller, q0: np.ndarray, qf: np.ndarray, settings: LoopSettings,
                  rng: np.random.Generator, disturbance: Disturbance | None = None) -> LoopRun:
    """Run ``controller`` on ``plant`` from rest at q0 (rad or m) toward qf."""
    wall = time.perf_counter()
    n = plant.n
    dt = settings.dt
    h = dt / settings.substeps
    K = int(np.ceil(settings.t_end / dt))
    dist = disturbance if disturbance is not None else NoDisturbance()
    dist.reset(rng, plant.effort_limit, dt)
    sensor = Sensor(settings.position_noise, settings.velocity_noise, settings.delay, rng)
    rl = settings.rate_limit
    act = Actuator(plant.effort_limit, None if rl is None else np.asarray(rl, float), settings.lag)
    q = np.asarray(q0, float).copy()
    v = np.zeros(n)
    act.reset(np.array(pin.computeGeneralizedGravity(plant.arm.model, plant.arm.new_data(), q)))
    controller.at_rest(q.copy(), act.tau.copy())  # the torque that held the plant at rest before the move
    ideal = act.rate is None and act.lag == 0.0
    ts = np.empty(K + 1)
    qs = np.empty((K + 1, n))
    vs = np.empty((K + 1, n))
    uc = np.empty((K, n))
    ua = np.empty((K, n))
    ts[0], qs[0], vs[0] = 0.0, q, v
    crit = settings.criterion
    held_since = np.nan
    lim = plant.effort_limit
    peak = 0.0
    peak_rate = 0.0
    k_end = K
    for k in range(K):
        t = k * dt
        qm, vm = sensor.measure(q, v)
        u = np.asarray(controller.command(t, qm, vm), float)
        peak = max(peak, float(np.max(np.abs(u) / lim)))
        d = dist.torque(t)
        tau_prev = act.tau.copy()
        if ideal:  # saturation only: the applied torque is constant over the sample
            a0, _ = act.advance(u, h)
            q, v = plant.step_constant(q, v, a0 + d, h, settings.substeps)
        else:
            for _ in range(settings.substeps):
                a0, a1 = act.advance(u, h)
                q, v = plant.step(q, v, a0 + d, a1 + d, h)
        if act.rate is not None:
            peak_rate = max(peak_rate, float(np.max(np.abs(act.tau - tau_prev) / dt / act.rate)))
        uc[k], ua[k] = u, act.tau
        ts[k + 1], qs[k + 1], vs[k + 1] = t + dt, q, v
        at = bool(np.all(np.abs(q - qf) <= crit.position_tol) and np.all(np.abs(v) <= crit.velocity_tol))
        if at:
            held_since = t + dt if not np.isfinite(held_since) else held_since
            if settings.stop_when_settled and t + dt - held_since >= crit.hold - 1e-12:
                k_end = k + 1
                break
        else:
            held_since = np.nan
        if not np.all(np.isfinite(q)) or np.max(np.abs(v)) > 1e4:
            k_end = k + 1
            break
    ts, qs, vs = ts[: k_end + 1], qs[: k_end + 1], vs[: k_end + 1]
    landing = evaluate_landing(ts, qs, vs, np.asarray(qf, float), crit)
    return LoopRun(controller.name, ts, qs, vs, uc[:k_end], ua[:k_end], landing, peak, peak_rate,
                   controller.takeover_time, controller.znw_end_time, time.perf_counter() - wall, controller.info())
