"""Initial guesses of the direct method: :class:`Guess`, :func:`default_guess`, :func:`estimate_tf`.

A guess is a trajectory on any time grid; :func:`guess_on_mesh` interpolates it
onto the uniform mesh of :func:`ocp.core.direct.solve_direct`.

Units: times in s, ``q`` in rad or m, ``v`` in rad/s or m/s, ``tau`` in N*m or N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .dynamics_memo import derived
from .problem import FloatArray, ProblemDefinitionError, TimeOptimalProblem
from .rk4 import call_dynamics

__all__ = ["Guess", "default_guess", "estimate_tf", "guess_on_mesh"]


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
    ``tau`` (rigid-body forward dynamics); ``f`` and ``df/dtau`` are evaluated mapped over the
    samples (the same numbers as one call each: a 100-node guess of the 2R arm 2.1 ms instead of
    6 ms for those calls alone).
    """
    n = problem.n
    fun = derived(problem.dynamics, "affine", lambda: _affine(problem.dynamics, n))
    tau = np.zeros_like(a)
    K = a.shape[0]
    a0s, jacs = fun.map(K)(np.asarray(q, float).T, np.asarray(v, float).T, np.zeros((n, K)))
    a0s, jacs = np.asarray(a0s, dtype=float), np.asarray(jacs, dtype=float)
    for k in range(K):
        try:
            tau[k] = np.linalg.solve(jacs[:, k * n:(k + 1) * n], a[k] - a0s[:, k])
        except np.linalg.LinAlgError:
            tau[k] = 0.0
    return np.clip(tau, -problem.u_max, problem.u_max)


def _affine(dyn: ca.Function, n: int) -> ca.Function:
    """``(q, v, tau) -> (f(q, v, tau), df/dtau)`` of the forward dynamics ``dyn``."""
    qs, vs, ts = ca.MX.sym("q", n), ca.MX.sym("v", n), ca.MX.sym("tau", n)
    acc = call_dynamics(dyn, qs, vs, ts)
    return ca.Function("affine", [qs, vs, ts], [acc, ca.jacobian(acc, ts)])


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


def guess_on_mesh(problem: TimeOptimalProblem, guess: Guess, nodes: int,
                  grid: FloatArray | None = None) -> tuple[float, FloatArray, FloatArray]:
    """Interpolate ``guess`` onto the mesh: ``(tf, X (2n, N+1), U (n, N))``.

    ``grid``: the mesh nodes as fractions of ``t_f`` (``N + 1`` values from 0 to 1; None: uniform).
    A piecewise-constant ``guess.tau`` gives each interval the value of the guess interval holding
    its midpoint.
    """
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
    sm = np.linspace(0.0, 1.0, nodes + 1) if grid is None else np.asarray(grid, dtype=float)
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
