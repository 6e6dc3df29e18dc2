"""Monte Carlo runs of several controllers on randomly perturbed plants, and their summary tables.

Run r draws (from ``numpy.random.default_rng([seed, r])``) a plant (:func:`perturbed_plant`, link
mass, centre of mass and inertia each scaled in [1 − mismatch, 1 + mismatch]), the sensor noise and
the disturbance realisation; every controller meets the *same* plant, noise and disturbance (common
random numbers). With ``reference=True`` the ZNW t_f of each true plant is solved too, so that each
controller's motion time can be compared with the ZNW motion the plant itself allows.

Units: positions rad or m, times s.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..arm import Arm
from ..exceptions import ConfigurationError
from ..result import ZnwResult, json_float
from ..solver import solve_znw
from .controllers import (
    REPLAN_RULE,
    THESIS_SWITCH_RULE,
    Controller,
    OpenLoopController,
    PidController,
    ReplanZnwController,
    ThesisZnwController,
    znw_torque_schedule,
)
from .disturbances import Disturbance, NoDisturbance
from .gains import PidGains, default_gains
from .loop import LoopRun, LoopSettings, simulate_loop
from .plant import nominal_plant, perturbed_plant
from .replanner import engine_replanner

__all__ = ["ControllerSpec", "ControllerSummary", "MonteCarloResult", "run_monte_carlo", "library_controllers",
           "CONTROLLER_NAMES"]

#: Controller names of the command line, in table order.
CONTROLLER_NAMES = ("thesis", "replan", "pd", "open-loop-emtc", "open-loop-znw")


@dataclass(frozen=True)
class Context:
    """What a controller factory gets: the controller's model, the motion, the offline plan, the gains."""

    arm: Arm
    q0: np.ndarray
    qf: np.ndarray
    plan: ZnwResult
    gains: PidGains
    dt: float


@dataclass(frozen=True)
class ControllerSpec:
    """A named controller factory; ``open_loop`` controllers get the shorter horizon 2·t_f + 0.5 s."""

    name: str
    build: Callable[[Context], Controller]
    open_loop: bool = False


def library_controllers(replan_period: float = 0.01) -> dict[str, ControllerSpec]:
    """The controllers of this package (EMTC playback is :func:`ocp.playback.emtc_playback_spec`)."""
    return {
        "thesis": ControllerSpec("thesis", lambda c: ThesisZnwController(c.arm, c.plan, c.gains, c.dt)),
        "replan": ControllerSpec("replan", lambda c: ReplanZnwController(c.arm, c.plan, c.gains, c.dt, engine_replanner(),
                                                                        period=replan_period)),
        "pd": ControllerSpec("pd", lambda c: PidController(c.arm, c.qf, c.gains, c.dt)),
        "open-loop-znw": ControllerSpec("open-loop-znw", lambda c: OpenLoopController(
            "open-loop-znw", znw_torque_schedule(c.arm, c.plan), c.dt), open_loop=True),
    }


def _median(x: list[float]) -> float:
    a = np.asarray([v for v in x if math.isfinite(v)], float)
    return float(np.median(a)) if a.size else float("nan")


def _max(x: list[float]) -> float:
    a = np.asarray([v for v in x if math.isfinite(v)], float)
    return float(np.max(a)) if a.size else float("nan")


@dataclass
class ControllerSummary:
    """One controller over the runs (times s, errors rad or m).

    ``landed_fraction``: runs that land (see :mod:`~znw_pin.closed_loop.landing`);
    ``final_error_max``: max over runs of max_i |q_i − qf_i| at the end of the run;
    ``settling_time_median``, ``motion_time_median``: medians over the runs that got there;
    ``peak_torque_ratio_max``: max over runs of the peak |commanded τ|/bound (saturated above 1);
    ``motion_time_ratio_max``: max over landed runs of motion time / ZNW t_f of the true plant
    (nan without reference); ``error_at_tf_max``: max over runs of the error at the nominal t_f;
    ``pd_takeover_fraction``: runs where the PD/PID took over (thesis scheme).
    """

    name: str
    runs: int
    landed_fraction: float
    final_error_max: float
    settling_time_median: float
    motion_time_median: float
    peak_torque_ratio_max: float
    motion_time_ratio_max: float = float("nan")
    error_at_tf_max: float = float("nan")
    pd_takeover_fraction: float = 0.0
    wall_time_per_simulated_s_median: float = float("nan")
    per_run: list[dict[str, Any]] = field(default_factory=list, repr=False)

    def to_dict(self, per_run: bool = False) -> dict[str, Any]:
        """JSON-ready dict (the public keys first)."""
        out = {"name": self.name, "runs": self.runs, "landed_fraction": self.landed_fraction,
               "final_error_max": json_float(self.final_error_max),
               "settling_time_median": json_float(self.settling_time_median),
               "motion_time_median": json_float(self.motion_time_median),
               "peak_torque_ratio_max": json_float(self.peak_torque_ratio_max),
               "motion_time_ratio_max": json_float(self.motion_time_ratio_max),
               "error_at_tf_max": json_float(self.error_at_tf_max),
               "pd_takeover_fraction": self.pd_takeover_fraction,
               "wall_time_per_simulated_s_median": json_float(self.wall_time_per_simulated_s_median)}
        if per_run:
            out["per_run"] = self.per_run
        return out


@dataclass
class MonteCarloResult:
    """Summaries per controller, the settings, the nominal plan and (optionally) the runs themselves."""

    controllers: list[ControllerSummary]
    settings: dict[str, Any]
    plan: ZnwResult
    runs: dict[str, list[LoopRun]] = field(default_factory=dict, repr=False)
    reference_tf: list[float] = field(default_factory=list)

    def to_dict(self, per_run: bool = False) -> dict[str, Any]:
        """``{"controllers": [...], "settings": {...}}`` (public contract)."""
        return {"controllers": [c.to_dict(per_run) for c in self.controllers], "settings": self.settings}

    def table(self) -> str:
        """The summary table, one row per controller."""
        head = (f"{'controller':<16}{'runs':>5}{'landed':>8}{'final err max':>15}{'settle med':>12}{'motion med':>12}"
                f"{'motion/ZNW_true max':>21}{'err@tf max':>12}{'peak|tau|':>10}{'PD on':>7}")
        lines = [head, "-" * len(head)]
        for c in self.controllers:
            lines.append(f"{c.name:<16}{c.runs:>5}{100 * c.landed_fraction:>7.0f}%{c.final_error_max:>15.2e}"
                         f"{c.settling_time_median:>12.4f}{c.motion_time_median:>12.4f}{c.motion_time_ratio_max:>21.4f}"
                         f"{c.error_at_tf_max:>12.2e}{c.peak_torque_ratio_max:>10.3f}{100 * c.pd_takeover_fraction:>6.0f}%")
        return "\n".join(lines)


def _error_at(run: LoopRun, t: float, qf: np.ndarray) -> float:
    k = min(int(np.searchsorted(run.t, t)), run.t.size - 1)
    return float(np.max(np.abs(run.q[k] - qf)))


def run_monte_carlo(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None, specs: Sequence[ControllerSpec], *,
                    settings: LoopSettings | None = None, runs: int = 1, seed: int = 0, mismatch: float = 0.0,
                    disturbance: Disturbance | None = None, reference: bool = True, keep_runs: bool = False,
                    plan: ZnwResult | None = None, progress: Callable[[int], None] | None = None,
                    plant_options: dict[str, Any] | None = None) -> MonteCarloResult:
    """Run every controller of ``specs`` on ``runs`` plants and summarise.

    Args:
        arm: The controller's model (the plants are drawn around it).
        q0, qf: Rest-to-rest motion, rad or m (qf default zeros).
        specs: Controllers (see :func:`library_controllers`, :func:`ocp.playback.emtc_playback_spec`).
        settings: Loop settings; default horizon t_end = 5·t_f + 1 s of the nominal ZNW plan.
        runs, seed: Number of runs and the seed of run r's generator ``default_rng([seed, r])``.
        mismatch: Link parameter scale range (0.2 = ±20 %); 0: every run on the nominal plant.
        disturbance: Torque disturbance (drawn per run for a random one).
        reference: Also solve the ZNW t_f of each true plant (for ``motion_time_ratio_max``).
        keep_runs: Keep the :class:`LoopRun` objects (``result.runs``).
        plan: The offline ZNW plan on the model (default: solved here, torque bounds only).
        progress: Called with 1 after each (run, controller).
        plant_options: damping=, coulomb=, armature= of the plant (default: the URDF's).

    Raises:
        ConfigurationError: no controllers, runs < 1, or the nominal ZNW plan is not solved.
    """
    if not specs:
        raise ConfigurationError("controllers: give at least one controller")
    if int(runs) != runs or runs < 1:
        raise ConfigurationError(f"runs: {runs!r} must be a whole number >= 1")
    q0a = arm.as_configuration(q0, "q0")
    qfa = arm.as_configuration(np.zeros(arm.n) if qf is None else qf, "qf")
    if plan is None:
        plan = solve_znw(arm, q0a, qfa, velocity_limits=False)
    if not plan.found:
        raise ConfigurationError(f"q0/qf: the offline ZNW plan is not solved ({plan.status}: {plan.message}); "
                                 "choose a reachable motion")
    base = settings if settings is not None else LoopSettings(t_end=5.0 * plan.tf + 1.0)
    dist = disturbance if disturbance is not None else NoDisturbance()
    gains = default_gains(arm, qfa)
    ctx = Context(arm, q0a, qfa, plan, gains, base.dt)
    popts = plant_options or {}
    per: dict[str, list[dict[str, Any]]] = {s.name: [] for s in specs}
    kept: dict[str, list[LoopRun]] = {s.name: [] for s in specs}
    ref_tf: list[float] = []
    for r in range(int(runs)):
        rng = np.random.default_rng([seed, r])
        plant = perturbed_plant(arm, mismatch, rng, **popts) if mismatch > 0 else nominal_plant(arm, **popts)
        tf_true = plan.tf
        if reference and mismatch > 0:
            ref = solve_znw(plant.arm, q0a, qfa, velocity_limits=False, engine="scipy", resimulate=False, trajectory=False)
            tf_true = ref.tf if ref.found else float("nan")
        ref_tf.append(tf_true)
        run_seed = int(rng.integers(2**31))
        for spec in specs:
            st = base
            if spec.open_loop:
                st = LoopSettings(**{**base.__dict__, "t_end": min(base.t_end, 2.0 * plan.tf + 0.5)})
            run = simulate_loop(plant, spec.build(ctx), q0a, qfa, st, np.random.default_rng(run_seed), dist)
            L = run.landing
            per[spec.name].append({
                "run": r, "landed": L.landed, "final_error": L.final_error, "motion_time": L.motion_time,
                "settling_time": L.settling_time, "peak_torque_ratio": run.peak_torque_ratio,
                "takeover_time": run.takeover_time, "znw_end_time": run.znw_end_time, "reference_tf": tf_true,
                "error_at_tf": _error_at(run, plan.tf, qfa), "wall_time_s": run.wall_time_s,
                "simulated_s": float(run.t[-1]), "plant_scales": plant.scales.to_dict(), **run.info})
            if keep_runs:
                kept[spec.name].append(run)
            if progress is not None:
                progress(1)
    summaries = []
    for spec in specs:
        rows = per[spec.name]
        landed = [x for x in rows if x["landed"]]
        summaries.append(ControllerSummary(
            name=spec.name, runs=len(rows), landed_fraction=len(landed) / len(rows),
            final_error_max=_max([x["final_error"] for x in rows]),
            settling_time_median=_median([x["settling_time"] for x in landed]),
            motion_time_median=_median([x["motion_time"] for x in landed]),
            peak_torque_ratio_max=_max([x["peak_torque_ratio"] for x in rows]),
            motion_time_ratio_max=_max([x["motion_time"] / x["reference_tf"] for x in landed]) if reference else float("nan"),
            error_at_tf_max=_max([x["error_at_tf"] for x in rows]),
            pd_takeover_fraction=float(np.mean([math.isfinite(x["takeover_time"]) for x in rows])),
            wall_time_per_simulated_s_median=_median([x["wall_time_s"] / x["simulated_s"] for x in rows]),
            per_run=rows))
    settings_out = {
        "arm": arm.name, "joints": list(arm.joint_names), "q0": q0a.tolist(), "qf": qfa.tolist(),
        "rate_hz": base.rate, "substeps": base.substeps, "t_end": base.t_end, "mismatch": mismatch,
        "position_noise": base.position_noise, "velocity_noise": base.velocity_noise, "delay_samples": base.delay,
        "rate_limit": base.rate_limit, "lag": base.lag, "disturbance": dist.describe(), "runs": int(runs), "seed": seed,
        "nominal_tf": plan.tf, "nominal_switch_position": [json_float(x) for x in plan.switch_position],
        "criterion": base.criterion.to_dict(), "thesis_switch_rule": THESIS_SWITCH_RULE, "replan_rule": REPLAN_RULE,
        "gains": gains.to_dict(), "reference": "ZNW t_f solved on each true plant" if reference else None,
    }
    return MonteCarloResult(summaries, settings_out, plan, kept if keep_runs else {}, ref_tf)
