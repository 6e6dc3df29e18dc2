"""Closed-loop simulation (issue 11): every controller on the nominal 2R model, mismatch with a fixed seed,
the JSON contract of ``znw simulate`` and clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from znw_app.cli import main
from znw_pin import load_arm, solve_znw
from znw_pin.closed_loop import (
    LoopSettings,
    OpenLoopController,
    PidController,
    ReplanZnwController,
    ThesisZnwController,
    default_gains,
    engine_replanner,
    library_controllers,
    nominal_plant,
    parse_disturbance,
    perturbed_plant,
    run_monte_carlo,
    simulate_loop,
    znw_torque_schedule,
)
from znw_pin.exceptions import ZnwError

Q0, QF = np.array([0.975, 0.0]), np.zeros(2)


@pytest.fixture(scope="module")
def two_link():
    arm = load_arm("two_link_ibm7535")
    plan = solve_znw(arm, Q0, QF, velocity_limits=False)
    return arm, plan, default_gains(arm, QF)


def test_thesis_gains_are_table_6_2(two_link):
    _, _, g = two_link
    assert g.kp.tolist() == [25.6, 300.0] and g.kd.tolist() == [27.0, 100.0] and not g.gravity_compensation


def test_thesis_scheme_on_nominal_model_is_the_offline_znw(two_link):
    arm, plan, g = two_link
    st = LoopSettings(t_end=plan.tf + 0.5, stop_when_settled=False)
    thesis = simulate_loop(nominal_plant(arm), ThesisZnwController(arm, plan, g, st.dt), Q0, QF, st, np.random.default_rng(0))
    ol = simulate_loop(nominal_plant(arm), OpenLoopController("ol", znw_torque_schedule(arm, plan), st.dt), Q0, QF, st,
                       np.random.default_rng(0))
    assert np.isnan(thesis.takeover_time)  # the PD never switches on
    assert abs(thesis.znw_end_time - plan.tf) < 1e-6  # the thesis t_f is unchanged
    assert thesis.landing.landed and thesis.landing.final_error < 1e-6
    # same torques as the open-loop playback of the nominal ZNW (up to the trajectory's sampling)
    k = int(plan.tf / st.dt) - 1
    assert np.max(np.abs(thesis.tau_command[:k] - ol.tau_command[:k])) < 1e-3 * 25.0
    assert np.max(np.abs(thesis.q - ol.q)) < 1e-5


@pytest.mark.parametrize("name", ["replan", "pd"])
def test_feedback_controllers_land_on_nominal_model(two_link, name):
    arm, plan, g = two_link
    st = LoopSettings(t_end=6.0, position_noise=1e-4, velocity_noise=1e-4)
    c = ReplanZnwController(arm, plan, g, st.dt, engine_replanner()) if name == "replan" else PidController(arm, QF, g, st.dt)
    r = simulate_loop(nominal_plant(arm), c, Q0, QF, st, np.random.default_rng(1))
    assert r.landing.landed and r.landing.final_error <= 1e-3
    if name == "replan":
        # within the 1 % deceleration margin of the re-plan (terminal guidance lands it)
        assert abs(r.landing.motion_time / plan.tf - 1.0) < 0.02
    else:
        assert r.landing.motion_time > 2.5 * plan.tf  # PD is far slower (thesis: 3.9 s vs 1.14 s)


def test_mismatch_fixed_seed_replan_lands_open_loop_misses(two_link):
    arm, plan, _ = two_link
    lib = library_controllers()
    res = run_monte_carlo(arm, Q0, QF, [lib["replan"], lib["open-loop-znw"]], runs=2, seed=3, mismatch=0.2, plan=plan,
                          settings=LoopSettings(t_end=3.0, position_noise=1e-4, velocity_noise=1e-4))
    rep, ol = res.controllers
    assert rep.landed_fraction == 1.0 and rep.final_error_max <= 1e-3
    assert rep.motion_time_ratio_max < 1.05
    assert ol.landed_fraction == 0.0 and ol.error_at_tf_max > 1e-2
    d = res.to_dict()
    assert set(d) == {"controllers", "settings"}
    for key in ("name", "runs", "landed_fraction", "final_error_max", "settling_time_median", "motion_time_median",
                "peak_torque_ratio_max"):
        assert key in d["controllers"][0]
    # same seed, same numbers
    res2 = run_monte_carlo(arm, Q0, QF, [lib["open-loop-znw"]], runs=2, seed=3, mismatch=0.2, plan=plan, reference=False,
                           settings=LoopSettings(t_end=3.0, position_noise=1e-4, velocity_noise=1e-4))
    assert res2.controllers[0].final_error_max == ol.final_error_max


def test_perturbed_plant_scales_within_range(two_link):
    arm, _, _ = two_link
    p = perturbed_plant(arm, 0.2, np.random.default_rng(0))
    for s in (p.scales.mass, p.scales.com, p.scales.inertia):
        assert np.all((s >= 0.8) & (s <= 1.2))
    m0 = [arm.model.inertias[i].mass for i in range(1, 3)]
    m1 = [p.arm.model.inertias[i].mass for i in range(1, 3)]
    assert np.allclose(np.array(m1) / np.array(m0), p.scales.mass)


def test_cli_json_contract(capsys):
    rc = main(["simulate", "two_link_ibm7535", "--q0", "0.975", "0", "--controller", "thesis", "pd", "--t-end", "2",
               "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and [c["name"] for c in out["controllers"]] == ["thesis", "pd"]
    assert out["controllers"][0]["landed_fraction"] == 1.0 and "settings" in out


@pytest.mark.parametrize("argv, word", [
    (["--mismatch", "2"], "--mismatch"),
    (["--runs", "0"], "--runs"),
    (["--noise", "-1"], "--noise"),
    (["--disturbance", "kick:1"], "disturbance"),
    (["--rate-limit", "0"], "--rate-limit"),
    (["--rate", "abc"], "--rate"),
])
def test_cli_bad_inputs_one_line_exit_2(capsys, argv, word):
    rc = main(["simulate", "two_link_ibm7535", "--q0", "0.975", "0", *argv])
    cap = capsys.readouterr()
    assert rc == 2 and cap.out == ""
    assert word in cap.err and len(cap.err.strip().splitlines()) == 1


def test_library_errors_are_znw_errors(two_link):
    arm, _, _ = two_link
    with pytest.raises(ZnwError, match="mismatch"):
        perturbed_plant(arm, 1.5, np.random.default_rng(0))
    with pytest.raises(ZnwError, match="disturbance"):
        parse_disturbance("step:x:1")
    with pytest.raises(ZnwError, match="rate"):
        LoopSettings(rate=0)
    with pytest.raises(ZnwError, match="controllers"):
        run_monte_carlo(arm, Q0, QF, [])


def test_delay_is_compensated_replan_lands(two_link):
    arm, plan, g = two_link
    st = LoopSettings(t_end=3.0, position_noise=1e-4, velocity_noise=1e-4, delay=3)
    c = ReplanZnwController(arm, plan, g, st.dt, engine_replanner(), delay=3)
    r = simulate_loop(perturbed_plant(arm, 0.2, np.random.default_rng(5)), c, Q0, QF, st, np.random.default_rng(2))
    assert r.landing.landed and r.landing.final_error <= 1e-3


@pytest.mark.parametrize("spec", ["step:0.3:0.05", "impulse:0.5:0.3:0.02", "random:0.02:0.05"])
def test_disturbances_are_rejected_by_replan(two_link, spec):
    arm, plan, g = two_link
    st = LoopSettings(t_end=3.0, position_noise=1e-4, velocity_noise=1e-4)
    c = ReplanZnwController(arm, plan, g, st.dt, engine_replanner())
    r = simulate_loop(nominal_plant(arm), c, Q0, QF, st, np.random.default_rng(4), parse_disturbance(spec))
    # a step within the controller's authority (5 % of the bound, and the impulse) is rejected: landed at rest
    if not spec.startswith("random"):
        assert r.landing.landed and r.landing.final_error <= 1e-3
    else:  # persistent random torque noise: runs, stays near the target
        assert np.max(np.abs(r.q[-1] - QF)) < 1e-2


def test_step_disturbance_rejected_by_pid_on_gravity_arm():
    arm = load_arm("ur5", joints=["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"])
    q0, qf = np.array([0.3, -0.2, 0.2]), np.zeros(3)
    st = LoopSettings(t_end=4.0)
    r = simulate_loop(nominal_plant(arm), PidController(arm, qf, default_gains(arm, qf), st.dt), q0, qf, st,
                      np.random.default_rng(0), parse_disturbance("step:0.2:0.02"))
    assert r.landing.landed and r.landing.final_error <= 1e-3  # the integral term removes the constant torque


def test_workers_do_not_change_the_numbers(two_link):
    arm, plan, _ = two_link
    lib = library_controllers()
    kw = dict(runs=2, seed=1, mismatch=0.2, plan=plan, reference=False,
              settings=LoopSettings(t_end=2.0, position_noise=1e-4, velocity_noise=1e-4))
    a = run_monte_carlo(arm, Q0, QF, [lib["open-loop-znw"]], workers=1, **kw)
    b = run_monte_carlo(arm, Q0, QF, [lib["open-loop-znw"]], workers=2, **kw)
    assert [x["final_error"] for x in a.controllers[0].per_run] == [x["final_error"] for x in b.controllers[0].per_run]


def test_controller_and_monte_carlo_bad_inputs(two_link):
    arm, plan, g = two_link
    with pytest.raises(ZnwError, match="margin"):
        ReplanZnwController(arm, plan, g, 1e-3, engine_replanner(), margin=0.7)
    with pytest.raises(ZnwError, match="delay"):
        ReplanZnwController(arm, plan, g, 1e-3, engine_replanner(), delay=-1)
    with pytest.raises(ZnwError, match="period"):
        ReplanZnwController(arm, plan, g, 1e-3, engine_replanner(), period=0.0)
    lib = library_controllers()
    with pytest.raises(ZnwError, match="workers"):
        run_monte_carlo(arm, Q0, QF, [lib["pd"]], workers=0)
    with pytest.raises(ZnwError, match="reference_engine"):
        run_monte_carlo(arm, Q0, QF, [lib["pd"]], reference_engine="c")
    with pytest.raises(ZnwError, match="disturbance"):
        parse_disturbance("impulse:0.1:0.2:-1")


UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
UR5_Q0 = [0.8, -0.6, 0.7]


def test_capture_law_closed_forms(two_link):
    from znw_pin.closed_loop.capture import CAPTURE_AUTHORITY, capture_acceleration, held_inertia

    arm, _, _ = two_link
    q, v, qf, w = np.array([1e-3, -2e-3]), np.array([0.01, 0.02]), np.zeros(2), 80.0
    # near the target: the critically damped PD -w^2 e - 2 w v
    assert np.allclose(capture_acceleration(q, v, qf, w, np.array([1e3, 1e3])), -w * w * q - 2 * w * v)
    # far from it: the approach speed is the one that stops at alpha * a_max
    e, a_max = np.array([0.5, -0.5]), np.array([10.0, 10.0])
    a = capture_acceleration(e, np.zeros(2), qf, w, a_max)
    assert np.allclose(a, -2 * w * np.sign(e) * np.sqrt(2 * CAPTURE_AUTHORITY * a_max * np.abs(e)))
    # the held-joint inertia is the Schur complement: inv((M^-1)_HH)
    import pinocchio as pin

    qc = np.array([0.3, 1.1])
    M = np.array(pin.crba(arm.model, arm.new_data(), qc))
    M = np.triu(M) + np.triu(M, 1).T
    S = held_inertia(arm.model, arm.new_data(), qc, np.array([False, True]))
    assert np.allclose(S, 1.0 / np.linalg.inv(M)[1, 1])


@pytest.fixture(scope="module")
def ur5_3():
    arm = load_arm("ur5", joints=UR5_JOINTS)
    return arm, solve_znw(arm, UR5_Q0, np.zeros(3), velocity_limits=False)


def _ur5_replan_run(ur5_3, run: int, reference: bool):
    arm, plan = ur5_3
    res = run_monte_carlo(arm, UR5_Q0, np.zeros(3), [library_controllers()["replan"]], runs=1, first_run=run, seed=0,
                          mismatch=0.2, plan=plan, reference=reference,
                          settings=LoopSettings(t_end=5 * plan.tf + 1, position_noise=1e-4, velocity_noise=1e-4))
    return res.controllers[0].per_run[0]


def test_ur5_3_mismatch_run_that_never_landed_now_lands_and_the_estimate_converges(ur5_3):
    # UR5-3 Monte Carlo run 12 (seed 0): with the soft PID on the held joints and cold re-moves at every
    # stray, the shoulder lift and elbow never settled (2.5 s, 1243 failed re-plans); now it lands
    import pinocchio as pin

    arm, plan = ur5_3
    rng = np.random.default_rng([0, 12])  # the Monte Carlo's draw of run 12
    plant = perturbed_plant(arm, 0.2, rng)
    st = LoopSettings(t_end=5 * plan.tf + 1, position_noise=1e-4, velocity_noise=1e-4)
    c = ReplanZnwController(arm, plan, default_gains(arm, np.zeros(3)), st.dt, engine_replanner())
    r = simulate_loop(plant, c, np.asarray(UR5_Q0), np.zeros(3), st, np.random.default_rng(int(rng.integers(2**31))))
    assert r.landing.landed and r.landing.final_error <= 1e-3
    assert r.peak_torque_ratio <= 1.0 + 1e-12  # never beyond the bounds
    assert c.failures <= 20
    # the pan (vertical axis, alone at the end) estimates the plant's torque authority M_model/M_plant at qf
    qf = np.zeros(3)
    Mm = pin.crba(arm.model, arm.new_data(), qf)
    Mp = pin.crba(plant.arm.model, plant.arm.new_data(), qf)
    assert abs(c.estimator.rho[0] / (Mm[0, 0] / Mp[0, 0]) - 1.0) < 5e-3
    # the shoulder lift's gravity-aware estimate predicts the plant's holding torque at the target to 1 %
    g = np.array(pin.computeGeneralizedGravity(arm.model, arm.new_data(), qf))
    gp = np.array(pin.computeGeneralizedGravity(plant.arm.model, plant.arm.new_data(), qf))
    pred = (g - c.estimator.gamma * g) / c.estimator.rho
    assert abs(pred[1] - gp[1]) < 0.01 * abs(gp[1])


@pytest.mark.slow
@pytest.mark.parametrize("run", [1, 12, 82])
def test_ur5_3_mismatch_run_lands_on_time(ur5_3, run):
    # run 1 (seed 0): the elbow missed, was re-moved and crept in under the PID: 1.63 x the true-plant ZNW t_f;
    # run 12: never landed, then (capture law, scalar authority) 1.18 x: the pan overshot under the coupling
    row = _ur5_replan_run(ur5_3, run, reference=True)
    assert row["landed"] and row["motion_time"] <= 1.05 * row["reference_tf"]


def test_ur5_3_coupling_residual_brings_the_pan_overshoot_run_on_time(ur5_3):
    # UR5-3 Monte Carlo run 34 (seed 0, elbow ~25 % weaker than modelled): without the moving joints' torque
    # residual the coupling mismatch made the pan overshoot and land at 1.137 x the true-plant ZNW t_f
    arm, plan = ur5_3
    rng = np.random.default_rng([0, 34])  # the Monte Carlo's draw of run 34
    plant = perturbed_plant(arm, 0.2, rng)
    seed = int(rng.integers(2**31))
    ref = solve_znw(plant.arm, UR5_Q0, np.zeros(3), engine="scipy", velocity_limits=False, resimulate=False,
                    trajectory=False)
    st = LoopSettings(t_end=5 * plan.tf + 1, position_noise=1e-4, velocity_noise=1e-4)
    times = {}
    for gain in (0.0, 0.05):
        c = ReplanZnwController(arm, plan, default_gains(arm, np.zeros(3)), st.dt, engine_replanner(), residual_gain=gain)
        r = simulate_loop(plant, c, np.asarray(UR5_Q0), np.zeros(3), st, np.random.default_rng(seed))
        assert r.landing.landed and r.peak_torque_ratio <= 1.0 + 1e-12
        times[gain] = r.landing.motion_time / ref.tf
    assert times[0.0] > 1.05 and times[0.05] <= 1.05
    with pytest.raises(ZnwError, match="residual_gain"):
        ReplanZnwController(arm, plan, default_gains(arm, np.zeros(3)), st.dt, engine_replanner(), residual_gain=1.0)


def test_replan_residual_vanishes_on_the_nominal_model(ur5_3):
    # on its own model (no noise) the measured residual of the moving joints is numerical only, and the
    # re-planning controller lands at the offline ZNW t_f
    arm, plan = ur5_3
    st = LoopSettings(t_end=plan.tf + 0.4)
    c = ReplanZnwController(arm, plan, default_gains(arm, np.zeros(3)), st.dt, engine_replanner())
    peak = np.zeros(3)
    command = c.command

    def watched(t, q, v):
        tau = command(t, q, v)
        np.maximum(peak, np.abs(c.residual), out=peak)
        return tau

    c.command = watched
    r = simulate_loop(nominal_plant(arm), c, np.asarray(UR5_Q0), np.zeros(3), st, np.random.default_rng(0))
    assert r.landing.landed and abs(r.landing.motion_time - plan.tf) < 0.01
    assert np.all(peak < 0.01 * arm.effort_limit)


def test_emtc_schedule_is_the_sample_mean_of_the_refined_control() -> None:
    """open-loop-emtc's ZOH torques: the mean of ``refined.control`` over MEAN_POINTS midpoints per
    sample, then the holding torque (RP case 2 has a singular arc: interpolated controls)."""
    from ocp.emtc import solve_emtc
    from ocp.playback import MEAN_POINTS, emtc_torque_schedule
    from znw_pin import holding_torque

    arm = load_arm("rp_set1")
    r = solve_emtc(arm, [0.2, 0.3], velocity_limits=False)
    assert "s" in "".join(r.refined.phase_kinds) and r.found
    sched = emtc_torque_schedule(arm, r)
    hold = holding_torque(arm.model, arm.new_data(), r.qf, np.zeros(2), np.ones(2, bool), np.zeros(2))
    dt = 1e-3
    for k in range(0, int(r.tf / dt) + 5):
        ts = (k + (np.arange(MEAN_POINTS) + 0.5) / MEAN_POINTS) * dt
        want = np.mean([r.refined.control(t) if t < r.tf else hold for t in ts], axis=0)
        np.testing.assert_allclose(sched(k * dt, (k + 1) * dt), want, rtol=0, atol=1e-12 * float(np.max(arm.effort_limit)))
