"""Loading arms: thesis URDFs, any URDF file, or example-robot-data robots, as 1-DoF-per-joint models.

An :class:`Arm` wraps a (possibly reduced) ``pin.Model`` whose every joint moves along one
coordinate (revolute or prismatic, nq = nv = 1), with torque/force bounds read from the model's
``effortLimit`` and overridable per call.

:func:`load_arm` turns a URDF into an Arm in this order:

1. **Continuous joints** (Pinocchio ``JointModelRUBX/RUBY/RUBZ`` and
   ``JointModelRevoluteUnboundedUnaligned``: nq = 2, q = (cos θ, sin θ), nv = 1) are rebuilt as
   the equivalent one-coordinate revolute joints (``RX/RY/RZ``, ``RevoluteUnaligned``) with the
   angle θ in rad as coordinate, the same placement, inertia, armature, damping, friction,
   effort and velocity limits, and no position limits (±inf). nq = nv = n everywhere after.
2. **Placeholder limits** are treated as absent and noted in ``Arm.notes``: position limits with
   lower == upper become ±inf, a velocity limit 0 becomes "no velocity limit" (inf); Pinocchio's
   "no limit" value (the largest double) is read as inf too. A zero effort is not a bound at all
   and must be overridden (``effort=``, CLI ``--effort``).
3. **Overrides**: ``position_limits``, then the choice of moving joints (``joints``, else the
   gripper rule below), the locked values, ``effort``, ``velocity_limit`` and ``gravity``. Every
   number given must be finite (position limits may be ±inf) or the call fails at once with one
   line naming the field and the fix.

**Gripper rule.** A joint is a *gripper joint* when its name, lower-cased, contains ``finger`` or
``gripper``, or has ``hand`` or ``jaw`` as a whole word (words are split at non-letters and at
lower -> upper case changes: ``panda_finger_joint1``, ``jointGripper``, ``left_hand_joint``).
Only the joint's own name counts, neither its child link (so100's ``wrist_roll`` carries a link
named ``gripper``) nor its type (the prismatic joint of ``rp_set1`` is an arm joint). When
``joints`` is not given and at least one non-gripper joint exists, the gripper joints are locked
and listed in ``Arm.gripper_locked``; a robot whose joints are all gripper joints (``finger_edu``)
keeps them all. ``joints=[...]`` overrides the rule.

**Locked joints** sit at ``locked_configuration[name]`` (rad or m; a continuous joint by its
angle in rad) or, by default, at the neutral configuration (0) clipped to the joint's limits.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import (
    ArmNotFoundError,
    ConfigurationError,
    EffortLimitError,
    UnknownJointError,
    UnsupportedJointError,
)
from .joint_types import SUPPORTED_JOINT_TYPES
from .resources import ERD_LIMIT_QUIRKS, ERD_ROBOTS, erd_robots_dir, erd_urdf_path, urdf_dir

__all__ = [
    "Arm",
    "load_arm",
    "thesis_arm_names",
    "available_arms",
    "is_gripper_joint",
    "continuous_as_revolute",
    "SUPPORTED_JOINT_TYPES",
]

logger = logging.getLogger(__name__)

EffortSpec = float | Sequence[float] | Mapping[str, float] | None
VelocitySpec = float | Sequence[float] | Mapping[str, float] | None
GravitySpec = float | Sequence[float] | None
PositionLimitsSpec = Mapping[str, tuple[float, float]] | None

#: Lower-cased substrings that make a joint name a gripper joint.
GRIPPER_SUBSTRINGS: tuple[str, ...] = ("finger", "gripper")
#: Whole words (see :func:`is_gripper_joint`) that make a joint name a gripper joint.
GRIPPER_WORDS: tuple[str, ...] = ("hand", "jaw")

#: Continuous joint types -> the one-coordinate revolute joint that replaces them.
_UNBOUNDED_AXIS_JOINTS = {
    "JointModelRUBX": pin.JointModelRX,
    "JointModelRUBY": pin.JointModelRY,
    "JointModelRUBZ": pin.JointModelRZ,
}
_UNBOUNDED_UNALIGNED = "JointModelRevoluteUnboundedUnaligned"

#: Per-velocity-coordinate model vectors copied verbatim when a model is rebuilt (those present
#: in the installed Pinocchio; ``effortLimit``/``velocityLimit`` alias the upper ones in 4.x).
_PER_V_VECTORS = (
    "lowerEffortLimit", "upperEffortLimit", "effortLimit",
    "lowerVelocityLimit", "upperVelocityLimit", "velocityLimit",
    "lowerDryFrictionLimit", "upperDryFrictionLimit",
    "armature", "damping", "friction", "rotorInertia", "rotorGearRatio",
)

#: Pinocchio's "no limit" (the largest double): read as inf.
_NO_LIMIT = 1e300


@dataclass(frozen=True)
class Arm:
    """A manipulator ready for ZNW/OCP: every joint is 1-DoF, every bound is finite and positive.

    Attributes:
        name: Short name (thesis arm, robot name or URDF stem).
        model: Pinocchio model of the moving joints (others locked). nq = nv = n. Its
            ``effortLimit``, ``velocityLimit`` and position limits are the ones below.
        joint_names: Names of the n moving joints, in model order.
        joint_kinds: "revolute" (q in rad, effort in N·m) or "prismatic" (q in m, effort in N).
        effort_limit: Torque/force bounds, shape (n,), N·m or N.
        velocity_limit: Velocity limits, shape (n,), rad/s or m/s; inf where the URDF gives none
            (or a placeholder 0) and none was passed.
        q_lower: Lower position limits, shape (n,), rad or m (may be -inf).
        q_upper: Upper position limits, shape (n,), rad or m (may be +inf).
        gravity: Gravity acceleration vector in the world frame, m/s².
        source: URDF path the model came from.
        locked: Joints locked by the reduction and their configuration values, rad or m
            (nan for a locked joint with several coordinates).
        notes: What the loader changed or assumed, one sentence each, starting with the arm name
            (continuous joints, placeholder limits, gripper joints locked, clipped lock values).
        gripper_locked: The joints locked by the gripper rule (a subset of ``locked``).
        continuous_joints: Moving or locked joints that were continuous in the URDF (angle in rad).
    """

    name: str
    model: pin.Model
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    effort_limit: np.ndarray
    velocity_limit: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    gravity: np.ndarray
    source: str
    locked: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    gripper_locked: tuple[str, ...] = ()
    continuous_joints: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        """Number of moving joints (= nq = nv)."""
        return len(self.joint_names)

    def units(self) -> tuple[str, ...]:
        """Position unit per joint: "rad" or "m"."""
        return tuple("rad" if k == "revolute" else "m" for k in self.joint_kinds)

    def effort_units(self) -> tuple[str, ...]:
        """Effort unit per joint: "N·m" or "N"."""
        return tuple("N·m" if k == "revolute" else "N" for k in self.joint_kinds)

    def new_data(self) -> pin.Data:
        """A fresh ``pin.Data`` for this arm's model."""
        return self.model.createData()

    def link_names(self) -> tuple[str, ...]:
        """Name of the body carried by each moving joint (fixed links merged into it)."""
        names = []
        for jid in range(1, self.model.njoints):
            frames = [f.name for f in self.model.frames if f.parentJoint == jid and f.type == pin.FrameType.BODY]
            names.append(frames[0] if frames else self.model.names[jid])
        return tuple(names)

    def as_configuration(self, values: Sequence[float] | np.ndarray, field_name: str = "q") -> np.ndarray:
        """Validate a configuration vector (length n, finite, within limits) and return it as an array."""
        try:
            q = np.asarray(values, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"{field_name}: expected {self.n} numbers, got {values!r}") from exc
        if q.shape != (self.n,):
            raise ConfigurationError(
                f"{field_name}: expected {self.n} values (one per moving joint {list(self.joint_names)}), got {q.size}"
            )
        if not np.all(np.isfinite(q)):
            raise ConfigurationError(f"{field_name}: values must be finite, got {q.tolist()}")
        for i, name in enumerate(self.joint_names):
            lo, hi = self.q_lower[i], self.q_upper[i]
            if q[i] < lo - 1e-12 or q[i] > hi + 1e-12:
                raise ConfigurationError(
                    f"{field_name}[{name}] = {q[i]:g} {self.units()[i]} is outside the joint limits [{lo:g}, {hi:g}]"
                )
        return q


def thesis_arm_names() -> list[str]:
    """Names of the URDF files shipped in ``urdf/`` (the thesis arms)."""
    return sorted(p.stem for p in urdf_dir().glob("*.urdf"))


def available_arms() -> dict[str, list[str]]:
    """Arms ``load_arm`` accepts by name: {"thesis": [...], "example-robot-data": [...]}."""
    erd = []
    if erd_robots_dir() is not None:
        erd = [name for name in ERD_ROBOTS if erd_urdf_path(name) is not None]
    return {"thesis": thesis_arm_names(), "example-robot-data": erd}


def is_gripper_joint(joint_name: str) -> bool:
    """Whether a joint name names a gripper/finger joint (the gripper rule of :mod:`znw_pin.arm`).

    True when the lower-cased name contains one of :data:`GRIPPER_SUBSTRINGS` or has one of
    :data:`GRIPPER_WORDS` as a whole word; words are split at non-letters and at lower -> upper
    case changes (``"jointGripper"`` -> ``joint``, ``gripper``).
    """
    low = joint_name.lower()
    if any(s in low for s in GRIPPER_SUBSTRINGS):
        return True
    words = {w.lower() for w in re.findall(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+", joint_name)}
    return any(w in words for w in GRIPPER_WORDS)


def _resolve(spec: str | Path) -> tuple[str, Path]:
    s = str(spec)
    p = Path(s).expanduser()
    if p.suffix.lower() == ".urdf" or p.exists():
        if not p.is_file():
            raise ArmNotFoundError(f"arm: URDF file {s!r} does not exist")
        return p.stem, p
    local = urdf_dir() / f"{s}.urdf"
    if local.is_file():
        return s, local
    erd = erd_urdf_path(s)
    if erd is not None:
        return s, erd
    avail = available_arms()
    raise ArmNotFoundError(
        f"arm: {s!r} is not a thesis arm ({', '.join(avail['thesis'])}), an example-robot-data robot "
        f"({', '.join(avail['example-robot-data']) or 'example-robot-data not installed'}) or a path to a .urdf file"
    )


def _build_model(path: Path) -> pin.Model:
    try:
        return pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError with its own text
        raise ArmNotFoundError(f"arm: could not parse URDF {path}: {exc}") from exc


def _revolute_equivalent(jm: pin.JointModel) -> pin.JointModel | None:
    """The one-coordinate revolute joint equivalent to a continuous joint, or None if ``jm`` is not one."""
    short = jm.shortname()
    if short in _UNBOUNDED_AXIS_JOINTS:
        return pin.JointModel(_UNBOUNDED_AXIS_JOINTS[short]())
    if short == _UNBOUNDED_UNALIGNED:  # the axis is not exposed in Python: read it off the motion subspace
        jd = jm.createData()
        jm.calc(jd, np.array([1.0, 0.0]))
        axis = np.array(jd.S, dtype=float).reshape(6)[3:]
        return pin.JointModel(pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis)))
    return None


def continuous_as_revolute(model: pin.Model) -> tuple[pin.Model, tuple[str, ...]]:
    """Rebuild ``model`` with every continuous joint replaced by its one-coordinate revolute twin.

    A continuous joint (``JointModelRUBX/RUBY/RUBZ``, ``JointModelRevoluteUnboundedUnaligned``)
    has q = (cos θ, sin θ); its replacement (``RX/RY/RZ``, ``RevoluteUnaligned`` about the same
    axis) has q = θ in rad, so the rebuilt model at θ has the same kinematics and dynamics as the
    original at (cos θ, sin θ). Placements, inertias, frames (same indices), armature, damping,
    friction, rotor parameters, effort and velocity limits are copied; the replaced joints get
    position limits ±inf. Other joints are copied unchanged; ``referenceConfigurations`` (none
    from a URDF) are not.

    Returns:
        The rebuilt model (``model`` itself when it has no continuous joint) and the names of the
        replaced joints.
    """
    replaced = [jid for jid in range(1, model.njoints) if _revolute_equivalent(model.joints[jid]) is not None]
    if not replaced:
        return model, ()
    if len(getattr(model, "mimicking_joints", ())) > 0:
        raise UnsupportedJointError(
            f"{model.name}: continuous joints in a model with mimic joints are not supported; "
            f"lock them by listing the other joints with joints=[...] (CLI: --joints)"
        )
    new = pin.Model()
    new.name = model.name
    new.gravity = pin.Motion(model.gravity)
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        twin = _revolute_equivalent(jm)
        nid = new.addJoint(model.parents[jid], twin if twin is not None else jm, model.jointPlacements[jid],
                           model.names[jid])
        assert nid == jid, (nid, jid)
        new.appendBodyToJoint(nid, model.inertias[jid], pin.SE3.Identity())
    for attr in _PER_V_VECTORS:
        if hasattr(model, attr):
            setattr(new, attr, np.array(getattr(model, attr), dtype=float))
    per_q = {attr: np.array(getattr(new, attr), dtype=float)
             for attr in ("lowerPositionLimit", "upperPositionLimit", "positionLimitMargin") if hasattr(model, attr)}
    unbounded = {"lowerPositionLimit": -np.inf, "upperPositionLimit": np.inf, "positionLimitMargin": 0.0}
    for jid in range(1, model.njoints):
        old, cur = model.joints[jid], new.joints[jid]
        for attr, arr in per_q.items():
            if jid in replaced:
                arr[cur.idx_q] = unbounded[attr]
            else:
                arr[cur.idx_q:cur.idx_q + cur.nq] = np.asarray(getattr(model, attr))[old.idx_q:old.idx_q + old.nq]
    for attr, arr in per_q.items():
        setattr(new, attr, arr)
    for f in list(model.frames)[1:]:
        new.addFrame(pin.Frame(f), False)  # inertias already appended above
    return new, tuple(model.names[j] for j in replaced)


def _reduce(full: pin.Model, lock_ids: list[int], q_ref: np.ndarray) -> pin.Model:
    """``pin.buildReducedModel``, also when a locked joint shares its name with a link.

    Pinocchio 4.1 fails ("Several frames match the filter") on e.g. so100, whose joint
    ``gripper`` moves a link ``jaw`` while the link before it is named ``gripper``: the locked
    joint and its frame are renamed for the reduction and the frame named back after it.
    """
    if not lock_ids:
        return full
    clashing = {jid for jid in lock_ids
                if sum(f.name == full.names[jid] for f in full.frames) > 1}
    if not clashing:
        return pin.buildReducedModel(full, lock_ids, q_ref)
    work = pin.Model(full)
    renamed = {}
    for jid in clashing:
        name = full.names[jid]
        tmp = f"{name}@locked_joint"
        work.names[jid] = tmp
        fid = work.getFrameId(name, pin.FrameType.JOINT)
        frame = work.frames[fid]
        frame.name = tmp
        work.frames[fid] = frame
        renamed[tmp] = name
    reduced = pin.buildReducedModel(work, lock_ids, q_ref)
    for fid in range(reduced.nframes):
        frame = reduced.frames[fid]
        if frame.name in renamed:
            frame.name = renamed[frame.name]
            reduced.frames[fid] = frame
    return reduced


def _clean_placeholder_limits(model: pin.Model, arm_name: str) -> list[str]:
    """Read placeholder position and velocity limits as absent (in place); one note per change."""
    notes = []
    lo = np.array(model.lowerPositionLimit, dtype=float)
    hi = np.array(model.upperPositionLimit, dtype=float)
    vel = np.array(model.velocityLimit, dtype=float)
    lo[lo <= -_NO_LIMIT] = -np.inf
    hi[hi >= _NO_LIMIT] = np.inf
    vel[vel >= _NO_LIMIT] = np.inf
    for jid in range(1, model.njoints):
        jm, jname = model.joints[jid], model.names[jid]
        if jm.nq == 1 and lo[jm.idx_q] == hi[jm.idx_q]:
            notes.append(f"{arm_name}: {jname} has placeholder position limits [{lo[jm.idx_q]:g}, {hi[jm.idx_q]:g}]; "
                         f"treated as unbounded")
            lo[jm.idx_q], hi[jm.idx_q] = -np.inf, np.inf
        if jm.nv == 1 and vel[jm.idx_v] == 0.0:
            notes.append(f"{arm_name}: {jname} has placeholder velocity limit 0; treated as no velocity limit")
            vel[jm.idx_v] = np.inf
    model.lowerPositionLimit = lo
    model.upperPositionLimit = hi
    model.velocityLimit = vel
    return notes


def _apply_position_limits(model: pin.Model, limits: PositionLimitsSpec, arm_name: str) -> None:
    """Override position limits by joint name, rad or m (±inf allowed, nan refused, lower < upper)."""
    if not limits:
        return
    lo = np.array(model.lowerPositionLimit, dtype=float)
    hi = np.array(model.upperPositionLimit, dtype=float)
    names = [model.names[j] for j in range(1, model.njoints)]
    if not isinstance(limits, Mapping):
        raise ConfigurationError(f"position_limits: give a mapping joint name -> (lower, upper), got {limits!r}")
    for jname, bounds in limits.items():
        if jname not in names:
            raise UnknownJointError(f"position_limits: {jname!r} not in {arm_name}; its joints are {', '.join(names)}")
        jm = model.joints[model.getJointId(jname)]
        if jm.nq != 1:
            raise ConfigurationError(
                f"position_limits[{jname}]: joint has nq = {jm.nq}; only 1-coordinate joints have limits to set"
            )
        try:
            a, b = (float(x) for x in bounds)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(
                f"position_limits[{jname}]: expected (lower, upper) in rad or m, got {bounds!r}"
            ) from exc
        if np.isnan(a) or np.isnan(b) or not a < b:
            raise ConfigurationError(
                f"position_limits[{jname}] = ({a:g}, {b:g}): need numbers lower < upper (use -inf/inf for no bound)"
            )
        lo[jm.idx_q], hi[jm.idx_q] = a, b
    model.lowerPositionLimit = lo
    model.upperPositionLimit = hi


def _joint_unit(jm: pin.JointModel) -> str:
    return "m" if SUPPORTED_JOINT_TYPES.get(jm.shortname()) == "prismatic" else "rad"


def _locked_value(full: pin.Model, jname: str, value: object, cli_hint: str) -> float:
    """A user-given locked value: one finite number within the joint's limits."""
    jm = full.joints[full.getJointId(jname)]
    unit = _joint_unit(jm)
    if jm.nq != 1:
        raise ConfigurationError(
            f"locked_configuration[{jname}]: joint has nq = {jm.nq}; only 1-coordinate joints can be given a value"
        )
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"locked_configuration[{jname}]: expected a number in {unit}, got {value!r} "
                                 f"({cli_hint})") from exc
    if not np.isfinite(v):
        raise ConfigurationError(f"locked_configuration[{jname}] = {v!r}: the locked value must be a finite number "
                                 f"in {unit} ({cli_hint})")
    lo, hi = float(full.lowerPositionLimit[jm.idx_q]), float(full.upperPositionLimit[jm.idx_q])
    if v < lo - 1e-12 or v > hi + 1e-12:
        raise ConfigurationError(f"locked_configuration[{jname}] = {v:g} {unit} is outside the joint limits "
                                 f"[{lo:g}, {hi:g}]; give a value within them ({cli_hint})")
    return v


def _per_joint(spec: object, names: list[str], default: np.ndarray, field_name: str, unit: str,
               error: type[Exception], arm_name: str) -> tuple[np.ndarray, np.ndarray]:
    """Parse a scalar / sequence / mapping-by-name override; returns (values, given mask)."""
    out = default.copy()
    given = np.zeros(len(names), dtype=bool)
    if spec is None:
        return out, given
    shape_hint = f"a number in {unit}, {len(names)} numbers (one per joint {names}) or a mapping joint name -> number"
    if isinstance(spec, Mapping):
        for k, val in spec.items():
            if k not in names:
                raise UnknownJointError(f"{field_name}: {k!r} is not a moving joint of {arm_name}; "
                                        f"moving joints: {', '.join(names)}")
            try:
                out[names.index(k)] = float(val)
            except (TypeError, ValueError) as exc:
                raise error(f"{field_name}[{k}]: expected a number in {unit}, got {val!r}") from exc
            given[names.index(k)] = True
        return out, given
    try:
        e = np.asarray(spec, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise error(f"{field_name}: give {shape_hint}, got {spec!r}") from exc
    if e.size == 1:
        out[:] = e[0]
    elif e.size == len(names):
        out[:] = e
    else:
        raise error(f"{field_name}: give one bound or {len(names)} (one per joint {names}), got {e.size}")
    given[:] = True
    return out, given


def _gravity_vector(gravity: GravitySpec, default: np.ndarray) -> np.ndarray:
    if gravity is None:
        return default.copy()
    msg = (f"gravity: give a finite magnitude in m/s² (>= 0, acting along world -z) or a finite 3-vector "
           f"(m/s², world frame), got {gravity!r}")
    try:
        g = np.asarray(gravity, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(msg) from exc
    if g.size not in (1, 3) or not np.all(np.isfinite(g)):
        raise ConfigurationError(msg)
    if g.size == 1:
        if g[0] < 0.0:
            raise ConfigurationError(f"{msg}; for gravity along +z give the 3-vector (0, 0, {-g[0]:g})")
        return np.array([0.0, 0.0, -float(g[0])])
    return g


def load_arm(
    spec: str | Path,
    joints: Sequence[str] | None = None,
    effort: EffortSpec = None,
    gravity: GravitySpec = None,
    locked_configuration: Mapping[str, float] | None = None,
    velocity_limit: VelocitySpec = None,
    position_limits: PositionLimitsSpec = None,
) -> Arm:
    """Load an arm and reduce it to the joints that move (see the module docstring for the rules).

    Args:
        spec: A thesis arm name (``"two_link_ibm7535"``), a path to a URDF file, or an
            example-robot-data robot name (``"ur5"``, ``"panda"``, ``"kinova"``...).
        joints: Names of the joints that move; every other joint is locked with
            ``pin.buildReducedModel``. Default: all joints but the gripper joints (gripper rule).
        effort: Torque/force bound override, N·m or N: a scalar for all moving joints, a sequence
            (one per moving joint) or a mapping joint name -> bound. Default: the URDF ``effort``.
            Finite and > 0.
        gravity: Gravity magnitude in m/s² (>= 0, acting along world -z) or a 3-vector, m/s².
            Default: the Pinocchio default (9.81 m/s² along -z). Finite.
        locked_configuration: Values of locked joints, rad or m (a continuous joint by its angle in
            rad), finite and within the joint's limits. Default: neutral (0) clipped to the limits.
        velocity_limit: Velocity limit override, rad/s or m/s, shaped like ``effort``; finite and
            > 0. Default: the URDF ``velocity`` (inf where absent or 0).
        position_limits: Position limit overrides ``{joint name: (lower, upper)}``, rad or m,
            lower < upper, ±inf for no bound. Applied before the locked values are checked.

    Raises:
        ArmNotFoundError, UnknownJointError, UnsupportedJointError, EffortLimitError, ConfigurationError.
    """
    name, path = _resolve(spec)
    full, continuous = continuous_as_revolute(_build_model(path))
    notes = [f"{name}: {j} is continuous; moved as an unbounded revolute joint (angle in rad)" for j in continuous]
    notes += _clean_placeholder_limits(full, name)
    _apply_position_limits(full, position_limits, name)
    all_names = [full.names[j] for j in range(1, full.njoints)]

    locked_configuration = dict(locked_configuration or {})
    bad_locked = [k for k in locked_configuration if k not in all_names]
    if bad_locked:
        raise UnknownJointError(
            f"locked_configuration: {bad_locked} not in {name}; its joints are {', '.join(all_names)}"
        )
    gripper: list[str] = []
    if joints is not None:
        joints = list(joints)
        unknown = [j for j in joints if j not in all_names]
        if unknown:
            raise UnknownJointError(
                f"joints: {', '.join(map(repr, unknown))} not in {name}; its joints are {', '.join(all_names)}"
            )
        if len(set(joints)) != len(joints):
            raise ConfigurationError(f"joints: duplicate names in {joints}")
        moving = set(joints)
    else:
        gripper = [j for j in all_names if is_gripper_joint(j)]
        if len(gripper) == len(all_names):
            gripper = []
        moving = set(all_names) - set(gripper)
    moving_but_locked = [k for k in locked_configuration if k in moving]
    if moving_but_locked:
        raise ConfigurationError(
            f"locked_configuration: {moving_but_locked} are moving joints; lock only joints not in `joints`"
        )

    q_ref = pin.neutral(full)
    locked: dict[str, float] = {}
    lock_ids = []
    for jid in range(1, full.njoints):
        jname = full.names[jid]
        if jname in moving:
            continue
        lock_ids.append(jid)
        jm = full.joints[jid]
        if jname in locked_configuration:
            q_ref[jm.idx_q] = _locked_value(full, jname, locked_configuration[jname], f"CLI: --lock {jname}=VALUE")
        elif jm.nq == 1:
            lo, hi = full.lowerPositionLimit[jm.idx_q], full.upperPositionLimit[jm.idx_q]
            v = float(np.clip(q_ref[jm.idx_q], lo, hi))
            if v != q_ref[jm.idx_q]:
                notes.append(f"{name}: {jname} locked at {v:g} {_joint_unit(jm)}, its limit nearest to the neutral "
                             f"{q_ref[jm.idx_q]:g} (give locked_configuration={{'{jname}': value}} to choose; "
                             f"CLI: --lock {jname}=VALUE)")
            q_ref[jm.idx_q] = v
        locked[jname] = float(q_ref[jm.idx_q]) if jm.nq == 1 else float("nan")
        if jname in gripper:
            notes.append(f"{name}: {jname} is a gripper joint; locked at {locked[jname]:g} {_joint_unit(jm)} "
                         f"(move it by listing it in joints=[...], CLI: --joints)")
    model = _reduce(full, lock_ids, q_ref)

    kinds = []
    names = []
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        jname = model.names[jid]
        kind = SUPPORTED_JOINT_TYPES.get(jm.shortname())
        if kind is None or jm.nq != 1 or jm.nv != 1:
            raise UnsupportedJointError(
                f"joint {jname!r} of {name} is {jm.shortname()} (nq = {jm.nq}, nv = {jm.nv}); ZNW moves only "
                f"1-coordinate revolute/prismatic joints. Lock it by listing the other joints with joints=[...] "
                f"(CLI: --joints)",
                joint_name=jname, joint_type=jm.shortname(), joint_id=jid,
            )
        kinds.append(kind)
        names.append(jname)
    if not names:
        raise ConfigurationError(f"joints: no moving joint left in {name}")
    effort_units = ["N·m" if k == "revolute" else "N" for k in kinds]
    speed_units = ["rad/s" if k == "revolute" else "m/s" for k in kinds]

    default_effort = np.array(model.effortLimit, dtype=float).copy()
    effort_arr, effort_given = _per_joint(effort, names, default_effort, "effort", "N·m or N", EffortLimitError, name)
    for i, jname in enumerate(names):
        val = effort_arr[i]
        if not effort_given[i] and default_effort[i] == 0.0:
            raise EffortLimitError(
                f"effort[{jname}] = 0: the URDF of {name} gives a placeholder effort 0 for {jname}, not a bound; "
                f"override it with effort={{'{jname}': value}} or effort=value in {effort_units[i]} (CLI: --effort)"
            )
        if not np.isfinite(val) or val <= 0.0:
            raise EffortLimitError(
                f"effort[{jname}] = {val:g}: the torque/force bound must be finite and > 0 "
                f"(the URDF gives {default_effort[i]:g}); override it with effort={{'{jname}': value}} "
                f"in {effort_units[i]} (CLI: --effort)"
            )
        if effort_given[i] and default_effort[i] == 0.0:
            notes.append(f"{name}: {jname} has placeholder effort 0; using effort = {val:g} {effort_units[i]} as given")

    default_vel = np.array(model.velocityLimit, dtype=float).copy()
    vel_arr, vel_given = _per_joint(velocity_limit, names, default_vel, "velocity_limit", "rad/s or m/s",
                                    ConfigurationError, name)
    for i, jname in enumerate(names):
        val = vel_arr[i]
        if vel_given[i] and (not np.isfinite(val) or val <= 0.0):
            raise ConfigurationError(
                f"velocity_limit[{jname}] = {val:g}: a velocity limit must be finite and > 0 {speed_units[i]}; "
                f"give velocity_limit={{'{jname}': value}} (CLI: --velocity-limit), or leave it out for the URDF value"
            )

    quirk = ERD_LIMIT_QUIRKS.get(name)
    if quirk is not None and erd_urdf_path(name) == path \
            and all(quirk[0].get(j) == (float(default_effort[i]), float(default_vel[i])) for i, j in enumerate(names)) \
            and not (np.all(effort_given) and np.all(vel_given)):
        notes.append(f"{name}: {quirk[1]}")
    g = _gravity_vector(gravity, np.array(model.gravity.linear))
    model.gravity = pin.Motion(g, np.zeros(3))
    model.effortLimit = effort_arr.copy()
    if hasattr(model, "lowerEffortLimit"):
        model.lowerEffortLimit = -effort_arr
    model.velocityLimit = vel_arr.copy()
    arm = Arm(
        name=name,
        model=model,
        joint_names=tuple(names),
        joint_kinds=tuple(kinds),
        effort_limit=effort_arr,
        velocity_limit=vel_arr,
        q_lower=np.array(model.lowerPositionLimit, dtype=float),
        q_upper=np.array(model.upperPositionLimit, dtype=float),
        gravity=g,
        source=str(path),
        locked=locked,
        notes=tuple(notes),
        gripper_locked=tuple(gripper),
        continuous_joints=continuous,
    )
    for note in notes:
        logger.info("%s", note)
    logger.debug("loaded %s from %s: joints %s, effort %s", name, path, names, effort_arr)
    return arm
