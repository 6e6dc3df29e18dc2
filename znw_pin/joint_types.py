"""The joint types that znw-pin moves: one coordinate each (nq = nv = 1)."""

from __future__ import annotations

__all__ = ["SUPPORTED_JOINT_TYPES"]

#: Pinocchio joint types (``JointModel.shortname()``) that ZNW, the symbolic dynamics and the OCP
#: drive, with their kind: "revolute" (rad, N·m) or "prismatic" (m, N).
SUPPORTED_JOINT_TYPES: dict[str, str] = {
    "JointModelRX": "revolute",
    "JointModelRY": "revolute",
    "JointModelRZ": "revolute",
    "JointModelRevoluteUnaligned": "revolute",
    "JointModelPX": "prismatic",
    "JointModelPY": "prismatic",
    "JointModelPZ": "prismatic",
    "JointModelPrismaticUnaligned": "prismatic",
}
