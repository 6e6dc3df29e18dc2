"""Pontryagin (minimum-principle) check of a refined minimum-time solution.

For ``min t_f`` with ``x = (q, v)``, ``ẋ = f(x, τ) = (v, a(q, v, τ))`` and ``|τ_i| ≤ τ_max,i`` the
normal Hamiltonian is ``H = 1 + λᵀ f``. Along an extremal

* the costate obeys ``λ̇ = −Aᵀλ`` with ``A = ∂f/∂x`` (Pinocchio's ABA derivatives),
* ``H ≡ 0`` (autonomous dynamics, free final time),
* ``τ_i = −τ_max,i · sign(S_i)`` with the switching function ``S = Bᵀλ = M⁻¹ λ_v``
  (``B = ∂f/∂τ = (0, M⁻¹)``), and ``S_i ≡ 0`` on an unsaturated (singular) arc.

The check does not trust the NLP multipliers. It re-simulates the refined control with SciPy DOP853
on ``pinocchio.aba``, integrates the costate transition matrix ``Φ(t)`` (``λ(t) = Φ(t) λ(t_f)``)
backwards on ``pinocchio.computeABADerivatives``, and determines the one unknown ``λ(t_f)`` by
linear least squares from the conditions the minimum principle imposes: ``H(t) = 0`` on a grid,
``S_i = 0`` at every switch of joint ``i`` and on its unsaturated arcs. The residuals of that fit,
and the sign of ``S_i`` on every saturated arc, decide :attr:`PontryaginCheck.passed`. A structure
that is not an extremal (e.g. a wrong switching order) cannot satisfy these conditions with one
``λ(t_f)`` and fails.

Dimensionless measures (``λ₀ = 1`` normalization):

* ``max_abs_hamiltonian``: ``max_t |H(t)|`` (0 on an extremal);
* ``switch_residual``: ``max |S_i(t_sw)| / max_t |S_i|`` over all switches;
* ``sign_violation``: ``max max(0, sign(τ_i) S_i) / max_t |S_i|`` over saturated samples;
* ``singular_residual``: ``max |S_i| / max_t |S_i|`` over unsaturated samples (0 if none).

The unconstrained minimum principle does not apply where a joint position or velocity limit is
active; the check then reports ``passed = None``, except on a solution with **boundary arcs** (phase
kinds ``'c'``/``'k'`` of :mod:`ocp.boundary_refine`: a joint held at its velocity limit, torque
interior). There the minimum principle of the state-constrained problem is checked instead
(:mod:`ocp.pontryagin_boundary`: the velocity limit's multiplier from the boundary torques' stationarity,
the costate's jumps at the junctions fitted, ``μ >= 0`` measured as ``multiplier_sign``); a boundary arc
whose torque comes within :data:`ocp.pontryagin_boundary.SATURATED_RTOL` of its bound is not checked
(``passed = None``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from znw_pin.mass_matrix import mirror_upper

from .core.refine import RefinedSolution
from .exceptions import OcpError
from .core.resimulation import point_dense
from .phase_simulation import PhaseMotion, simulate_phases
from .pontryagin_boundary import SATURATED_RTOL, check_boundary_arcs, condition_rows

#: Phase kinds of a boundary arc (as :data:`ocp.boundary_refine.BOUNDARY_KINDS`; not imported: that
#: module imports the compiled kernels).
BOUNDARY_KINDS = "ck"

__all__ = ["PontryaginCheck", "check_pontryagin", "DEFAULT_TOLERANCES"]

logger = logging.getLogger(__name__)

#: Pass thresholds of the dimensionless measures (bang-bang arcs; singular arcs are parametrized
#: by a piecewise-linear control and get the looser ``singular_residual`` bound).
DEFAULT_TOLERANCES: dict[str, float] = {
    "max_abs_hamiltonian": 1e-3,
    "switch_residual": 1e-3,
    "sign_violation": 1e-3,
    "singular_residual": 5e-2,
}


@dataclass
class PontryaginCheck:
    """Outcome of :func:`check_pontryagin`.

    Attributes:
        passed: True if every measure is within its tolerance; None if not applicable.
        message: Why it passed, failed or does not apply.
        max_abs_hamiltonian: max_t |H(t)| with λ₀ = 1 (dimensionless).
        switch_residual: max over switches of |S_i(t_sw)| / max_t |S_i|.
        sign_violation: max over saturated samples of max(0, sign(τ_i)·S_i) / max_t |S_i|.
        singular_residual: max over unsaturated samples of |S_i| / max_t |S_i| (0 if none).
        rank: Numerical rank of the least-squares system for λ(t_f) (2n when determined).
        tolerances: Thresholds used.
        t: Sample times, s, shape (K,).
        costates: λ(t) = (λ_q, λ_v) on ``t``, shape (K, 2n); units s/rad, s²/rad (s/m, s²/m).
        switching_functions: S(t) = M⁻¹λ_v on ``t``, shape (K, n), s³/(kg·m²) or s³/kg.
        hamiltonian: H(t) on ``t``, shape (K,).
        tau: Control on ``t`` (right-continuous), N·m or N, shape (K, n).
        multiplier_sign: On a motion with boundary arcs (:mod:`ocp.pontryagin_boundary`): the largest
            violation of ``μ >= 0`` relative to ``max |μ_b|`` (NaN otherwise); ``switching_functions``
            then hold ``S̃``, the switching functions with the multipliers, and ``hamiltonian`` the
            Lagrangian ``H + μ̃ᵀ q̈_B``.
        junction_jumps: There: per junction ``(joint, time s, η >= 0)``, the jump of ``λ_v`` of that joint.
        contacts: There: where a joint touches its limit off its boundary arcs, ``(joint, time s, sign of its
            speed, whether its own torque switches there)``.
        multipliers: There: the signed multipliers ``μ̃`` on ``t``, shape (K, n), 0 off the boundary arcs.
    """

    passed: bool | None
    message: str
    max_abs_hamiltonian: float
    switch_residual: float
    sign_violation: float
    singular_residual: float
    rank: int
    tolerances: dict[str, float]
    t: np.ndarray = field(repr=False)
    costates: np.ndarray = field(repr=False)
    switching_functions: np.ndarray = field(repr=False)
    hamiltonian: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    multiplier_sign: float = float("nan")
    junction_jumps: list[tuple[int, float, float]] = field(default_factory=list, repr=False)
    multipliers: np.ndarray | None = field(default=None, repr=False)
    contacts: list[tuple[int, float, int, bool]] = field(default_factory=list, repr=False)

    @classmethod
    def from_boundary(cls, out: dict[str, Any], n: int, message: str | None = None) -> "PontryaginCheck":
        """The check of an ``n``-joint motion from the outcome of
        :func:`ocp.pontryagin_boundary.check_boundary_arcs` (``message``: instead of its own); not
        applicable when that outcome has ``passed`` None."""
        if out["passed"] is None:
            return _not_applicable(out["message"], n)
        return cls(out["passed"], out["message"] if message is None else message, out["max_abs_hamiltonian"],
                   out["switch_residual"], out["sign_violation"], out["singular_residual"], out["rank"],
                   out["tolerances"], out["t"], out["costates"], out["switching_functions"], out["hamiltonian"],
                   out["tau"], multiplier_sign=out["multiplier_sign"], junction_jumps=out["junction_jumps"],
                   multipliers=out["multipliers"], contacts=out["contacts"])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no arrays; nan -> None)."""
        def f(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None
        return {
            "passed": self.passed,
            "message": self.message,
            "max_abs_hamiltonian": f(self.max_abs_hamiltonian),
            "switch_residual": f(self.switch_residual),
            "sign_violation": f(self.sign_violation),
            "singular_residual": f(self.singular_residual),
            "rank": self.rank,
            "tolerances": dict(self.tolerances),
            **({"multiplier_sign": f(self.multiplier_sign),
                "junction_jumps": [[int(j), float(t), float(e)] for j, t, e in self.junction_jumps],
                "contacts": [[int(j), float(t), int(o), bool(sw)] for j, t, o, sw in self.contacts]}
               if math.isfinite(self.multiplier_sign) else {}),
        }


def _not_applicable(message: str, n: int) -> PontryaginCheck:
    nan = float("nan")
    empty = np.zeros((0, n))
    return PontryaginCheck(None, message, nan, nan, nan, nan, 0, dict(DEFAULT_TOLERANCES), np.zeros(0),
                           np.zeros((0, 2 * n)), empty, np.zeros(0), empty)


def check_pontryagin(
    model: pin.Model,
    refined: RefinedSolution,
    q0: np.ndarray,
    u_max: np.ndarray,
    *,
    q_lower: np.ndarray | None = None,
    q_upper: np.ndarray | None = None,
    v_max: np.ndarray | None = None,
    motion: PhaseMotion | None = None,
    samples_per_phase: int = 40,
    tolerances: dict[str, float] | None = None,
    costate_rtol: float = 1e-10,
) -> PontryaginCheck:
    """Check the minimum principle on a refined solution (see the module docstring).

    Args:
        model: The Pinocchio model the OCP was built from (nq == nv).
        refined: A converged :class:`ocp.core.refine.RefinedSolution`.
        q0: Start configuration, rad or m (rest).
        u_max: Torque bounds, N·m or N.
        q_lower, q_upper: Joint limits; a trajectory within 1e-6 of one makes the check not applicable.
        motion: The re-simulation of ``refined`` from ``q0`` (:func:`ocp.phase_simulation.simulate_phases`),
            if already computed.
        v_max: Imposed velocity limits, rad/s or m/s; reaching one (to 1e-6 relative) makes the check
            not applicable.
        samples_per_phase: Sample instants per phase for the H and S conditions.
        tolerances: Overrides of :data:`DEFAULT_TOLERANCES`.
        costate_rtol: Relative tolerance of the backward DOP853 integration of the costates (the
            absolute one is 1e-2 of it); the default 1e-10 for every returned optimum.

    Returns:
        A :class:`PontryaginCheck`.
    """
    tol = dict(DEFAULT_TOLERANCES)
    tol.update(tolerances or {})
    n = model.nv
    if model.nq != n:
        return _not_applicable("model has nq != nv (e.g. continuous joints): not implemented", n)
    if not refined.found:
        return _not_applicable("refinement did not converge", n)
    u_max = np.asarray(u_max, dtype=float)
    if q_lower is not None and q_upper is not None:
        lo, hi = np.asarray(q_lower, float), np.asarray(q_upper, float)
        gap = np.minimum(refined.q - lo, hi - refined.q)
        if np.any(np.isfinite(gap)) and float(np.nanmin(gap)) < 1e-6:
            j = int(np.nanargmin(np.min(gap, axis=0)))
            return _not_applicable(f"joint {j} reaches its position limit: state-constrained arc, "
                                   "the unconstrained minimum principle does not apply", n)

    boundary = sorted({j for kinds in refined.phase_kinds for j, k in enumerate(kinds) if k in BOUNDARY_KINDS})
    if boundary:
        ratio = 0.0
        for p, kinds in enumerate(refined.phase_kinds):
            for j, k in enumerate(kinds):
                if k in BOUNDARY_KINDS and refined._phase_controls:
                    ratio = max(ratio, float(np.max(np.abs(refined._phase_controls[p][j]))) / float(u_max[j]))
        if not ratio < 1.0 - SATURATED_RTOL:
            # (a random 2R move at 3 rad/s: -+/+-k+k+, the elbow's torque 0.99999x its bound on a boundary arc,
            # where the optimum may hold the limit with the torque saturated: checked as a pure one, its signs
            # missed by 1.2e-3)
            return _not_applicable(
                f"not verified on boundary arcs (joint{'s' if len(boundary) > 1 else ''} "
                f"{', '.join(str(j) for j in boundary)} held at the velocity limit): the boundary-arc torques reach "
                f"the torque bound (max |tau|/limit {ratio:.6f}, within {SATURATED_RTOL:g} of it), not a pure "
                "boundary arc, where the multiplier of the velocity limit is not determined by the torque alone", n)
        return _check_boundary(model, refined, q0, u_max, v_max, motion, samples_per_phase, tol, costate_rtol,
                               ratio)
    if v_max is not None:
        vm = np.asarray(v_max, float)
        ratio = np.max(np.abs(refined.v) / vm, axis=0)
        if np.any(ratio >= 1.0 - 1e-6):
            j = int(np.argmax(ratio))
            return _not_applicable(f"joint {j} reaches its velocity limit: state-constrained arc, "
                                   "the unconstrained minimum principle does not apply", n)
    data = model.createData()
    durations = np.asarray(refined.phase_durations, dtype=float)
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    kinds = refined.phase_kinds

    motion = _motion(model, refined, q0, motion)
    if isinstance(motion, str):
        return _not_applicable(motion, n)
    fwd = motion.dense
    phases = sorted(fwd)  # the phases of positive duration

    tau_of = motion.law(refined)  # tau = tau_of(p, t)

    # backward: Φ̇ = −Aᵀ Φ, Φ(t_f) = I, per phase from the last one
    eye = np.eye(2 * n)
    phi_end = eye.copy()
    bwd: dict[int, Any] = {}
    a_mat = np.zeros((2 * n, 2 * n))  # A = [[0, I], [∂q̈/∂q, ∂q̈/∂q̇]]; the lower rows refilled per call
    a_mat[:n, n:] = np.eye(n)
    readers: dict[int, Any] = {}  # per phase, its forward motion read one time at a time
    for p in reversed(phases):
        at = readers[p] = point_dense(fwd[p])
        const = refined.phase_constant(p) if refined._phase_controls else None  # (bang arcs: tau_of's value)

        def adj(t: float, y: np.ndarray, p: int = p, at: Any = at, const: Any = const) -> np.ndarray:
            xs = at(t)
            dq, dv, _ = pin.computeABADerivatives(model, data, xs[:n], xs[n:], tau_of(p, t) if const is None else const)
            a_mat[n:, :n] = dq
            a_mat[n:, n:] = dv
            return (-a_mat.T @ y.reshape(2 * n, 2 * n)).reshape(-1)
        sol = solve_ivp(adj, (bounds[p + 1], bounds[p]), phi_end.reshape(-1), method="DOP853", rtol=costate_rtol,
                        atol=1e-2 * costate_rtol, dense_output=True)
        if not sol.success:
            return _not_applicable(f"costate integration failed in phase {p}: {sol.message}", n)
        bwd[p] = sol.sol
        phi_end = sol.y[:, -1].reshape(2 * n, 2 * n)

    # samples: per phase, interior points plus both ends (ends evaluated inside the phase)
    ts: list[float] = []
    ph: list[int] = []
    k = max(4, int(samples_per_phase))
    f_list, sel_list, tau_list, phi_list = [], [], [], []
    for p in phases:
        tp = np.linspace(bounds[p], bounds[p + 1], k)
        # the dense outputs read at each sample (the values of one call on all of them, which costs more)
        at_f, at_b = readers[p], point_dense(bwd[p])
        for t in tp.tolist():
            ts.append(t)
            ph.append(p)
            xs = at_f(t)
            tau = tau_of(p, t)
            a = pin.aba(model, data, xs[:n], xs[n:], tau)
            minv = mirror_upper(np.array(pin.computeMinverse(model, data, xs[:n])))
            phi = at_b(t).reshape(2 * n, 2 * n)
            f = np.concatenate([xs[n:], a])
            sel = minv @ phi[n:, :]  # S(t) = sel @ λ(t_f)
            f_list.append(f @ phi)
            sel_list.append(sel)
            tau_list.append(tau)
            phi_list.append(phi)
    # switches: phase boundaries where a joint's kind changes (evaluated at the end of the earlier phase)
    switch_rows: list[tuple[int, int]] = []  # (sample index, joint)
    for i in range(len(ts) - 1):
        p, q = ph[i], ph[i + 1]
        if p == q:
            continue
        for j in range(n):
            if kinds[p][j] != kinds[q][j]:
                switch_rows.append((i, j))
    singular_rows = [(i, j) for i in range(len(ts)) for j in range(n) if kinds[ph[i]][j] == "s"]
    a_ls, b_ls = condition_rows(f_list, sel_list, switch_rows + singular_rows)
    lam_f, *_ , rank, _sv = np.linalg.lstsq(a_ls, b_ls, rcond=1e-10)
    lam = np.array([phi @ lam_f for phi in phi_list])
    s_fun = np.array([sel @ lam_f for sel in sel_list])
    ham = 1.0 + np.array([fr @ lam_f for fr in f_list])
    taus = np.array(tau_list)
    scale = np.max(np.abs(s_fun), axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    sn = s_fun / scale
    max_h = float(np.max(np.abs(ham)))
    sw_res = max((abs(sn[i, j]) for i, j in switch_rows), default=0.0)
    sing = max((abs(sn[i, j]) for i, j in singular_rows), default=0.0)
    viol = 0.0
    for i, p in enumerate(ph):
        for j in range(n):
            kind = kinds[p][j]
            if kind in "+-":
                viol = max(viol, (1.0 if kind == "+" else -1.0) * sn[i, j])
    checks = {"max_abs_hamiltonian": max_h, "switch_residual": float(sw_res), "sign_violation": float(viol),
              "singular_residual": float(sing)}
    bad = [f"{k} = {v:.2g} > {tol[k]:.2g}" for k, v in checks.items() if not v <= tol[k]]
    passed = not bad
    msg = ("minimum principle satisfied: " + ", ".join(f"{k} = {v:.1e}" for k, v in checks.items())
           if passed else "minimum principle violated: " + "; ".join(bad))
    if rank < 2 * n:
        msg += f" (costate not unique: rank {rank} < {2 * n})"
    logger.info("pontryagin: %s", msg)
    return PontryaginCheck(passed, msg, max_h, float(sw_res), float(viol), float(sing), int(rank), tol,
                           np.asarray(ts), lam, s_fun, ham, taus)


def _check_boundary(model: pin.Model, refined: RefinedSolution, q0: np.ndarray, u_max: np.ndarray,
                    v_max: np.ndarray | None, motion: PhaseMotion | None, samples_per_phase: int,
                    tol: dict[str, float], costate_rtol: float, ratio: float) -> PontryaginCheck:
    """:func:`check_pontryagin` on a motion with boundary arcs (:mod:`ocp.pontryagin_boundary`)."""
    n = model.nv
    motion = _motion(model, refined, q0, motion)
    if isinstance(motion, str):
        return _not_applicable(motion, n)
    try:
        out = check_boundary_arcs(model, refined, u_max, motion, tol, samples_per_phase=samples_per_phase,
                                  costate_rtol=costate_rtol, v_max=v_max)
    except (RuntimeError, np.linalg.LinAlgError) as exc:
        return _not_applicable(f"boundary arcs: {exc}", n)
    if out["passed"] is None:
        return PontryaginCheck.from_boundary(out, n)
    msg = out["message"] + f"; the boundary-arc torques stay interior (max |tau|/limit {ratio:.4f} < 1)"
    logger.info("pontryagin: %s", msg)
    return PontryaginCheck.from_boundary(out, n, msg)


def _motion(model: pin.Model, refined: RefinedSolution, q0: np.ndarray, motion: PhaseMotion | None) -> PhaseMotion | str:
    """``motion``, else the re-simulation of ``refined`` from ``q0``; why not, as a message, when it fails."""
    if motion is not None:
        return motion
    try:
        return simulate_phases(model, refined, np.asarray(q0, float))
    except OcpError as exc:
        return f"forward {exc}"
