"""znw-pin: near-minimum-time zero-net-work (ZNW) control of robot manipulators on Pinocchio.

The library logger ``logging.getLogger("znw_pin")`` is silent unless the application configures
logging.
"""

from __future__ import annotations

import logging

from .arm import Arm, available_arms, load_arm, thesis_arm_names
from .exceptions import (
    ArmNotFoundError,
    CaseNotFoundError,
    ConfigurationError,
    EffortLimitError,
    UnknownJointError,
    UnsupportedJointError,
    ZnwError,
)
from .holding import holding_torque
from .pd import PdResult, simulate_pd
from .result import TerminalError, Trajectory, ZnwResult
from .replan import replan
from .solver import ThesisSearchOptions, arm_velocity_limit, simulate_policy, solve_znw
from .work import LinkWork, link_work

__all__ = [
    "Arm",
    "load_arm",
    "available_arms",
    "thesis_arm_names",
    "solve_znw",
    "replan",
    "arm_velocity_limit",
    "simulate_policy",
    "ThesisSearchOptions",
    "ZnwResult",
    "TerminalError",
    "Trajectory",
    "LinkWork",
    "link_work",
    "holding_torque",
    "simulate_pd",
    "PdResult",
    "ZnwError",
    "ArmNotFoundError",
    "UnknownJointError",
    "UnsupportedJointError",
    "EffortLimitError",
    "ConfigurationError",
    "CaseNotFoundError",
]

__version__ = "0.1.0"

logging.getLogger(__name__).addHandler(logging.NullHandler())
