"""How a sweep names its arm: the load options, sent to the workers instead of the model itself.

Each worker process loads the arm once (:func:`load_cached`) and keeps it for every move it solves;
the compiled ZNW engine is cached on disk per arm (``$ZNW_PIN_CACHE``), so only the first worker
ever compiles it.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass
from typing import Any

from znw_pin import Arm, load_arm

from ..arguments import parse_locks, parse_number, parse_numbers

__all__ = ["ArmSpec", "load_cached"]


@dataclass(frozen=True)
class ArmSpec:
    """The arguments of :func:`znw_pin.load_arm` (units: N·m or N, rad/s or m/s, m/s²)."""

    name: str
    joints: tuple[str, ...] | None = None
    effort: tuple[float, ...] | None = None
    gravity: float | None = None
    locks: tuple[tuple[str, float], ...] | None = None
    velocity_limit: tuple[float, ...] | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "ArmSpec":
        """From the options of :func:`znw_app.arguments.add_arm_arguments`."""
        locks = parse_locks(args.lock)
        eff = parse_numbers(args.effort, "--effort")
        vl = parse_numbers(args.velocity_limit, "--velocity-limit")
        return cls(name=args.arm, joints=tuple(args.joints) if args.joints else None,
                   effort=tuple(eff) if eff else None,
                   gravity=parse_number(args.gravity, "--gravity") if args.gravity is not None else None,
                   locks=tuple(sorted(locks.items())) if locks else None,
                   velocity_limit=tuple(vl) if vl else None)

    def load(self) -> Arm:
        """Load the arm (raises the loader's ZnwError on a bad name, joint or bound)."""
        return load_arm(self.name, joints=list(self.joints) if self.joints else None,
                        effort=list(self.effort) if self.effort else None, gravity=self.gravity,
                        locked_configuration=dict(self.locks) if self.locks else None,
                        velocity_limit=list(self.velocity_limit) if self.velocity_limit else None)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (the sweep manifest)."""
        d = asdict(self)
        return {k: (list(map(list, v)) if k == "locks" and v else (list(v) if isinstance(v, tuple) else v))
                for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ArmSpec":
        """Inverse of :meth:`to_dict`."""
        def tup(v: Any) -> Any:
            return tuple(v) if v is not None else None
        return cls(name=d["name"], joints=tup(d.get("joints")), effort=tup(d.get("effort")), gravity=d.get("gravity"),
                   locks=tuple((k, float(x)) for k, x in d["locks"]) if d.get("locks") else None,
                   velocity_limit=tup(d.get("velocity_limit")))


_CACHE: dict[ArmSpec, Arm] = {}


def load_cached(spec: ArmSpec) -> Arm:
    """The arm of ``spec``, loaded once per process."""
    arm = _CACHE.get(spec)
    if arm is None:
        arm = _CACHE[spec] = spec.load()
    return arm
