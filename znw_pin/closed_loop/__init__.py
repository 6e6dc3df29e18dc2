"""Closed-loop simulation of the online ZNW controller (thesis Sec. 6.3.2, Fig. 6.5) and its baselines.

A plant that may differ from the controller's model (:mod:`.plant`), a noisy, delayed sensor
(:mod:`.sensor`), a saturating, slew-rate-limited actuator (:mod:`.actuator`), torque disturbances
(:mod:`.disturbances`), the sampled ZNW law (:mod:`.sampled_law`), the controllers
(:mod:`.controllers`: thesis scheme with PD/PID backup, re-planning ZNW, PD/PID, open-loop playback),
the re-planning interface (:mod:`.replanner`), the online authority estimate (:mod:`.estimation`), the
loop (:mod:`.loop`), the landing criterion (:mod:`.landing`), Monte Carlo runs (:mod:`.monte_carlo`)
and the figures (:mod:`.figures`).

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, times s.
"""

from __future__ import annotations

from .actuator import Actuator
from .controllers import (
    REPLAN_RULE,
    THESIS_SWITCH_RULE,
    Controller,
    OpenLoopController,
    PidController,
    PidLaw,
    ReplanZnwController,
    ThesisZnwController,
    znw_torque_schedule,
)
from .disturbances import Disturbance, ImpulseDisturbance, NoDisturbance, RandomDisturbance, StepDisturbance, parse_disturbance
from .gains import PidGains, default_gains
from .landing import Landing, LandingCriterion, evaluate_landing
from .loop import LoopRun, LoopSettings, simulate_loop
from .monte_carlo import CONTROLLER_NAMES, ControllerSpec, ControllerSummary, MonteCarloResult, library_controllers, run_monte_carlo
from .plant import Plant, PlantScales, nominal_plant, perturbed_plant
from .replanner import Replanner, engine_replanner
from .sensor import Sensor

__all__ = [
    "Plant", "PlantScales", "nominal_plant", "perturbed_plant", "Sensor", "Actuator",
    "Disturbance", "NoDisturbance", "StepDisturbance", "ImpulseDisturbance", "RandomDisturbance", "parse_disturbance",
    "Controller", "PidLaw", "ThesisZnwController", "ReplanZnwController", "PidController", "OpenLoopController",
    "znw_torque_schedule", "THESIS_SWITCH_RULE", "REPLAN_RULE", "Replanner", "engine_replanner",
    "PidGains", "default_gains", "Landing", "LandingCriterion", "evaluate_landing",
    "LoopSettings", "LoopRun", "simulate_loop",
    "ControllerSpec", "ControllerSummary", "MonteCarloResult", "run_monte_carlo", "library_controllers",
    "CONTROLLER_NAMES",
]
