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
import multiprocessing as mp
import os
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
    delay: int = 0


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
                                                                        period=replan_period, delay=c.delay)),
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
    ``pd_takeover_fraction``: runs where the PD/PID took over (thesis scheme);
    ``motion_time_ratio_median``: median of that ratio; ``on_time_fraction``: runs that land AND have
    motion time <= 1.05 x the true plant's ZNW t_f (nan without reference).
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
    motion_time_ratio_median: float = float("nan")
    on_time_fraction: float = float("nan")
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
               "wall_time_per_simulated_s_median": json_float(self.wall_time_per_simulated_s_median),
               "motion_time_ratio_median": json_float(self.motion_time_ratio_median),
               "on_time_fraction": json_float(self.on_time_fraction)}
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
                f"{'motion/ZNW_true med':>20}{'max':>8}{'<=1.05':>8}{'err@tf max':>12}{'peak|tau|':>10}{'PD on':>7}")
        lines = [head, "-" * len(head)]
        for c in self.controllers:
            lines.append(f"{c.name:<16}{c.runs:>5}{100 * c.landed_fraction:>7.0f}%{c.final_error_max:>15.2e}"
                         f"{c.settling_time_median:>12.4f}{c.motion_time_median:>12.4f}{c.motion_time_ratio_median:>20.4f}"
                         f"{c.motion_time_ratio_max:>8.4f}{100 * c.on_time_fraction:>7.0f}%"
                         f"{c.error_at_tf_max:>12.2e}{c.peak_torque_ratio_max:>10.3f}{100 * c.pd_takeover_fraction:>6.0f}%")
        return "\n".join(lines)


def _error_at(run: LoopRun, t: float, qf: np.ndarray) -> float:
    k = min(int(np.searchsorted(run.t, t)), run.t.size - 1)
    return float(np.max(np.abs(run.q[k] - qf)))


@dataclass
class _Job:
    arm: Arm
    q0: np.ndarray
    qf: np.ndarray
    specs: list[ControllerSpec]
    base: LoopSettings
    dist: Disturbance
    ctx: Context
    plant_options: dict[str, Any]
    seed: int
    mismatch: float
    reference: bool
    reference_engine: str
    keep_runs: bool
    plan: ZnwResult


def _engine_name(engine: str, arm: Arm) -> str:
    return ("vm" if arm.n <= 2 else "scipy") if engine == "auto" else engine


def _reference_tf(job: _Job, plant_arm: Arm) -> float:
    eng = _engine_name(job.reference_engine, job.arm)
    kw = dict(velocity_limits=False, resimulate=False, trajectory=False)
    if eng == "scipy":
        ref = solve_znw(plant_arm, job.q0, job.qf, engine="scipy", **kw)
    else:
        old = os.environ.get("ZNW_PIN_NO_COMPILE")
        os.environ["ZNW_PIN_NO_COMPILE"] = "1"  # the VM: no C compile of a library per perturbed model
        try:
            ref = solve_znw(plant_arm, job.q0, job.qf, **kw)
        finally:
            if old is None:
                os.environ.pop("ZNW_PIN_NO_COMPILE", None)
            else:
                os.environ["ZNW_PIN_NO_COMPILE"] = old
    return ref.tf if ref.found else float("nan")


def _one_run(job: _Job, r: int) -> tuple[dict[str, dict[str, Any]], dict[str, LoopRun], float, float]:
    rng = np.random.default_rng([job.seed, r])
    plan = job.plan
    popts = job.plant_options
    plant = perturbed_plant(job.arm, job.mismatch, rng, **popts) if job.mismatch > 0 else nominal_plant(job.arm, **popts)
    tf_true = plan.tf
    wall = 0.0
    if job.reference and job.mismatch > 0:
        t0 = time.perf_counter()
        tf_true = _reference_tf(job, plant.arm)
        wall = time.perf_counter() - t0
    run_seed = int(rng.integers(2**31))
    rows: dict[str, dict[str, Any]] = {}
    kept: dict[str, LoopRun] = {}
    for spec in job.specs:
        st = job.base
        if spec.open_loop:
            st = LoopSettings(**{**job.base.__dict__, "t_end": min(job.base.t_end, 2.0 * plan.tf + 0.5)})
        run = simulate_loop(plant, spec.build(job.ctx), job.q0, job.qf, st, np.random.default_rng(run_seed), job.dist)
        L = run.landing
        rows[spec.name] = {
            "run": r, "landed": L.landed, "final_error": L.final_error, "motion_time": L.motion_time,
            "settling_time": L.settling_time, "peak_torque_ratio": run.peak_torque_ratio,
            "takeover_time": run.takeover_time, "znw_end_time": run.znw_end_time, "reference_tf": tf_true,
            "error_at_tf": _error_at(run, plan.tf, job.qf), "wall_time_s": run.wall_time_s,
            "simulated_s": float(run.t[-1]), "plant_scales": plant.scales.to_dict(), **run.info}
        if job.keep_runs:
            kept[spec.name] = run
    return rows, kept, tf_true, wall


_FORK_JOB: _Job | None = None


def _fork_run(r: int):
    assert _FORK_JOB is not None
    return _one_run(_FORK_JOB, r)


def _map_runs(job: _Job, runs: range, workers: int, progress):
    """Run results in run order; ``workers`` > 1: a fork process pool (the job, lambdas included, is
    inherited, not pickled)."""
    nspec = len(job.specs)
    if workers <= 1 or len(runs) == 1 or "fork" not in mp.get_all_start_methods():
        for r in runs:
            out = _one_run(job, r)
            if progress is not None:
                progress(nspec)
            yield out
        return
    global _FORK_JOB
    _FORK_JOB = job
    try:
        with mp.get_context("fork").Pool(min(workers, len(runs))) as pool:
            for out in pool.imap(_fork_run, runs):
                if progress is not None:
                    progress(nspec)
                yield out
    finally:
        _FORK_JOB = None


def run_monte_carlo(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None, specs: Sequence[ControllerSpec], *,
                    settings: LoopSettings | None = None, runs: int = 1, seed: int = 0, mismatch: float = 0.0,
                    disturbance: Disturbance | None = None, reference: bool = True, keep_runs: bool = False,
                    plan: ZnwResult | None = None, progress: Callable[[int], None] | None = None,
                    plant_options: dict[str, Any] | None = None, workers: int = 1,
                    reference_engine: str = "auto", first_run: int = 0,
                    on_run: Callable[[dict[str, dict[str, Any]]], None] | None = None) -> MonteCarloResult:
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
        first_run: Index of the first run (runs first_run … first_run + runs − 1: a Monte Carlo in blocks).
        on_run: Called with ``{controller: row}`` after each run (e.g. to save rows as they come).
        workers: Processes (fork) the runs are spread over; 1: in this process. Results do not
            depend on it (each run has its own generator).
        reference_engine: Engine of the true-plant ZNW reference: "vm" (CasADi VM: no C compile per
            perturbed model; fastest on small arms), "scipy" (event-located DOP853 on ``pin.aba``) or
            "auto" (VM up to 2 joints, else scipy). The C engine is never used there: it would compile
            a library per perturbed model.

    Raises:
        ConfigurationError: no controllers, runs < 1, or the nominal ZNW plan is not solved.
    """
    if not specs:
        raise ConfigurationError("controllers: give at least one controller")
    if int(runs) != runs or runs < 1:
        raise ConfigurationError(f"runs: {runs!r} must be a whole number >= 1")
    if int(workers) != workers or workers < 1:
        raise ConfigurationError(f"workers: {workers!r} must be a whole number >= 1")
    if reference_engine not in ("auto", "vm", "scipy"):
        raise ConfigurationError(f"reference_engine: {reference_engine!r} is not one of 'auto', 'vm', 'scipy'")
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
    ctx = Context(arm, q0a, qfa, plan, gains, base.dt, base.delay)  # the replan controller knows the delay
    job = _Job(arm, q0a, qfa, list(specs), base, dist, ctx, plant_options or {}, seed, mismatch, reference,
               reference_engine, keep_runs, plan)
    per: dict[str, list[dict[str, Any]]] = {s.name: [] for s in specs}
    kept: dict[str, list[LoopRun]] = {s.name: [] for s in specs}
    ref_tf: list[float] = []
    ref_wall: list[float] = []
    for rows, runs_kept, tf_true, wall in _map_runs(job, range(int(first_run), int(first_run) + int(runs)), int(workers),
                                                    progress):
        if on_run is not None:
            on_run(rows)
        ref_tf.append(tf_true)
        ref_wall.append(wall)
        for name in per:
            per[name].append(rows[name])
            if keep_runs:
                kept[name].append(runs_kept[name])
    summaries = summarize(per, reference)
    return _finish(arm, q0a, qfa, base, dist, plan, gains, summaries, kept, ref_tf, ref_wall, runs, seed, mismatch,
                   reference, reference_engine, workers, keep_runs)


def summarize(per: dict[str, list[dict[str, Any]]], reference: bool = True) -> list[ControllerSummary]:
    """Summaries from per-run rows (``{controller: [row of run r, ...]}``, rows as in ``per_run``)."""
    summaries = []
    for name, rows in per.items():
        landed = [x for x in rows if x["landed"]]
        summaries.append(ControllerSummary(
            name=name, runs=len(rows), landed_fraction=len(landed) / len(rows),
            final_error_max=_max([x["final_error"] for x in rows]),
            settling_time_median=_median([x["settling_time"] for x in landed]),
            motion_time_median=_median([x["motion_time"] for x in landed]),
            peak_torque_ratio_max=_max([x["peak_torque_ratio"] for x in rows]),
            motion_time_ratio_max=_max([x["motion_time"] / x["reference_tf"] for x in landed]) if reference else float("nan"),
            error_at_tf_max=_max([x["error_at_tf"] for x in rows]),
            pd_takeover_fraction=float(np.mean([math.isfinite(x["takeover_time"]) for x in rows])),
            wall_time_per_simulated_s_median=_median([x["wall_time_s"] / x["simulated_s"] for x in rows]),
            motion_time_ratio_median=_median([x["motion_time"] / x["reference_tf"] for x in landed]) if reference else float("nan"),
            on_time_fraction=(float(np.mean([x["landed"] and x["motion_time"] <= 1.05 * x["reference_tf"] for x in rows]))
                              if reference else float("nan")),
            per_run=rows))
    return summaries


def _finish(arm, q0a, qfa, base, dist, plan, gains, summaries, kept, ref_tf, ref_wall, runs, seed, mismatch, reference,
            reference_engine, workers, keep_runs) -> MonteCarloResult:
    settings_out = {
        "arm": arm.name, "joints": list(arm.joint_names), "q0": q0a.tolist(), "qf": qfa.tolist(),
        "rate_hz": base.rate, "substeps": base.substeps, "t_end": base.t_end, "mismatch": mismatch,
        "position_noise": base.position_noise, "velocity_noise": base.velocity_noise, "delay_samples": base.delay,
        "rate_limit": base.rate_limit, "lag": base.lag, "disturbance": dist.describe(), "runs": int(runs), "seed": seed,
        "nominal_tf": plan.tf, "nominal_switch_position": [json_float(x) for x in plan.switch_position],
        "criterion": base.criterion.to_dict(), "thesis_switch_rule": THESIS_SWITCH_RULE, "replan_rule": REPLAN_RULE,
        "gains": gains.to_dict(),
        "reference": (f"ZNW t_f solved on each true plant ({_engine_name(reference_engine, arm)} engine, "
                      f"median {_median(ref_wall):.3f} s per plant)") if reference and mismatch > 0 else None,
        "workers": int(workers),
    }
    return MonteCarloResult(summaries, settings_out, plan, kept if keep_runs else {}, ref_tf)
