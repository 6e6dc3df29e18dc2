"""Property tests of the ZNW solver (hypothesis): every answer is verified or explained.

Default run: the thesis arms (2R, RP, one-link), whose C engines compile in < 1 s. UR5/Panda are
only under ``-m slow``: on a fresh machine their C library compiles once per arm (UR5 ~18 s,
Panda ~70 s), which would dominate the default run.
"""

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from znw_pin import load_arm, solve_znw
from znw_pin.exceptions import ConfigurationError
from znw_pin.fast_solve import ARRIVAL_TOL

THESIS_ARMS = ["two_link_ibm7535", "two_link_small", "two_link_large", "rp_set1", "rp_set2"]
_ARMS: dict = {}


def _arm(spec):
    if spec not in _ARMS:
        joints = [f"panda_joint{i}" for i in range(1, 8)] if spec == "panda" else None
        _ARMS[spec] = load_arm(spec, joints=joints)
    return _ARMS[spec]


def _box(arm):
    lo = np.where(np.isfinite(arm.q_lower), arm.q_lower, -np.pi)
    hi = np.where(np.isfinite(arm.q_upper), arm.q_upper, np.pi)
    return np.maximum(lo, -2 * np.pi), np.minimum(hi, 2 * np.pi)


def _check_answer(arm, r):
    """The properties every answer has, whatever its status."""
    assert r.status != "not_converged", r.message
    if r.status == "solved":
        assert r.found
        te = r.terminal_error
        assert te is not None and te.position <= ARRIVAL_TOL and te.velocity <= 1e-6
        assert r.peak_torque_ratio <= 1.0 + 1e-7
        if r.trajectory is not None:
            assert np.all(np.abs(r.trajectory.tau) <= arm.effort_limit * (1.0 + 1e-7))
            assert np.allclose(r.trajectory.q[-1], r.qf, atol=1e-8)
        assert r.details["n_roots"] >= 1
        if r.details["n_roots"] > 1:
            assert "fastest" in r.message
            admissible = [x["tf"] for x in r.details["roots"] if x["status"] == "solved"]
            assert r.tf == pytest.approx(min(admissible), abs=1e-12)
    elif r.status in ("holding_torque_exceeded", "cruise_torque_exceeded", "position_limit_exceeded", "velocity_limit_exceeded"):
        # the returned switching positions bring every joint to rest at its target, to the acceptance of
        # the independent check (after a polish on the verifier the residual is that fresh run's: on a
        # 7.5 s whirl of two_link_small whose engine root ended 2.35 rad off in the verifier, 1.06e-9)
        moving = np.abs(r.qf - r.q0) > 1e-12
        assert np.all(np.abs(r.residual[moving]) <= ARRIVAL_TOL)
        v = r.details["violation"]  # ... and say which bound is violated, when and by how much
        assert v["kind"] == r.status and v["joint"] in arm.joint_names
        if "ratio" in v:
            assert v["ratio"] > 1.0 and np.isfinite(v["time"])
        if "by" in v:
            assert v["by"] > 0.0
        if "peak_velocity" in v:
            assert v["peak_velocity"] > v["limit"]
    elif r.status == "cannot_arrive":
        v = r.details["violation"]
        assert v["evidence"], "cannot_arrive needs evidence"
        kinds = {e["kind"] for e in v["evidence"]}
        assert kinds <= {"short_at_full_torque", "overshoots_decelerating_from_start", "never_stops",
                         "rest_position_jumps", "decelerating_joint_misses", "no_root_found"}
        for e in v["evidence"]:
            if e["kind"] == "rest_position_jumps":
                assert e["stops_short_by"] > 0 and e["overshoot"] > 0 and e["fraction_interval"] < 1e-9
    elif r.status == "search_budget_exhausted":
        # a sampled search (> 3 unknowns) or a rollout budget ran out without a root or an obstruction:
        # said so, with what was searched — never a silent number
        v = r.details["violation"]
        assert v["kind"] == "search_budget_exhausted" and "budget" in r.message and "not proven" in r.message
        assert v["search"]["rollouts"] >= 1 and np.isfinite(v["best_residual"])
    else:
        assert r.status == "resimulation_failed", r.status
        assert r.message


def _solve_or_refuse(arm, q0, qf, **kw):
    try:
        return solve_znw(arm, q0, qf, **kw)
    except ConfigurationError as exc:  # not holdable at q0/qf: refused up front, with the reason
        assert "hold" in str(exc)
        return None


@st.composite
def thesis_move(draw, arms=tuple(THESIS_ARMS)):
    spec = draw(st.sampled_from(arms))
    arm = _arm(spec)
    lo, hi = _box(arm)
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=2 * arm.n, max_size=2 * arm.n))
    q0 = lo + np.array(u[: arm.n]) * (hi - lo)
    qf = lo + np.array(u[arm.n:]) * (hi - lo)
    return spec, q0, qf


def _verified_or_explained(move) -> None:
    spec, q0, qf = move
    arm = _arm(spec)
    r = _solve_or_refuse(arm, q0, qf, trajectory=True, samples=120)
    if r is not None:
        _check_answer(arm, r)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(thesis_move())
# found by a fresh CI run: a holding-torque violation whose residual, after the polish on the verifier,
# is the independent check's 1.06e-9
@example(("two_link_small", np.array([1.125 * np.pi, -0.8125 * np.pi]), np.array([-1.25 * np.pi, 2.0 * np.pi])))
def test_thesis_arms_every_answer_verified_or_explained(move):
    _verified_or_explained(move)


@pytest.mark.slow
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(thesis_move())
def test_thesis_arms_every_answer_verified_or_explained_many(move):
    _verified_or_explained(move)


@pytest.mark.slow
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(thesis_move(arms=("ur5", "panda")))
def test_urdf_arms_every_answer_verified_or_explained(move):
    spec, q0, qf = move
    arm = _arm(spec)
    r = _solve_or_refuse(arm, q0, qf, trajectory=False)
    if r is not None:
        _check_answer(arm, r)


@settings(max_examples=25, deadline=None)
@given(st.floats(-6.0, 6.0), st.floats(-6.0, 6.0))
def test_one_link_horizontal_closed_form(q0, qf):
    arm = _arm("one_link_horizontal")
    r = solve_znw(arm, [q0], [qf], trajectory=False)
    if abs(qf - q0) <= 1e-9:  # within 10·margin of the target: already there
        assert r.status == "solved" and r.tf == 0.0 and r.terminal_error.position <= 1e-9
        return
    J = pin.crba(arm.model, arm.new_data(), np.array([q0]))[0, 0]
    assert r.status == "solved", r.message
    # the law comes to rest `margin` (1e-10) short of the target, by design (solve_znw(margin=))
    dq = abs(qf - q0) - 1e-10
    assert r.tf == pytest.approx(2.0 * np.sqrt(J * dq / arm.effort_limit[0]), rel=1e-9, abs=1e-12)
    assert r.terminal_error.position <= 1e-9
    assert r.switch_position[0] == pytest.approx(0.5 * (q0 + qf), abs=1e-9)


def _one_link_gravity_reference(arm, q0, qf):
    """Independent closed form / quadrature for one link with gravity (no integrator):
    energy gives ½J q̇² = s·τ(q − q0) − (V(q) − V(q0)) accelerating and ½J q̇² = s·τ(qf − q) + V(qf) − V(q)
    decelerating, so qsw = (q0 + qf)/2 + s·(V(qf) − V(q0))/(2τ) and t_f = ∫ dq/|q̇|.
    Returns (qsw, tf), or None when q̇² ≤ 0 inside (the law stalls)."""
    model, data = arm.model, arm.new_data()
    tau = arm.effort_limit[0]
    J = pin.crba(model, data, np.array([q0]))[0, 0]  # constant for one revolute link

    def V(q):
        return pin.computePotentialEnergy(model, data, np.array([q]))

    s = np.sign(qf - q0)
    qsw = 0.5 * (q0 + qf) + s * (V(qf) - V(q0)) / (2.0 * tau)
    if not (min(q0, qf) < qsw < max(q0, qf)):
        return None

    def v2(q):
        if s * (q - qsw) <= 0:
            return 2.0 * (s * tau * (q - q0) - (V(q) - V(q0))) / J
        return 2.0 * (s * tau * (qf - q) + V(qf) - V(q)) / J

    grid = np.linspace(q0, qf, 2001)[1:-1]
    if min(v2(q) for q in grid) <= 1e-9:
        return None
    # 1/|q̇| ~ 1/sqrt(distance u to the rest end): with u as variable and the algebraic weight u^(-1/2)
    # the integrand sqrt(u/q̇²) is smooth. Within 1e-6 L of the rest end q̇² = O(u) is a difference of
    # nearly equal energies, so u/q̇² (smooth, nonzero at u = 0) is extrapolated linearly from 1e-6 L and
    # 2e-6 L there (error O(1e-12) relative) instead of evaluated in roundoff.
    def leg(rest, other):
        L = abs(other - rest)
        d = np.sign(other - rest)
        delta = 1e-6 * L

        def g(u):
            return u / v2(rest + d * u)

        g1, g2 = g(delta), g(2.0 * delta)

        def w(u):
            return np.sqrt(g(u) if u >= delta else g1 + (g2 - g1) * (u - delta) / delta)
        return quad(w, 0.0, L, weight="alg", wvar=(-0.5, 0.0), epsabs=1e-12, epsrel=1e-10, limit=200)[0]

    t1 = leg(q0, qsw)
    t2 = leg(qf, qsw)
    return qsw, t1 + t2


@settings(max_examples=25, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0))
def test_one_link_vertical_matches_quadrature(q0, qf):
    arm = _arm("one_link_vertical")
    if abs(qf - q0) < 1e-3:
        return
    r = solve_znw(arm, [q0], [qf], trajectory=False, velocity_limits=False)
    ref = _one_link_gravity_reference(arm, q0, qf)
    if ref is None:
        assert r.status == "cannot_arrive", (r.status, r.message)
        return
    qsw, tf = ref
    assert r.status == "solved", r.message
    assert r.switch_position[0] == pytest.approx(qsw, abs=1e-8)
    assert r.tf == pytest.approx(tf, rel=1e-7)


def test_cruising_joint_has_zero_acceleration_in_samples():
    arm = _arm("two_link_ibm7535")
    r = solve_znw(arm, [0.76, 0.2618], velocity_limits=[1.0, 1.0])
    assert r.status == "solved", r.message
    tr = r.trajectory
    for i, c in enumerate(r.cruise):
        assert c is not None
        inside = (tr.t > c[0] + 1e-9) & (tr.t < c[1] - 1e-9)
        assert inside.any()
        assert np.all(tr.a[inside, i] == 0.0)
        assert np.allclose(np.abs(tr.v[inside, i]), 1.0, atol=1e-9)


def test_an_unconfirmed_root_is_not_reported_as_a_bound_violation():
    # found by hypothesis: the engine's root on this move is ill-conditioned (link 2 whirls past the
    # top) and the accurate integrator ends 3 rad away; a "holding torque exceeded at these switching
    # positions" claim would be unverified, so it must come back as a failed re-simulation
    arm = _arm("two_link_small")
    r = solve_znw(arm, [1.5 * np.pi, -2 * np.pi], [-2 * np.pi, 0.75 * np.pi], samples=120)
    _check_answer(arm, r)
    assert r.status == "resimulation_failed" and "not confirmed" in r.message
