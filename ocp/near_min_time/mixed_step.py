"""The mixed-arc dynamics of the planner: a masked solve in which a helper joint's row is its partner's.

On a *mixed arc* (:class:`~ocp.near_min_time.plan.BangBangPlan`, event ``"x"``) joint ``j`` gets the
torque that holds its partner ``b`` (locked, cruising on its velocity limit: q̈_b = 0) with ``b``'s
torque at a given value ``τ_b``. With ``F`` the joints that are not locked, the accelerations solve

    M[R, F] q̈_F = τ_R − h_R,   R = (F \\ J) ∪ B,

where ``J`` are the mixed joints and ``B`` their partners (row ``b`` in the place of row ``j``), and the
applied torques are ``τ = M q̈ + h`` (the mixed joints' own, the locked joints' holding torques, the
partners' ≈ their targets). ``M`` and ``h`` come from the planner's CasADi RNEA
(:func:`znw_pin.casadi_dynamics.inverse_dynamics`): ``h = rnea(q, v, 0)``, column ``k`` of ``M`` is
``rnea(q, 0, e_k) − rnea(q, 0, 0)``. Without mixed joints the solve is the engine's masked ABA's.

A locked joint ``k`` may have a **prescribed acceleration** ``c_k`` instead of zero (an acceleration arc
of the plan, event ``"a"``): then ``q̈_k = c_k`` and the driven joints solve
``M[R, F] q̈_F = τ_R − h_R − M[R, L] c_L`` (``L`` the locked joints); its torque comes from the dynamics
as a lock's does. With ``c = 0`` the solve is the one above, to the bit.

The one-step function ``nmt_mstep(x, h, p) -> (x⁺, ẋ⁺, τ⁺)`` has the signature of the engine's
``znw_step`` (:mod:`znw_pin.compiled`: the 12-stage DOP853 at a fixed step) with the parameters
``p = (τ, w, P, c)``: torques (n), drive mask (n), the partner matrix ``P`` (n·n, row-major,
``P[j, b] = 1`` when ``j`` is mixed with partner ``b``; the target ``τ_b`` is ``τ[b]``) and the locked
joints' accelerations ``c`` (n; used where ``w = 0``). It is compiled
to C once per arm and cached on disk beside the engine (:func:`znw_pin.compiled.cache_dir`), with its
compile time reported like the engine's; without a C compiler it runs in CasADi's virtual machine.

Units: s, rad or m, rad/s or m/s, N·m or N.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import threading
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from znw_pin.casadi_dynamics import inverse_dynamics
from znw_pin.compiled import CompiledDynamics, RawFunction, cache_dir, compile_library, dop853_fixed_step
from znw_pin.mass_matrix import mass_matrix

__all__ = ["MixedStep", "mixed_step", "mixed_dynamics", "MIXED_VERSION"]

logger = logging.getLogger(__name__)

#: Part of the cache key of the compiled mixed step (bump when the generated function changes).
MIXED_VERSION = "nmt-mixed-2"


def mixed_dynamics(model: pin.Model, w: np.ndarray, mix: np.ndarray | None = None, acc: np.ndarray | None = None):
    """``(accel, torque)`` of one phase's modes, both ``f(q, v, tau)``, by the masked solve with mixed rows
    (module docstring) on Pinocchio's CRBA and non-linear effects (independent of the planner's CasADi
    functions: the re-simulation's dynamics). Without mixed joints it is the locked solve
    ``q̈_F = M_FF⁻¹ (τ_F − h_F)``. ``torque`` returns ``tau`` with the entries of the locked and the mixed
    joints replaced by the torques the dynamics give them (``M_CF q̈_F + h_C``).

    Args:
        w: Drive mask (n): 0 locked (q̈ = 0), 1 driven or mixed.
        mix: Partner map (n): ``b + 1`` for a joint mixed with partner ``b``, else 0 (None: none). ``tau``
            holds the partners' targets, N·m or N.
        acc: The locked joints' prescribed accelerations (n; used where ``w = 0``; None: zero), rad/s² or m/s².
    """
    data = model.createData()
    driven = np.asarray(w) > 0.5
    mix = np.zeros(model.nv) if mix is None else np.asarray(mix, float)
    F = np.flatnonzero(driven)
    R = np.array([int(mix[j]) - 1 if mix[j] > 0 else j for j in F], int)  # b's row in the place of j's
    C = np.flatnonzero(~driven | (mix > 0))  # the torques that come from the dynamics
    rf, cf = np.ix_(R, F), np.ix_(C, F)  # the blocks' index grids, built once
    L = np.flatnonzero(~driven)
    c = np.zeros(model.nv) if acc is None else np.where(driven, 0.0, np.asarray(acc, float))
    # (the locked joints' prescribed accelerations enter only where there are any: without them the arithmetic
    # is the plain locked solve's, to the bit)
    cL = c[L] if np.any(c != 0.0) else None
    rl, cl = np.ix_(R, L), np.ix_(C, L)

    def solve(q, v, tau):
        M = mass_matrix(model, data, q)
        h = pin.nonLinearEffects(model, data, q, v)
        a = c.copy()
        rhs, hc = np.asarray(tau)[R] - h[R], h[C]
        if cL is not None:
            rhs, hc = rhs - M[rl] @ cL, hc + M[cl] @ cL
        if F.size:
            a[F] = np.linalg.solve(M[rf], rhs)
        return a, M[cf] @ a[F] + hc

    def accel(q, v, tau):
        return solve(q, v, tau)[0]

    def torque(q, v, tau):
        full = np.array(tau, float)
        full[C] = solve(q, v, tau)[1]
        return full

    return accel, torque


def _mixed_accel_function(model: pin.Model) -> ca.Function:
    """SX ``nmt_maccel(q, v, τ, w, P, c) -> (q̈, τ_applied)`` (module docstring)."""
    n = model.nv
    rnea = inverse_dynamics(model, backend="native")
    q, v, tau, w, c = (ca.SX.sym(nm, n) for nm in ("q", "v", "tau", "w", "c"))
    P = ca.SX.sym("P", n * n)
    zero = ca.SX.zeros(n)
    hv = rnea(q, v, zero)
    g = rnea(q, zero, zero)
    M = ca.horzcat(*[rnea(q, zero, ca.DM.eye(n)[:, k]) - g for k in range(n)])
    Pm = ca.reshape(P, n, n).T  # row-major: Pm[j, b] = P[j*n + b]
    mixed = ca.sum2(Pm)  # 1 on a mixed joint's row
    S = ca.SX.eye(n) - ca.diag(mixed) + Pm  # row j of S selects row b of the system
    W = ca.diag(w)
    A = W @ S @ M @ W + ca.diag(1 - w)
    cl = (1 - w) * c  # the locked joints' accelerations
    rhs = W @ S @ (tau - hv - M @ cl) + cl
    a = ca.solve(A, rhs)
    return ca.Function("nmt_maccel", [q, v, tau, w, P, c], [a, M @ a + hv])


def _build(model: pin.Model) -> list[ca.Function]:
    """``[nmt_mstep]``: the DOP853 step of the mixed dynamics, an MX graph calling the SX accelerations."""
    n = model.nv
    acc = _mixed_accel_function(model)
    x, h, p = ca.MX.sym("x", 2 * n), ca.MX.sym("h"), ca.MX.sym("p", 3 * n + n * n)
    tau, w, P, c = p[:n], p[n:2 * n], p[2 * n:2 * n + n * n], p[2 * n + n * n:]

    def f(xx):
        return ca.vertcat(xx[n:], acc(xx[:n], xx[n:], tau, w, P, c)[0])

    fx = f(x)
    xn = dop853_fixed_step(f, x, h, fx)
    an, taun = acc(xn[:n], xn[n:], tau, w, P, c)
    step = ca.Function("nmt_mstep", [x, h, p], [xn, ca.vertcat(xn[n:], an), taun], ["x", "h", "p"],
                       ["xn", "xdotn", "taun"])
    return [step]


@dataclass
class MixedStep:
    """The compiled (or VM) mixed step of one arm.

    Attributes:
        n: Joints.
        step: ``(x, h, p) -> (x⁺, ẋ⁺, τ⁺)``, ``p = (τ, w, P, c)`` (module docstring).
        backend: ``"c"`` or ``"vm"``.
        compile_time_s: Time spent compiling in this process (0 when cached), s.
        library: The shared library (None for the VM).
    """

    n: int
    step: RawFunction
    backend: str
    compile_time_s: float
    library: str | None
    step_address: int | None = None
    work_address: int | None = None
    handle: object | None = None  # the loaded library (kept loaded while the addresses are used)

    def parameters(self, tau: np.ndarray, w: np.ndarray, mix: np.ndarray, acc: np.ndarray | None = None) -> np.ndarray:
        """The step parameters ``(τ, w, P, c)`` of phases with torques ``tau``, masks ``w``, partner maps
        ``mix`` (``b + 1`` or 0) and the locked joints' accelerations ``acc`` (None: zero), each (P, n) ->
        (P, 3n + n²)."""
        tau, w, mix = (np.atleast_2d(np.asarray(a, float)) for a in (tau, w, mix))
        Pn, n = tau.shape
        Pm = np.zeros((Pn, n, n))
        rows, cols = np.nonzero(mix > 0)
        Pm[rows, cols, mix[rows, cols].astype(int) - 1] = 1.0
        c = np.zeros((Pn, n)) if acc is None else np.atleast_2d(np.asarray(acc, float)).reshape(Pn, n)
        return np.ascontiguousarray(np.concatenate([tau, w, Pm.reshape(Pn, n * n), c], axis=1))


_LOCK = threading.Lock()
_MEMO: dict[str, MixedStep] = {}


def mixed_step(eng: CompiledDynamics, model: pin.Model) -> MixedStep:
    """The mixed step of ``model`` (whose engine is ``eng``): compiled to C and cached on disk when the
    engine is compiled, else the VM; memoised per process."""
    key = hashlib.sha256(f"{MIXED_VERSION}|{eng.key}".encode()).hexdigest()[:24]
    memo = f"{key}|{eng.backend}"  # the VM engine of a model has the compiled one's key
    with _LOCK:
        if memo in _MEMO:
            return _MEMO[memo]
        out = None
        if eng.backend == "c":
            lib = cache_dir() / f"nmt_mixed_{key}.so"
            compile_time = 0.0
            if not lib.exists():
                t0 = time.perf_counter()
                compile_library(_build(model), lib, opt="-O1")
                compile_time = time.perf_counter() - t0
            if not lib.exists():
                logger.warning("mixed step: C compilation failed; using the CasADi VM")
            else:
                fn = ca.external("nmt_mstep", str(lib))
                cdll = ctypes.CDLL(str(lib))
                out = MixedStep(model.nv, RawFunction(fn, cdll), "c", compile_time, str(lib),
                                ctypes.cast(cdll.nmt_mstep, ctypes.c_void_p).value,
                                ctypes.cast(cdll.nmt_mstep_work, ctypes.c_void_p).value, cdll)
                logger.info("mixed step for nv=%d: compiled in %.2f s (0: cached)", model.nv, compile_time)
        if out is None:
            out = MixedStep(model.nv, RawFunction(_build(model)[0], None), "vm", 0.0, None)
        _MEMO[memo] = out
        return out
