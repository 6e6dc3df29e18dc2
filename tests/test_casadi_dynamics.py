"""Native CasADi ABA/RNEA (znw_pin.casadi_dynamics) against pin.aba / pin.rnea."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

REPO = Path(__file__).resolve().parents[1]

from znw_pin.casadi_dynamics import (  # noqa: E402
    SUPPORTED_JOINT_TYPES,
    check_supported,
    forward_dynamics,
    inverse_dynamics,
    pinocchio_casadi_available,
)
from znw_pin.exceptions import UnsupportedJointError, ZnwError  # noqa: E402
from znw_pin.resources import erd_robots_dir  # noqa: E402

RTOL = 1e-10
ATOL = 1e-12  # absolute floor for (near-)zero reference vectors
N_STATES = 20
URDF_DIR = REPO / "urdf"


# --------------------------------------------------------------------------- #
# helpers
# --------------------------------------------------------------------------- #
def _erd_robots() -> Path:
    """example-robot-data robots directory (the library's own lookup)."""
    robots = erd_robots_dir()
    if robots is None:
        pytest.skip("example-robot-data robots not found in site-packages")
    return robots


def _assert_close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    err = float(np.linalg.norm(actual - expected))
    tol = RTOL * float(np.linalg.norm(expected)) + ATOL
    assert err <= tol, f"{what}: |diff|={err:.3e} > tol={tol:.3e}\n{actual}\n{expected}"


def _random_states(model: pin.Model, seed: int, n: int = N_STATES):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform(-np.pi, np.pi, model.nq)
        v = rng.uniform(-3.0, 3.0, model.nv)
        u = rng.uniform(-10.0, 10.0, model.nv)  # tau for ABA, a for RNEA
        yield q, v, u


def _compare(model: pin.Model, seed: int = 0) -> None:
    """ABA, RNEA and the round trip on random states, against Pinocchio."""
    aba = forward_dynamics(model, backend="native")
    rnea = inverse_dynamics(model, backend="native")
    data = model.createData()
    for q, v, u in _random_states(model, seed):
        a_ref = pin.aba(model, data, q, v, u).copy()
        a_ca = np.asarray(aba(q, v, u)).reshape(-1)
        _assert_close(a_ca, a_ref, "aba")

        tau_ref = pin.rnea(model, data, q, v, u).copy()
        tau_ca = np.asarray(rnea(q, v, u)).reshape(-1)
        _assert_close(tau_ca, tau_ref, "rnea")

        # inverse_dynamics(forward_dynamics(tau)) == tau
        tau_rt = np.asarray(rnea(q, v, aba(q, v, u))).reshape(-1)
        _assert_close(tau_rt, u, "rnea(aba(tau))")


def _all_supported(model: pin.Model) -> bool:
    return all(model.joints[i].shortname() in SUPPORTED_JOINT_TYPES for i in range(1, model.njoints))


def _random_inertia(rng: np.random.Generator) -> pin.Inertia:
    mass = rng.uniform(0.5, 5.0)
    lever = rng.uniform(-0.3, 0.3, 3)
    A = rng.normal(size=(3, 3))
    inertia = A @ A.T * 0.05 + 0.01 * np.eye(3)
    return pin.Inertia(mass, lever, inertia)


def _random_se3(rng: np.random.Generator) -> pin.SE3:
    R = pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3))
    return pin.SE3(R, rng.uniform(-0.5, 0.5, 3))


def _unit(rng: np.random.Generator) -> np.ndarray:
    x = rng.normal(size=3)
    return x / np.linalg.norm(x)


# --------------------------------------------------------------------------- #
# fixtures / models
# --------------------------------------------------------------------------- #
@pytest.fixture(scope="module")
def ur5() -> pin.Model:
    path = _erd_robots() / "ur_description" / "urdf" / "ur5_robot.urdf"
    if not path.is_file():
        pytest.skip(f"{path} missing")
    model = pin.buildModelFromUrdf(str(path))
    assert model.nq == model.nv == 6
    return model


def _panda_arm() -> pin.Model:
    path = _erd_robots() / "panda_description" / "urdf" / "panda.urdf"
    if not path.is_file():
        pytest.skip(f"{path} missing")
    full = pin.buildModelFromUrdf(str(path))
    lock = [full.getJointId(n) for n in full.names if "finger" in n]
    assert len(lock) == 2
    return pin.buildReducedModel(full, lock, pin.neutral(full))


def _hand_built() -> pin.Model:
    """Tree (not a chain) with prismatic, unaligned revolute/prismatic and aligned joints."""
    rng = np.random.default_rng(1234)
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRevoluteUnaligned(_unit(rng)), _random_se3(rng), "rev_unaligned")
    j2 = model.addJoint(j1, pin.JointModelPZ(), _random_se3(rng), "prism_z")
    j3 = model.addJoint(j2, pin.JointModelPrismaticUnaligned(_unit(rng)), _random_se3(rng), "prism_unaligned")
    j4 = model.addJoint(j3, pin.JointModelRY(), _random_se3(rng), "rev_y")
    j5 = model.addJoint(j1, pin.JointModelRX(), _random_se3(rng), "branch_rev_x")
    j6 = model.addJoint(j5, pin.JointModelPX(), _random_se3(rng), "branch_prism_x")
    for j in (j1, j2, j3, j4, j5, j6):
        model.appendBodyToJoint(j, _random_inertia(rng), pin.SE3.Identity())
    model.armature[:] = rng.uniform(0.0, 0.2, model.nv)
    model.gravity = pin.Motion(np.array([0.5, -1.0, -9.7]), np.zeros(3))
    return model


# --------------------------------------------------------------------------- #
# comparisons with Pinocchio
# --------------------------------------------------------------------------- #
def test_sample_manipulator() -> None:
    model = pin.buildSampleModelManipulator()
    if not _all_supported(model):
        pytest.skip("sample manipulator has unsupported joints")
    _compare(model, seed=1)


def test_ur5(ur5: pin.Model) -> None:
    assert all(ur5.joints[i].shortname().startswith("JointModelR") for i in range(1, ur5.njoints))
    _compare(ur5, seed=2)


def test_panda_reduced_arm() -> None:
    model = _panda_arm()
    assert model.nq == model.nv == 7
    _compare(model, seed=3)


def test_armature_and_gravity_are_read(ur5: pin.Model) -> None:
    model = pin.Model(ur5)  # copy; keep the fixture untouched
    model.armature[:] = 0.1
    model.gravity = pin.Motion(np.array([0.3, -0.2, -9.8]), np.zeros(3))
    _compare(model, seed=4)

    # ... and they actually change the result relative to the default model.
    q, v, tau = next(_random_states(model, seed=5, n=1))
    a_mod = np.asarray(forward_dynamics(model, backend="native")(q, v, tau)).ravel()
    a_def = np.asarray(forward_dynamics(ur5, backend="native")(q, v, tau)).ravel()
    assert np.linalg.norm(a_mod - a_def) > 1e-3


def test_hand_built_prismatic_and_unaligned() -> None:
    model = _hand_built()
    kinds = {model.joints[i].shortname() for i in range(1, model.njoints)}
    assert {"JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned", "JointModelPZ"} <= kinds
    _compare(model, seed=6)


def test_urdf_negative_axis_is_unaligned() -> None:
    """pin turns a URDF axis "0 0 -1" into RevoluteUnaligned (not RZ with a sign flip)."""
    inertial = (
        '<inertial><origin xyz="0.1 0.2 0.05"/><mass value="1.5"/>'
        '<inertia ixx="0.1" ixy="0.01" ixz="0" iyy="0.2" iyz="0" izz="0.15"/></inertial>'
    )
    urdf = f"""<robot name="neg">
      <link name="base"/><link name="l1">{inertial}</link><link name="l2">{inertial}</link>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
        <origin xyz="0 0 0.3" rpy="0.2 0 0"/><axis xyz="0 0 -1"/>
        <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
        <origin xyz="0.4 0 0" rpy="0 0.3 0"/><axis xyz="0 -1 0"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    </robot>"""
    model = pin.buildModelFromXML(urdf)
    assert [model.joints[i].shortname() for i in (1, 2)] == [
        "JointModelRevoluteUnaligned",
        "JointModelPrismaticUnaligned",
    ]
    _compare(model, seed=7)


_THESIS_URDFS = sorted(URDF_DIR.glob("*.urdf"))


@pytest.mark.parametrize(
    "urdf",
    _THESIS_URDFS or [pytest.param(None, marks=pytest.mark.skip(reason=f"no *.urdf in {URDF_DIR}"))],
    ids=lambda p: p.name if isinstance(p, Path) else "none",
)
def test_thesis_urdf(urdf: Path) -> None:
    model = pin.buildModelFromUrdf(str(urdf))
    if not _all_supported(model):
        # Unsupported joints must be reported; the rest is checked on a reduced model.
        with pytest.raises(UnsupportedJointError):
            forward_dynamics(model, backend="native")
        lock = [i for i in range(1, model.njoints) if model.joints[i].shortname() not in SUPPORTED_JOINT_TYPES]
        model = pin.buildReducedModel(model, lock, pin.neutral(model))
        if model.nv == 0:
            pytest.skip(f"{urdf.name}: no supported joint left")
    _compare(model, seed=8)


# --------------------------------------------------------------------------- #
# errors, API, backend selection
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize(
    ("joint", "kind"),
    [
        (pin.JointModelFreeFlyer(), "JointModelFreeFlyer"),
        (pin.JointModelSpherical(), "JointModelSpherical"),
        (pin.JointModelRUBZ(), "JointModelRUBZ"),  # continuous joint, nq = 2
    ],
)
def test_unsupported_joint_raises(joint: pin.JointModel, kind: str) -> None:
    rng = np.random.default_rng(9)
    model = pin.Model()
    root = model.addJoint(0, joint, pin.SE3.Identity(), "my_root_joint")
    model.appendBodyToJoint(root, _random_inertia(rng), pin.SE3.Identity())
    child = model.addJoint(root, pin.JointModelRZ(), _random_se3(rng), "elbow")
    model.appendBodyToJoint(child, _random_inertia(rng), pin.SE3.Identity())
    for builder in (forward_dynamics, inverse_dynamics):
        with pytest.raises(UnsupportedJointError) as info:
            builder(model, backend="native")
        msg = str(info.value)
        assert "my_root_joint" in msg and kind in msg
        assert "revolute" in msg and "prismatic" in msg and "buildReducedModel" in msg
        assert isinstance(info.value, ZnwError)
        assert info.value.joint_name == "my_root_joint"
    with pytest.raises(UnsupportedJointError):
        check_supported(model)


def test_function_signature_and_mx_expand(ur5: pin.Model) -> None:
    aba = forward_dynamics(ur5, backend="native")
    rnea = inverse_dynamics(ur5, backend="native")
    assert aba.name() == "aba" and rnea.name() == "rnea"
    assert aba.name_in() == ["q", "v", "tau"] and aba.name_out() == ["a"]
    assert rnea.name_in() == ["q", "v", "a"] and rnea.name_out() == ["tau"]
    for f in (aba, rnea):
        assert [f.size1_in(k) for k in range(3)] == [6, 6, 6] and f.size1_out(0) == 6
    # Usable on MX and map-able, as inside a multiple-shooting NLP.
    x = ca.MX.sym("x", 18, 4)
    mapped = aba.map(4)
    out = ca.Function("g", [x], [mapped(x[:6, :], x[6:12, :], x[12:, :])]).expand()
    vals = np.random.default_rng(10).uniform(-1, 1, (18, 4))
    got = np.asarray(out(vals))
    ref = np.column_stack([np.asarray(aba(*np.split(vals[:, k], 3))).ravel() for k in range(4)])
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_backend_selection(ur5: pin.Model) -> None:
    with pytest.raises(ValueError):
        forward_dynamics(ur5, backend="bogus")  # type: ignore[arg-type]
    if pinocchio_casadi_available():
        f = forward_dynamics(ur5, backend="pinocchio")
        assert f.name() == "aba"
    else:
        with pytest.raises(ImportError):
            forward_dynamics(ur5, backend="pinocchio")
        # "auto" falls back to the native implementation.
        assert forward_dynamics(ur5, backend="auto").n_instructions() == forward_dynamics(
            ur5, backend="native"
        ).n_instructions()


def test_masked_aba_locks_joints_like_the_holding_torque(ur5: pin.Model) -> None:
    """Locked joints (w = 0) do not accelerate; the free ones move as pin.aba under the torque that
    holds the locked ones (znw_pin.holding), which RNEA of the masked acceleration reproduces."""
    from znw_pin.casadi_dynamics import masked_forward_dynamics  # noqa: PLC0415
    from znw_pin.holding import holding_torque  # noqa: PLC0415

    aba_w = masked_forward_dynamics(ur5)
    data = ur5.createData()
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, v, tau = rng.uniform(-2, 2, ur5.nv), rng.uniform(-2, 2, ur5.nv), rng.uniform(-20, 20, ur5.nv)
        locked = rng.random(ur5.nv) < 0.5
        a = np.asarray(aba_w(q, v, tau, (~locked).astype(float))).reshape(-1)
        assert np.all(a[locked] == 0.0)
        tau_h = holding_torque(ur5, data, q, v, locked, np.where(locked, 0.0, tau))
        _assert_close(a, np.where(locked, 0.0, pin.aba(ur5, data, q, v, tau_h)), "masked aba")
        _assert_close(pin.rnea(ur5, data, q, v, a), tau_h, "rnea(masked aba)")


def test_functions_are_memoised_on_the_model_content(ur5: pin.Model) -> None:
    """Equal models share one function; a model changed in place (inertia, gravity) gets a new one
    that follows the change (never a stale graph)."""
    model = pin.Model(ur5)
    f1 = forward_dynamics(model, backend="native")
    assert forward_dynamics(pin.Model(ur5), backend="native") is f1
    assert inverse_dynamics(model, backend="native") is inverse_dynamics(pin.Model(ur5), backend="native")
    q, v, tau = next(_random_states(model, seed=6, n=1))
    a1 = np.asarray(f1(q, v, tau)).ravel()
    model.inertias[2].mass *= 1.5
    model.gravity = pin.Motion(np.array([0.0, 0.0, -3.0]), np.zeros(3))
    f2 = forward_dynamics(model, backend="native")
    assert f2 is not f1
    a2 = np.asarray(f2(q, v, tau)).ravel()
    data = model.createData()
    np.testing.assert_allclose(a2, pin.aba(model, data, q, v, tau), rtol=RTOL, atol=ATOL)
    assert np.linalg.norm(a2 - a1) > 1e-3
