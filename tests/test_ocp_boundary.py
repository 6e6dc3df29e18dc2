"""Boundary-arc (velocity-constrained) refinement of EMTC (ocp.boundary_refine, ocp.velocity_emtc).

The fast case: the thesis 2R arm (two_link_ibm7535, case 1: q0 = [0.975, 0] -> 0) with its velocity
limits lowered to 4 rad/s (its torque-only optimum reaches 6.1 rad/s on the elbow), so that the elbow
cruises at +4 rad/s on a boundary arc.

Reference t_f: 1.0845694534 s, from the independent pipeline ``solve_emtc(..., starts=4)`` (unlifted
direct multi-start, then the ``'s'``-arc refinement of :mod:`ocp.core.refine` with the velocity box
on every RK4 substep: the boundary arc is a free piecewise-linear control there, not a kind), which
the slow test recomputes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from znw_pin import load_arm
from znw_pin.casadi_dynamics import inverse_dynamics

from ocp.boundary_refine import (boundary_torque_ratio, detect_boundary_structure, refine_boundary,
                                 simulate_boundary)
from ocp.emtc import VERIFY_POSITION_TOL, VERIFY_VELOCITY_TOL, build_problem, resimulate, solve_emtc
from ocp.invariants import check_toppra
from ocp.phase_simulation import simulate_phases
from ocp.pontryagin import check_pontryagin
from ocp.toppra_bound import straight_path_motion, toppra_available
from ocp.velocity_emtc import solve_velocity_limited, velocity_binds

REF_TF = 1.0845694534  # s, independent pipeline (see the module docstring)
Q0 = [0.975, 0.0]
VMAX = 4.0


@pytest.fixture(scope="module")
def arm():
    return load_arm("two_link_ibm7535", velocity_limit=VMAX)


@pytest.fixture(scope="module")
def problem(arm):
    pr = build_problem(arm, Q0)
    return dataclasses.replace(pr, inverse_dynamics=inverse_dynamics(arm.model))


@pytest.fixture(scope="module")
def plan(arm, problem):
    traj = straight_path_motion(arm.model, problem.q0, problem.qf, problem.u_max, problem.v_max) \
        if toppra_available() else None
    return solve_velocity_limited(problem, traj)


def test_direct_structure_has_a_boundary_arc(plan, problem):
    assert plan.direct is not None and plan.direct.found
    pats = [("".join(a.kind for a in arcs)) for arcs in detect_boundary_structure(plan.direct, problem)]
    assert "c" in pats[1] and "c" not in pats[0] and "k" not in pats[0]
    # the direct motion rides the limit at its nodes (interior-point: within 1e-4) and never passes it there
    assert VMAX * (1 - 1e-4) <= np.max(np.abs(plan.direct.v[:, 1])) <= VMAX * (1 + 1e-9)


def test_refined_tf_matches_the_independent_solution(plan):
    assert plan.refined is not None, plan.reason
    ref = plan.refined
    assert ref.found
    assert ref.tf <= plan.direct.tf * (1 + 1e-6)  # the mesh bias removed, never worse
    assert abs(ref.tf - REF_TF) <= 1e-6 * REF_TF
    assert ref.patterns[1].count("c") == 1


def test_refined_resimulation_and_limits(arm, problem, plan):
    ref = plan.refined
    motion = simulate_phases(arm.model, ref, problem.q0)  # open loop, DOP853 on pinocchio.aba
    te = resimulate(arm, ref, problem.q0, problem.qf, motion)
    assert te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL
    peak_v = max(float(np.max(np.abs(motion.dense[p](t)[2:]) / VMAX))
                 for p in motion.dense for t in np.linspace(motion.bounds[p], motion.bounds[p + 1], 9))
    assert 1.0 - 1e-6 <= peak_v <= 1.0 + 1e-3  # at the limit, O(h^2) over it between nodes
    ratio = boundary_torque_ratio(ref, problem.u_max)
    assert 0.0 < ratio < 0.99  # the boundary-arc torque is interior
    # with the elbow locked at its limit (its torque computed), the same controls end near the target
    m2, peak_tau, peak_v2 = simulate_boundary(arm.model, ref, problem.q0, problem.u_max, problem.v_max)
    assert peak_v2 <= 1.0 + 1e-6 and peak_tau <= 1.0 + 1e-9
    assert np.max(np.abs(m2.end_state[:2] - problem.qf)) < 1e-4


def test_invariant_below_the_straight_path(arm, problem, plan):
    if not toppra_available():
        pytest.skip("toppra not installed")
    chk = check_toppra(plan.refined.tf, arm.model, problem.q0, problem.qf, problem.u_max, problem.v_max)
    assert chk.passed is True and chk.bound_tf > plan.refined.tf


def test_pontryagin_with_the_velocity_limit_multiplier(arm, problem, plan):
    """The refined extremal satisfies the state-constrained minimum principle: H = 0, the shoulder's
    signs and switch, the elbow's multiplier >= 0 on its arc and the costate's jumps at its ends >= 0."""
    chk = check_pontryagin(arm.model, plan.refined, problem.q0, arm.effort_limit, v_max=problem.v_max)
    assert chk.passed is True, chk.message
    assert "velocity-limit multipliers" in chk.message and "stay interior" in chk.message
    assert chk.max_abs_hamiltonian <= 1e-4 and chk.sign_violation <= 1e-6 and chk.multiplier_sign <= 1e-6
    assert len(chk.junction_jumps) == 2 and all(j == 1 and eta >= 0.0 for j, _t, eta in chk.junction_jumps)
    on_arc = np.abs(chk.multipliers[:, 1]) > 0
    assert on_arc.any() and np.all(chk.multipliers[on_arc, 1] >= -1e-9 * np.max(np.abs(chk.multipliers[:, 1])))
    assert chk.to_dict()["multiplier_sign"] == chk.multiplier_sign


def test_velocity_binds_rule(arm, problem):
    assert not velocity_binds(problem)  # the elbow does not move: the coupling makes the limit bind
    ur5 = load_arm("ur5")
    assert velocity_binds(build_problem(ur5, [0.8, -0.6, 0.7, 0.5, 0.6, 0.9]))
    assert not velocity_binds(build_problem(ur5, [0.8, -0.6, 0.7, 0.5, 0.6, 0.9], velocity_limits=False))


def test_boundary_arc_on_a_joint_without_limit_is_rejected(plan, problem):
    pr = dataclasses.replace(problem, v_max=None)
    with pytest.raises(ValueError, match="without a velocity limit"):
        refine_boundary(pr, detect_boundary_structure(plan.direct, problem), plan.direct)


@pytest.mark.slow
def test_independent_reference_and_solve_emtc(arm):
    r_ms = solve_emtc(arm, Q0, starts=4)
    assert r_ms.found and abs(r_ms.tf - REF_TF) <= 1e-9 * REF_TF + 1e-10
    r = solve_emtc(arm, Q0)
    assert r.found and r.status == "solved" and r.message.startswith("velocity-limited path")
    assert abs(r.tf - r_ms.tf) <= 1e-6 * r_ms.tf
    assert all(c.passed is not False for c in r.invariants)


@pytest.mark.slow
def test_ur5_velocity_limited():
    ur5 = load_arm("ur5")
    r = solve_emtc(ur5, [0.8, -0.6, 0.7, 0.5, 0.6, 0.9])
    assert r.status in ("solved", "direct_verified", "direct_only"), r.message
    assert r.terminal_error is not None and r.terminal_error.position < 1e-5
    assert r.peak_torque_ratio <= 1.0 + 1e-9 and r.peak_velocity_ratio <= 1.0 + 1e-3
    tp = [c for c in r.invariants if c.name == "toppra"]
    assert tp and tp[0].passed is not False
    if r.status == "direct_only":
        assert not r.found and "mesh-limited direct value only" in r.message
    if r.status == "direct_verified":
        assert r.found and r.terminal_error.position <= 1e-6 and r.terminal_error.velocity <= 1e-6


def test_one_link_closed_form():
    """One horizontal link (no gravity, constant inertia I): accelerate at alpha = u_max / I to the limit,
    cruise, brake: t_f = d / v_max + v_max / alpha, pattern '+c-' (inertia from Pinocchio's CRBA)."""
    import pinocchio as pin

    probe = load_arm("one_link_horizontal")
    inertia = float(pin.crba(probe.model, probe.new_data(), np.zeros(1))[0, 0])
    alpha = float(probe.effort_limit[0]) / inertia
    q0, d = [-0.6], 0.6
    v_max = 0.5 * np.sqrt(alpha * d)  # half the bang-bang peak velocity: a long cruise
    arm1 = load_arm("one_link_horizontal", velocity_limit=v_max)
    expected = d / v_max + v_max / alpha
    r = solve_emtc(arm1, q0)
    assert r.status == "solved" and r.found, r.message
    assert r.message.startswith("velocity-limited path")
    assert r.patterns == ["+c-"]
    assert abs(r.tf - expected) <= 1e-9 * expected
    assert r.terminal_error.position <= VERIFY_POSITION_TOL and r.terminal_error.velocity <= VERIFY_VELOCITY_TOL
    assert r.peak_velocity_ratio <= 1.0 + 1e-9 and r.peak_torque_ratio <= 1.0 + 1e-12
    assert r.pmp_ok is True and "velocity-limit multipliers" in r.pmp.message, r.pmp.message
    # the closed form of the double integrator's state-constrained extremal (H = 1 + λ_q v + λ_v τ/I): λ_q =
    # -1/v_max; on the arc [t1, t2] (t1 = v_max/alpha) the multiplier μ = (t2 - t)/v_max, from the jump
    # η = (t2 - t1)/v_max at the entry down to 0 at the exit, where the costate does not jump
    chk = r.pmp
    t1, t2 = v_max / alpha, r.tf - v_max / alpha
    assert chk.costates[:, 0] == pytest.approx(-1.0 / v_max, rel=1e-6)
    (j_in, t_in, eta_in), (j_out, t_out, eta_out) = chk.junction_jumps
    assert (t_in, t_out) == (pytest.approx(t1, rel=1e-6), pytest.approx(t2, rel=1e-6))
    assert eta_in == pytest.approx((t2 - t1) / v_max, rel=1e-6) and abs(eta_out) <= 1e-6 * eta_in
    arc = (chk.t > t1 + 1e-9) & (chk.t < t2 - 1e-9)
    assert chk.multipliers[arc, 0] == pytest.approx((t2 - chk.t[arc]) / v_max, rel=1e-6, abs=1e-6 * eta_in)
    assert all(c.passed is not False for c in r.invariants)


def test_a_contact_point_is_a_junction():
    """The 2R arm at 3 rad/s, (-0.5645, -0.2300) -> (0.9831, -0.2724): the elbow leaves its lower limit,
    brakes through zero and touches its upper limit at t = 0.8619 s inside a saturated arc (a contact
    point, where the costate may jump as at a junction). With that jump the refined extremal passes the
    state-constrained minimum principle, and what is left of H = 0 is the refinement's discretization: it
    falls as h² (160 -> 640 RK4 steps: 2.0e-5 -> 1.2e-6); without it (the contact not seen) the fit misses
    by 1.1e-2 at every step count."""
    arm3 = load_arm("two_link_ibm7535", velocity_limit=3.0)
    q0, qf = [-0.5645056439685436, -0.23002065308227304], [0.9831077814613254, -0.2724025908925163]
    pr = dataclasses.replace(build_problem(arm3, q0, qf), inverse_dynamics=inverse_dynamics(arm3.model))
    traj = straight_path_motion(arm3.model, pr.q0, pr.qf, pr.u_max, pr.v_max) if toppra_available() else None
    vp = solve_velocity_limited(pr, traj)
    structure = detect_boundary_structure(vp.direct, pr)
    residual = {}
    for steps in (160, 640):
        ref = refine_boundary(pr, structure, vp.direct, steps_total=steps, warm=True, cold_fallback=False)
        assert ref.found and ref.patterns == ["+-+", "-k+-"]
        chk = check_pontryagin(arm3.model, ref, pr.q0, arm3.effort_limit, v_max=pr.v_max)
        assert chk.passed is True, chk.message
        assert "contact with the limit: joint 1 at t = 0.86" in chk.message
        (j1, t1, e1), (j2, t2, e2), (j3, t3, e3) = chk.junction_jumps  # entry, exit, contact
        assert (j1, j2, j3) == (1, 1, 1) and t3 == pytest.approx(0.8619, abs=1e-3)
        assert e1 > 0 and e3 > 0 and abs(e2) <= 1e-9 * e1  # no jump where the arc ends, as for the double integrator
        residual[steps] = chk.max_abs_hamiltonian
    assert residual[640] < residual[160] / 8.0  # O(h²): 16x


def test_a_boundary_arc_at_the_torque_bound_is_not_checked(arm, problem, plan):
    """Where the boundary torque comes within 1e-3 of its bound, the velocity limit's multiplier is not
    fixed by the torque's stationarity alone (the torque bound may be active too): not checked."""
    ref = plan.refined
    controls = [[np.array(c, float) for c in row] for row in ref._phase_controls]
    for p, kinds in enumerate(ref.phase_kinds):
        for j, k in enumerate(kinds):
            if k in "ck":
                controls[p][j] = np.full_like(controls[p][j], np.sign(controls[p][j][0]) * arm.effort_limit[j] * (1 - 1e-4))
    near = dataclasses.replace(ref, _phase_controls=controls)
    chk = check_pontryagin(arm.model, near, problem.q0, arm.effort_limit, v_max=problem.v_max)
    assert chk.passed is None and "reach the torque bound" in chk.message
