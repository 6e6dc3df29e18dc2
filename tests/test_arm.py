"""Arm loading: names, paths, example-robot-data, reduction, limits and clear errors."""

import numpy as np
import pinocchio as pin
import pytest

from znw_pin import (
    ArmNotFoundError,
    ConfigurationError,
    EffortLimitError,
    UnknownJointError,
    UnsupportedJointError,
    load_arm,
    solve_znw,
)
from znw_pin.arm import continuous_as_revolute, is_gripper_joint
from znw_pin.resources import cases_file, erd_urdf_path, urdf_dir

_URDF_HEAD = """<?xml version="1.0"?>
<robot name="test">
  <link name="base"/>"""
_INERTIAL = """<inertial><origin xyz="{x} 0.02 -0.01" rpy="0.1 0.2 0.3"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0.001" ixz="0.002" iyy="0.03" iyz="0.003" izz="0.04"/></inertial>"""


def test_thesis_arms_and_cases_are_package_data():
    names = sorted(p.stem for p in urdf_dir().glob("*.urdf"))
    assert names == sorted(["one_link_horizontal", "one_link_vertical", "rp_set1", "rp_set2",
                            "two_link_ibm7535", "two_link_small", "two_link_large"])
    assert cases_file().is_file()


def test_load_by_path_equals_by_name():
    a = load_arm("two_link_small")
    b = load_arm(str(urdf_dir() / "two_link_small.urdf"))
    assert a.joint_names == b.joint_names
    np.testing.assert_allclose(a.effort_limit, b.effort_limit)


def test_example_robot_data_ur5_and_panda_reduction():
    ur5 = load_arm("ur5")
    assert ur5.n == 6 and ur5.effort_limit.min() > 0
    panda = load_arm("panda", joints=[f"panda_joint{i}" for i in range(1, 8)])
    assert panda.n == 7
    assert set(panda.locked) == {"panda_finger_joint1", "panda_finger_joint2"}


def test_zero_effort_is_an_error_naming_joint_and_fix():
    with pytest.raises(EffortLimitError, match=r"effort\[joint1\].*override"):
        load_arm("double_pendulum_simple")
    arm = load_arm("double_pendulum_simple", effort=[5.0, 2.0])
    np.testing.assert_allclose(arm.effort_limit, [5.0, 2.0])
    arm = load_arm("two_link_small", effort={"q2": 0.2})
    np.testing.assert_allclose(arm.effort_limit, [0.25, 0.2])


def test_unknown_joint_and_unknown_arm():
    with pytest.raises(UnknownJointError, match="nope"):
        load_arm("two_link_small", joints=["nope"])
    with pytest.raises(ArmNotFoundError, match="not a thesis arm"):
        load_arm("no_such_robot")
    with pytest.raises(UnknownJointError):
        load_arm("two_link_small", effort={"nope": 1.0})


def test_multi_coordinate_joint_refused_with_fix(tmp_path):
    urdf = tmp_path / "planar.urdf"
    urdf.write_text(_URDF_HEAD + """
  <link name="l1">""" + _INERTIAL.format(x=0.0) + """</link>
  <link name="l2">""" + _INERTIAL.format(x=0.5) + """</link>
  <joint name="slider" type="planar"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/></joint>
  <joint name="elbow" type="revolute"><parent link="l1"/><child link="l2"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="2" velocity="3"/></joint>
</robot>""")
    with pytest.raises(UnsupportedJointError, match=r"'slider'.*nq = 4.*--joints") as info:
        load_arm(urdf)
    assert info.value.joint_name == "slider" and info.value.joint_type == "JointModelPlanar"
    arm = load_arm(urdf, joints=["elbow"])
    assert arm.n == 1 and np.isnan(arm.locked["slider"])
    with pytest.raises(ConfigurationError, match=r"locked_configuration\[slider\].*nq = 4"):
        load_arm(urdf, joints=["elbow"], locked_configuration={"slider": 1.0})


def test_lock_a_joint_makes_one_link_arm():
    arm = load_arm("two_link_ibm7535", joints=["q1"], locked_configuration={"q2": 0.0})
    assert arm.joint_names == ("q1",)
    r = solve_znw(arm, [0.975], [0.0], trajectory=False)
    J = 4.9599 + 0.815 + 2 * 1.35  # c1 + c2 + 2 c3 of eq. 6.64 (4 digits)
    assert r.tf == pytest.approx(2 * np.sqrt(0.975 * J / 25.0), rel=1e-4)


def test_q0_outside_limits_and_bad_shapes():
    arm = load_arm("rp_set1")
    with pytest.raises(ConfigurationError, match=r"q0\[r\]"):
        solve_znw(arm, [0.2, 5.0])
    with pytest.raises(ConfigurationError, match="expected 2 values"):
        solve_znw(arm, [0.2])
    with pytest.raises(ConfigurationError, match="method"):
        solve_znw(arm, [0.2, 0.1], method="magic")


def test_unreachable_against_gravity():
    arm = load_arm("one_link_vertical", gravity=9.8, effort=5.0)  # needs 7.35 N m to hold at q = 0
    with pytest.raises(ConfigurationError, match="unreachable"):
        solve_znw(arm, [1.0], [0.0])


# --- thesis arms: untouched by the new rules --------------------------------------------------


@pytest.mark.parametrize("name", ["one_link_horizontal", "one_link_vertical", "rp_set1", "rp_set2",
                                  "two_link_ibm7535", "two_link_small", "two_link_large"])
def test_thesis_arm_model_is_the_urdf_model(name):
    arm = load_arm(name, gravity=9.8)
    raw = pin.buildModelFromUrdf(str(urdf_dir() / f"{name}.urdf"))
    raw.gravity = pin.Motion(np.array([0.0, 0.0, -9.8]), np.zeros(3))
    assert arm.model.saveToString() == raw.saveToString()
    assert arm.notes == () and arm.gripper_locked == () and arm.continuous_joints == () and arm.locked == {}
    np.testing.assert_array_equal(arm.velocity_limit, np.full(arm.n, 100.0))
    np.testing.assert_array_equal(arm.effort_limit, raw.effortLimit)


# --- gripper rule -------------------------------------------------------------------------------


@pytest.mark.parametrize("joint, expected", [
    ("panda_finger_joint1", True), ("jointGripper", True), ("gripper", True), ("gripper_left_joint", True),
    ("left_hand_joint", True), ("LeftHandJoint", True), ("HAND_joint", True), ("jaw", True),
    ("leftfinger_joint", True),
    ("wrist_roll", False), ("handle_joint", False), ("shank_joint", False), ("shoulder_pan_joint", False),
    ("q1", False), ("r", False), ("j2s6s200_joint_1", False), ("jawbreaker", False),
])
def test_is_gripper_joint(joint, expected):
    assert is_gripper_joint(joint) is expected


def test_panda_has_seven_joints_and_fingers_locked_at_neutral():
    panda = load_arm("panda")
    assert panda.n == 7 and panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.gripper_locked == ("panda_finger_joint1", "panda_finger_joint2")
    assert panda.locked == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert "panda: panda_finger_joint1 is a gripper joint; locked at 0 m (move it by listing it in joints=[...], " \
           "CLI: --joints)" in panda.notes
    explicit = load_arm("panda", joints=[f"panda_joint{i}" for i in range(1, 8)])
    assert explicit.gripper_locked == ()
    assert panda.model.saveToString() == explicit.model.saveToString()
    # joints=[...] overrides the rule
    with_finger = load_arm("panda", joints=[f"panda_joint{i}" for i in range(1, 8)] + ["panda_finger_joint1"])
    assert with_finger.n == 8 and with_finger.joint_kinds[-1] == "prismatic" and with_finger.gripper_locked == ()
    # a gripper locked by the rule can be given a value (m) within its limits [0, 0.04]
    open_hand = load_arm("panda", locked_configuration={"panda_finger_joint1": 0.03})
    assert open_hand.locked["panda_finger_joint1"] == 0.03 and open_hand.n == 7
    with pytest.raises(ConfigurationError, match=r"locked_configuration\[panda_finger_joint1\] = 0.05 m is outside "
                                                 r"the joint limits \[0, 0.04\].*--lock panda_finger_joint1=VALUE"):
        load_arm("panda", locked_configuration={"panda_finger_joint1": 0.05})


def test_gripper_rule_looks_at_joint_names_only():
    so100 = load_arm("so100")  # wrist_roll carries a link named "gripper"; the joint "gripper" moves "jaw"
    assert so100.joint_names[-1] == "wrist_roll" and so100.gripper_locked == ("gripper",)
    assert so100.link_names()[-1] == "gripper"
    assert load_arm("z1").gripper_locked == ("jointGripper",) and load_arm("z1").n == 6
    finger = load_arm("finger_edu")  # every joint is a finger joint: none is locked
    assert finger.n == 3 and finger.gripper_locked == ()
    assert load_arm("rp_set1").joint_kinds == ("revolute", "prismatic")  # prismatic is not a gripper


def test_ur5_has_six_revolute_joints():
    ur5 = load_arm("ur5")
    assert ur5.n == 6 and ur5.continuous_joints == () and ur5.notes == ()
    np.testing.assert_allclose(ur5.velocity_limit, [3.15, 3.15, 3.15, 3.2, 3.2, 3.2])
    np.testing.assert_allclose(ur5.q_upper, [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])


def test_ur3_urdf_with_the_ur10_limits_is_noted_until_they_are_overridden():
    """example-robot-data's ur3 URDF carries the UR10's effort and velocity limits with the UR3's links:
    a note says so while those values are used (also for a subset of the joints), none once both are
    overridden, and the UR10 itself gets none."""
    ur3 = load_arm("ur3")
    np.testing.assert_allclose(ur3.effort_limit, [330, 330, 150, 54, 54, 54])
    (note,) = ur3.notes
    assert note.startswith("ur3: the example-robot-data URDF gives the UR10's limits") and "--effort" in note
    assert len(load_arm("ur3", joints=["shoulder_pan_joint", "elbow_joint"]).notes) == 1
    assert len(load_arm("ur3", effort=[56, 56, 28, 12, 12, 12]).notes) == 1  # the velocity limits are still the UR10's
    real = load_arm("ur3", effort=[56, 56, 28, 12, 12, 12], velocity_limit=[3.14, 3.14, 3.14, 6.28, 6.28, 6.28])
    assert real.notes == () and real.effort_limit[5] == 12.0
    assert load_arm("ur10").notes == ()


# --- continuous joints ---------------------------------------------------------------------------


def _compare_with_continuous_original(original: pin.Model, rebuilt: pin.Model, seed: int) -> None:
    """ABA/RNEA/CRBA and frame placements of ``rebuilt`` at θ equal those of ``original`` at (cos θ, sin θ)."""
    rng = np.random.default_rng(seed)
    assert rebuilt.nq == rebuilt.nv == original.nv and rebuilt.nframes == original.nframes
    d0, d1 = original.createData(), rebuilt.createData()
    for _ in range(5):
        theta = rng.uniform(-4.0, 4.0, rebuilt.nq)
        q0 = np.zeros(original.nq)
        for jid in range(1, original.njoints):
            jo, jr = original.joints[jid], rebuilt.joints[jid]
            t = theta[jr.idx_q]
            q0[jo.idx_q:jo.idx_q + jo.nq] = [np.cos(t), np.sin(t)] if jo.nq == 2 else [t]
        v, a, tau = (rng.normal(size=rebuilt.nv) for _ in range(3))
        np.testing.assert_allclose(pin.rnea(rebuilt, d1, theta, v, a), pin.rnea(original, d0, q0, v, a), atol=1e-10)
        np.testing.assert_allclose(pin.aba(rebuilt, d1, theta, v, tau), pin.aba(original, d0, q0, v, tau), atol=1e-9)
        np.testing.assert_allclose(pin.crba(rebuilt, d1, theta), pin.crba(original, d0, q0), atol=1e-10)
        pin.framesForwardKinematics(rebuilt, d1, theta)
        pin.framesForwardKinematics(original, d0, q0)
        for fid in range(original.nframes):
            assert rebuilt.frames[fid].name == original.frames[fid].name
            np.testing.assert_allclose(d1.oMf[fid].homogeneous, d0.oMf[fid].homogeneous, atol=1e-12)


@pytest.mark.parametrize("robot", ["kinova", "double_pendulum_continuous"])
def test_continuous_joints_become_revolute_with_same_dynamics(robot):
    original = pin.buildModelFromUrdf(str(erd_urdf_path(robot)))
    assert original.nq > original.nv
    rebuilt, replaced = continuous_as_revolute(original)
    assert all(original.joints[original.getJointId(j)].shortname().startswith("JointModelRUB") for j in replaced)
    for attr in ("effortLimit", "velocityLimit", "armature", "damping", "friction", "rotorInertia", "rotorGearRatio"):
        np.testing.assert_array_equal(getattr(rebuilt, attr), getattr(original, attr))
    _compare_with_continuous_original(original, rebuilt, seed=len(robot))


def test_kinova_loads_with_unbounded_continuous_joints():
    kinova = load_arm("kinova")
    assert kinova.n == 6 and kinova.model.nq == kinova.model.nv == 6
    assert kinova.continuous_joints == ("j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6")
    assert kinova.joint_kinds == ("revolute",) * 6
    assert {kinova.model.joints[j].shortname() for j in (1, 4, 6)} == {"JointModelRZ"}
    np.testing.assert_array_equal(kinova.q_lower[[0, 3, 5]], -np.inf)
    np.testing.assert_array_equal(kinova.q_upper[[0, 3, 5]], np.inf)
    np.testing.assert_allclose(kinova.q_lower[1], 0.82030475, atol=1e-8)  # a bounded joint keeps its limits
    np.testing.assert_allclose(kinova.effort_limit, [40, 80, 40, 20, 20, 20])
    np.testing.assert_allclose(kinova.velocity_limit, [0.628318530718] * 3 + [0.837758040957] * 3)
    assert "kinova: j2s6s200_joint_4 is continuous; moved as an unbounded revolute joint (angle in rad)" in kinova.notes
    assert kinova.link_names() == tuple(f"j2s6s200_link_{i}" for i in range(1, 7))
    kinova.as_configuration([10.0, 1.0, 1.0, -10.0, 1.0, 7.0])  # any angle on a continuous joint


def test_lock_a_continuous_joint_by_its_angle():
    original = pin.buildModelFromUrdf(str(erd_urdf_path("kinova")))
    moving = [f"j2s6s200_joint_{i}" for i in range(1, 6)]
    theta6 = 7.5  # rad, beyond 2 pi: the joint is unbounded
    arm = load_arm("kinova", joints=moving, locked_configuration={"j2s6s200_joint_6": theta6})
    assert arm.n == 5 and arm.locked == {"j2s6s200_joint_6": theta6}
    q = np.array([0.3, 2.0, 1.5, -0.7, 2.5])
    q_full = np.concatenate([[np.cos(q[0]), np.sin(q[0])], q[1:3], [np.cos(q[3]), np.sin(q[3])], q[4:],
                             [np.cos(theta6), np.sin(theta6)]])
    d, d0 = arm.new_data(), original.createData()
    pin.framesForwardKinematics(arm.model, d, q)
    pin.framesForwardKinematics(original, d0, q_full)
    tip = "j2s6s200_end_effector"
    np.testing.assert_allclose(d.oMf[arm.model.getFrameId(tip)].homogeneous,
                               d0.oMf[original.getFrameId(tip)].homogeneous, atol=1e-12)
    g0 = pin.computeGeneralizedGravity(original, d0, q_full)
    np.testing.assert_allclose(pin.computeGeneralizedGravity(arm.model, d, q), g0[:5], atol=1e-10)
    with pytest.raises(ConfigurationError, match=r"locked_configuration\[j2s6s200_joint_6\] = nan.*finite.*rad"):
        load_arm("kinova", joints=moving, locked_configuration={"j2s6s200_joint_6": float("nan")})


def test_default_lock_outside_limits_is_clipped_with_a_note():
    arm = load_arm("kinova", joints=[f"j2s6s200_joint_{i}" for i in (1, 3, 4, 5, 6)])
    assert arm.locked["j2s6s200_joint_2"] == pytest.approx(0.82030475, abs=1e-8)
    assert any(n.startswith("kinova: j2s6s200_joint_2 locked at 0.820305 rad, its limit nearest to the neutral 0")
               for n in arm.notes)


def _one_link_continuous(tmp_path, axis="0 0 1", effort="3", velocity="2"):
    urdf = tmp_path / "wheel.urdf"
    urdf.write_text(_URDF_HEAD + f"""
  <link name="l1"><inertial><origin xyz="0.4 0 0"/><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.05"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/><axis xyz="{axis}"/>
    <origin xyz="0 0 0.5" rpy="1.5707963267948966 0 0"/><limit effort="{effort}" velocity="{velocity}"/></joint>
</robot>""")
    return urdf


def test_continuous_pendulum_closed_form(tmp_path):
    """Horizontal axis (the joint's z is the world -y): I θ'' = τ - m g l cos θ with I = izz + m l²."""
    arm = load_arm(_one_link_continuous(tmp_path), gravity=9.81)
    assert arm.continuous_joints == ("j1",) and arm.model.nq == 1
    m, l, izz, g = 2.0, 0.4, 0.05, 9.81
    inertia = izz + m * l**2
    for theta, tau in [(0.0, 0.0), (1.0, 0.5), (4.0, -1.0), (-7.0, 2.0)]:
        acc = pin.aba(arm.model, arm.new_data(), np.array([theta]), np.zeros(1), np.array([tau]))
        assert acc[0] == pytest.approx((tau - m * g * l * np.cos(theta)) / inertia, rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(arm.effort_limit, [3.0])
    np.testing.assert_allclose(arm.velocity_limit, [2.0])


def test_unaligned_continuous_joint(tmp_path):
    original = pin.buildModelFromUrdf(str(_one_link_continuous(tmp_path, axis="0 0.6 0.8")))
    assert original.joints[1].shortname() == "JointModelRevoluteUnboundedUnaligned"
    rebuilt, replaced = continuous_as_revolute(original)
    assert replaced == ("j1",) and rebuilt.joints[1].shortname() == "JointModelRevoluteUnaligned"
    _compare_with_continuous_original(original, rebuilt, seed=3)


# --- placeholder limits ----------------------------------------------------------------------------


def test_double_pendulum_placeholders_are_noted_and_effort_is_required():
    with pytest.raises(EffortLimitError, match=r"effort\[joint1\] = 0: the URDF of double_pendulum gives a "
                                               r"placeholder effort 0.*effort=\{'joint1': value\}.*--effort"):
        load_arm("double_pendulum")
    arm = load_arm("double_pendulum", effort={"joint1": 5.0, "joint2": 2.0})
    assert arm.n == 2
    assert "double_pendulum: joint1 has placeholder position limits [0, 0]; treated as unbounded" in arm.notes
    assert "double_pendulum: joint2 has placeholder velocity limit 0; treated as no velocity limit" in arm.notes
    assert "double_pendulum: joint1 has placeholder effort 0; using effort = 5 N·m as given" in arm.notes
    np.testing.assert_array_equal(arm.q_lower, [-np.inf, -np.inf])
    np.testing.assert_array_equal(arm.q_upper, [np.inf, np.inf])
    np.testing.assert_array_equal(arm.velocity_limit, [np.inf, np.inf])
    np.testing.assert_array_equal(arm.model.velocityLimit, [np.inf, np.inf])
    np.testing.assert_array_equal(arm.model.effortLimit, [5.0, 2.0])
    arm.as_configuration([3.0, -3.0])  # was outside [0, 0]
    with pytest.raises(EffortLimitError, match=r"effort\[joint2\] = 0: the URDF"):
        load_arm("double_pendulum", effort={"joint1": 5.0})


# --- velocity and position limits ------------------------------------------------------------------


def test_velocity_limit_overrides():
    ur5 = load_arm("ur5", velocity_limit=1.5)
    np.testing.assert_array_equal(ur5.velocity_limit, np.full(6, 1.5))
    np.testing.assert_array_equal(ur5.model.velocityLimit, np.full(6, 1.5))
    ur5 = load_arm("ur5", velocity_limit={"elbow_joint": 0.5})
    np.testing.assert_allclose(ur5.velocity_limit, [3.15, 3.15, 0.5, 3.2, 3.2, 3.2])
    arm = load_arm("rp_set1", velocity_limit=[2.0, 0.3])
    np.testing.assert_array_equal(arm.velocity_limit, [2.0, 0.3])
    for bad in (float("nan"), float("inf"), 0.0, -1.0):
        with pytest.raises(ConfigurationError,
                           match=r"velocity_limit\[joint1\] = .*finite and > 0 rad/s.*--velocity-limit"):
            load_arm("one_link_horizontal", velocity_limit=bad)
    with pytest.raises(ConfigurationError, match=r"velocity_limit\[r\] = nan.*m/s"):
        load_arm("rp_set1", velocity_limit={"r": float("nan")})
    with pytest.raises(ConfigurationError, match="velocity_limit: give one bound or 2"):
        load_arm("rp_set1", velocity_limit=[1.0, 2.0, 3.0])
    with pytest.raises(UnknownJointError, match="velocity_limit: 'nope'"):
        load_arm("rp_set1", velocity_limit={"nope": 1.0})
    with pytest.raises(ConfigurationError, match="velocity_limit: give a number"):
        load_arm("rp_set1", velocity_limit="fast")


def test_position_limits_override():
    arm = load_arm("two_link_small", position_limits={"q1": (-1.0, 1.0)})
    np.testing.assert_array_equal(arm.q_lower, [-1.0, -2 * np.pi])
    np.testing.assert_array_equal(arm.model.upperPositionLimit, [1.0, 2 * np.pi])
    with pytest.raises(ConfigurationError, match=r"q0\[q1\] = 1.5 rad is outside the joint limits \[-1, 1\]"):
        arm.as_configuration([1.5, 0.0], "q0")
    arm = load_arm("kinova", position_limits={"j2s6s200_joint_1": (-np.pi, np.pi)})
    assert arm.q_lower[0] == -np.pi and arm.q_upper[0] == np.pi
    with pytest.raises(ConfigurationError, match=r"position_limits\[q1\] = \(1, -1\): need numbers lower < upper"):
        load_arm("two_link_small", position_limits={"q1": (1.0, -1.0)})
    with pytest.raises(ConfigurationError, match=r"position_limits\[q1\] = \(nan, 1\)"):
        load_arm("two_link_small", position_limits={"q1": (float("nan"), 1.0)})
    with pytest.raises(ConfigurationError, match=r"position_limits\[q1\]: expected \(lower, upper\)"):
        load_arm("two_link_small", position_limits={"q1": 1.0})
    with pytest.raises(UnknownJointError, match="position_limits: 'nope'"):
        load_arm("two_link_small", position_limits={"nope": (0.0, 1.0)})
    # locked values are checked against the overridden limits
    with pytest.raises(ConfigurationError, match=r"locked_configuration\[q2\] = 0.5 rad is outside.*\[-0.1, 0.1\]"):
        load_arm("two_link_small", joints=["q1"], locked_configuration={"q2": 0.5},
                 position_limits={"q2": (-0.1, 0.1)})


# --- every number finite ---------------------------------------------------------------------------


@pytest.mark.parametrize("gravity", [float("nan"), float("inf"), [0.0, 0.0, float("nan")], [0.0, 9.8],
                                     "down", -9.81])
def test_bad_gravity_refused(gravity):
    with pytest.raises(ConfigurationError, match=r"^gravity: give a finite magnitude in m/s²"):
        load_arm("one_link_vertical", gravity=gravity)


def test_gravity_vector_and_magnitude():
    np.testing.assert_array_equal(load_arm("one_link_vertical", gravity=9.8).gravity, [0.0, 0.0, -9.8])
    arm = load_arm("one_link_vertical", gravity=[0.0, 0.0, 9.8])
    np.testing.assert_array_equal(arm.model.gravity.linear, [0.0, 0.0, 9.8])


@pytest.mark.parametrize("effort, match", [
    (float("nan"), r"effort\[joint1\] = nan: the torque/force bound must be finite and > 0 \(the URDF gives 10\)"),
    (float("inf"), r"effort\[joint1\] = inf"),
    (-1.0, r"effort\[joint1\] = -1"),
    ({"joint1": float("nan")}, r"effort\[joint1\] = nan.*effort=\{'joint1': value\} in N·m \(CLI: --effort\)"),
    ({"joint1": "strong"}, r"effort\[joint1\]: expected a number in N·m or N, got 'strong'"),
    ("strong", r"effort: give a number"),
])
def test_bad_effort_refused(effort, match):
    with pytest.raises(EffortLimitError, match=match):
        load_arm("one_link_horizontal", effort=effort)


@pytest.mark.parametrize("value, match", [
    (float("nan"), r"= nan: the locked value must be a finite number in rad \(CLI: --lock q2=VALUE\)"),
    (float("inf"), r"= inf: the locked value must be a finite number"),
    (7.0, r"= 7 rad is outside the joint limits \[-6.28319, 6.28319\]; give a value within them"),
    ("up", r": expected a number in rad, got 'up'"),
])
def test_bad_locked_value_refused(value, match):
    with pytest.raises(ConfigurationError, match=r"^locked_configuration\[q2\] ?" + match):
        load_arm("two_link_ibm7535", joints=["q1"], locked_configuration={"q2": value})


def test_locked_value_changes_the_reduced_dynamics():
    """One link + a locked link at angle c: the inertia about q1 is c1 + c2 + 2 c3 cos c (eq. 6.64)."""
    c1, c2, c3 = 4.9599, 0.815, 1.35
    for c in (0.0, 1.0, -2.5):
        arm = load_arm("two_link_ibm7535", joints=["q1"], locked_configuration={"q2": c})
        m = pin.crba(arm.model, arm.new_data(), np.zeros(1))[0, 0]
        assert m == pytest.approx(c1 + c2 + 2 * c3 * np.cos(c), rel=1e-4)
