"""Every solver's result serializes to the one common shape (znw_pin.result.result_envelope)."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from ocp.emtc import EmtcStatus, solve_emtc
from ocp.seeded import SeededStatus, seeded_extremal
from znw_pin import load_arm, simulate_pd, solve_znw
from znw_pin.result import SCHEMA_VERSION, StrEnum, ZnwStatus

COMMON = {"schema_version", "method", "arm", "status", "found", "message", "tf", "solve_time_s", "terminal_error",
          "peak_torque_ratio", "joints"}
JOINT = {"name", "unit", "q0", "qf", "effort_limit", "switch_times", "switch_positions", "pattern"}
TERMINAL = {"position", "velocity", "per_joint_position", "per_joint_velocity", "integrator", "tf"}


def _check_shape(d: dict, method: str, family: str, status_enum: type[StrEnum], arm: str, n: int) -> None:
    assert COMMON <= set(d), COMMON - set(d)
    assert d["schema_version"] == SCHEMA_VERSION
    assert d["method"] == method and d["arm"] == arm
    assert d["status"] in {s.value for s in status_enum}
    assert isinstance(d["found"], bool) and isinstance(d["message"], str)
    assert family in d and isinstance(d[family], dict)
    assert len(d["joints"]) == n
    for j in d["joints"]:
        assert JOINT <= set(j), JOINT - set(j)
        assert j["unit"] in ("rad", "m")
        assert isinstance(j["switch_times"], list)
    te = d["terminal_error"]
    assert te is None or TERMINAL <= set(te)
    json.loads(json.dumps(d, allow_nan=False))  # strict JSON: no NaN/inf


@pytest.fixture(scope="module")
def two_link():
    return load_arm("two_link_ibm7535")


def test_znw_shape_and_values(two_link) -> None:
    r = solve_znw(two_link, [0.76, 0.2618], trajectory=False)
    d = r.to_dict()
    _check_shape(d, "root", "znw", ZnwStatus, "two_link_ibm7535", 2)
    assert d["found"] is True and d["status"] == "solved" and isinstance(r.status, ZnwStatus)
    for i, j in enumerate(d["joints"]):
        assert j["switch_times"] == [pytest.approx(r.switch_time[i], abs=0)]
        assert j["switch_positions"] == [pytest.approx(r.switch_position[i], abs=0)]
        # both joints move toward 0 (negative direction): accelerate with -, brake with +
        assert j["pattern"] == "-+"
        assert j["q0"] == pytest.approx([0.76, 0.2618][i]) and j["qf"] == 0.0
    assert d["terminal_error"]["position"] < 1e-8
    assert d["znw"]["n_rollouts"] == r.n_rollouts


def test_znw_held_joint_has_no_switch(two_link) -> None:
    d = solve_znw(two_link, [0.5, 0.0], trajectory=False).to_dict()
    held = d["joints"][1]
    assert held["switch_times"] == [] and held["switch_positions"] == [] and held["pattern"] == ""
    assert held["arrival"] == "start"


def test_emtc_shape_and_found_means_verified() -> None:
    arm = load_arm("one_link_horizontal")
    r = solve_emtc(arm, [1.0], starts=1)
    d = r.to_dict()
    _check_shape(d, "emtc", "emtc", EmtcStatus, "one_link_horizontal", 1)
    assert d["found"] is True and d["terminal_error"]["position"] < 1e-6
    assert d["emtc"]["local_optima"] and {"tf", "patterns"} == set(d["emtc"]["local_optima"][0])
    # accelerate, cruise at 0.8 rad/s, brake: t_f = d/v + v/a = 2.05 s, re-simulated, so found;
    # the unconstrained minimum-principle check does not apply (None), which the JSON says
    lim = solve_emtc(load_arm("one_link_horizontal", velocity_limit=0.8), [1.0], starts=1)
    assert lim.found is True and lim.tf == pytest.approx(2.05, rel=1e-4)
    dl = lim.to_dict()
    assert dl["emtc"]["velocity_limits"] is True and dl["emtc"]["pmp_ok"] is None


def test_seeded_shape() -> None:
    arm = load_arm("one_link_horizontal")
    s = seeded_extremal(arm, [1.0], None, [[0.9]], 1.9)
    d = s.to_dict()
    _check_shape(d, "seeded", "seeded", SeededStatus, "one_link_horizontal", 1)
    assert d["found"] is True and d["tf"] == pytest.approx(2.0, rel=1e-8)
    assert d["joints"][0]["printed_switch_times"] == [0.9]
    assert d["seeded"]["printed_tf"] == 1.9


def test_pd_shape() -> None:
    arm = load_arm("two_link_ibm7535")
    r = simulate_pd(arm, [0.5, 0.2], [0.0, 0.0], kp=[300.0, 100.0], kd=[60.0, 20.0])
    d = r.to_dict()
    from znw_pin.pd import PdStatus  # noqa: PLC0415

    _check_shape(d, "pd", "pd", PdStatus, "two_link_ibm7535", 2)
    assert d["found"] == bool(math.isfinite(r.tf))
    assert [j["kp"] for j in d["joints"]] == [300.0, 100.0]
    assert "criterion" in d["pd"]


def test_terminal_error_is_one_type() -> None:
    from znw_pin.result import TerminalError  # noqa: PLC0415

    arm = load_arm("one_link_horizontal")
    assert isinstance(solve_znw(arm, [1.0], trajectory=False).terminal_error, TerminalError)
    e = solve_emtc(arm, [1.0], starts=1)
    assert isinstance(e.terminal_error, TerminalError)
    assert e.terminal_error.per_joint_position.shape == (1,)
    assert np.isclose(e.terminal_error.position, e.terminal_error.per_joint_position.max())


def test_one_time_compile_is_reported_once(tmp_path, monkeypatch):
    """A solve that has to compile its arm's kernels says how long that took (a part of its solve time);
    the next solve of the same arm finds them compiled and says 0 (ZNW: ``details.compile_time_s``; its
    engine's own one-time cost stays in ``details.engine_compile_time_s``)."""
    from ocp.near_min_time import solve_multi
    from znw_pin.compiled import _find_compiler, compile_seconds

    if _find_compiler() is None or os.environ.get("ZNW_PIN_NO_COMPILE"):
        pytest.skip("no C compiler: nothing is compiled")
    monkeypatch.setenv("ZNW_PIN_CACHE", str(tmp_path))  # nothing cached on disk
    arm = load_arm("one_link_vertical")
    arm.model.inertias[1].mass *= 1.0 + 1e-3  # a model (its gravity torque) no other test compiled
    arm_z = load_arm("one_link_vertical")
    arm_z.model.inertias[1].mass *= 1.0 + 2e-3  # another such model, for ZNW alone
    c0 = compile_seconds()
    z1 = solve_znw(arm_z, [1.0], trajectory=False)  # its ZNW engine
    assert z1.found and 0.0 < z1.details["compile_time_s"] <= z1.solve_time_s
    z2 = solve_znw(arm_z, [1.0], trajectory=False)
    assert z2.details["compile_time_s"] == 0.0  # paid once, not repeated by the next solve
    assert z2.details["engine_compile_time_s"] == z1.details["engine_compile_time_s"] > 0.0  # the engine's own
    m1 = solve_multi(arm, [1.0])
    assert m1.found and 0.0 < m1.compile_time_s <= m1.solve_time_s + m1.verify_time_s
    assert m1.to_dict()["multi"]["compile_time_s"] == m1.compile_time_s
    e1 = solve_emtc(arm, [1.0])
    assert e1.found and 0.0 < e1.compile_time_s <= e1.solve_time_s  # its shooting kernel
    assert e1.to_dict()["emtc"]["compile_time_s"] == e1.compile_time_s
    assert compile_seconds() - c0 == pytest.approx(z1.details["compile_time_s"] + m1.compile_time_s + e1.compile_time_s)
    assert solve_multi(arm, [1.0]).compile_time_s == 0.0
    assert solve_emtc(arm, [1.0]).compile_time_s == 0.0


def test_compile_seconds_count_the_calling_thread_only(tmp_path):
    """A library compiled in another thread (another solve of a threaded sweep) is not this thread's cost."""
    import threading

    import casadi as ca

    from znw_pin.compiled import _find_compiler, compile_library, compile_seconds

    if _find_compiler() is None:
        pytest.skip("no C compiler")
    x = ca.SX.sym("x")
    c0 = compile_seconds()
    seen: list[float] = []

    def other() -> None:
        t0 = compile_seconds()
        assert compile_library([ca.Function("f_other", [x], [ca.sin(x)])], tmp_path / "other.so")
        seen.append(compile_seconds() - t0)

    th = threading.Thread(target=other)
    th.start()
    th.join()
    assert seen and seen[0] > 0.0
    assert compile_seconds() == c0
    assert compile_library([ca.Function("f_mine", [x], [ca.cos(x)])], tmp_path / "mine.so")
    assert compile_seconds() > c0
