"""The time-optimal rest-to-rest problem: :class:`TimeOptimalProblem` and its validation.

.. math::

    \\min t_f \\quad \\text{s.t.}\\quad \\dot q = v,\\; \\dot v = f(q, v, \\tau),\\;
    |\\tau_i| \\le u_{\\max,i},\\; q(0) = q_0,\\; v(0) = 0,\\; q(t_f) = q_f,\\;
    v(t_f) = 0,\\; t_f \\in [t_{\\min}, t_{\\max}]

with optional box bounds on ``q`` and ``v``.  The dynamics are any CasADi
function ``a = f(q, v, tau)``; nothing here knows about robot arms.

Units: times in seconds, ``q`` in the generalized-coordinate units of the
dynamics (rad or m), ``v`` in those units per second, ``tau`` in N*m or N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import OcpError

__all__ = ["FloatArray", "ProblemDefinitionError", "TimeOptimalProblem", "as_vector"]

FloatArray = NDArray[np.float64]


class ProblemDefinitionError(OcpError, ValueError):
    """An argument of the time-optimal problem (or of a guess) is malformed."""



def as_vector(value: ArrayLike | None, n: int | None, name: str) -> FloatArray:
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
        inverse_dynamics: Optional CasADi inverse dynamics ``tau = g(q, v, a)`` of the same
            system (e.g. RNEA).  When given, the compiled NLPs (:mod:`ocp.compiled_nlp`) write
            each RK4 stage as the implicit residual ``g(q_s, v_s, a_s) - tau_s = 0`` (same
            discretization, far cheaper second derivatives than ``a_s - f(q_s, v_s, tau_s)``).
    """

    dynamics: ca.Function
    q0: FloatArray
    qf: FloatArray
    u_max: FloatArray
    q_lower: FloatArray | None = None
    q_upper: FloatArray | None = None
    v_max: FloatArray | None = None
    tf_bounds: tuple[float, float] = (1e-3, 1e3)
    inverse_dynamics: ca.Function | None = None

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
        self.q0 = as_vector(self.q0, None, "q0")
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
        self.qf = as_vector(self.qf, n, "qf")
        if not (np.all(np.isfinite(self.q0)) and np.all(np.isfinite(self.qf))):
            raise ProblemDefinitionError("q0/qf: must be finite")
        if np.all(self.q0 == self.qf):
            raise ProblemDefinitionError("qf: equals q0, the minimum time is zero")
        self.u_max = as_vector(self.u_max, n, "u_max")
        if np.any(~np.isfinite(self.u_max)) or np.any(self.u_max <= 0.0):
            raise ProblemDefinitionError(f"u_max: must be finite and > 0, got {self.u_max}")
        if self.q_lower is not None:
            self.q_lower = as_vector(self.q_lower, n, "q_lower")
        if self.q_upper is not None:
            self.q_upper = as_vector(self.q_upper, n, "q_upper")
        lo, hi = self.q_bounds
        if np.any(lo >= hi):
            raise ProblemDefinitionError(f"q_lower/q_upper: need q_lower < q_upper, got {lo} / {hi}")
        for name, q in (("q0", self.q0), ("qf", self.qf)):
            if np.any(q < lo) or np.any(q > hi):
                raise ProblemDefinitionError(f"{name}: outside the position bounds [{lo}, {hi}]")
        if self.v_max is not None:
            self.v_max = as_vector(self.v_max, n, "v_max")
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
