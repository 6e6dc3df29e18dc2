"""Minimum-principle check (costates by backward integration) and the thesis-seeded extremals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ocp.emtc import solve_emtc
from ocp.pontryagin import check_pontryagin
from ocp.seeded import seeded_extremal
from znw_pin import load_arm
from znw_pin.cases import get_case


def test_point_dense_output_is_scipys_to_the_bit() -> None:
    """The costates' one-time reader of a DOP853 dense output gives SciPy's values to the bit, inside
    the segments, at their ends and just outside the motion; other dense outputs are used as they are."""
    from scipy.integrate import solve_ivp

    from ocp.core.resimulation import point_dense

    def f(_t, y):
        return np.array([y[1], -np.sin(y[0]) - 0.3 * y[1] + 0.5])

    sol = solve_ivp(f, (0.2, 3.0), [1.0, 0.0], method="DOP853", rtol=1e-9, dense_output=True).sol
    at = point_dense(sol)
    ts = np.concatenate([sol.ts, np.linspace(0.2 - 1e-3, 3.0 + 1e-3, 301)])
    for t in ts:
        assert at(float(t)).tobytes() == sol(float(t)).tobytes()
    other = solve_ivp(f, (0.0, 1.0), [1.0, 0.0], method="RK45", dense_output=True).sol
    assert point_dense(other) is other
    # more components than POINT_DENSE_FLOATS (a 7-joint arm's costate matrix: 196): the NumPy reader
    rng = np.random.default_rng(0)
    big_a = rng.normal(size=(40, 40)) / 40

    def g(_t, y):
        return big_a @ y

    big = solve_ivp(g, (0.0, 2.0), rng.normal(size=40), method="DOP853", rtol=1e-9, dense_output=True).sol
    at_big = point_dense(big)
    for t in np.concatenate([big.ts, np.linspace(-1e-3, 2.001, 101)]):
        assert at_big(float(t)).tobytes() == big(float(t)).tobytes()


def test_double_integrator_costates_are_analytic() -> None:
    # J = 10 kg m^2, u = 10 N m, 1 -> 0 rad: tau = -u on [0, 1), +u on [1, 2] s.
    # H = 1 + lq v + lv tau / J = 0 and S = lv / J = 0 at t_sw = 1 give lv(0) = J/u = 1, lq = 1.
    arm = load_arm("one_link_horizontal")
    r = solve_emtc(arm, [1.0], starts=1)
    chk = r.pmp
    assert chk is not None and chk.passed is True and r.pmp_ok is True
    assert chk.max_abs_hamiltonian < 1e-9
    np.testing.assert_allclose(chk.costates[0], [1.0, 1.0], atol=1e-8)
    np.testing.assert_allclose(chk.costates[:, 0], 1.0, atol=1e-8)  # lambda_q constant
    lv_exact = 1.0 - chk.t  # lambda_v(t) = lv(0) - lq t
    np.testing.assert_allclose(chk.costates[:, 1], lv_exact, atol=1e-8)
    # minimizing H: tau = -u sign(S)
    sat = np.abs(chk.switching_functions[:, 0]) > 1e-6
    assert np.all(np.sign(chk.tau[sat, 0]) == -np.sign(chk.switching_functions[sat, 0]))


def test_extra_switch_is_not_an_extremal() -> None:
    # a "-+-" control on the double integrator: S is linear in t and cannot vanish twice
    arm = load_arm("one_link_horizontal")
    ref = solve_emtc(arm, [1.0], starts=1).refined
    assert ref is not None
    fake = dataclasses.replace(
        ref,
        phase_durations=np.array([0.5, 1.0, 0.5]),
        phase_kinds=["-", "+", "-"],
        _phase_controls=[[np.array([-10.0, -10.0])], [np.array([10.0, 10.0])], [np.array([-10.0, -10.0])]],
    )
    chk = check_pontryagin(arm.model, fake, np.array([1.0]), arm.effort_limit)
    assert chk.passed is False
    assert chk.switch_residual > 0.1


def test_two_link_optimum_passes_and_thesis_extremal_is_a_local_one() -> None:
    c = get_case("two_link_case1")
    arm = load_arm(c.arm)
    best = solve_emtc(arm, c.q0, c.qf, starts=2)
    assert best.pmp_ok is True and best.pmp is not None and best.pmp.rank == 4
    seeded = seeded_extremal(arm, c.q0, c.qf, c.emtc["switch_times"], c.emtc["tf"])
    assert seeded.found and seeded.pmp is not None and seeded.pmp.passed is True
    # the thesis' MUSN extremal: printed switches to 1e-4 s and printed t_f 1.0834 to print precision
    assert seeded.max_switch_shift < 1e-4
    assert seeded.tf == pytest.approx(1.0834, abs=5e-5)
    assert seeded.patterns == ["-+", "+-+"]
    # ... but not the global optimum: our best is another extremal, 1.1 ms faster
    assert best.tf < seeded.tf - 1e-3
    assert best.patterns != seeded.patterns
    assert max(seeded.terminal_error.position, seeded.terminal_error.velocity) < 1e-7


def test_rp_singular_arc_beats_the_printed_bang_bang_structure() -> None:
    c = get_case("rp_case2")
    arm = load_arm(c.arm)
    best = solve_emtc(arm, c.q0, c.qf, starts=2)
    assert best.patterns[0] == "-s-+"
    assert best.pmp_ok is True and best.pmp.singular_residual < 1e-6
    seeded = seeded_extremal(arm, c.q0, c.qf, c.emtc["switch_times"], c.emtc["tf"])
    assert seeded.found and seeded.patterns == ["+-+", "-+"]
    # the printed bang-bang structure refines to a feasible motion that violates the minimum principle
    assert seeded.pmp is not None and seeded.pmp.passed is False and seeded.pmp.sign_violation > 0.01
    assert best.tf < seeded.tf < best.tf + 5e-4
    # the printed control (t_f = 0.768 s) does not reach rest at the target
    assert seeded.printed_terminal_error["velocity"] > 5e-3
    assert c.emtc["tf"] < best.tf


def test_seeded_extremal_rejects_bad_seeds() -> None:
    from ocp.exceptions import OcpError

    arm = load_arm("two_link_ibm7535")
    with pytest.raises(OcpError, match="switch_times: expected one list per joint"):
        seeded_extremal(arm, [0.975, 0.0], None, [[0.5]], 1.08)
    with pytest.raises(OcpError, match=r"switch_times\[1\].*\(0, tf"):
        seeded_extremal(arm, [0.975, 0.0], None, [[0.5], [1.2]], 1.08)
    with pytest.raises(OcpError, match="tf: must be a positive final time"):
        seeded_extremal(arm, [0.975, 0.0], None, [[0.5], [0.6]], -1.0)
    with pytest.raises(OcpError, match="first_signs"):
        seeded_extremal(arm, [0.975, 0.0], None, [[0.5], [0.6]], 1.08, first_signs=["+", "x"])
