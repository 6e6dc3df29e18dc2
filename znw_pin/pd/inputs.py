"""Per-joint inputs of the PD baseline: one value for all joints or one per joint, and unit labels.

Units: the labels name the units of positions (rad or m), velocities (rad/s or m/s), kp (N·m/rad or
N/m) and kd (N·m·s/rad or N·s/m) for an arm's joints.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..exceptions import ConfigurationError

__all__ = ["UnitLabels", "unit_labels", "per_joint"]


class UnitLabels(NamedTuple):
    """Unit labels of one arm's PD quantities ("rad or m" style when revolute and prismatic joints mix)."""

    position: str
    velocity: str
    kp: str
    kd: str


def unit_labels(units: Sequence[str]) -> UnitLabels:
    """Labels for joints whose positions are in ``units`` (per joint "rad" or "m", :meth:`Arm.units`)."""
    kinds = set(units)
    if kinds == {"rad"}:
        return UnitLabels("rad", "rad/s", "N·m/rad", "N·m·s/rad")
    if kinds == {"m"}:
        return UnitLabels("m", "m/s", "N/m", "N·s/m")
    return UnitLabels("rad or m", "rad/s or m/s", "N·m/rad or N/m", "N·m·s/rad or N·s/m")


def per_joint(value: Any, name: str, joint_names: Sequence[str], unit: str, allow_zero: bool = False) -> np.ndarray:
    """A positive finite scalar (broadcast to every joint) or one value per joint, shape (n,).

    Args:
        value: The input.
        name: Its parameter name, for the error message.
        joint_names: The arm's joint names (n of them).
        unit: Its unit label, for the error message.
        allow_zero: Accept 0 as well.

    Raises:
        ConfigurationError: missing, the wrong length, non-finite or not positive.
    """
    n = len(joint_names)
    if value is None:
        raise ConfigurationError(
            f"{name}: required; give one value for all joints or {n} (one per joint {list(joint_names)}), in {unit}"
        )
    try:
        a = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{name}: expected a number or {n} numbers ({unit}), got {value!r}") from exc
    if a.size == 1:
        a = np.full(n, float(a[0]))
    elif a.size != n:
        raise ConfigurationError(f"{name}: expected 1 value or {n} (one per joint {list(joint_names)}), got {a.size}")
    for i, jn in enumerate(joint_names):
        ok = np.isfinite(a[i]) and (a[i] >= 0.0 if allow_zero else a[i] > 0.0)
        if not ok:
            need = ">= 0" if allow_zero else "> 0"
            raise ConfigurationError(f"{name}[{jn}] = {a[i]:g}: must be finite and {need} ({unit})")
    return a
