"""Compiled, structure-exploiting RK4 NLPs: one small per-step kernel, compiled once per system.

Every NLP of the pipeline (the direct multiple shooting of :mod:`ocp.core.direct` and the
switching-time NLP of :mod:`ocp.core.phase_shooting`) is a chain of RK4 steps.  Here each step
is *lifted*: its start state ``x = (q, v)``, its four stage accelerations ``a_1..a_4`` and its end
state ``x+`` are decision variables, tied by one small residual ``G(z) = 0`` (6n equations) of
``z = [x, ua, ub, h, a_1..a_4, x+]`` (10n + 1 entries):

* stage ``s`` at ``(q_s, v_s)`` (the classical RK4 stage points, polynomial in ``h``, ``v``,
  ``a``): ``rnea(q_s, v_s, a_s) - u_s`` when the problem has inverse dynamics, else
  ``a_s - f(q_s, v_s, u_s)``; ``u_1 = ua``, ``u_2 = u_3 = (ua + ub)/2``, ``u_4 = ub``;
* continuity: ``x+ - (x + h/6 (k_1 + 2k_2 + 2k_3 + k_4))``, ``k_s = (v_s, a_s)``.

That is exactly the RK4 step of :func:`ocp.core.rk4.make_rk4_step` (same discrete problem, same
optimum), but with small dense derivatives per step instead of derivatives of a whole horizon.
``G``, its Jacobian and the Hessian of ``mu^T G`` (:class:`StepKernel`) are generated as C,
compiled with the system compiler (-O1) and cached on disk (:func:`znw_pin.compiled.cache_dir`,
key: a hash of the serialized dynamics), then used through ``casadi.external`` and ``map``;
without a compiler (or with ``ZNW_PIN_NO_COMPILE=1``) the same functions run in CasADi's SX VM.
Every step's ``z`` is an affine function ``P w + b`` of the NLP variables ``w``, so
:func:`lifted_nlp` assembles IPOPT's constraint Jacobian as ``blockdiag(J_k) P`` and its
Lagrangian Hessian as ``P^T blockdiag(H_k) P`` (custom ``jac_g`` / ``hess_lag`` of ``nlpsol``).

The same machinery serves the *unlifted* multiple-shooting NLP of :func:`ocp.core.direct.solve_direct`
(:func:`shooting_kernel`): there ``z = [x, u, h, x+]`` (5n + 1 entries) and ``G(z) = x+ - F(x, u, h)``
(2n equations) with ``F`` the RK4 step of :func:`ocp.core.rk4.make_rk4_step`, so the NLP (variables,
constraints, bounds, their order) is the VM one's and only its derivatives are evaluated in compiled
code; it is built only where the step's Hessian is small (:data:`SHOOTING_MAX_INSTRUCTIONS`: the thesis
arms), as the nested RK4 stages make it grow fast with the arm (UR5-6: 530 000 instructions).

Units: as the problem (s, rad or m, rad/s or m/s, N*m or N).
"""

from __future__ import annotations

import hashlib
import logging
import os
import threading
import time
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .problem import FloatArray, TimeOptimalProblem

__all__ = ["register_compiler", "StepKernel", "StepMap", "step_kernel", "shooting_kernel", "LiftedNlp", "lifted_nlp",
           "stage_guess", "kernel_stats", "compiled_enabled", "SHOOTING_MAX_INSTRUCTIONS"]

logger = logging.getLogger(__name__)

#: Bump when the generated kernel changes (part of the cache key).
KERNEL_VERSION = "ocp-step-1"
#: Largest Hessian (SX instructions) of the unlifted RK4 step compiled by :func:`shooting_kernel`
#: (measured: 2R 4 976, RP 1 572, UR5-3 90 585, UR5-6 529 680); above it the direct solve keeps
#: CasADi's VM. Measured on UR5-3 with the limit raised: a direct solve at N = 100 takes 0.39 s
#: instead of 3.99 s (same 60 iterations, same t_f), but its one-time compile takes 51 s, and every
#: other locked configuration or gravity is another kernel; the thesis arms compile in 0.2-0.6 s.
SHOOTING_MAX_INSTRUCTIONS = 20_000

_LOCK = threading.Lock()
#: Per ``(id(dynamics), id(inverse dynamics), compile, layout)``: ``(weak references to the dynamics
#: and inverse dynamics, kernel)``; an entry is dropped when its functions are collected (before a
#: later function can take their ids), and a hit is checked for identity.
_MEMO: dict[Any, tuple[Any, "StepKernel | None"]] = {}
_STATS: dict[str, dict[str, Any]] = {}
#: ``(cache_dir() -> Path, compile_library(funcs, lib) -> bool)``, registered by
#: :mod:`ocp.compiled_nlp` (the core imports nothing above NumPy/SciPy/CasADi); None: SX VM only.
_COMPILER: tuple[Any, Any] | None = None


def register_compiler(cache_dir: Any, compile_library: Any) -> None:
    """Register the on-disk cache and the C compiler used for the kernels."""
    global _COMPILER
    _COMPILER = (cache_dir, compile_library)


def compiled_enabled() -> bool:
    """Whether the direct solves use the lifted NLP by default: only with ``OCP_COMPILED_NLP=1``.

    Measured (see ``benchmarks/emtc_speed.py`` and the issue report): on the 2R thesis arm the
    lifted direct solve takes 0.16 s vs 0.28 s (same t_f to 2e-14, 32 vs 33 iterations); on the
    UR5-6 torque-only move from the straight-line guess it did not converge in 3000 iterations
    (145 ms/iteration, the unlifted NLP converges), so it is opt-in (``{"lifted": True}`` in the
    direct IPOPT options, or the environment variable) until that is understood. With the scaled
    variables of :func:`ocp.core.direct.solve_direct` (controls / u_max, stage accelerations /
    acceleration scale) it converges there (553 iterations, 35.7 s, t_f 0.209547 s) but to a worse
    local optimum than the unlifted NLP (35 iterations, 17.8 s, t_f 0.208683 s; both on a loaded
    2-core machine); the velocity-limited path (:mod:`ocp.velocity_emtc`) always uses it.
    """
    return os.environ.get("OCP_COMPILED_NLP", "") not in ("", "0")


@dataclass
class StepKernel:
    """The per-step functions of one system (see the module docstring).

    Attributes:
        n: Number of coordinates.
        nz: Entries of ``z`` (``10 n + 1``; shooting layout: ``5 n + 1``).
        G, JG, HG: ``r = G(z)`` (6n; shooting: 2n), ``J = JG(z)`` (sparse rows x nz), ``H = HG(z, mu)``
            (sparse symmetric nz x nz, the Hessian of ``mu^T G``).
        stages: ``A = stages(x, ua, ub, h)``: the RK4 stage accelerations (n x 4) from the explicit
            dynamics (initial guesses; None in the shooting layout).
        backend: ``"c"`` or ``"vm"``.
        compile_time_s: Code generation + compilation time spent in this process (0 if cached), s.
        library: Path of the shared library (None for the VM).
    """

    n: int
    nz: int
    G: ca.Function
    JG: ca.Function
    HG: ca.Function
    stages: ca.Function
    backend: str
    compile_time_s: float = 0.0
    library: str | None = None
    key: str = ""
    residual: str = "rnea"
    #: ``"lifted"`` (``z = [x, ua, ub, h, a_1..a_4, x+]``) or ``"shooting"`` (``z = [x, u, h, x+]``,
    #: :func:`shooting_kernel`; ``iua == iub`` is its one control); the offsets below follow it.
    layout: str = "lifted"

    # offsets in z
    @property
    def ix(self) -> int:
        return 0

    @property
    def iua(self) -> int:
        return 2 * self.n

    @property
    def iub(self) -> int:
        return 3 * self.n if self.layout == "lifted" else 2 * self.n

    @property
    def ih(self) -> int:
        return 4 * self.n if self.layout == "lifted" else 3 * self.n

    @property
    def ia(self) -> int:
        if self.layout != "lifted":
            raise AttributeError("the shooting layout has no stage accelerations")
        return 4 * self.n + 1

    @property
    def ixn(self) -> int:
        return 8 * self.n + 1 if self.layout == "lifted" else 3 * self.n + 1


def _stage_points(n: int, x: Any, h: Any, A: Any) -> tuple[list[Any], list[Any]]:
    q, v = x[:n], x[n:]
    a1, a2, a3 = A[:, 0], A[:, 1], A[:, 2]
    v2 = v + h / 2 * a1
    v3 = v + h / 2 * a2
    qs = [q, q + h / 2 * v, q + h / 2 * v2, q + h * v3]
    vs = [v, v2, v3, v + h * a3]
    return qs, vs


def _build(problem: TimeOptimalProblem) -> tuple[list[ca.Function], str]:
    n = problem.n
    S = ca.SX
    z = S.sym("z", 10 * n + 1)
    x, ua, ub, h = z[: 2 * n], z[2 * n : 3 * n], z[3 * n : 4 * n], z[4 * n]
    A = ca.reshape(z[4 * n + 1 : 8 * n + 1], n, 4)
    xn = z[8 * n + 1 :]
    um = 0.5 * (ua + ub)
    us = [ua, um, um, ub]
    qs, vs = _stage_points(n, x, h, A)
    res = []
    kind = "rnea" if problem.inverse_dynamics is not None else "aba"
    for s in range(4):
        if kind == "rnea":
            res.append(problem.inverse_dynamics.call([qs[s], vs[s], A[:, s]])[0] - us[s])
        else:
            res.append(A[:, s] - problem.dynamics.call([qs[s], vs[s], us[s]])[0])
    q, v = x[:n], x[n:]
    res.append(xn[:n] - (q + h / 6 * (vs[0] + 2 * vs[1] + 2 * vs[2] + vs[3])))
    res.append(xn[n:] - (v + h / 6 * (A[:, 0] + 2 * A[:, 1] + 2 * A[:, 2] + A[:, 3])))
    g = ca.vertcat(*res)
    mu = S.sym("mu", 6 * n)
    jac = ca.jacobian(g, z)
    hess = ca.hessian(ca.dot(mu, g), z)[0]
    G = ca.Function("ocp_step_G", [z], [g])
    JG = ca.Function("ocp_step_JG", [z], [jac])
    HG = ca.Function("ocp_step_HG", [z, mu], [hess])
    # explicit stages for initial guesses
    xs, uas, ubs, hs = S.sym("x", 2 * n), S.sym("ua", n), S.sym("ub", n), S.sym("h")
    ums = 0.5 * (uas + ubs)
    f = problem.dynamics
    k_a = []
    qq, vv = xs[:n], xs[n:]
    a1 = f.call([qq, vv, uas])[0]
    a2 = f.call([qq + hs / 2 * vv, vv + hs / 2 * a1, ums])[0]
    a3 = f.call([qq + hs / 2 * (vv + hs / 2 * a1), vv + hs / 2 * a2, ums])[0]
    a4 = f.call([qq + hs * (vv + hs / 2 * a2), vv + hs * a3, ubs])[0]
    k_a = ca.horzcat(a1, a2, a3, a4)
    stages = ca.Function("ocp_step_stages", [xs, uas, ubs, hs], [k_a])
    return [G, JG, HG, stages], kind


def _build_shooting(problem: TimeOptimalProblem) -> tuple[list[ca.Function], str] | None:
    """``G(z) = x+ - F(x, u, h)`` of the unlifted RK4 step, its Jacobian and Hessian (SX); None when
    the dynamics cannot be evaluated on SX symbols or the Hessian exceeds :data:`SHOOTING_MAX_INSTRUCTIONS`."""
    from .rk4 import make_rk4_step

    n = problem.n
    z = ca.SX.sym("z", 5 * n + 1)
    x, u, h, xn = z[: 2 * n], z[2 * n : 3 * n], z[3 * n], z[3 * n + 1 :]
    try:
        g = xn - make_rk4_step(problem)(x, u, u, h)
    except Exception:  # noqa: BLE001 - an MX-only step: the VM NLP
        return None
    mu = ca.SX.sym("mu", 2 * n)
    HG = ca.Function("ocp_shoot_HG", [z, mu], [ca.hessian(ca.dot(mu, g), z)[0]])
    if HG.n_instructions() > SHOOTING_MAX_INSTRUCTIONS:
        return None
    return [ca.Function("ocp_shoot_G", [z], [g]), ca.Function("ocp_shoot_JG", [z], [ca.jacobian(g, z)]), HG], "shooting"


def _jac_wrapper(JG: ca.Function, n: int) -> ca.Function:
    """``jac_G(z, r) = JG(z)`` in the signature CasADi expects of a custom Jacobian."""
    z = ca.MX.sym("z", 10 * n + 1)
    r = ca.MX.sym("r", 6 * n)
    return ca.Function("jac_ocp_step_G", [z, r], [JG(z)], ["i0", "out_o0"], ["jac_o0_i0"])


def _key(problem: TimeOptimalProblem, kind: str) -> str:
    hsh = hashlib.sha256()
    hsh.update(f"{KERNEL_VERSION}|{ca.__version__}|{kind}|{problem.n}".encode())
    hsh.update(problem.dynamics.serialize().encode())
    if problem.inverse_dynamics is not None:
        hsh.update(problem.inverse_dynamics.serialize().encode())
    return hsh.hexdigest()[:24]


def step_kernel(problem: TimeOptimalProblem, compile: bool | None = None) -> StepKernel:
    """The lifted :class:`StepKernel` of ``problem``'s dynamics, compiled and cached (memoised per process).

    ``compile``: True/None: C when a compiler is found (None: unless ``ZNW_PIN_NO_COMPILE``);
    False: the SX VM.
    """
    kernel = _kernel(problem, compile, "lifted")
    assert kernel is not None
    return kernel


def shooting_kernel(problem: TimeOptimalProblem) -> StepKernel | None:
    """The compiled kernel of the unlifted RK4 step (``layout == "shooting"``, see the module
    docstring), cached on disk; None without a compiler (or with ``ZNW_PIN_NO_COMPILE``), or where
    the step is too large (:data:`SHOOTING_MAX_INSTRUCTIONS`): the caller then keeps the VM NLP."""
    if os.environ.get("ZNW_PIN_NO_COMPILE") or _COMPILER is None:
        return None
    kernel = _kernel(problem, True, "shooting")
    return kernel if kernel is not None and kernel.backend == "c" else None


def _kernel(problem: TimeOptimalProblem, compile: bool | None, layout: str) -> StepKernel | None:
    if compile is None and os.environ.get("ZNW_PIN_NO_COMPILE"):
        compile = False
    memo_id = (id(problem.dynamics), id(problem.inverse_dynamics), compile, layout)
    hit = _MEMO.get(memo_id)
    if hit is not None and all((ref() if ref is not None else None) is f
                               for ref, f in zip(hit[0], (problem.dynamics, problem.inverse_dynamics))):
        return hit[1]
    kind = ("rnea" if problem.inverse_dynamics is not None else "aba") if layout == "lifted" else "shooting"
    key = _key(problem, kind)
    with _LOCK:
        for k, (_refs, v) in list(_MEMO.items()):
            if v is not None and v.key == key and k[2:] == (compile, layout):
                _remember(memo_id, problem, v)
                return v
        t0 = time.perf_counter()
        built = _build(problem) if layout == "lifted" else _build_shooting(problem)
        if built is None:
            _remember(memo_id, problem, None)
            return None
        funcs, kind = built
        nz = (10 if layout == "lifted" else 5) * problem.n + 1
        stages = funcs[3] if layout == "lifted" else None
        kernel: StepKernel | None = None
        compile_time = 0.0
        if compile is not False:
            if _COMPILER is None:
                compile = False
        if compile is not False and _COMPILER is not None:
            cache_dir, compile_library = _COMPILER
            prefix = "ocp_step" if layout == "lifted" else "ocp_shoot"
            lib = Path(cache_dir()) / f"{prefix}_{key}.so"
            ok = lib.exists()
            if not ok:
                tc = time.perf_counter()
                ok = compile_library(funcs[1:3], lib)
                compile_time = time.perf_counter() - tc
                logger.info("compiled the %s step kernel (n=%d, %s) in %.1f s", layout, problem.n, kind, compile_time)
            if ok:
                JG = ca.external(funcs[1].name(), str(lib))
                HG = ca.external(funcs[2].name(), str(lib))
                G = funcs[0]  # the SX residual stays differentiable (CasADi's own nlp_grad); cheap in the VM
                kernel = StepKernel(problem.n, nz, G, JG, HG, stages, "c", compile_time, str(lib), key, kind, layout)
        if kernel is None:
            kernel = StepKernel(problem.n, nz, funcs[0], funcs[1], funcs[2], stages, "vm", 0.0, None, key, kind, layout)
        _STATS[key] = {"n": problem.n, "backend": kernel.backend, "residual": kind, "layout": layout,
                       "compile_time_s": compile_time, "build_time_s": time.perf_counter() - t0 - compile_time,
                       "library": kernel.library}
        _remember(memo_id, problem, kernel)
        return kernel


def _remember(memo_id: Any, problem: TimeOptimalProblem, kernel: StepKernel | None) -> None:
    """Memoise ``kernel`` for ``problem``'s functions, the entry dropped when one of them is collected."""
    funcs = (problem.dynamics, problem.inverse_dynamics)
    _MEMO[memo_id] = (tuple(weakref.ref(f) if f is not None else None for f in funcs), kernel)
    for f in funcs:
        if f is not None:
            weakref.finalize(f, _MEMO.pop, memo_id, None)


def kernel_stats() -> dict[str, dict[str, Any]]:
    """One-time costs of the kernels built in this process (per key: backend, compile time, ...)."""
    return {k: dict(v) for k, v in _STATS.items()}


def _to_dm(m: sp.spmatrix) -> ca.DM:
    m = sp.csc_matrix(m)
    m.sort_indices()
    spars = ca.Sparsity(m.shape[0], m.shape[1], m.indptr.astype(np.int64).tolist(), m.indices.astype(np.int64).tolist())
    return ca.DM(spars, m.data.astype(float))


@dataclass
class LiftedNlp:
    """An NLP of lifted RK4 steps, ready for :func:`ocp.core.ipopt.solve_nlp`.

    Attributes:
        nlp: ``{"x": w, "f": c^T w, "g": [G(z_k) for all k; A_lin w]}``.
        options: ``nlpsol`` options with the structured ``jac_g`` and ``hess_lag``.
        n_dyn: Number of step-residual rows (``6 n K``).
        P, b: ``z = P w + b`` (all steps, ``nz`` rows per step).
    """

    nlp: dict[str, Any]
    options: dict[str, Any]
    n_dyn: int
    P: sp.csr_matrix
    b: FloatArray


def lifted_nlp(kernel: StepKernel, P: sp.spmatrix, b: FloatArray, c: FloatArray,
               A_lin: sp.spmatrix | None = None, r_diag: FloatArray | None = None) -> LiftedNlp:
    """Assemble the lifted NLP of ``K = P.shape[0] / nz`` steps with ``z = P w + b``.

    Objective ``c^T w`` (linear), plus ``0.5 sum_i r_i w_i^2`` when ``r_diag`` is given (a diagonal
    regularization, e.g. of the controls); constraints ``G(z_k) = 0`` for every step (rows
    ``6n k ..``), then ``A_lin w`` (bounds given by the caller).
    """
    nz, n6 = kernel.nz, kernel.G.size1_out(0)  # residual rows per step (6n lifted, 2n shooting)
    P = sp.csr_matrix(P)
    nw = P.shape[1]
    K = P.shape[0] // nz
    Pdm = _to_dm(P)
    bdm = ca.DM(np.asarray(b, dtype=float))
    w = ca.MX.sym("w", nw)
    p = ca.MX.sym("p", 0)
    Z = ca.reshape(ca.mtimes(Pdm, w) + bdm, nz, K)
    Gm = kernel.G.map(K, "serial")
    JGm = kernel.JG.map(K, "serial")
    HGm = kernel.HG.map(K, "serial")
    g_dyn = ca.vec(Gm(Z))
    lin = _to_dm(A_lin) if A_lin is not None and A_lin.shape[0] > 0 else None
    g = ca.vertcat(g_dyn, ca.mtimes(lin, w)) if lin is not None else g_dyn
    f = ca.dot(ca.DM(np.asarray(c, float)), w)
    rd = None
    if r_diag is not None and np.any(np.asarray(r_diag) != 0):
        rd = ca.DM(np.asarray(r_diag, float))
        f = f + 0.5 * ca.dot(rd, w * w)
    # Jacobian: blockdiag(J_k) P
    spJ = kernel.JG.sparsity_out(0)
    diag_J = ca.Sparsity.diagcat([spJ] * K) if hasattr(ca.Sparsity, "diagcat") else ca.diagcat(*[spJ] * K)
    Jall = JGm(Z)
    Jblk = ca.sparsity_cast(Jall, diag_J)
    Jdyn = ca.mtimes(Jblk, Pdm)
    J = ca.vertcat(Jdyn, lin) if lin is not None else Jdyn
    jac_g = ca.Function("nlp_jac_g", [w, p], [g, J], ["x", "p"], ["g", "jac_g_x"])
    # Hessian: P^T blockdiag(H_k) P (f is linear)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", g.shape[0])
    mu = ca.reshape(lam_g[: n6 * K], n6, K)
    spH = kernel.HG.sparsity_out(0)
    diag_H = ca.Sparsity.diagcat([spH] * K) if hasattr(ca.Sparsity, "diagcat") else ca.diagcat(*[spH] * K)
    Hblk = ca.sparsity_cast(HGm(Z, mu), diag_H)
    Pt = _to_dm(P.T)
    Hw = ca.mtimes(Pt, ca.mtimes(Hblk, Pdm))
    if rd is not None:
        Hw = Hw + lam_f * ca.diag(rd)
    Hw = ca.triu(Hw)
    hess = ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [Hw], ["x", "p", "lam_f", "lam_g"],
                       ["triu_hess_gamma_x_x"])
    opts = {"jac_g": jac_g, "hess_lag": hess, "calc_lam_p": False, "calc_lam_x": False}
    return LiftedNlp({"x": w, "f": f, "g": g}, opts, n6 * K, P, np.asarray(b, float))


def stage_guess(kernel: StepKernel, X: FloatArray, UA: FloatArray, UB: FloatArray, H: FloatArray) -> FloatArray:
    """Stage accelerations (4n x K, column = vec of n x 4) of K steps from (2n x K, n x K, n x K, K)."""
    K = X.shape[1]
    out = np.asarray(kernel.stages.map(K)(X, UA, UB, np.asarray(H).reshape(1, -1)), dtype=float)
    n = kernel.n
    # map output: n x (4K), blocks of 4 columns per step
    return out.reshape(n, 4, K, order="F").reshape(4 * n, K, order="F")


class StepMap:
    """Builder of ``z = P w + b``: per step and per entry of ``z``, a variable index or a constant."""

    def __init__(self, kernel: StepKernel, n_steps: int, nw: int):
        self.nz = kernel.nz
        self.K = n_steps
        self.nw = nw
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []
        self.b = np.zeros(self.nz * n_steps)

    def var(self, offset: int, steps: np.ndarray, cols: np.ndarray, coef: float | np.ndarray = 1.0) -> None:
        """Entries ``offset + i`` of the steps ``steps`` (K'), += coef * w[cols] (cols: K' x m)."""
        steps = np.asarray(steps, dtype=np.int64).reshape(-1)
        cols = np.asarray(cols, dtype=np.int64).reshape(steps.size, -1)
        m = cols.shape[1]
        rows = steps[:, None] * self.nz + offset + np.arange(m)[None, :]
        self.rows.append(rows.ravel())
        self.cols.append(cols.ravel())
        self.vals.append(np.broadcast_to(np.asarray(coef, float), cols.shape).ravel().copy())

    def const(self, offset: int, steps: np.ndarray, values: np.ndarray) -> None:
        steps = np.asarray(steps, dtype=np.int64).reshape(-1)
        values = np.asarray(values, float).reshape(steps.size, -1)
        m = values.shape[1]
        rows = steps[:, None] * self.nz + offset + np.arange(m)[None, :]
        self.b[rows.ravel()] += values.ravel()

    def matrix(self) -> sp.csr_matrix:
        if not self.rows:
            return sp.csr_matrix((self.nz * self.K, self.nw))
        r = np.concatenate(self.rows)
        c = np.concatenate(self.cols)
        v = np.concatenate(self.vals)
        return sp.csr_matrix((v, (r, c)), shape=(self.nz * self.K, self.nw))
