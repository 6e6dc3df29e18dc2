"""The sampled controllers of the closed loop: every one maps (t, measured q, q̇) to a torque per sample.

* :class:`ThesisZnwController` (Sec. 6.3.2, Fig. 6.5): the offline ZNW switching positions applied to
  the measured state (:class:`~znw_pin.closed_loop.sampled_law.SampledZnwLaw`), with the PD/PID of
  :class:`PidLaw` switched on — once, for the rest of the run — by :data:`THESIS_SWITCH_RULE`.
* :class:`ReplanZnwController`: the same law with its switching positions re-solved from the
  measured state every ``period`` (default 0.01 s, 100 Hz) by a
  :data:`~znw_pin.closed_loop.replanner.Replanner`, on the model with the torque bounds scaled by
  the online authority estimate (:mod:`~znw_pin.closed_loop.estimation`); the joints it holds are
  under the terminal capture law of :mod:`~znw_pin.closed_loop.capture`; see :data:`REPLAN_RULE`.
* :class:`PidController`: the saturated PD of :mod:`znw_pin.pd` (its law :class:`znw_pin.pd.law.SaturatedPd`)
  with the thesis gains, + integral where gravity acts (:mod:`~znw_pin.closed_loop.gains`).
* :class:`OpenLoopController`: playback of a torque schedule (sample averages), e.g.
  :func:`znw_torque_schedule`; EMTC playback lives in :mod:`ocp.playback`.

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, times s.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ..arm import Arm
from ..exceptions import ConfigurationError
from ..holding import holding_torque
from ..pd.law import SaturatedPd
from ..result import ZnwResult
from .capture import CAPTURE_BANDWIDTH, capture_acceleration, held_inertia
from .estimation import AuthorityEstimator, GravityAuthorityEstimator
from .gains import PidGains
from .replanner import Replanner
from .sampled_law import _ACCEL, _DECEL, _HELD, LawMode, SampledZnwLaw

__all__ = ["Controller", "PidLaw", "ThesisZnwController", "ReplanZnwController", "PidController",
           "OpenLoopController", "znw_torque_schedule", "THESIS_SWITCH_RULE", "REPLAN_RULE"]

THESIS_SWITCH_RULE = (
    "PD/PID on (latched) at the first sample where a joint the ZNW law holds (arrived, or held from the start) "
    "is farther than takeover_tol (default 1e-3 rad) from its target, or the ZNW law has not held every joint "
    "by timeout x the offline t_f (default 1.5)")
REPLAN_RULE = (
    "switching positions re-solved every period (default 0.01 s) while a joint accelerates, from the measured "
    "(delay-compensated) state on the model with bounds = the estimated decelerating authority "
    "rho*tau_max - s*gamma*g(q) (online estimate per joint: torque authority rho and, on gravity arms, the "
    "relative gravity error gamma, from the full-bang samples and the torque that held the arm at rest "
    "before the move; on a decelerating joint also - s*r, r the residual RNEA_model(measured q, qdot, qddot) "
    "- rho*tau - gamma*g filtered over its motion (gain 0.05 per sample), which the law's predictions of "
    "the moving joints use too), x (1 - margin) on the joint arriving last (margin 0.01; 0.05 while other joints still "
    "move after its switch), held joints planned at their target; once no joint accelerates, the joint "
    "stopping last under terminal guidance (deceleration cut to v^2/(2 d) where the bang would stop short); held joints (arrived, or "
    "stopped short / past the target): capture law = model holding torque + S*a_des (S: held-joint inertia, "
    "a_des = -2w(qdot - qdot_ref), qdot_ref = -sign(e) min(w|e|/2, sqrt(2*0.5*a_max|e|)), w = 80 rad/s), "
    "less the estimated gravity error, divided by rho, minus the disturbance-observer torque error, scaled "
    "as a whole to fit the bounds; a held joint farther than capture_range x land_tol (20 x 1e-3 rad) when "
    "every joint is held triggers a cold re-plan of a new motion (at the re-plan rate; 5 periods of back-off "
    "after a failed one); no PD takeover")


class Controller:
    """A sampled controller. ``command`` is called once per sample with the measurement."""

    name = "controller"

    def command(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Torque command for the coming sample, N·m or N."""
        raise NotImplementedError

    @property
    def takeover_time(self) -> float:
        """When the PD/PID took over, s (nan: never)."""
        return float("nan")

    @property
    def znw_end_time(self) -> float:
        """When the ZNW law held every joint, s (nan: never / not a ZNW controller)."""
        return float("nan")

    def info(self) -> dict:
        """Controller-specific statistics."""
        return {}

    def at_rest(self, q: np.ndarray, tau: np.ndarray) -> None:
        """Called once before the first sample: the arm rests at ``q`` held by the torque ``tau`` (N·m or N;
        the measured holding torque). Default: ignored."""


class PidLaw:
    """The saturated PD of :class:`znw_pin.pd.law.SaturatedPd` (u = −kp·(q − qf) − kd·q̇ [+ g(q)]) plus
    an integral term ki·∫(qf − q)dt with anti-windup, clipped to the bounds."""

    def __init__(self, arm: Arm, qf: np.ndarray, gains: PidGains, dt: float) -> None:
        self.pd = SaturatedPd(arm.model, arm.new_data(), np.asarray(qf, float), gains.kp, gains.kd,
                              np.asarray(arm.effort_limit, float), gains.gravity_compensation)
        self.ki = gains.ki
        self.dt = dt
        self.integral = np.zeros(arm.n)

    def command(self, q: np.ndarray, v: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
        """The clipped command (``extra`` is added before clipping, e.g. a holding torque)."""
        u = self.pd.command(q, v) + self.ki * self.integral + (0.0 if extra is None else extra)
        inside = np.abs(u) < self.pd.limit
        self.integral = self.integral + np.where(inside, (self.pd.qf - q) * self.dt, 0.0)
        return np.clip(u, -self.pd.limit, self.pd.limit)


class PidController(Controller):
    """PD (PID with gravity) from the start: the baseline."""

    name = "pd"

    def __init__(self, arm: Arm, qf: np.ndarray, gains: PidGains, dt: float) -> None:
        self.law = PidLaw(arm, qf, gains, dt)

    def command(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.law.command(q, v)


def _fit_scale(base: np.ndarray, corr: np.ndarray, limit: np.ndarray) -> float:
    """Largest λ in [0, 1] with |base + λ·corr| <= limit wherever |base| <= limit (the capture's commanded
    acceleration scaled as a whole, so that one saturating joint does not break the others' decoupling)."""
    lam = 1.0
    for b, c, lim in zip(base, corr, limit, strict=True):
        if abs(b) > lim or c == 0.0:
            continue
        room = (lim - b) / c if c > 0 else (-lim - b) / c
        lam = min(lam, room)
    return max(0.0, lam)


def _switch_positions(plan: ZnwResult) -> np.ndarray:
    return np.where(np.isfinite(plan.switch_position), plan.switch_position, plan.qf)


class ThesisZnwController(Controller):
    """Offline switching positions on the measured state, PD/PID backup by :data:`THESIS_SWITCH_RULE`."""

    name = "thesis"

    def __init__(self, arm: Arm, plan: ZnwResult, gains: PidGains, dt: float, *, takeover_tol: float = 1e-3,
                 timeout: float = 1.5) -> None:
        self.law = SampledZnwLaw(arm, dt)
        self.law.set_plan(plan.q0, plan.qf, _switch_positions(plan))
        self.pid = PidLaw(arm, plan.qf, gains, dt)
        self.qf = plan.qf
        self.tol = takeover_tol
        self.t_timeout = timeout * plan.tf
        self._takeover = float("nan")

    def command(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        if np.isfinite(self._takeover):
            return self.pid.command(q, v)
        tau = self.law.command(t, q, v)
        held = self.law.modes == LawMode.HELD
        off = held & (np.abs(q - self.qf) > self.tol)
        if off.any() or (t > self.t_timeout and not held.all()):
            self._takeover = t
            return self.pid.command(q, v)
        return tau

    @property
    def takeover_time(self) -> float:
        return self._takeover

    @property
    def znw_end_time(self) -> float:
        return self.law.all_held_time


class ReplanZnwController(Controller):
    """ZNW re-planned from the measured state (see :data:`REPLAN_RULE`).

    Args:
        arm, plan, gains, dt: The controller's model, the offline plan, the PID gains, the sample period (s).
        replanner: See :mod:`~znw_pin.closed_loop.replanner`.
        period: Re-plan period, s (default 0.01: 100 Hz).
        land_tol: A held joint farther than this from its target (rad or m) is re-planned.
        adapt: Estimate the torque authority ρ online (:mod:`~znw_pin.closed_loop.estimation`).
        margin: The re-plan assumes the deceleration authority (1 − margin)·ρ·τmax for the joint arriving
            last, so that the terminal guidance of the law has headroom (:mod:`~znw_pin.closed_loop.sampled_law`).
        coupled_margin: That margin while the plan has other joints still moving after the last joint's
            switch (their motion, hence the coupling torque on it, differs from the plan under model error).
        gravity_estimate: On an arm with gravity, estimate the relative gravity error γ beside ρ
            (:class:`~znw_pin.closed_loop.estimation.GravityAuthorityEstimator`; it uses :meth:`at_rest`).
        delay: Known measurement delay, samples: the estimator pairs each measured state change with
            the torque applied then, and the law acts on the state predicted forward over the delay
            (model with authority ρ, the commands already sent).
        prior_weight: Weight of the prior ρ = 1 of the estimator, samples.
        capture_bandwidth: ω of the held joints' capture law (:mod:`~znw_pin.closed_loop.capture`), rad/s.
        capture_range: A held joint farther than this many ``land_tol`` from its target is re-moved by a
            cold ZNW re-plan (at the re-plan rate, not again for :attr:`RETRY_AFTER` re-plan periods after
            a failed one); nearer, the capture law alone brings it in.
        residual_gain: Per-sample gain (0 < g < 1; 0: off) of the filtered torque residual r of the moving
            joints, r = RNEA_model(measured q, q̇, q̈) − ρ·τ − γ·g(q) (N·m or N; the coupling error that the
            per-joint ρ, γ do not capture): the law's predictions of the moving joints (sub-sample switch
            and stop, terminal guidance) add it to the model torque, and the re-plan takes a decelerating
            joint's authority as ρ·τmax − s·(γ·g + r).

    ``gains`` is not used by this controller (the capture law replaces the PID); it keeps the common
    factory signature.
    """

    name = "replan"
    #: Re-plan periods without a cold re-move after one failed.
    RETRY_AFTER = 5
    #: Per-sample gain of the held joints' disturbance observer.
    OBSERVER_GAIN = 0.2

    def __init__(self, arm: Arm, plan: ZnwResult, gains: PidGains, dt: float, replanner: Replanner, *,
                 period: float = 0.01, land_tol: float = 1e-3, adapt: bool = True, margin: float = 0.01,
                 delay: int = 0, prior_weight: float = 2.0, capture_bandwidth: float = CAPTURE_BANDWIDTH,
                 capture_range: float = 20.0, gravity_estimate: bool = True, coupled_margin: float = 0.05,
                 residual_gain: float = 0.05) -> None:
        for name, m in (("margin", margin), ("coupled_margin", coupled_margin)):
            if not (np.isfinite(m) and 0.0 <= m < 0.5):
                raise ConfigurationError(f"{name}: {m!r} must be a fraction in [0, 0.5)")
        if int(delay) != delay or delay < 0:
            raise ConfigurationError(f"delay: {delay!r} must be a whole number of samples >= 0")
        if not (np.isfinite(period) and period > 0):
            raise ConfigurationError(f"period: {period!r} must be a re-plan period > 0 s")
        if not (np.isfinite(capture_bandwidth) and capture_bandwidth > 0):
            raise ConfigurationError(f"capture_bandwidth: {capture_bandwidth!r} must be > 0 rad/s")
        if not (np.isfinite(residual_gain) and 0.0 <= residual_gain < 1.0):
            raise ConfigurationError(f"residual_gain: {residual_gain!r} must be a per-sample gain in [0, 1)")
        if not (np.isfinite(capture_range) and capture_range >= 1):
            raise ConfigurationError(f"capture_range: {capture_range!r} must be >= 1 (a multiple of land_tol)")
        self.arm = arm
        self.law = SampledZnwLaw(arm, dt, guidance=True, guide_latest=True)
        self.law.set_plan(plan.q0, plan.qf, _switch_positions(plan))
        self.qf = plan.qf
        self.dt = dt
        self.capture_bandwidth = float(capture_bandwidth)
        self.capture_range = float(capture_range)
        self.residual_gain = float(residual_gain)
        self._retry_at = 0
        self.every = max(1, int(round(period / dt)))
        self.replanner = replanner
        self.plan: ZnwResult | None = plan
        self.land_tol = land_tol
        self.margin = float(margin)
        self.coupled_margin = max(float(coupled_margin), self.margin)
        self.delay = int(delay)
        gravity = bool(np.any(np.abs(np.array(pin.computeGeneralizedGravity(arm.model, arm.new_data(), plan.qf))) > 1e-9))
        if not adapt:
            self.estimator = None
        elif gravity and gravity_estimate:
            self.estimator = GravityAuthorityEstimator(arm, dt)
        else:
            self.estimator = AuthorityEstimator(arm, dt, prior_weight)
        self.data = arm.new_data()
        self._k = 0
        self._sent: deque = deque(maxlen=self.delay + 1)  # (τ, bang) of the last delay + 1 samples
        self._held_sent: deque = deque(maxlen=self.delay + 1)
        self._prev_meas: tuple[np.ndarray, np.ndarray] | None = None
        #: Disturbance observer of the held joints: the torque error e = RNEA_model(measured motion)/ρ − τ
        #: (first-order filter, gain :attr:`OBSERVER_GAIN` per sample); the held joints get τ_hold − e.
        self.disturbance = np.zeros(arm.n)
        #: Moving joints: filtered model-equivalent torque residual RNEA_model(measured) − ρ·τ − γ·g, N·m or N.
        self.residual = np.zeros(arm.n)
        self.n_replans = 0
        self.n_cold = 0
        self.replan_time_s = 0.0
        self.failures = 0

    def at_rest(self, q: np.ndarray, tau: np.ndarray) -> None:
        if isinstance(self.estimator, GravityAuthorityEstimator):
            self.estimator.at_rest(q, tau)

    def _bias(self, q: np.ndarray) -> np.ndarray:
        """Model-equivalent gravity error γ∘g(q) of the estimate, N·m or N (zero without one)."""
        est = self.estimator
        if isinstance(est, GravityAuthorityEstimator):
            return est.gamma * est.gravity(q)
        return np.zeros(self.arm.n)

    def _rho(self) -> np.ndarray:
        return self.estimator.rho if self.estimator is not None else np.ones(self.arm.n)

    def _replan(self, q: np.ndarray, v: np.ndarray, cold: bool, landed: np.ndarray) -> None:
        rho = self._rho()
        # the margin goes to the joint that arrives last (the one the terminal guidance will land)
        last = np.zeros(self.arm.n, bool)
        margin = self.margin
        if self.plan is not None and self.plan.arrival_time is not None:
            at = np.where(np.isfinite(self.plan.arrival_time), self.plan.arrival_time, -np.inf)
            if np.isfinite(at).any():
                j = int(np.argmax(at))
                last[j] = True
                # other joints still moving while it decelerates: their motion (coupling) differs from the plan
                # as much as their estimates err, so the last joint's deceleration needs more headroom
                sw = self.plan.switch_time[j] if self.plan.switch_time is not None else np.nan
                others = np.delete(at, j)
                if np.isfinite(sw) and np.any(others > sw):
                    margin = self.coupled_margin
        # the planner's bound: the decelerating authority rho*tau_max - s*gamma*g at the mean of here and the target
        b = rho * self.arm.effort_limit - self.law.direction * self._bias(0.5 * (q + self.qf))
        # (decelerating joints: also the coupling residual measured over their deceleration so far)
        dec = self.law.modes == _DECEL
        b = b - np.where(dec, self.law.direction * self.residual, 0.0)
        scale = np.maximum(b, 0.5 * rho * self.arm.effort_limit) / self.arm.effort_limit
        # decelerating joints: that full bang, or under terminal guidance the fraction of it they actually use;
        # the others: x (1 - margin) on the joint arriving last
        scale = np.where(dec, scale * np.minimum(1.0, self.law.decel_fraction), scale * np.where(last, 1.0 - margin, 1.0))
        arm_est = dataclasses.replace(self.arm, effort_limit=self.arm.effort_limit * scale)
        qp = np.where(landed, self.qf, q)
        vp = np.where(landed, 0.0, v)
        t0 = time.perf_counter()
        try:
            p = self.replanner(arm_est, qp, vp, self.qf, None if cold else self.plan)
        except Exception:  # noqa: BLE001 - a failed re-plan keeps the current switches
            self.failures += 1
            return
        finally:
            self.replan_time_s += time.perf_counter() - t0
        self.n_replans += 1
        self.n_cold += int(cold)
        if p.status != "solved" and not cold:
            # the warm re-plan keeps decelerating joints decelerating: where one would stop short, a cold
            # solve from the moving state may re-accelerate it; where it overshoots, nothing can help
            self._replan(q, v, True, landed)
            return
        if p.status != "solved":
            self.failures += 1
            return
        self.plan = p
        if cold:
            self.law.set_plan(q, self.qf, _switch_positions(p), held=landed)
        else:
            self.law.update_switches(p.switch_position)

    def _capture(self, q: np.ndarray, v: np.ndarray, held: np.ndarray) -> np.ndarray:
        """The capture law's torque on top of the holding torque (zero on the moving joints), N·m or N."""
        out = np.zeros(self.arm.n)
        S = held_inertia(self.arm.model, self.data, q, held)
        rho = self._rho()[held]
        a_max = rho * self.arm.effort_limit[held] / np.diag(S)
        a_des = capture_acceleration(q[held], v[held], self.qf[held], self.capture_bandwidth, a_max)
        out[held] = S @ a_des / rho
        return out

    def _observe(self, q: np.ndarray, v: np.ndarray) -> None:
        prev, self._prev_meas = self._prev_meas, (q.copy(), v.copy())
        if prev is None or len(self._sent) < self._sent.maxlen:
            return
        tau, _ = self._sent[0]
        held = self._held_sent[0]
        qm, vm = 0.5 * (q + prev[0]), 0.5 * (v + prev[1])
        a = (v - prev[1]) / self.dt
        tau_eq = (np.array(pin.rnea(self.arm.model, self.data, qm, vm, a)) - self._bias(qm)) / self._rho()
        e = tau_eq - tau
        if self.residual_gain > 0:
            # moving joints: the model-equivalent torque the plant needed beyond rho*tau + gamma*g (coupling error)
            gr = self.residual_gain
            self.residual = np.where(held, 0.0, (1.0 - gr) * self.residual + gr * self._rho() * e)
        if not held.any():
            self.disturbance[:] = 0.0
            return
        g = self.OBSERVER_GAIN
        self.disturbance = np.where(held, (1.0 - g) * self.disturbance + g * e, 0.0)

    def _predict(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state now, from the measurement ``delay`` samples old and the commands sent since."""
        if self.delay == 0 or len(self._sent) == 0:
            return q, v
        rho = self._rho()
        model, data = self.arm.model, self.data
        h = self.dt
        for tau, _ in list(self._sent)[-self.delay:]:
            u = rho * tau + self._bias(q)
            a1 = pin.aba(model, data, q, v, u)
            a2 = pin.aba(model, data, q + 0.5 * h * v, v + 0.5 * h * a1, u)
            a3 = pin.aba(model, data, q + 0.5 * h * (v + 0.5 * h * a1), v + 0.5 * h * a2, u)
            a4 = pin.aba(model, data, q + h * (v + 0.5 * h * a2), v + h * a3, u)
            q, v = q + h * v + h * h / 6.0 * (a1 + a2 + a3), v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q, v

    def command(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        law = self.law
        if self.estimator is not None:
            # the measured change is over the sample delay + 1 samples ago: pair it with the torque sent then
            old = self._sent[0] if len(self._sent) == self._sent.maxlen else (None, None)
            self.estimator.update(q, v, *old)
        self._observe(q, v)
        q, v = self._predict(q, v)
        held = law.modes == _HELD
        stray = held & (np.abs(q - self.qf) > self.capture_range * self.land_tol)
        on_schedule = self._k % self.every == 0
        if stray.any() and held.all() and on_schedule and self._k >= self._retry_at:
            # a large excursion of a held joint: a new ZNW motion (cold: it resets the others too)
            fails = self.failures
            self._replan(q, v, True, held & ~stray)
            if self.failures > fails:
                self._retry_at = self._k + self.RETRY_AFTER * self.every
        elif on_schedule and np.any(law.modes == _ACCEL):
            self._replan(q, v, False, held)  # held joints: planned at their target (the capture law holds them)
        self._k += 1
        rho = self._rho()
        law.authority = rho
        law.hold_scale = 1.0 / rho
        law.bias = self._bias(q)
        # moving joints: the law predicts (sub-sample switch/stop, terminal guidance) with the measured residual too
        law.bias = law.bias + np.where(law.modes == _HELD, 0.0, self.residual)
        before = law.modes.copy()
        tau = law.command(t, q, v)
        after = law.modes
        hold_now = after == _HELD
        if hold_now.any():
            base = tau - self.disturbance
            corr = self._capture(q, v, hold_now)
            lam = _fit_scale(base[hold_now], corr[hold_now], self.arm.effort_limit[hold_now])
            tau = np.where(hold_now, np.clip(base + lam * corr, -self.arm.effort_limit, self.arm.effort_limit), tau)
        bang = (before == after) & (after != _HELD) & (np.abs(np.abs(tau) - self.arm.effort_limit) < 1e-12)
        self._sent.append((tau.copy(), bang))
        self._held_sent.append(hold_now.copy())
        return tau

    @property
    def znw_end_time(self) -> float:
        return self.law.all_held_time

    def info(self) -> dict:
        return {"replans": self.n_replans, "cold_replans": self.n_cold, "replan_failures": self.failures,
                "replan_time_s": self.replan_time_s, "authority": self._rho().tolist()}


class OpenLoopController(Controller):
    """Plays back ``schedule(t0, t1)``: the mean torque over each sample [t0, t1) (N·m or N)."""

    def __init__(self, name: str, schedule: Callable[[float, float], np.ndarray], dt: float) -> None:
        self.name = name
        self.schedule = schedule
        self.dt = dt

    def command(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.schedule(t, t + self.dt)


def znw_torque_schedule(arm: Arm, plan: ZnwResult) -> Callable[[float, float], np.ndarray]:
    """Sample means of the nominal ZNW torque (``plan.trajectory``), then the holding torque at qf.

    Raises:
        ValueError: the plan has no trajectory (solve with ``trajectory=True``).
    """
    tr = plan.trajectory
    if tr is None:
        raise ValueError("plan: no trajectory; solve_znw(..., trajectory=True)")
    t = np.asarray(tr.t, float)
    tau = np.asarray(tr.tau, float)
    data = arm.new_data()
    hold = holding_torque(arm.model, data, plan.qf, np.zeros(arm.n), np.ones(arm.n, bool), np.zeros(arm.n))
    dtk = np.diff(t)
    cum = np.vstack([np.zeros(arm.n), np.cumsum(0.5 * (tau[1:] + tau[:-1]) * dtk[:, None], axis=0)])
    tf = float(t[-1])

    def integral(x: float) -> np.ndarray:
        if x <= tf:
            return np.array([np.interp(x, t, cum[:, j]) for j in range(arm.n)])
        return cum[-1] + hold * (x - tf)

    def schedule(t0: float, t1: float) -> np.ndarray:
        return (integral(t1) - integral(t0)) / (t1 - t0)

    return schedule
