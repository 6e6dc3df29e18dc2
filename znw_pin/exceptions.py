"""Exceptions raised by :mod:`znw_pin`.

Every error names the offending field and, where there is one, the fix.
"""

from __future__ import annotations

__all__ = [
    "ZnwError",
    "ArmNotFoundError",
    "UnknownJointError",
    "UnsupportedJointError",
    "EffortLimitError",
    "ConfigurationError",
    "CaseNotFoundError",
]


class ZnwError(Exception):
    """Base class of every error raised by znw_pin."""


class ArmNotFoundError(ZnwError):
    """The arm spec is neither a thesis arm, a URDF path, nor an example-robot-data robot."""


class UnknownJointError(ZnwError):
    """A joint name given by the user is not in the model."""


class UnsupportedJointError(ZnwError, ValueError):
    """A joint that cannot be moved along one coordinate (free-flyer, spherical, planar...).

    Attributes:
        joint_name: Name of the offending joint (None if unknown).
        joint_type: Its Pinocchio type (``JointModel.shortname()``).
        joint_id: Its joint index in the model.
    """

    def __init__(self, message: str, *, joint_name: str | None = None, joint_type: str | None = None,
                 joint_id: int | None = None) -> None:
        super().__init__(message)
        self.joint_name = joint_name
        self.joint_type = joint_type
        self.joint_id = joint_id


class EffortLimitError(ZnwError):
    """A torque/force bound is missing, zero, negative or not finite."""


class ConfigurationError(ZnwError):
    """A configuration (q0, qf, locked joints, gravity) is malformed or outside the joint limits."""


class CaseNotFoundError(ZnwError):
    """A thesis case id is not in the cases file."""
