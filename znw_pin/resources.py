"""Where the packaged data lives: thesis URDFs, the cases file, example-robot-data."""

from __future__ import annotations

import importlib.resources
import site
import sys
import sysconfig
from functools import lru_cache
from pathlib import Path

__all__ = ["urdf_dir", "cases_file", "erd_robots_dir", "ERD_ROBOTS", "ERD_LIMIT_QUIRKS", "erd_urdf_path"]


@lru_cache(maxsize=1)
def urdf_dir() -> Path:
    """Directory holding the thesis URDF files and ``cases.toml``.

    Installed: the package data ``znw_pin/urdf``; source checkout: ``<repo>/urdf``.
    """
    here = Path(__file__).resolve().parent
    for d in (here / "urdf", here.parent / "urdf"):
        if (d / "cases.toml").is_file():
            return d
    try:  # zipped or unusual installs
        res = importlib.resources.files("znw_pin.urdf")
        d = Path(str(res))
        if (d / "cases.toml").is_file():
            return d
    except (ModuleNotFoundError, TypeError):  # pragma: no cover
        pass
    return here.parent / "urdf"


def cases_file() -> Path:
    """Path of ``cases.toml``, the published values of every thesis case."""
    return urdf_dir() / "cases.toml"


@lru_cache(maxsize=1)
def erd_robots_dir() -> Path | None:
    """``<prefix>/share/example-robot-data/robots`` of the installed example-robot-data, or None.

    The PyPI wheel (6.x) ships data only, under ``site-packages/cmeel.prefix``.
    """
    candidates: list[Path] = []
    for key in ("purelib", "platlib"):
        candidates.append(Path(sysconfig.get_paths()[key]))
    for p in sys.path:
        if p:
            candidates.append(Path(p))
    try:
        candidates.extend(Path(p) for p in site.getsitepackages())
    except AttributeError:  # pragma: no cover
        pass
    for base in candidates:
        for sub in ("cmeel.prefix/share/example-robot-data/robots",):
            d = base / sub
            if d.is_dir():
                return d
    for d in (Path(sys.prefix) / "share/example-robot-data/robots", Path("/opt/openrobots/share/example-robot-data/robots")):
        if d.is_dir():
            return d
    return None


#: Short names of example-robot-data arms -> URDF path relative to the robots directory.
ERD_ROBOTS: dict[str, str] = {
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur5_limited": "ur_description/urdf/ur5_joint_limited_robot.urdf",
    "ur5_gripper": "ur_description/urdf/ur5_gripper.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "double_pendulum_simple": "double_pendulum_description/urdf/double_pendulum_simple.urdf",
    "double_pendulum_continuous": "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "asr_twodof": "asr_twodof_description/urdf/TwoDofs.urdf",
    "finger_edu": "finger_edu_description/robots/finger_edu.urdf",
    "talos_left_arm": "talos_data/robots/talos_left_arm.urdf",
}


#: example-robot-data URDFs whose limits are another robot's: short name -> ({joint: (the URDF's effort
#: limit, N·m or N, and velocity limit, rad/s or m/s)}, what the loader notes while they are used). The
#: note is made only while the URDF gives exactly these values to the moving joints.
_UR10_LIMITS = {"shoulder_pan_joint": (330.0, 2.16), "shoulder_lift_joint": (330.0, 2.16),
                "elbow_joint": (150.0, 3.15), "wrist_1_joint": (54.0, 3.2), "wrist_2_joint": (54.0, 3.2),
                "wrist_3_joint": (54.0, 3.2)}
ERD_LIMIT_QUIRKS: dict[str, tuple[dict[str, tuple[float, float]], str]] = {
    "ur3": (_UR10_LIMITS,
            "the example-robot-data URDF gives the UR10's limits (effort 330/330/150/54/54/54 N·m, velocity "
            "2.16/2.16/3.15/3.2/3.2/3.2 rad/s) with the UR3's links; Universal Robots gives the UR3 about "
            "56/56/28/12/12/12 N·m and 3.14 rad/s (6.28 on the wrists): pass effort= and velocity_limit= "
            "(CLI: --effort, --velocity-limit) to study that arm"),
}


def erd_urdf_path(name: str) -> Path | None:
    """URDF path of an example-robot-data robot by short name, or None if unknown/not installed."""
    root = erd_robots_dir()
    if root is None:
        return None
    rel = ERD_ROBOTS.get(name)
    if rel is not None:
        p = root / rel
        return p if p.exists() else None
    # Fall back to any URDF of that stem.
    hits = sorted(root.glob(f"*/*/{name}.urdf"))
    return hits[0] if hits else None
