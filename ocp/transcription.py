"""Exact minimum-time point-to-point motions under box torque bounds.

This module is the robot-library-independent solver core of ``znw-pin``.  It
works with *any* CasADi forward-dynamics function ``a = f(q, v, tau)`` (a
:class:`casadi.Function` with inputs ``q[n]``, ``v[n]``, ``tau[n]`` and first
output ``a[n]``) and solves

.. math::

    \\min t_f \\quad \\text{s.t.}\\quad \\dot q = v,\\; \\dot v = f(q, v, \\tau),\\;
    |\\tau_i| \\le u_{\\max,i},\\; q(0) = q_0,\\; v(0) = 0,\\; q(t_f) = q_f,\\;
    v(t_f) = 0,\\; t_f \\in [t_{\\min}, t_{\\max}]

with optional box bounds on ``q`` and ``v``.

The pipeline has three stages:

1. :func:`solve_direct` -- direct multiple shooting (RK4, piecewise-constant
   controls, ``h = t_f / N`` with ``t_f`` a decision variable) solved by IPOPT.
   On bang-bang problems ``t_f`` converges only like ``O(h)``-``O(h^2)``
   (erratically, depending on where the switches fall in the mesh) because
   the switching times are tied to the mesh; ``t_f`` is biased upwards.
2. :func:`detect_structure` -- reads the switching structure (sequence of
   ``'+'``, ``'-'`` and ``'s'`` arcs per joint) off the direct solution.
3. :func:`refine` -- a multi-phase "switching-time" problem whose decision
   variables are the phase durations (plus free controls on unsaturated arcs),
   integrated with many RK4 substeps per phase, which recovers ``t_f`` and the
   switching times to high accuracy (the switching times are no longer tied to
   a mesh).

:func:`solve` chains the three stages with multi-start and local-optimum
bookkeeping; :func:`mesh_study` reports the direct ``t_f`` for several mesh
sizes.

Caveats:

* The refinement keeps the *order* of all switches (across joints) found by
  the direct solution.  A spurious arc shows up as a phase of zero length
  (reported in :attr:`RefinedSolution.spurious_arcs`); a missing arc or a
  wrongly ordered pair of near-simultaneous switches of different joints
  cannot be repaired and gives a larger (or infeasible) refined ``t_f``;
  :func:`solve` then rejects the refinement and falls back to the direct
  value (``OcpResult.exact = False``).
* Unsaturated (``'s'``) arcs are parametrized by a piecewise-linear control,
  so on genuinely singular or state-constrained arcs the refined ``t_f`` is
  only as accurate as that parametrization (and a bang-bang arc mislabelled
  ``'s'`` is approximated by ramps).  Exactness (1e-10 relative) is reached
  on bang-bang structures; on non-unique (slack) joints the control is
  arbitrary but ``t_f`` is exact.

Units: times in seconds, ``q`` in the generalized-coordinate units of the
dynamics (rad or m), ``v`` in those units per second, ``tau`` in N*m or N.

The module logs to ``logging.getLogger("ocp")`` (silent unless configured).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple, Sequence

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import OcpError

__all__ = [
    "Arc",
    "ArcKind",
    "DirectSolution",
    "Guess",
    "LocalOptimum",
    "OcpResult",
    "ProblemDefinitionError",
    "RefinedSolution",
    "StructureError",
    "TimeOptimalProblem",
    "default_guess",
    "detect_structure",
    "estimate_tf",
    "mesh_study",
    "pattern",
    "refine",
    "solve",
    "solve_direct",
]

logger = logging.getLogger("ocp")
logger.addHandler(logging.NullHandler())

FloatArray = NDArray[np.float64]
ArcKind = Literal["+", "-", "s"]

#: IPOPT return statuses that count as a converged solve.
_SUCCESS_STATUSES = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})

#: Interior-point "warm start" from a near-optimal primal point.
_WARM_IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.mu_init": 1e-4,
    "ipopt.bound_push": 1e-6,
    "ipopt.bound_frac": 1e-6,
    "ipopt.slack_bound_push": 1e-6,
    "ipopt.slack_bound_frac": 1e-6,
}

_BASE_IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "show_eval_warnings": False,
}


class ProblemDefinitionError(OcpError, ValueError):
    """An argument of the time-optimal problem (or of a guess) is malformed."""


class StructureError(OcpError, ValueError):
    """A switching structure is inconsistent with the problem or solution."""


# --------------------------------------------------------------------------- #
# Problem definition
# --------------------------------------------------------------------------- #


def _vector(value: ArrayLike | None, n: int | None, name: str) -> FloatArray:
    """Return ``value`` as a 1-D float array of length ``n`` (scalars broadcast)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProblemDefinitionError(f"{name}: cannot convert to a float array ({exc})") from exc
    if arr.ndim == 0:
        if n is None:
            raise ProblemDefinitionError(f"{name}: expected a vector, got a scalar")
        arr = np.full(n, float(arr))
    arr = arr.reshape(-1) if arr.ndim == 2 and 1 in arr.shape else arr
    if arr.ndim != 1:
        raise ProblemDefinitionError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ProblemDefinitionError(f"{name}: expected length {n}, got length {arr.shape[0]}")
    if np.any(np.isnan(arr)):
        raise ProblemDefinitionError(f"{name}: contains NaN")
    return arr.copy()


@dataclass
class TimeOptimalProblem:
    """Minimum-time rest-to-rest problem ``q0 -> qf`` under ``|tau_i| <= u_max_i``.

    Attributes:
        dynamics: CasADi forward dynamics ``a = f(q, v, tau)``; three inputs of
            ``n`` elements each, first output of ``n`` elements (accelerations
            in [unit of q]/s^2).
        q0: Initial configuration, shape ``(n,)`` [rad or m]; ``v(0) = 0``.
        qf: Final configuration, shape ``(n,)`` [rad or m]; ``v(t_f) = 0``.
        u_max: Torque/force bounds, shape ``(n,)`` or scalar, all ``> 0``
            [N*m or N].
        q_lower: Optional lower position bounds, shape ``(n,)`` or scalar
            (``-inf`` allowed) [rad or m].
        q_upper: Optional upper position bounds, shape ``(n,)`` or scalar
            (``+inf`` allowed) [rad or m].
        v_max: Optional symmetric velocity bounds ``|v_i| <= v_max_i``, shape
            ``(n,)`` or scalar, ``> 0`` (``inf`` allowed) [rad/s or m/s].
        tf_bounds: ``(t_min, t_max)`` bounds on the final time [s],
            ``0 < t_min < t_max``.
    """

    dynamics: ca.Function
    q0: FloatArray
    qf: FloatArray
    u_max: FloatArray
    q_lower: FloatArray | None = None
    q_upper: FloatArray | None = None
    v_max: FloatArray | None = None
    tf_bounds: tuple[float, float] = (1e-3, 1e3)

    def __post_init__(self) -> None:
        dyn = self.dynamics
        if not isinstance(dyn, ca.Function):
            raise ProblemDefinitionError(
                f"dynamics: expected a casadi.Function a = f(q, v, tau), got {type(dyn).__name__}"
            )
        if dyn.n_in() != 3 or dyn.n_out() < 1:
            raise ProblemDefinitionError(
                f"dynamics: expected 3 inputs (q, v, tau) and >= 1 output, "
                f"got {dyn.n_in()} inputs and {dyn.n_out()} outputs"
            )
        self.q0 = _vector(self.q0, None, "q0")
        n = self.q0.shape[0]
        if n < 1:
            raise ProblemDefinitionError("q0: must have at least one element")
        for i, label in enumerate(("q", "v", "tau")):
            if dyn.numel_in(i) != n:
                raise ProblemDefinitionError(
                    f"dynamics: input {i} ({label}) has {dyn.numel_in(i)} elements, "
                    f"expected n = len(q0) = {n}"
                )
        if dyn.numel_out(0) != n:
            raise ProblemDefinitionError(
                f"dynamics: output 0 (a) has {dyn.numel_out(0)} elements, expected {n}"
            )
        self.qf = _vector(self.qf, n, "qf")
        if not (np.all(np.isfinite(self.q0)) and np.all(np.isfinite(self.qf))):
            raise ProblemDefinitionError("q0/qf: must be finite")
        if np.all(self.q0 == self.qf):
            raise ProblemDefinitionError("qf: equals q0, the minimum time is zero")
        self.u_max = _vector(self.u_max, n, "u_max")
        if np.any(~np.isfinite(self.u_max)) or np.any(self.u_max <= 0.0):
            raise ProblemDefinitionError(f"u_max: must be finite and > 0, got {self.u_max}")
        if self.q_lower is not None:
            self.q_lower = _vector(self.q_lower, n, "q_lower")
        if self.q_upper is not None:
            self.q_upper = _vector(self.q_upper, n, "q_upper")
        lo, hi = self.q_bounds
        if np.any(lo >= hi):
            raise ProblemDefinitionError(f"q_lower/q_upper: need q_lower < q_upper, got {lo} / {hi}")
        for name, q in (("q0", self.q0), ("qf", self.qf)):
            if np.any(q < lo) or np.any(q > hi):
                raise ProblemDefinitionError(f"{name}: outside the position bounds [{lo}, {hi}]")
        if self.v_max is not None:
            self.v_max = _vector(self.v_max, n, "v_max")
            if np.any(self.v_max <= 0.0):
                raise ProblemDefinitionError(f"v_max: must be > 0, got {self.v_max}")
        try:
            t_min, t_max = (float(x) for x in self.tf_bounds)
        except (TypeError, ValueError) as exc:
            raise ProblemDefinitionError(f"tf_bounds: expected (t_min, t_max), got {self.tf_bounds!r}") from exc
        if not (0.0 < t_min < t_max) or not math.isfinite(t_max):
            raise ProblemDefinitionError(
                f"tf_bounds: need 0 < t_min < t_max < inf, got ({t_min}, {t_max})"
            )
        self.tf_bounds = (t_min, t_max)
        try:
            a0 = np.asarray(dyn(self.q0, np.zeros(n), np.zeros(n)), dtype=float).reshape(-1)
        except Exception as exc:  # noqa: BLE001 - any evaluation failure is a definition error
            raise ProblemDefinitionError(f"dynamics: evaluation at (q0, 0, 0) failed: {exc}") from exc
        if not np.all(np.isfinite(a0)):
            raise ProblemDefinitionError(f"dynamics: non-finite acceleration at (q0, 0, 0): {a0}")

    @property
    def n(self) -> int:
        """Number of generalized coordinates (``nq = nv = n``)."""
        return int(self.q0.shape[0])

    @property
    def q_bounds(self) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)`` position bounds with missing ones as ``-inf/+inf``."""
        lo = self.q_lower if self.q_lower is not None else np.full(self.n, -np.inf)
        hi = self.q_upper if self.q_upper is not None else np.full(self.n, np.inf)
        return lo, hi

    @property
    def v_bound(self) -> FloatArray:
        """Velocity bound ``|v| <= v_bound`` (``inf`` where unbounded)."""
        return self.v_max if self.v_max is not None else np.full(self.n, np.inf)

    @property
    def x0(self) -> FloatArray:
        """Initial state ``[q0, 0]``."""
        return np.concatenate([self.q0, np.zeros(self.n)])

    @property
    def xf(self) -> FloatArray:
        """Final state ``[qf, 0]``."""
        return np.concatenate([self.qf, np.zeros(self.n)])


# --------------------------------------------------------------------------- #
# Integrators
# --------------------------------------------------------------------------- #


def _call_dynamics(dyn: ca.Function, q: Any, v: Any, tau: Any) -> Any:
    return dyn.call([q, v, tau])[0]


def _make_rk4_step(problem: TimeOptimalProblem) -> ca.Function:
    """One RK4 step ``x+ = F(x, ua, ub, h)`` with the control linear from ``ua`` to ``ub``.

    With ``ua == ub`` this is the classical RK4 step for a constant control.
    SX symbols are used when the dynamics can be evaluated on them (faster),
    otherwise MX.
    """
    n = problem.n
    dyn = problem.dynamics
    last_exc: Exception | None = None
    for sym in (ca.SX, ca.MX):
        try:
            x = sym.sym("x", 2 * n)
            ua = sym.sym("ua", n)
            ub = sym.sym("ub", n)
            h = sym.sym("h")
            um = 0.5 * (ua + ub)

            def f(xx: Any, uu: Any) -> Any:
                return ca.vertcat(xx[n:], _call_dynamics(dyn, xx[:n], xx[n:], uu))

            k1 = f(x, ua)
            k2 = f(x + 0.5 * h * k1, um)
            k3 = f(x + 0.5 * h * k2, um)
            k4 = f(x + h * k3, ub)
            x_next = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            return ca.Function("rk4_step", [x, ua, ub, h], [x_next], ["x", "ua", "ub", "h"], ["xn"])
        except Exception as exc:  # noqa: BLE001 - fall back to MX symbols
            last_exc = exc
    raise OcpError(f"cannot build an RK4 step from the dynamics: {last_exc}")


def _make_interval(step: ca.Function, n: int, substeps: int) -> ca.Function:
    """``x+ = G(x, u, h)``: ``substeps`` RK4 steps of size ``h/substeps``, constant ``u``."""
    x = ca.MX.sym("x", 2 * n)
    u = ca.MX.sym("u", n)
    h = ca.MX.sym("h")
    xk = x
    for _ in range(substeps):
        xk = step(xk, u, u, h / substeps)
    return ca.Function("interval", [x, u, h], [xk])


def _ipopt_options(defaults: dict[str, Any], user: dict[str, Any] | None) -> dict[str, Any]:
    opts: dict[str, Any] = dict(_BASE_IPOPT_OPTIONS)
    opts.update(defaults)
    opts["error_on_fail"] = False
    if user:
        for key, value in user.items():
            if key in ("print_time", "error_on_fail", "expand", "record_time") or key.startswith("ipopt."):
                opts[key] = value
            else:
                opts["ipopt." + key] = value
    return opts


# --------------------------------------------------------------------------- #
# Guesses
# --------------------------------------------------------------------------- #


@dataclass
class Guess:
    """Initial guess for :func:`solve_direct`, on an arbitrary time grid.

    The grid ``t`` (shape ``(M,)``, increasing) is mapped affinely onto
    ``[0, tf]``; velocities are rescaled accordingly, so an internally
    consistent trajectory may be re-timed by changing only ``tf``.

    Attributes:
        tf: Guessed final time [s].
        t: Time grid [s], shape ``(M,)``, ``M >= 2``.
        q: Positions on the grid, shape ``(M, n)``.
        v: Velocities on the grid, shape ``(M, n)``; ``None`` -> finite
            differences of ``q``.
        tau: Controls, shape ``(M, n)`` (values at the grid points) or
            ``(M-1, n)`` (piecewise constant on the grid intervals); ``None``
            -> inverse dynamics of the guessed motion, clipped to the bounds.
    """

    tf: float
    t: FloatArray
    q: FloatArray
    v: FloatArray | None = None
    tau: FloatArray | None = None


def _accel_authority(problem: TimeOptimalProblem, q: FloatArray) -> FloatArray:
    """Acceleration each joint gets from its own full torque at rest, at ``q`` [unit/s^2]."""
    n = problem.n
    z = np.zeros(n)
    a_free = np.asarray(problem.dynamics(q, z, z), dtype=float).reshape(-1)
    out = np.empty(n)
    for i in range(n):
        tau = np.zeros(n)
        tau[i] = problem.u_max[i]
        a = np.asarray(problem.dynamics(q, z, tau), dtype=float).reshape(-1)
        out[i] = abs(a[i] - a_free[i])
    return out


def estimate_tf(problem: TimeOptimalProblem) -> float:
    """Double-integrator estimate of the minimum time [s].

    Each joint is treated as a decoupled double integrator with the
    acceleration authority ``|df_i/dtau_i| * u_max_i`` (the smaller of the values
    at ``q0`` and ``qf``, gravity and coupling ignored); the estimate is the
    largest of the bang-bang times ``2 sqrt(|dq_i| / a_i)``, clipped to
    ``tf_bounds``.
    """
    a = np.minimum(_accel_authority(problem, problem.q0), _accel_authority(problem, problem.qf))
    dq = np.abs(problem.qf - problem.q0)
    with np.errstate(divide="ignore", invalid="ignore"):
        times = np.where(dq > 0, 2.0 * np.sqrt(dq / np.maximum(a, 1e-300)), 0.0)
    tf = float(np.max(times)) if np.all(np.isfinite(times)) else problem.tf_bounds[1]
    return float(np.clip(tf, *problem.tf_bounds))


def _inverse_dynamics(problem: TimeOptimalProblem, q: FloatArray, v: FloatArray, a: FloatArray) -> FloatArray:
    """Torques giving accelerations ``a`` (rows are samples), clipped to ``u_max``.

    Uses ``tau = (df/dtau)^{-1} (a - f(q, v, 0))``, exact when ``f`` is affine in
    ``tau`` (rigid-body forward dynamics).
    """
    n = problem.n
    qs, vs, ts = ca.MX.sym("q", n), ca.MX.sym("v", n), ca.MX.sym("tau", n)
    acc = _call_dynamics(problem.dynamics, qs, vs, ts)
    fun = ca.Function("affine", [qs, vs, ts], [acc, ca.jacobian(acc, ts)])
    tau = np.zeros_like(a)
    z = np.zeros(n)
    for k in range(a.shape[0]):
        a0, jac = fun(q[k], v[k], z)
        try:
            tau[k] = np.linalg.solve(np.asarray(jac, dtype=float), a[k] - np.asarray(a0).reshape(-1))
        except np.linalg.LinAlgError:
            tau[k] = 0.0
    return np.clip(tau, -problem.u_max, problem.u_max)


def default_guess(problem: TimeOptimalProblem, nodes: int = 100, tf: float | None = None) -> Guess:
    """Straight joint-space line ``q0 -> qf`` with a smooth-step time law.

    ``q(t) = q0 + (qf - q0) * (3 s^2 - 2 s^3)``, ``s = t / tf``, rest to rest.
    The default ``tf`` is ``sqrt(1.5) * estimate_tf(problem)`` (the smooth-step
    peak acceleration is 1.5 times the bang-bang one), clipped to
    ``tf_bounds``; torques come from inverse dynamics, clipped to ``u_max``.
    """
    if tf is None:
        tf = float(np.clip(math.sqrt(1.5) * estimate_tf(problem), *problem.tf_bounds))
    s = np.linspace(0.0, 1.0, int(nodes) + 1)
    dq = problem.qf - problem.q0
    q = problem.q0 + np.outer(3 * s**2 - 2 * s**3, dq)
    v = np.outer(6 * s - 6 * s**2, dq) / tf
    a = np.outer(6 - 12 * s, dq) / tf**2
    tau = _inverse_dynamics(problem, q, v, a)
    return Guess(tf=tf, t=s * tf, q=q, v=v, tau=tau)


def _guess_on_mesh(problem: TimeOptimalProblem, guess: Guess, nodes: int) -> tuple[float, FloatArray, FloatArray]:
    """Interpolate ``guess`` onto the uniform mesh: ``(tf, X (2n, N+1), U (n, N))``."""
    n = problem.n
    tf = float(guess.tf)
    if not math.isfinite(tf) or tf <= 0:
        raise ProblemDefinitionError(f"guess.tf: must be finite and > 0, got {guess.tf}")
    t = np.asarray(guess.t, dtype=float).reshape(-1)
    m = t.shape[0]
    if m < 2 or np.any(np.diff(t) <= 0):
        raise ProblemDefinitionError("guess.t: needs >= 2 strictly increasing samples")
    if np.size(guess.q) != m * n:
        raise ProblemDefinitionError(f"guess.q: expected shape ({m}, {n}), got {np.shape(guess.q)}")
    q = np.asarray(guess.q, dtype=float).reshape(m, n)
    span = t[-1] - t[0]
    sg = (t - t[0]) / span
    sm = np.linspace(0.0, 1.0, nodes + 1)
    if guess.v is None:
        v = np.gradient(q, t, axis=0)
    else:
        if np.size(guess.v) != m * n:
            raise ProblemDefinitionError(f"guess.v: expected shape ({m}, {n}), got {np.shape(guess.v)}")
        v = np.asarray(guess.v, dtype=float).reshape(m, n)
    v = v * (span / tf)
    qm = np.column_stack([np.interp(sm, sg, q[:, j]) for j in range(n)])
    vm = np.column_stack([np.interp(sm, sg, v[:, j]) for j in range(n)])
    mid = (sm[:-1] + sm[1:]) / 2
    if guess.tau is None:
        am = np.gradient(vm, sm * tf, axis=0)
        um = _inverse_dynamics(problem, qm, vm, am)
        um = 0.5 * (um[:-1] + um[1:])
    else:
        tau = np.asarray(guess.tau, dtype=float)
        if tau.size == m * n:
            tau = tau.reshape(m, n)
            um = np.column_stack([np.interp(mid, sg, tau[:, j]) for j in range(n)])
        elif tau.size == (m - 1) * n:
            tau = tau.reshape(m - 1, n)
            idx = np.clip(np.searchsorted(sg, mid, side="right") - 1, 0, m - 2)
            um = tau[idx]
        else:
            raise ProblemDefinitionError(
                f"guess.tau: expected shape ({m}, {n}) or ({m - 1}, {n}), got {np.shape(guess.tau)}"
            )
    um = np.clip(um, -problem.u_max, problem.u_max)
    lo, hi = problem.q_bounds
    qm = np.clip(qm, lo, hi)
    vm = np.clip(vm, -problem.v_bound, problem.v_bound)
    x = np.vstack([qm.T, vm.T])
    x[:, 0] = problem.x0
    x[:, -1] = problem.xf
    return float(np.clip(tf, *problem.tf_bounds)), x, um.T


# --------------------------------------------------------------------------- #
# Direct multiple shooting
# --------------------------------------------------------------------------- #


@dataclass
class DirectSolution:
    """Result of :func:`solve_direct` on a uniform mesh of ``N`` intervals.

    Attributes:
        found: ``True`` if IPOPT converged (``Solve_Succeeded`` or
            ``Solved_To_Acceptable_Level``).
        status: IPOPT return status, or ``"exception: ..."`` if the solver raised.
        tf: Final time [s] (last iterate if not converged, NaN on exception).
        t: Mesh times [s], shape ``(N+1,)``.
        q: Positions at the mesh nodes, shape ``(N+1, n)``.
        v: Velocities at the mesh nodes, shape ``(N+1, n)``.
        tau: Piecewise-constant controls, ``tau[k]`` acts on ``[t[k], t[k+1])``,
            shape ``(N, n)``.
        multipliers: IPOPT multipliers of the continuity constraints
            ``x_{k+1} - F(x_k, tau_k, h) = 0``, shape ``(N, 2n)`` (row ``k`` is
            attached to node ``k+1``).  CasADi's Lagrangian is
            ``t_f + lam^T g``, so ``-multipliers[k]`` approximates the costate
            ``lambda(t[k+1])`` of the minimum principle with Hamiltonian
            ``H = 1 + lambda^T [v; f]`` (see :attr:`costates`).
        iterations: IPOPT iteration count.
        solve_time_s: Wall time of the NLP solve [s] (excluding construction).
        nodes: Number of mesh intervals ``N``.
        substeps: RK4 steps per interval.
    """

    found: bool
    status: str
    tf: float
    t: FloatArray
    q: FloatArray
    v: FloatArray
    tau: FloatArray
    multipliers: FloatArray
    iterations: int
    solve_time_s: float
    nodes: int
    substeps: int = 1

    @property
    def costates(self) -> FloatArray:
        """Costate estimates ``lambda(t[1:])``, shape ``(N, 2n)`` (``H = 1 + lambda^T f``)."""
        return -self.multipliers

    def as_guess(self) -> Guess:
        """This solution as a :class:`Guess` (e.g. to warm-start a finer mesh)."""
        return Guess(tf=self.tf, t=self.t.copy(), q=self.q.copy(), v=self.v.copy(), tau=self.tau.copy())


def solve_direct(
    problem: TimeOptimalProblem,
    nodes: int = 100,
    guess: Guess | None = None,
    ipopt_options: dict[str, Any] | None = None,
    substeps: int = 1,
    warm: bool = False,
) -> DirectSolution:
    """Direct multiple shooting for the minimum-time problem.

    Decision variables: ``t_f``, the states at the ``N + 1`` nodes and one
    constant control per interval; ``h = t_f / N``.  Each interval is
    integrated with ``substeps`` RK4 steps.  Box bounds on ``q``/``v`` are
    imposed at the nodes.

    Args:
        problem: The problem.
        nodes: Number of intervals ``N`` (>= 2).
        guess: Initial guess (any grid); ``None`` -> :func:`default_guess`.
        ipopt_options: Extra options; keys without a ``"ipopt."`` prefix are
            treated as IPOPT options (``{"max_iter": 500}``).
        substeps: RK4 steps per interval (>= 1).
        warm: The guess is a (near-)optimal solution, e.g. of a coarser mesh:
            start IPOPT with a small barrier parameter and small bound pushes.
            (With IPOPT's default start, a near-optimal bang-bang guess is
            pushed into the interior of the torque box and may end in a
            different, worse local optimum.)

    Returns:
        A :class:`DirectSolution`.  Never raises for a non-converged solve:
        failure is reported in ``found``/``status``.
    """
    nodes = int(nodes)
    substeps = int(substeps)
    if nodes < 2:
        raise ProblemDefinitionError(f"nodes: need >= 2 intervals, got {nodes}")
    if substeps < 1:
        raise ProblemDefinitionError(f"substeps: need >= 1, got {substeps}")
    n = problem.n
    nx = 2 * n
    if guess is None:
        guess = default_guess(problem, nodes)
    tf0, x0g, u0g = _guess_on_mesh(problem, guess, nodes)

    step = _make_rk4_step(problem)
    interval = _make_interval(step, n, substeps)
    fmap = interval.map(nodes)
    tf = ca.MX.sym("tf")
    X = ca.MX.sym("X", nx, nodes + 1)
    U = ca.MX.sym("U", n, nodes)
    h = tf / nodes
    x_next = fmap(X[:, :-1], U, ca.repmat(h, 1, nodes))
    g = ca.vec(X[:, 1:] - x_next)
    w = ca.vertcat(tf, ca.vec(X), ca.vec(U))
    defaults: dict[str, Any] = {"ipopt.tol": 1e-9, "ipopt.max_iter": 3000}
    if warm:
        defaults.update(_WARM_IPOPT_OPTIONS)
    opts = _ipopt_options(defaults, ipopt_options)
    solver = ca.nlpsol("znw_direct", "ipopt", {"x": w, "f": tf, "g": g}, opts)

    lo, hi = problem.q_bounds
    vb = problem.v_bound
    xlb = np.tile(np.concatenate([lo, -vb])[:, None], (1, nodes + 1))
    xub = np.tile(np.concatenate([hi, vb])[:, None], (1, nodes + 1))
    xlb[:, 0] = xub[:, 0] = problem.x0
    xlb[:, -1] = xub[:, -1] = problem.xf
    ulb = np.tile(-problem.u_max[:, None], (1, nodes))
    uub = -ulb
    lbx = np.concatenate([[problem.tf_bounds[0]], xlb.ravel(order="F"), ulb.ravel(order="F")])
    ubx = np.concatenate([[problem.tf_bounds[1]], xub.ravel(order="F"), uub.ravel(order="F")])
    w0 = np.concatenate([[tf0], x0g.ravel(order="F"), u0g.ravel(order="F")])

    t_start = time.perf_counter()
    lam = np.zeros(nx * nodes)
    try:
        res = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", -1))
        wopt = np.asarray(res["x"], dtype=float).reshape(-1)
        lam = np.asarray(res["lam_g"], dtype=float).reshape(-1)
        found = bool(stats.get("success", False)) or status in _SUCCESS_STATUSES
        found = found and bool(np.all(np.isfinite(wopt)))
    except Exception as exc:  # noqa: BLE001 - report, never raise
        status = f"exception: {exc}"
        iterations = -1
        wopt = w0.copy()
        wopt[0] = np.nan
        found = False
    elapsed = time.perf_counter() - t_start

    tf_opt = float(wopt[0])
    xs = wopt[1 : 1 + nx * (nodes + 1)].reshape((nx, nodes + 1), order="F")
    us = wopt[1 + nx * (nodes + 1) :].reshape((n, nodes), order="F")
    t_grid = np.linspace(0.0, tf_opt, nodes + 1) if math.isfinite(tf_opt) else np.full(nodes + 1, np.nan)
    logger.info(
        "solve_direct: N=%d status=%s tf=%.10g iter=%d time=%.3fs",
        nodes, status, tf_opt, iterations, elapsed,
    )
    return DirectSolution(
        found=found,
        status=status,
        tf=tf_opt,
        t=t_grid,
        q=xs[:n].T.copy(),
        v=xs[n:].T.copy(),
        tau=us.T.copy(),
        multipliers=lam.reshape((nx, nodes), order="F").T.copy(),
        iterations=iterations,
        solve_time_s=elapsed,
        nodes=nodes,
        substeps=substeps,
    )


# --------------------------------------------------------------------------- #
# Switching structure
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class Arc:
    """One arc of a joint's control: ``kind`` on ``[t_start, t_end]`` [s].

    ``kind`` is ``'+'`` (``tau = +u_max``), ``'-'`` (``tau = -u_max``) or
    ``'s'`` (unsaturated: interior of the bounds, e.g. singular or non-unique).
    """

    kind: ArcKind
    t_start: float
    t_end: float

    @property
    def duration(self) -> float:
        """``t_end - t_start`` [s]."""
        return self.t_end - self.t_start


def pattern(arcs: Sequence[Arc]) -> str:
    """The arc kinds of one joint as a string, e.g. ``"-+-"`` or ``"+s-"``."""
    return "".join(a.kind for a in arcs)


def _sign(kind: str) -> float:
    return 1.0 if kind == "+" else -1.0


def _joint_arcs(r: FloatArray, t: FloatArray, tol: float, min_nodes: int) -> list[Arc]:
    """Arcs of one joint from its normalized controls ``r = tau / u_max`` (per interval)."""
    labels = np.where(r >= 1.0 - tol, "+", np.where(r <= -(1.0 - tol), "-", "s"))
    # runs: [kind, k0, k1 (exclusive), t_start, t_end]
    runs: list[list[Any]] = []
    for k, lab in enumerate(labels):
        if runs and runs[-1][0] == lab:
            runs[-1][2] = k + 1
            runs[-1][4] = t[k + 1]
        else:
            runs.append([str(lab), k, k + 1, t[k], t[k + 1]])

    def normalize() -> None:
        i = 0
        while i < len(runs) - 1:
            if runs[i][0] == runs[i + 1][0]:
                runs[i][2] = runs[i + 1][2]
                runs[i][4] = runs[i + 1][4]
                del runs[i + 1]
            else:
                i += 1

    while len(runs) > 1:
        best: int | None = None
        for i, run in enumerate(runs):
            length = run[2] - run[1]
            if length > min_nodes:
                continue
            left = runs[i - 1][0] if i > 0 else None
            right = runs[i + 1][0] if i < len(runs) - 1 else None
            if run[0] != "s" and not ((left in ("s", None)) and (right in ("s", None))):
                continue  # a short bang between bangs may be genuine: keep it
            if best is None or length < runs[best][2] - runs[best][1]:
                best = i
        if best is None:
            break
        i = best
        run = runs[i]
        left_run = runs[i - 1] if i > 0 else None
        right_run = runs[i + 1] if i < len(runs) - 1 else None
        if run[0] != "s":
            run[0] = "s"  # absorbed into the neighbouring unsaturated arc(s)
        elif left_run is None or right_run is None:
            other = right_run if left_run is None else left_run
            assert other is not None
            run[0] = other[0]
        elif left_run[0] == right_run[0]:
            run[0] = left_run[0]
        else:
            # a switch smeared over the run: place it where the impulse matches
            r_mean = float(np.mean(r[run[1] : run[2]]))
            s_l, s_r = _sign(left_run[0]), _sign(right_run[0])
            alpha = float(np.clip((r_mean - s_r) / (s_l - s_r), 0.0, 1.0))
            t_switch = run[3] + alpha * (run[4] - run[3])
            left_run[4] = t_switch
            left_run[2] = run[2]
            right_run[3] = t_switch
            del runs[i]
        normalize()
    return [Arc(kind=run[0], t_start=float(run[3]), t_end=float(run[4])) for run in runs]


def detect_structure(
    sol: DirectSolution,
    u_max: ArrayLike,
    tol: float = 1e-3,
    min_nodes: int = 2,
) -> list[list[Arc]]:
    """Switching structure of a direct solution: per joint, its sequence of arcs.

    Each control interval is labelled ``'+'`` if ``tau >= (1 - tol) u_max``,
    ``'-'`` if ``tau <= -(1 - tol) u_max`` and ``'s'`` otherwise.  Runs of at
    most ``min_nodes`` intervals are then merged, shortest first:

    * a short ``'s'`` run between opposite bangs is a switch smeared over the
      mesh: it is removed and the switching time placed where the impulse of
      the ideal switch equals that of the discrete controls;
    * a short ``'s'`` run between equal bangs, or at either end, is absorbed by
      its neighbour(s);
    * a short bang touching only unsaturated runs (or the ends) is absorbed into
      the unsaturated arc (ringing of a singular arc);
    * a short bang between two bangs is kept (it may be genuine; if it is
      spurious, :func:`refine` collapses it to zero length).

    Args:
        sol: Direct solution.
        u_max: Torque bounds [N*m or N], shape ``(n,)`` or scalar.
        tol: Relative distance to the bound still counted as saturated.
        min_nodes: Longest run (in intervals) considered a transition artifact.

    Returns:
        ``structure[j]`` = list of :class:`Arc` covering ``[0, sol.tf]`` for joint ``j``.
    """
    tau = np.asarray(sol.tau, dtype=float)
    n = tau.shape[1]
    umax = _vector(u_max, n, "u_max")
    if not (0.0 <= tol < 1.0):
        raise StructureError(f"tol: must be in [0, 1), got {tol}")
    if not math.isfinite(sol.tf):
        raise StructureError("sol.tf: not finite (failed direct solve?)")
    t = np.asarray(sol.t, dtype=float)
    return [_joint_arcs(tau[:, j] / umax[j], t, tol, int(min_nodes)) for j in range(n)]


# --------------------------------------------------------------------------- #
# Refinement (switching-time optimization)
# --------------------------------------------------------------------------- #


@dataclass
class RefinedSolution:
    """Result of :func:`refine`.

    Attributes:
        found: ``True`` if IPOPT converged.
        status: IPOPT return status (or ``"exception: ..."``).
        tf: Final time [s].
        switching_times: Per joint, the times [s] between consecutive arcs of
            the refined structure (collapsed arcs removed).
        patterns: Per joint, the refined arc pattern (e.g. ``"-+"``).
        structure: Per joint, the refined :class:`Arc` list.
        input_patterns: Per joint, the patterns of the structure that was refined.
        phase_durations: Optimal phase durations [s], shape ``(P,)``.
        phase_kinds: Per phase, one kind character per joint (e.g. ``"+-s"``).
        collapsed_phases: Indices of phases whose duration went to ~0.
        spurious_arcs: ``(joint, arc index in the input structure)`` of the arcs
            whose total duration collapsed to ~0 (the detected structure had a
            spurious arc).
        t: Fine time grid [s] (every RK4 substep), shape ``(M+1,)``.
        q: Positions on ``t``, shape ``(M+1, n)``.
        v: Velocities on ``t``, shape ``(M+1, n)``.
        tau: Controls at the start of each substep, shape ``(M, n)``.
        terminal_defect: ``max |x(t_f) - x_f|`` when the optimal control is
            re-simulated with CVODES (rtol = atol = 1e-14, or 1e-12 BDF fallback): an estimate of the
            RK4 discretization error (NaN if the check was skipped or failed).
        iterations: IPOPT iteration count.
        solve_time_s: Wall time of the NLP solve [s].
        path_violation: Largest excess of ``q``/``v`` over their boxes on the
            fine grid [rad, m, rad/s or m/s] (0 when feasible).
    """

    found: bool
    status: str
    tf: float
    switching_times: list[list[float]]
    patterns: list[str]
    structure: list[list[Arc]]
    input_patterns: list[str]
    phase_durations: FloatArray
    phase_kinds: list[str]
    collapsed_phases: list[int]
    spurious_arcs: list[tuple[int, int]]
    t: FloatArray
    q: FloatArray
    v: FloatArray
    tau: FloatArray
    terminal_defect: float
    iterations: int
    solve_time_s: float
    path_violation: float = 0.0
    _phase_controls: list[list[FloatArray]] = field(default_factory=list, repr=False)

    def phase_control(self, p: int, s: float) -> FloatArray:
        """Control [N*m or N] of phase ``p`` at normalized phase time ``s`` in [0, 1]."""
        out = np.empty(len(self._phase_controls[p]))
        for j, nodes in enumerate(self._phase_controls[p]):
            nodes = np.asarray(nodes, dtype=float).reshape(-1)
            out[j] = nodes[0] if nodes.size == 1 else float(np.interp(s, np.linspace(0.0, 1.0, nodes.size), nodes))
        return out

    def control(self, t: float) -> FloatArray:
        """Optimal control ``tau(t)`` [N*m or N] of the refined solution (right-continuous)."""
        bounds = np.concatenate([[0.0], np.cumsum(self.phase_durations)])
        p = int(np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(self.phase_durations) - 1))
        d = self.phase_durations[p]
        return self.phase_control(p, 0.0 if d <= 0 else float(np.clip((t - bounds[p]) / d, 0.0, 1.0)))


def _structure_events(structure: Sequence[Sequence[Arc]], tf: float) -> list[tuple[float, int, int]]:
    """Every switch as ``(time [s], joint, index of the arc it ends)``, in time order (ties by joint)."""
    events: list[tuple[float, int, int]] = []
    for j, arcs in enumerate(structure):
        last = 0.0
        for a, arc in enumerate(arcs[:-1]):
            te = float(np.clip(arc.t_end, last, tf))
            events.append((te, j, a))
            last = te
    events.sort(key=lambda e: (e[0], e[1]))
    return events


def refine(
    problem: TimeOptimalProblem,
    structure: Sequence[Sequence[Arc]],
    direct_solution: DirectSolution,
    substeps_per_phase: int = 80,
    controls_per_phase: int | None = None,
    ipopt_options: dict[str, Any] | None = None,
    collapse_tol: float = 1e-6,
    verify: bool = True,
    path_constraints: Literal["nodes", "substeps"] = "substeps",
    defect_tol: float | None = 1e-8,
    max_doublings: int = 2,
) -> RefinedSolution:
    """Switching-time refinement of a detected structure.

    The horizon is cut into phases at the union of all joints' switching times
    (ties broken by joint index; the order of the switches is fixed by the
    structure).  The decision variables are

    * the phase durations ``d_p >= 0`` [s] (``t_f = sum d_p``);
    * only where a joint is on an ``'s'`` arc: its control values on the nodes
      of a piecewise-linear (in time), continuous-along-the-arc control,
      bounded by ``u_max``; on ``'+'``/``'-'`` arcs the control is fixed at
      ``+-u_max``;
    * the states at the start of every control piece (multiple shooting, with
      continuity constraints), initialized from the direct solution.

    Each phase is integrated with fixed-size RK4 steps: ``substeps_per_phase``
    per phase on average, allocated in proportion to the guessed phase
    durations (at least ``max(4, substeps_per_phase // 8)`` per phase and 2 per
    control piece).  On bang-bang structures the integration
    is the only approximation (RK4 error ~ (d_p/substeps)^4; ``t_f`` typically
    to 1e-10 relative with the default).  Terminal state and ``tf_bounds`` are
    enforced; ``t_f`` is minimized.

    Args:
        problem: The problem.
        structure: Per joint, arcs covering ``[0, direct_solution.tf]`` (from
            :func:`detect_structure`).
        direct_solution: Provides the initial guess (durations, free controls,
            states).
        substeps_per_phase: Average number of RK4 steps per phase.
        controls_per_phase: Control pieces per phase on phases where some joint
            is unsaturated; ``None``: as many as direct mesh intervals in the
            phase, clipped to ``[8, 64]``.
        ipopt_options: Extra IPOPT options (see :func:`solve_direct`).
        collapse_tol: A phase (or arc) shorter than ``collapse_tol * t_f`` is
            reported as collapsed (spurious).
        verify: Re-simulate the optimal control with CVODES and report
            :attr:`RefinedSolution.terminal_defect`.
        path_constraints: Where the ``q``/``v`` boxes are imposed:
            ``"substeps"`` (every RK4 substep: the reported trajectory is
            feasible, but on state-constrained arcs the finite control
            parametrization makes ``t_f`` slightly conservative and the NLP
            degenerate/slower) or ``"nodes"`` (shooting nodes only, like the
            direct method: faster, ``t_f`` slightly optimistic; see
            :attr:`RefinedSolution.path_violation`).
        defect_tol: If the CVODES terminal defect (max-abs, state units)
            exceeds this, the refinement is repeated with twice the substeps,
            at most ``max_doublings`` times (``None``: never).
        max_doublings: See ``defect_tol``.

    Returns:
        A :class:`RefinedSolution`; never raises for a non-converged solve.
    """
    n = problem.n
    if len(structure) != n:
        raise StructureError(f"structure: expected {n} joints, got {len(structure)}")
    for j, arcs in enumerate(structure):
        if len(arcs) == 0:
            raise StructureError(f"structure[{j}]: empty arc list")
        for arc in arcs:
            if arc.kind not in ("+", "-", "s"):
                raise StructureError(f"structure[{j}]: unknown arc kind {arc.kind!r}")
    if not math.isfinite(direct_solution.tf):
        raise StructureError("direct_solution.tf: not finite (failed direct solve?)")
    if path_constraints not in ("nodes", "substeps"):
        raise StructureError(f"path_constraints: expected 'nodes' or 'substeps', got {path_constraints!r}")
    substeps_per_phase = max(1, int(substeps_per_phase))
    tf_d = float(direct_solution.tf)

    events = _structure_events(structure, tf_d)
    n_phases = len(events) + 1
    times = np.array([0.0] + [e[0] for e in events] + [tf_d])
    arc_idx = np.zeros((n_phases, n), dtype=int)
    cur = np.zeros(n, dtype=int)
    for p in range(n_phases):
        arc_idx[p] = cur
        if p < n_phases - 1:
            cur[events[p][1]] += 1
    kinds = [[structure[j][arc_idx[p, j]].kind for j in range(n)] for p in range(n_phases)]
    d0 = np.maximum(np.diff(times), 0.0)
    h_direct = tf_d / max(direct_solution.nodes, 1)
    # RK4 steps per phase: substeps_per_phase on average, in proportion to the
    # guessed durations (uniform step size), at least max(4, S // 8) per phase
    min_steps = max(4, substeps_per_phase // 8)
    steps_of = [
        max(min_steps, round(substeps_per_phase * n_phases * d0[p] / max(tf_d, 1e-300))) for p in range(n_phases)
    ]
    pieces_of: list[int] = []
    for p in range(n_phases):
        if not any(k == "s" for k in kinds[p]):
            pieces_of.append(1)
        elif controls_per_phase is not None:
            pieces_of.append(max(1, int(controls_per_phase)))
        else:  # at least the resolution of the direct mesh, 8 <= pieces <= 64
            pieces_of.append(int(np.clip(math.ceil(d0[p] / h_direct - 1e-9), 8, 64)))

    # free control nodes on 's' arcs: joint j, arc a -> (symbol, first phase)
    ctrl_syms: list[ca.MX] = []
    ctrl_lb: list[FloatArray] = []
    ctrl_ub: list[FloatArray] = []
    ctrl_guess: list[FloatArray] = []
    node_of: dict[tuple[int, int], tuple[ca.MX, int]] = {}  # (p, j) -> (arc symbol, offset)
    t_mid = 0.5 * (direct_solution.t[:-1] + direct_solution.t[1:])
    for j in range(n):
        for a, arc in enumerate(structure[j]):
            if arc.kind != "s":
                continue
            phases = [p for p in range(n_phases) if arc_idx[p, j] == a]
            n_nodes = sum(pieces_of[p] for p in phases) + 1
            sym = ca.MX.sym(f"c_{j}_{a}", n_nodes)
            ctrl_syms.append(sym)
            ctrl_lb.append(np.full(n_nodes, -problem.u_max[j]))
            ctrl_ub.append(np.full(n_nodes, problem.u_max[j]))
            t_nodes = np.concatenate(
                [np.linspace(times[p], times[p + 1], pieces_of[p] + 1)[:-1] for p in phases]
                + [[times[phases[-1] + 1]]]
            )
            # sample the direct controls from inside the arc only, so that the
            # junction nodes do not average the neighbouring bang value in
            inside = (t_mid >= arc.t_start) & (t_mid <= arc.t_end)
            if np.any(inside):
                guess_u = np.interp(t_nodes, t_mid[inside], direct_solution.tau[inside, j])
            else:
                guess_u = np.interp(t_nodes, t_mid, direct_solution.tau[:, j])
            ctrl_guess.append(np.clip(guess_u, -problem.u_max[j], problem.u_max[j]))
            offset = 0
            for p in phases:
                node_of[(p, j)] = (sym, offset)
                offset += pieces_of[p]

    d = ca.MX.sym("d", n_phases)
    lo, hi = problem.q_bounds
    vb = problem.v_bound
    box_lo = np.concatenate([lo, -vb])
    box_hi = np.concatenate([hi, vb])
    step = _make_rk4_step(problem)
    acc_cache: dict[int, ca.Function] = {}
    # Multiple shooting: a state variable at the start of every control piece
    # (except t = 0), continuity constraints between pieces.  The initial
    # guess interpolates the direct solution's states, so the refinement
    # starts close to feasibility even when the open-loop dynamics are
    # sensitive (single shooting over the whole horizon is not robust).
    node_syms: list[ca.MX] = []
    node_guess: list[FloatArray] = []
    defects: list[ca.MX] = []
    x_dir = np.hstack([direct_solution.q, direct_solution.v])
    x = ca.MX(problem.x0)
    states: list[ca.MX] = [x]
    steps_h: list[ca.MX] = []
    ctrl_cols: list[ca.MX] = []
    for p in range(n_phases):
        pieces = pieces_of[p]
        k_steps = max(2 if pieces > 1 else 1, math.ceil(steps_of[p] / pieces))
        if k_steps not in acc_cache:
            acc_cache[k_steps] = step.mapaccum("phase_acc", k_steps)
        acc = acc_cache[k_steps]
        frac_a = ca.DM(np.arange(k_steps).reshape(1, -1) / k_steps)
        frac_b = ca.DM(np.arange(1, k_steps + 1).reshape(1, -1) / k_steps)
        h = d[p] / (pieces * k_steps)
        for m in range(pieces):
            if p > 0 or m > 0:
                xn = ca.MX.sym(f"x_{p}_{m}", 2 * n)
                t_node = times[p] + d0[p] * m / pieces
                node_guess.append(
                    np.clip([np.interp(t_node, direct_solution.t, x_dir[:, r]) for r in range(2 * n)], box_lo, box_hi)
                )
                node_syms.append(xn)
                defects.append(x - xn)
                x = xn
            rows_a: list[ca.MX] = []
            rows_b: list[ca.MX] = []
            for j in range(n):
                if kinds[p][j] == "s":
                    sym, off = node_of[(p, j)]
                    c0, c1 = sym[off + m], sym[off + m + 1]
                    rows_a.append(c0 + (c1 - c0) * frac_a)
                    rows_b.append(c0 + (c1 - c0) * frac_b)
                else:
                    val = _sign(kinds[p][j]) * problem.u_max[j]
                    rows_a.append(ca.MX(ca.DM.ones(1, k_steps) * val))
                    rows_b.append(ca.MX(ca.DM.ones(1, k_steps) * val))
            ua = ca.vertcat(*rows_a)
            ub = ca.vertcat(*rows_b)
            xs = acc(x, ua, ub, ca.repmat(h, 1, k_steps))
            states.append(xs)
            ctrl_cols.append(ua)
            steps_h.append(ca.repmat(h, k_steps, 1))
            x = xs[:, -1]

    x_all = ca.horzcat(*states)
    w = ca.vertcat(d, *ctrl_syms, *node_syms)
    tf_expr = ca.sum1(d)
    n_def = 2 * n * len(defects)
    g_parts: list[ca.MX] = [x - problem.xf, *defects, tf_expr]
    lbg_parts: list[FloatArray] = [np.zeros(2 * n), np.zeros(n_def), np.array([problem.tf_bounds[0]])]
    ubg_parts: list[FloatArray] = [np.zeros(2 * n), np.zeros(n_def), np.array([problem.tf_bounds[1]])]
    n_cols = x_all.shape[1]
    for r in range(2 * n if path_constraints == "substeps" else 0):
        if math.isfinite(box_lo[r]) or math.isfinite(box_hi[r]):
            g_parts.append(x_all[r, 1:-1].T)
            lbg_parts.append(np.full(n_cols - 2, box_lo[r]))
            ubg_parts.append(np.full(n_cols - 2, box_hi[r]))
    g = ca.vertcat(*g_parts)
    nlp = {"x": w, "f": tf_expr, "g": g}
    base = {"ipopt.tol": 1e-12, "ipopt.acceptable_tol": 1e-9, "ipopt.max_iter": 500, "ipopt.constr_viol_tol": 1e-11}
    # The direct solution is close to the optimum: start IPOPT with a small
    # barrier parameter and small bound pushes (a "warm" interior-point start),
    # which keeps active state-constrained arcs from being pushed into a worse
    # local optimum.  Fall back to IPOPT's default start if that fails.
    warm = dict(base)
    warm.update({"ipopt.mu_init": 1e-6, "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8,
                 "ipopt.slack_bound_push": 1e-8, "ipopt.slack_bound_frac": 1e-8})
    attempts = [("warm", _ipopt_options(warm, ipopt_options)), ("cold", _ipopt_options(base, ipopt_options))]

    w0 = np.concatenate([d0, *ctrl_guess, *node_guess])
    lbx = np.concatenate([np.zeros(n_phases), *ctrl_lb, np.tile(box_lo, len(node_syms))])
    ubx = np.concatenate([np.full(n_phases, problem.tf_bounds[1]), *ctrl_ub, np.tile(box_hi, len(node_syms))])
    lbg = np.concatenate(lbg_parts)
    ubg = np.concatenate(ubg_parts)

    t_start = time.perf_counter()
    status, iterations, wopt, found = "not solved", 0, w0.copy(), False
    for label, opts in attempts:
        try:
            solver = ca.nlpsol("znw_refine", "ipopt", nlp, opts)
            res = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            stats = solver.stats()
            status = str(stats.get("return_status", "unknown"))
            iterations += int(stats.get("iter_count", 0))
            wopt = np.asarray(res["x"], dtype=float).reshape(-1)
            found = (bool(stats.get("success", False)) or status in _SUCCESS_STATUSES) and bool(
                np.all(np.isfinite(wopt))
            )
        except Exception as exc:  # noqa: BLE001 - report, never raise
            status = f"exception: {exc}"
            wopt = w0.copy()
            found = False
        if found:
            break
        logger.info("refine: %s start failed (%s)", label, status)
    elapsed = time.perf_counter() - t_start

    durations = np.maximum(wopt[:n_phases], 0.0)
    tf = float(np.sum(durations))
    ctrl_vals: dict[int, FloatArray] = {}
    offset = n_phases
    for sym in ctrl_syms:
        ctrl_vals[id(sym)] = wopt[offset : offset + sym.numel()]
        offset += sym.numel()

    # per-phase control nodes (numeric)
    phase_controls: list[list[FloatArray]] = []
    for p in range(n_phases):
        row: list[FloatArray] = []
        for j in range(n):
            if kinds[p][j] == "s":
                sym, off = node_of[(p, j)]
                row.append(ctrl_vals[id(sym)][off : off + pieces_of[p] + 1].copy())
            else:
                row.append(np.full(2, _sign(kinds[p][j]) * problem.u_max[j]))
        phase_controls.append(row)

    # trajectory on the substep grid
    traj = ca.Function("traj", [w], [x_all, ca.vertcat(*steps_h), ca.horzcat(*ctrl_cols)])
    x_num, h_num, u_num = (np.asarray(o, dtype=float) for o in traj(wopt))
    t_fine = np.concatenate([[0.0], np.cumsum(h_num.reshape(-1))])
    with np.errstate(invalid="ignore"):
        excess = np.maximum(x_num - box_hi[:, None], box_lo[:, None] - x_num)
    path_violation = float(max(0.0, np.nanmax(excess))) if excess.size else 0.0

    # refined structure: drop collapsed phases/arcs
    thr = collapse_tol * max(tf, 1e-300)
    collapsed = [p for p in range(n_phases) if durations[p] < thr]
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    refined_structure: list[list[Arc]] = []
    spurious: list[tuple[int, int]] = []
    for j in range(n):
        arcs_j: list[Arc] = []
        for a, arc in enumerate(structure[j]):
            phases = [p for p in range(n_phases) if arc_idx[p, j] == a]
            dur = float(sum(durations[p] for p in phases)) if phases else 0.0
            if dur < thr:
                if len(structure[j]) > 1:
                    spurious.append((j, a))
                continue
            t0 = float(bounds[phases[0]])
            t1 = float(bounds[phases[-1] + 1])
            if arcs_j and arcs_j[-1].kind == arc.kind:
                arcs_j[-1] = Arc(arc.kind, arcs_j[-1].t_start, t1)
            else:
                arcs_j.append(Arc(arc.kind, t0, t1))
        if not arcs_j:
            arcs_j = [Arc(structure[j][0].kind, 0.0, tf)]
        # close the gaps left by collapsed arcs: switch at the gap's midpoint
        edges = [0.0] + [0.5 * (a.t_end + b.t_start) for a, b in zip(arcs_j[:-1], arcs_j[1:])] + [tf]
        arcs_j = [Arc(a.kind, edges[i], edges[i + 1]) for i, a in enumerate(arcs_j)]
        refined_structure.append(arcs_j)

    defect = float("nan")
    if verify and found:
        try:
            defect = _verify_cvodes(problem, durations, kinds, phase_controls, pieces_of)
        except Exception as exc:  # noqa: BLE001 - the check is diagnostic only
            logger.warning("refine: CVODES verification failed: %s", exc)
    if (
        found and defect_tol is not None and math.isfinite(defect) and defect > defect_tol
        and max_doublings > 0
    ):
        logger.info(
            "refine: terminal defect %.2g > %.2g with %d substeps per phase; doubling",
            defect, defect_tol, substeps_per_phase,
        )
        return refine(
            problem, structure, direct_solution, 2 * substeps_per_phase, controls_per_phase, ipopt_options,
            collapse_tol, verify, path_constraints, defect_tol, max_doublings - 1,
        )
    if spurious:
        logger.info("refine: spurious arcs collapsed to zero length: %s", spurious)
    if found and math.isfinite(defect) and defect_tol is not None and defect > defect_tol:
        logger.warning("refine: terminal defect %.3g under CVODES; increase substeps_per_phase", defect)
    logger.info(
        "refine: status=%s tf=%.12g phases=%d collapsed=%s iter=%d time=%.3fs defect=%.2g",
        status, tf, n_phases, collapsed, iterations, elapsed, defect,
    )
    return RefinedSolution(
        found=found,
        status=status,
        tf=tf,
        switching_times=[[a.t_end for a in arcs[:-1]] for arcs in refined_structure],
        patterns=[pattern(arcs) for arcs in refined_structure],
        structure=refined_structure,
        input_patterns=[pattern(arcs) for arcs in structure],
        phase_durations=durations,
        phase_kinds=["".join(k) for k in kinds],
        collapsed_phases=collapsed,
        spurious_arcs=spurious,
        t=t_fine,
        q=x_num[:n].T.copy(),
        v=x_num[n:].T.copy(),
        tau=u_num.T.copy(),
        terminal_defect=defect,
        iterations=iterations,
        solve_time_s=elapsed,
        path_violation=path_violation,
        _phase_controls=phase_controls,
    )


_refine = refine


def _verify_cvodes(
    problem: TimeOptimalProblem,
    durations: FloatArray,
    kinds: list[list[str]],
    phase_controls: list[list[FloatArray]],
    pieces_of: list[int],
) -> float:
    """Re-simulate the phase-wise control law with CVODES; return ``max |x(tf) - xf|``.

    Tries Adams/functional iteration at rtol = atol = 1e-14 (non-stiff rigid
    bodies), then BDF/Newton at 1e-12.
    """
    n = problem.n
    x = ca.MX.sym("x", 2 * n)
    s = ca.MX.sym("s")
    p = ca.MX.sym("p", 1 + 2 * n)
    h, ua, ub = p[0], p[1 : 1 + n], p[1 + n :]
    u = ua + s * (ub - ua)
    ode = h * ca.vertcat(x[n:], _call_dynamics(problem.dynamics, x[:n], x[n:], u))
    dae = {"x": x, "t": s, "p": p, "ode": ode}
    attempts: list[dict[str, Any]] = [
        {"abstol": 1e-14, "reltol": 1e-14, "max_num_steps": 500000,
         "linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
        {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 500000},
    ]
    last_exc: Exception | None = None
    for opts in attempts:
        sim = ca.integrator("znw_verify", "cvodes", dae, 0.0, 1.0, opts)
        try:
            return _simulate_phases(problem, sim, durations, kinds, phase_controls, pieces_of)
        except Exception as exc:  # noqa: BLE001 - retry with the stiff settings
            last_exc = exc
    raise OcpError(f"CVODES verification failed: {last_exc}")


def _simulate_phases(
    problem: TimeOptimalProblem,
    sim: ca.Function,
    durations: FloatArray,
    kinds: list[list[str]],
    phase_controls: list[list[FloatArray]],
    pieces_of: list[int],
) -> float:
    n = problem.n
    xk = problem.x0.copy()
    for ph, dur in enumerate(durations):
        if dur <= 0.0:
            continue
        pieces = pieces_of[ph]
        for m in range(pieces):
            ua_v = np.empty(n)
            ub_v = np.empty(n)
            for j in range(n):
                nodes = phase_controls[ph][j]
                if kinds[ph][j] == "s":
                    ua_v[j], ub_v[j] = nodes[m], nodes[m + 1]
                else:
                    ua_v[j] = ub_v[j] = nodes[0]
            out = sim(x0=xk, p=np.concatenate([[dur / pieces], ua_v, ub_v]))
            xk = np.asarray(out["xf"], dtype=float).reshape(-1)
    return float(np.max(np.abs(xk - problem.xf)))


# --------------------------------------------------------------------------- #
# Multi-start driver and mesh study
# --------------------------------------------------------------------------- #


class LocalOptimum(NamedTuple):
    """A distinct local optimum of the direct problem: ``(tf [s], patterns per joint)``."""

    tf: float
    patterns: tuple[str, ...]


@dataclass
class OcpResult:
    """Result of :func:`solve`.

    Attributes:
        found: ``True`` if at least one direct solve converged.
        tf: Best final time [s] (refined if refinement succeeded, else direct).
        refined: Best refined solution (``None`` if not refined or failed).
        direct: Direct solution of the best local optimum (``None`` if none converged).
        structure: Switching structure of the best solution (refined if available).
        patterns: Per joint, the pattern of the best solution.
        local_optima: Distinct converged direct optima ``(tf, patterns)``,
            sorted by ``tf``; grouped by pattern and ``tf`` within ``tf_rtol``.
        refined_optima: Refined solutions of the optima that were refined
            (same order as the refined entries of ``local_optima``).
        direct_solutions: Every direct solution, one per guess (including failures).
        exact: ``True`` if ``tf`` comes from an accepted refinement (converged,
            not worse than its direct seed by more than ``accept_rtol``, path
            violation below ``1e-6``); ``False`` if it is a mesh-limited direct
            value.
    """

    found: bool
    tf: float
    refined: RefinedSolution | None
    direct: DirectSolution | None
    structure: list[list[Arc]]
    patterns: list[str]
    local_optima: list[LocalOptimum]
    refined_optima: list[RefinedSolution]
    direct_solutions: list[DirectSolution]
    exact: bool = False



def _swap_collapsed_switches(
    structure: Sequence[Sequence[Arc]], tf: float, collapsed: Sequence[int]
) -> list[list[Arc]] | None:
    """The structure with the order of the two switches around each collapsed phase swapped.

    :func:`refine` keeps the order of all switches.  When the direct mesh puts two
    near-simultaneous switches of *different* joints in the wrong order, the refinement
    drives the interior phase between them to zero length (a constrained optimum on
    ``d_p >= 0``, not an extremal).  Phase ``p`` lies between switch events ``p - 1`` and
    ``p`` (:func:`_structure_events`); if they belong to different joints, their switching
    times are exchanged around their midpoint.  Returns ``None`` when no collapsed interior
    phase separates two different joints.
    """
    events = _structure_events(structure, tf)
    new = [list(arcs) for arcs in structure]
    used: set[int] = set()
    changed = False
    for p in sorted(set(int(c) for c in collapsed)):
        if p < 1 or p > len(events) - 1 or (p - 1) in used or p in used:
            continue
        (ta, ja, aa), (tb, jb, ab) = events[p - 1], events[p]
        if ja == jb:
            continue  # a spurious arc of one joint, not an ordering problem
        mid = 0.5 * (ta + tb)
        eps = max(0.25 * (tb - ta), 1e-9 * tf)
        for j, a, t_new in ((ja, aa, mid + eps), (jb, ab, mid - eps)):
            lo = new[j][a].t_start
            hi = new[j][a + 1].t_end
            t_new = float(np.clip(t_new, lo, hi))
            new[j][a] = Arc(new[j][a].kind, lo, t_new)
            new[j][a + 1] = Arc(new[j][a + 1].kind, t_new, hi)
        used.update((p - 1, p))
        changed = True
    return new if changed else None


def _refine_reordering(
    problem: TimeOptimalProblem,
    structure: list[list[Arc]],
    direct_solution: DirectSolution,
    refine_options: dict[str, Any] | None,
    max_reorders: int,
) -> RefinedSolution:
    """:func:`refine`, repeated with swapped switch orders while that lowers ``t_f``.

    See :func:`_swap_collapsed_switches`; a swap is kept only if the refinement converges to a
    smaller ``t_f`` (by more than 1e-12 relative).
    """
    opts = refine_options or {}
    ref = _refine(problem, structure, direct_solution, **opts)
    for _ in range(max(0, int(max_reorders))):
        if not ref.found or not ref.collapsed_phases:
            break
        swapped = _swap_collapsed_switches(structure, float(direct_solution.tf), ref.collapsed_phases)
        if swapped is None:
            break
        cand = _refine(problem, swapped, direct_solution, **opts)
        if not cand.found or not cand.tf < ref.tf * (1.0 - 1e-12):
            logger.info("solve: swapping the switches around collapsed phases %s did not lower tf (%.12g vs %.12g)",
                        ref.collapsed_phases, cand.tf, ref.tf)
            break
        logger.info("solve: swapped the switches around collapsed phases %s: tf %.12g -> %.12g",
                    ref.collapsed_phases, ref.tf, cand.tf)
        structure, ref = swapped, cand
    return ref


def solve(
    problem: TimeOptimalProblem,
    nodes: int = 100,
    guesses: Sequence[Guess | None] | None = None,
    refine: bool = True,
    refine_all: bool = False,
    tf_rtol: float = 1e-3,
    substeps: int = 1,
    detect_tol: float = 1e-3,
    ipopt_options: dict[str, Any] | None = None,
    refine_options: dict[str, Any] | None = None,
    accept_rtol: float = 1e-6,
    max_reorders: int = 3,
) -> OcpResult:
    """Multi-start direct solve, local-optimum grouping and refinement.

    Args:
        problem: The problem.
        nodes: Mesh intervals of the direct solves.
        guesses: Initial guesses (``None`` entries -> :func:`default_guess`);
            ``None`` -> a single default guess.
        refine: Refine the best optimum with :func:`refine`.
        refine_all: Refine every distinct optimum (the best is then the lowest
            refined ``t_f``).
        tf_rtol: Relative ``t_f`` tolerance under which two direct optima with
            equal patterns are considered the same.
        substeps: RK4 steps per interval of the direct solves.
        detect_tol: ``tol`` of :func:`detect_structure`.
        ipopt_options: Extra IPOPT options for the direct solves.
        refine_options: Keyword arguments passed to :func:`refine`.
        accept_rtol: A refinement whose ``t_f`` exceeds its direct seed's by
            more than this relative amount is rejected (its structure was
            wrong; the refined solution is still listed in ``refined_optima``).
        max_reorders: When a refinement collapses the phase between switches of
            two different joints (the direct mesh ordered them wrongly), swap
            them and refine again, at most this many times, keeping a swap only
            if it lowers ``t_f`` (0: never).

    Returns:
        An :class:`OcpResult`.
    """
    starts: list[Guess | None] = list(guesses) if guesses is not None else [None]
    if not starts:
        starts = [None]
    directs = [solve_direct(problem, nodes, g, ipopt_options, substeps) for g in starts]

    groups: list[tuple[LocalOptimum, DirectSolution, list[list[Arc]]]] = []
    for sol in sorted((s for s in directs if s.found), key=lambda s: s.tf):
        struct = detect_structure(sol, problem.u_max, tol=detect_tol)
        pats = tuple(pattern(a) for a in struct)
        if any(g[0].patterns == pats and abs(sol.tf - g[0].tf) <= tf_rtol * g[0].tf for g in groups):
            continue
        groups.append((LocalOptimum(sol.tf, pats), sol, struct))
    logger.info("solve: %d/%d starts converged, %d distinct optima", sum(s.found for s in directs),
                len(directs), len(groups))
    if not groups:
        return OcpResult(False, float("nan"), None, None, [], [], [], [], directs)

    refined_list: list[RefinedSolution] = []
    best_ref: RefinedSolution | None = None
    best_direct = groups[0][1]
    if refine:
        targets = groups if refine_all else groups[:1]
        for _, sol, struct in targets:
            ref = _refine_reordering(problem, struct, sol, refine_options, max_reorders)
            refined_list.append(ref)
            if not ref.found:
                continue
            if ref.tf > sol.tf * (1.0 + accept_rtol) or ref.path_violation > 1e-6:
                logger.warning(
                    "solve: refinement rejected (refined tf %.10g vs direct %.10g, path violation %.2g); "
                    "the detected structure %s is probably wrong", ref.tf, sol.tf, ref.path_violation,
                    ref.input_patterns,
                )
                continue
            if best_ref is None or ref.tf < best_ref.tf:
                best_ref = ref
                best_direct = sol
        if best_ref is None:
            logger.warning("solve: no refinement accepted; returning the direct (mesh-limited) optimum")
    if best_ref is not None:
        return OcpResult(True, best_ref.tf, best_ref, best_direct, best_ref.structure, list(best_ref.patterns),
                         [g[0] for g in groups], refined_list, directs, exact=True)
    struct0 = groups[0][2]
    return OcpResult(True, groups[0][1].tf, None, groups[0][1], struct0, [pattern(a) for a in struct0],
                     [g[0] for g in groups], refined_list, directs)


def mesh_study(
    problem: TimeOptimalProblem,
    nodes: Sequence[int] = (100, 200, 400),
    guess: Guess | None = None,
    warm_start: bool = True,
    ipopt_options: dict[str, Any] | None = None,
) -> dict[int, float]:
    """Direct ``t_f`` [s] for each mesh size (NaN where the solve failed).

    With ``warm_start`` each mesh is initialized from the previous converged
    solution with IPOPT's warm-start settings (meshes are solved in increasing
    order; a failed warm solve is retried from ``guess``).
    """
    out: dict[int, float] = {}
    current = guess
    warm = False
    for n_nodes in sorted(int(k) for k in nodes):
        sol = solve_direct(problem, n_nodes, current, ipopt_options, warm=warm)
        if warm and not sol.found:
            sol = solve_direct(problem, n_nodes, guess, ipopt_options)
        out[n_nodes] = sol.tf if sol.found else float("nan")
        if warm_start and sol.found:
            current = sol.as_guess()
            warm = True
    return out
