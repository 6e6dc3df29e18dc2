"""The velocity-limited EMTC path (ocp.velocity_emtc, ocp.boundary_refine) on the UR5-3 reference move
and on the thesis 2R arm at 4 rad/s.

UR5-3 (pan, lift, elbow; URDF velocity limits) q0 = (0.8, -0.6, 0.7) -> 0: the 80-interval direct value
is 0.332956722 s (0.332954244 s before the direct solves bounded each interval's travel by its duration
times the velocity limit: ``travel_limits`` of ocp.core.direct.solve_direct). Its elbow rides the limit at a relative gap of 1e-4 to 4e-4 (interior point), read
as ``'s'`` with the old detection threshold 1e-4 (``sk+``): that refinement did not converge within
the path's 25 IPOPT iterations (``direct_only``; 99 iterations without a budget, and its answer failed
the re-simulation). Read at 1e-3 the elbow is ``+csk+`` and the refinement converges in ~19
iterations. Reference t_f: the same structure refined with 1280 RK4 steps, 0.3329176382 s (160 steps:
0.3329176510, 320: 0.3329176441, 640: 0.3329176382).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from znw_pin import load_arm
from znw_pin.casadi_dynamics import inverse_dynamics

from ocp.boundary_refine import detect_boundary_structure, refine_boundary
from ocp.core.structure import Arc
from ocp.emtc import VERIFY_POSITION_TOL, VERIFY_VELOCITY_TOL, build_problem, solve_emtc
from ocp.toppra_bound import straight_path_motion, toppra_available
from ocp.velocity_emtc import solve_velocity_limited

UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
UR5_Q0 = [0.8, -0.6, 0.7]
UR5_DIRECT_TF = 0.332956722  # s, 80 intervals
UR5_REF_TF = 0.3329176382  # s, 1280 RK4 steps (see the module docstring)
TWO_LINK_REF_TF = 1.0845694534  # s, tests/test_ocp_boundary.py (independent pipeline)


def _problem(arm, q0):
    return dataclasses.replace(build_problem(arm, q0), inverse_dynamics=inverse_dynamics(arm.model))


def _plan(arm, problem):
    traj = straight_path_motion(arm.model, problem.q0, problem.qf, problem.u_max, problem.v_max) \
        if toppra_available() else None
    return solve_velocity_limited(problem, traj)


@pytest.fixture(scope="module")
def ur5_3():
    return load_arm("ur5", joints=UR5_JOINTS)


def test_ur5_3_reference_move_is_refined_and_verified(ur5_3):
    r = solve_emtc(ur5_3, UR5_Q0)
    assert r.status == "solved" and r.found, r.message
    assert r.message.startswith("velocity-limited path")
    assert r.patterns == ["-k+", "-+c-", "+csk+"]
    assert r.tf < UR5_DIRECT_TF  # the mesh bias removed
    assert abs(r.tf - UR5_REF_TF) <= 3e-8 * UR5_REF_TF
    te = r.terminal_error
    assert te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL
    assert r.peak_velocity_ratio <= 1.0 + 1e-4 and r.peak_torque_ratio <= 1.0 + 1e-9
    # the state-constrained minimum principle holds (every joint on boundary arcs, 8 junctions)
    assert r.pmp_ok is True and "velocity-limit multipliers" in r.pmp.message, r.pmp.message
    assert r.pmp.max_abs_hamiltonian <= 1e-4 and r.pmp.multiplier_sign <= 1e-6 and len(r.pmp.junction_jumps) == 8
    assert all(c.passed is not False for c in r.invariants)
    vb = [c for c in r.invariants if c.name == "velocity_bound"]
    bound = float(np.max(np.abs(np.asarray(UR5_Q0)) / ur5_3.velocity_limit))
    assert vb and vb[0].passed is True and vb[0].bound_tf == pytest.approx(bound, rel=1e-12)
    assert bound < r.tf


def test_boundary_arcs_are_read_at_the_direct_solutions_gap(ur5_3):
    problem = _problem(ur5_3, UR5_Q0)
    plan = _plan(ur5_3, problem)
    assert plan.refined is not None, plan.reason
    direct = plan.direct
    gap = 1.0 - np.abs(direct.v[:, 2]) / problem.v_bound[2]
    assert np.any((gap > 1e-4) & (gap < 1e-3))  # the elbow rides its limit above 1e-4 off it
    assert plan.structure_patterns[2] == "+csk+"
    old = ["".join(a.kind for a in arcs) for arcs in detect_boundary_structure(direct, problem, v_tol=1e-4)]
    assert "c" not in old[2]  # at 1e-4 the elbow's cruise is not seen (it read sk+ before the travel rows)


def test_a_collapsing_short_phase_keeps_the_refinement_regular():
    """The 2R elbow cruises at +4 rad/s; a spurious 5 ms '+' inserted into the shoulder's '-' arc while the
    elbow is on its boundary arc must collapse. With the elbow's velocity pinned at both ends of that
    phase (``short_phase=0``) the collapsed phase has no constraint qualification, and how IPOPT fares
    depends on the last bits of its warm start: 85 iterations and 88 s when first measured; no
    convergence within 40 from the direct solution of IPOPT's default MUMPS pivot tolerance, and
    convergence in 27 (0.3 s, t_f 1.5e-6 from the acceleration form's) from that of the velocity path's
    1e-3, whose t_f differs in the last bit. (A slow test asserted the failure within 40; it asserted
    that knife edge, not a property, and was removed.) In acceleration form 29-30 iterations, 0.2 s."""
    arm = load_arm("two_link_ibm7535", velocity_limit=4.0)
    problem = _problem(arm, [0.975, 0.0])
    plan = _plan(arm, problem)
    st = detect_boundary_structure(plan.direct, problem)
    read = ["".join(a.kind for a in arcs) for arcs in st]
    # the elbow is slack: its arcs follow the seed and the NLP (both refine to the same t_f to 1e-11)
    assert read[0] == "-+" and read[1] in ("+c-+", "-+c-"), read
    shoulder = [Arc("-", 0.0, 0.12), Arc("+", 0.12, 0.125), Arc("-", 0.125, st[0][0].t_end), st[0][1]]
    r = refine_boundary(problem, [shoulder, st[1]], plan.direct, steps_total=320, cold_fallback=False,
                        ipopt_options={"max_iter": 40})
    assert r.found, r.status
    assert r.spurious_arcs == [(0, 1)] and r.patterns == read
    # the same extremal as without the spurious arc, to the accuracy of the step allocation
    assert abs(r.tf - TWO_LINK_REF_TF) <= 3e-6 * TWO_LINK_REF_TF


def _common(arm, q0, qf):
    return dict(joint_names=tuple(arm.joint_names), arm=arm.name, q0=q0, qf=qf,
                effort_limit=np.asarray(arm.effort_limit, float).copy(), units=tuple(arm.units()))


def test_interval_defects_measure_the_mismatch_with_the_arms_dynamics(ur5_3):
    """The direct solution's own RK4 trajectory agrees with the arm's dynamics interval by interval (the
    UR5-3 mesh resolves it); an offset put on one node state shows up as that interval's defect."""
    from ocp.phase_simulation import interval_defects
    from ocp.velocity_emtc import direct_as_refined

    plan = _plan(ur5_3, _problem(ur5_3, UR5_Q0))
    ref = direct_as_refined(plan.direct)
    dq, dv = interval_defects(ur5_3.model, ref)
    assert dq.shape == dv.shape == (plan.direct.nodes, 3)
    assert float(np.max(dv)) < 1e-4 and float(np.max(dq)) < 1e-5
    k, eps = 37, 1e-3
    v = ref.v.copy()
    v[k + 1, 1] += eps
    dq2, dv2 = interval_defects(ur5_3.model, dataclasses.replace(ref, v=v))
    assert abs(dv2[k, 1] - eps) <= dv[k, 1] + 1e-12
    assert dq2[k + 1, 1] > 1e-2 * eps * ref.phase_durations[k + 1]  # the next interval starts off it
    assert np.array_equal(dq2[:k + 1], dq[:k + 1])


def test_a_direct_value_whose_replay_misses_is_not_reported_as_mesh_limited(ur5_3, monkeypatch):
    """A velocity-path direct value whose torques, replayed open loop, end far from the target is
    ``resimulation_failed`` (its t_f is no time of the arm), never ``direct_only``; the same value
    with its own torques is ``direct_verified``: its replay ends 6e-6 rad/s from rest, its torques
    polished (ocp.direct_polish) end at rest at the target, re-simulated independently, within the
    limits; when the polish does not converge it stays ``direct_only`` (re-simulated, within the
    replay tolerances)."""
    import ocp.emtc as emtc
    from ocp.emtc import DIRECT_REPLAY_POSITION_TOL, EmtcStatus, _velocity_result
    from ocp.phase_simulation import simulate_phases

    problem = build_problem(ur5_3, UR5_Q0)
    plan = dataclasses.replace(_plan(ur5_3, _problem(ur5_3, UR5_Q0)), refined=None, reason="test: not refined")
    q0, qf = np.asarray(UR5_Q0, float), np.zeros(3)
    good = _velocity_result(ur5_3, problem, plan, _common(ur5_3, q0, qf), q0, qf, float("nan"), 0.0)
    assert good.status == EmtcStatus.DIRECT_VERIFIED and good.found, good.message
    assert good.tf == plan.direct.tf and "torques polished" in good.message
    assert good.terminal_error.position <= 1e-6 and good.terminal_error.velocity <= 1e-6
    assert good.peak_torque_ratio <= 1.0 + 1e-9 and 1.0 < good.peak_velocity_ratio <= 1.0 + emtc.VELOCITY_EXCESS_TOL
    # its control is the returned one: replayed once more, it ends where the result says
    end = simulate_phases(ur5_3.model, good.refined, q0).end_state
    assert np.max(np.abs(end - np.concatenate([qf, qf]))) <= 1e-6
    assert float(np.max(np.abs(good.refined.tau - plan.direct.tau) / ur5_3.effort_limit)) < 1e-5
    # with a tolerance below its replay's peak (1.00022 x the limit before the travel rows, 1.000036 with
    # them) the motion is run slower, by that peak x DIRECT_SCALES[0], and polished with the limits kept
    # between the nodes
    excess = good.peak_velocity_ratio - 1.0
    monkeypatch.setattr(emtc, "VELOCITY_EXCESS_TOL", 0.5 * excess)
    slow = _velocity_result(ur5_3, problem, plan, _common(ur5_3, q0, qf), q0, qf, float("nan"), 0.0)
    assert slow.status == EmtcStatus.DIRECT_VERIFIED and slow.found, slow.message
    scale = good.peak_velocity_ratio * emtc.DIRECT_SCALES[0]
    assert slow.tf == pytest.approx(scale * plan.direct.tf, rel=1e-5) and "x slower than the mesh value" in slow.message
    assert slow.peak_velocity_ratio <= 1.0 + 0.5 * excess and slow.terminal_error.velocity <= 1e-6
    assert slow.refined.tf == slow.tf
    # its switching instants are those of the slower motion (the structure's, scaled with it)
    assert np.allclose(np.concatenate(slow.switch_times), np.concatenate(good.switch_times) * slow.tf / plan.direct.tf)
    assert max(np.concatenate(slow.switch_times)) < slow.tf
    # a polish that does not converge leaves the direct value as it was: direct_only, re-simulated
    real = emtc.polish_direct

    def stuck(*args, **kwargs):
        return dataclasses.replace(real(*args, **{**kwargs, "max_iterations": 0}), converged=False)

    monkeypatch.setattr(emtc, "polish_direct", stuck)
    # ... the intervals polished to continuity instead (ocp.continuity_polish) give the verified motion
    cont = _velocity_result(ur5_3, problem, plan, _common(ur5_3, q0, qf), q0, qf, float("nan"), 0.0)
    assert cont.status == EmtcStatus.DIRECT_VERIFIED and cont.found, cont.message
    assert "the direct polish did not converge" in cont.message and "joins the next" in cont.message
    assert cont.terminal_error.velocity <= 1e-6 and cont.peak_velocity_ratio <= 1.0 + 0.5 * excess
    assert cont.tf == pytest.approx(slow.tf, rel=1e-6)  # about the same slower run (its peak measured on its own motion)
    # ... and when that polish does not converge either, the direct value stays direct_only
    real_c = emtc.polish_continuity
    monkeypatch.setattr(emtc, "polish_continuity", lambda *a, **k: dataclasses.replace(
        real_c(*a, **{**k, "max_iterations": 0}), converged=False))
    good = _velocity_result(ur5_3, problem, plan, _common(ur5_3, q0, qf), q0, qf, float("nan"), 0.0)
    assert good.status == EmtcStatus.DIRECT_ONLY and not good.found, good.message
    assert "the continuity polish did not converge" in good.message
    assert "the direct polish did not converge" in good.message
    assert good.terminal_error.position <= DIRECT_REPLAY_POSITION_TOL
    assert "largest local defect" in good.message
    mesh = good.to_dict()["emtc"]["direct_mesh"]
    assert [m["intervals"] for m in mesh] == [40, 80] and mesh[-1]["tf"] == plan.direct.tf
    assert mesh[0]["tf"] > mesh[1]["tf"]  # the finer mesh is faster (its bang-bang switches fall nearer)
    assert f"{mesh[0]['tf']:.9g} s (+" in good.message  # the spread, as the mesh error's order
    tau = plan.direct.tau.copy()
    tau[:10, 0] *= -1.0  # the pan's first eighth reversed
    bad_plan = dataclasses.replace(plan, direct=dataclasses.replace(plan.direct, tau=tau))
    bad = _velocity_result(ur5_3, problem, bad_plan, _common(ur5_3, q0, qf), q0, qf, float("nan"), 0.0)
    assert bad.status == EmtcStatus.RESIMULATION_FAILED and not bad.found
    assert bad.terminal_error.position > DIRECT_REPLAY_POSITION_TOL
    assert "does not resolve the arm's dynamics" in bad.message and bad.tf == plan.direct.tf
    # how much its open loop amplifies errors: on this 0.33 s move too little to defeat the replay (on a
    # random 1.66 s Panda-7 move 1.3e8: errors of the re-simulation's 1e-11 grow to 1e-3)
    gain = float(bad.message.split("amplifies a state error by up to ")[1].split(" ")[0])
    assert 1.0 < gain < emtc.VERIFY_POSITION_TOL / 1e-11 and "it needs feedback" not in bad.message
    monkeypatch.setattr(emtc, "VERIFY_POSITION_TOL", 0.5 * gain * 1e-11)
    strict = _velocity_result(ur5_3, problem, bad_plan, _common(ur5_3, q0, qf), q0, qf, float("nan"), 0.0)
    assert "no replay of this motion can be relied on to verify it (it needs feedback)" in strict.message


def test_an_answer_below_the_velocity_bound_is_no_motion_of_the_arm(ur5_3):
    """``t_f >= max_i |dq_i|/v_max,i`` for every motion within the velocity limits: a result below it
    (as the 80-interval direct values of two random Panda-7 moves were) becomes ``resimulation_failed``,
    ``found`` false, whatever its status; one above it keeps its status, the check recorded."""
    from ocp.emtc import EmtcStatus, _apply_velocity_bound, _velocity_result
    from ocp.invariants import check_velocity_bound, velocity_bound

    problem = build_problem(ur5_3, UR5_Q0)
    bound = velocity_bound(problem.q0, problem.qf, problem.v_max)
    assert bound == pytest.approx(0.8 / ur5_3.velocity_limit[0], rel=1e-12)  # the pan: 0.8 rad at its limit
    assert check_velocity_bound(bound * (1 - 2e-3), problem.q0, problem.qf, problem.v_max).passed is False
    assert check_velocity_bound(bound * (1 - 5e-4), problem.q0, problem.qf, problem.v_max).passed is True
    assert check_velocity_bound(1.0, problem.q0, problem.qf, None).passed is None
    plan = dataclasses.replace(_plan(ur5_3, _problem(ur5_3, UR5_Q0)), refined=None, reason="test: not refined")
    q0, qf = np.asarray(UR5_Q0, float), np.zeros(3)
    r = _velocity_result(ur5_3, problem, plan, _common(ur5_3, q0, qf), q0, qf, float("nan"), 0.0)
    _apply_velocity_bound(r, problem)
    assert r.status == EmtcStatus.DIRECT_VERIFIED and [c.passed for c in r.invariants] == [True]
    r.tf = 0.9 * bound
    _apply_velocity_bound(r, problem)
    assert r.status == EmtcStatus.RESIMULATION_FAILED and not r.found
    assert r.message.startswith(f"t_f = {r.tf:.9g} s is below the velocity bound")
    assert [c.name for c in r.invariants] == ["velocity_bound"]


def test_a_faster_planner_motion_seeds_the_velocity_path_once_more(ur5_3, monkeypatch):
    """The velocity path checks the planner invariant: on the UR5-3 move (0.2, -0.1, 0.15) -> 0 the
    planner's verified motion (0.151970 s) and the direct value (0.151974 s, 80 intervals) agree within
    the mesh's resolution (MESH_TOL), so it passes; a planner motion 1 % faster (faked) fails it: the
    direct solve runs once more from the planner's motion and, still slower, the answer is a
    ``local_optimum`` (found: a verified motion) that says why."""
    import ocp.emtc as emtc
    import ocp.velocity_emtc as vel

    q0 = [0.2, -0.1, 0.15]
    r = solve_emtc(ur5_3, q0)
    chk = {c.name: c for c in r.invariants}["planner"]
    assert r.status == "direct_verified" and chk.passed is True and chk.rtol == vel.MESH_TOL
    assert chk.bound_tf < r.tf < chk.bound_tf * (1 + vel.MESH_TOL)  # the planner is faster, by the mesh error
    real = emtc._planner_motion
    monkeypatch.setattr(emtc, "_planner_motion", lambda *a: dataclasses.replace(real(*a), tf=0.99 * chk.bound_tf))
    seeds = []
    real_solve = emtc.solve_velocity_limited

    def counted(problem, traj=None, **kw):
        seeds.append(kw.get("seed_name", "toppra" if traj is not None else "straight line"))
        return real_solve(problem, traj, **kw)

    monkeypatch.setattr(emtc, "solve_velocity_limited", counted)
    r2 = solve_emtc(ur5_3, q0)
    assert seeds == ["toppra" if toppra_available() else "straight line", "planner"]
    assert r2.status == "local_optimum" and r2.found and r2.tf == pytest.approx(r.tf, rel=1e-6)
    assert {c.name: c.passed for c in r2.invariants}["planner"] is False
    assert r2.message.startswith("local optimum, not the minimum") and "verified planner time" in r2.message


def test_no_planner_run_for_a_direct_value_whose_replay_fails(ur5_3, monkeypatch):
    """A ``resimulation_failed`` direct value is no motion: the velocity path records its planner invariant
    as not applicable instead of running the planner (2-20 s on random Panda-7 moves) to compare with it."""
    import ocp.emtc as emtc
    from ocp.emtc import EmtcStatus

    real = emtc._velocity_result

    def failed(*a, **k):
        r = real(*a, **k)
        r.status, r.found = EmtcStatus.RESIMULATION_FAILED, False
        return r

    def no_planner(*_a, **_k):
        raise AssertionError("the planner ran")

    monkeypatch.setattr(emtc, "_velocity_result", failed)
    monkeypatch.setattr(emtc, "_planner_motion", no_planner)
    r = solve_emtc(ur5_3, [0.2, -0.1, 0.15])
    assert r.status == EmtcStatus.RESIMULATION_FAILED and not r.found
    chk = {c.name: c for c in r.invariants}["planner"]
    assert chk.passed is None and chk.message.startswith("not checked: the direct value's re-simulation failed")


def test_the_refinement_is_not_run_on_a_slack_joint(ur5_3):
    """UR5-3 move (0.2, -0.1, 0.15) -> 0: the elbow cruises, the lift has time to spare (interior arcs
    over most of the motion): the boundary-arc refinement, flat there, is not run and the reason names
    the joint and its cover; the reference move (all joints time-critical, cover 0.04) is refined."""
    from ocp.velocity_emtc import SLACK_SKIP

    q0 = [0.2, -0.1, 0.15]
    plan = _plan(ur5_3, _problem(ur5_3, q0))
    assert plan.refined is None and "not run: joint 1 is on interior ('s') arcs" in plan.reason, plan.reason
    st = detect_boundary_structure(plan.direct, _problem(ur5_3, q0))
    cover = sum(a.duration for a in st[1] if a.kind == "s") / plan.direct.tf
    assert cover >= SLACK_SKIP and f"{100 * cover:.0f} %" in plan.reason
    r = solve_emtc(ur5_3, q0)
    # not an extremal, but its direct value's motion is verified (a feasible motion, no Pontryagin check)
    assert r.status == "direct_verified" and r.found and "not run" in r.message and r.pmp is None
    assert r.terminal_error.position <= 1e-6 and r.peak_velocity_ratio <= 1.0 + 1e-3


def test_a_point_contact_at_a_switch_becomes_a_boundary_arc():
    """The 2R arm at 2 rad/s, (-1.3382, -0.3499) -> (-0.2746, -1.3642): the first refinement touches the
    elbow's lower limit at its own switch (0.5903 s) and fails the state-constrained minimum principle
    (max |H| 1.4e-3 at every step count: no discretization error); with a short boundary arc there the
    refinement is 2.1e-6 s faster and passes (ocp.velocity_emtc.contact_refinement)."""
    arm2 = load_arm("two_link_ibm7535", velocity_limit=2.0)
    q0, qf = [-1.3382078928550307, -0.3498933576434453], [-0.27458038374000404, -1.3641744182926645]
    r = solve_emtc(arm2, q0, qf)
    assert r.status == "solved" and r.found and r.pmp_ok is True, r.message
    assert r.patterns == ["+c-", "-k+-k+-"] and "with a boundary arc where the first one touched the limit" in r.message
    first = float(r.message.split("-k+-+- at ")[1].split(" s)")[0])
    assert first - 5e-6 < r.tf < first  # the point contact's extremal was slower
    assert r.pmp.max_abs_hamiltonian < 1e-4 and not any(sw for *_c, sw in r.pmp.contacts)
    te = r.terminal_error
    assert te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL
