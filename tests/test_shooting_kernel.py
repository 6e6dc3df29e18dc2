"""The compiled per-step kernel of the unlifted direct NLP (ocp.core.lifted.shooting_kernel) gives that NLP.

Same variables, constraints and bounds as CasADi's VM NLP, with the Jacobian and Hessian from compiled
C: the solve must take the same iterations to the same optimum, and the kernel's derivatives must be
those of the RK4 step.
"""

from __future__ import annotations

import shutil

import casadi as ca
import numpy as np
import pytest

import ocp.compiled_nlp  # noqa: F401 - registers the compiler
from ocp.core import direct
from ocp.core.lifted import shooting_kernel
from ocp.core.rk4 import make_rk4_step
from ocp.emtc import build_problem
from znw_pin import load_arm


@pytest.fixture(scope="module")
def problem():
    return build_problem(load_arm("two_link_ibm7535"), [0.975, 0.0])


needs_cc = pytest.mark.skipif(not any(shutil.which(c) for c in ("cc", "gcc", "clang")), reason="no C compiler")


@needs_cc
def test_kernel_derivatives_are_those_of_the_rk4_step(problem) -> None:
    k = shooting_kernel(problem)
    assert k is not None and k.backend == "c" and k.layout == "shooting" and k.nz == 5 * problem.n + 1
    n = problem.n
    rng = np.random.default_rng(3)
    z = rng.uniform(-1, 1, k.nz)
    z[3 * n] = 0.01  # h
    mu = rng.uniform(-1, 1, 2 * n)
    zs = ca.SX.sym("z", k.nz)
    g = zs[3 * n + 1:] - make_rk4_step(problem)(zs[: 2 * n], zs[2 * n: 3 * n], zs[2 * n: 3 * n], zs[3 * n])
    jac = ca.Function("j", [zs], [ca.jacobian(g, zs)])
    mus = ca.SX.sym("mu", 2 * n)
    hes = ca.Function("h", [zs, mus], [ca.hessian(ca.dot(mus, g), zs)[0]])
    np.testing.assert_allclose(np.asarray(k.G(z)).ravel(), np.asarray(ca.Function("g", [zs], [g])(z)).ravel(), atol=1e-13)
    np.testing.assert_allclose(np.asarray(ca.densify(k.JG(z))), np.asarray(ca.densify(jac(z))), atol=1e-12)
    np.testing.assert_allclose(np.asarray(ca.densify(k.HG(z, mu))), np.asarray(ca.densify(hes(z, mu))), atol=1e-10)


@needs_cc
def test_compiled_and_vm_nlps_take_the_same_steps(problem, monkeypatch: pytest.MonkeyPatch) -> None:
    fast = direct.solve_direct(problem, 60)
    monkeypatch.setattr(direct, "_shooting_nlp", lambda *_a, **_k: None)  # CasADi's VM NLP
    vm = direct.solve_direct(problem, 60)
    assert fast.found and vm.found
    assert fast.iterations == vm.iterations
    assert fast.tf == pytest.approx(vm.tf, rel=1e-10)
    np.testing.assert_allclose(fast.tau, vm.tau, atol=1e-6 * float(np.max(problem.u_max)))


def test_large_steps_keep_the_vm() -> None:
    arm = load_arm("ur5")
    prob = build_problem(arm, np.full(arm.n, 0.1))
    assert shooting_kernel(prob) is None  # UR5-6: about 530 000 instructions > SHOOTING_MAX_INSTRUCTIONS


@needs_cc
@pytest.mark.parametrize("reuse_ids", [False, True])
def test_kernels_follow_their_problem_when_problems_come_and_go(reuse_ids: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Problems built and dropped one after another (the report's mesh tasks): every kernel must be
    that of its own dynamics, even when a dropped function's id is reused by a new one (forced with
    ``reuse_ids``: every object gets the same id in the kernel memo)."""
    import ocp.core.lifted as lifted
    from ocp.core.lifted import _key

    def shooting_entries() -> set:
        return {k for k, v in lifted._MEMO.items() if v[1] is not None and v[1].layout == "shooting"}

    before = shooting_entries()
    if reuse_ids:
        monkeypatch.setattr(lifted, "id", lambda _obj: 7, raising=False)
    specs = [("two_link_ibm7535", [0.5, 0.1]), ("rp_set1", [0.2, 0.3]), ("one_link_vertical", [1.0])]
    for k in range(12):
        name, q0 = specs[k % 3]
        prob = build_problem(load_arm(name), q0)
        kern = shooting_kernel(prob)
        assert kern is not None and kern.key == _key(prob, "shooting"), (k, name)
        del prob, kern
    import gc  # noqa: PLC0415

    gc.collect()
    # the memo holds its functions weakly: no entry outlives its dynamics function; the problems of one arm
    # share that function (znw_pin.casadi_dynamics memoises it on the model), so the 12 problems of the 3
    # arms add at most 3 entries
    assert not any(v[1] is not None and v[1].layout == "shooting" and v[0][0]() is None for v in lifted._MEMO.values())
    assert len(shooting_entries() - before) <= 3


@needs_cc
def test_a_kernel_of_other_dynamics_is_refused(problem, monkeypatch: pytest.MonkeyPatch) -> None:
    """The solution of a compiled NLP is re-evaluated with the problem's own RK4 step: a kernel built
    for other dynamics (here the RP arm's) gives found = False with the defect, never its t_f."""
    import ocp.core.lifted as lifted

    other = shooting_kernel(build_problem(load_arm("rp_set1"), [0.2, 0.3]))
    monkeypatch.setattr(lifted, "shooting_kernel", lambda _p: other)
    sol = direct.solve_direct(problem, 40)
    assert sol.found is False and sol.status.startswith("refused: continuity defect")
