"""Phase-by-phase re-simulation of a piecewise control law.

A minimum-time control switches at known instants.  :func:`integrate_phases` integrates the
motion one phase at a time, so that no integrator ever steps across a switch; what happens inside
a phase is a :data:`PhaseFlow`.  :func:`dop853_flow` is the SciPy DOP853 flow of a NumPy
acceleration function (used on ``pinocchio.aba`` by :mod:`ocp.phase_simulation` and
:func:`ocp.seeded.simulate_bang_bang`); the refinement's own terminal check uses a CasADi CVODES
flow (:mod:`ocp.core.verification`).

Units: times in s, states ``x = [q, v]`` in rad or m and rad/s or m/s, torques in N*m or N.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import bisect

import numpy as np
from scipy.integrate import OdeSolution, solve_ivp
from scipy.integrate._ivp.rk import Dop853DenseOutput

from ..exceptions import OcpError
from .problem import FloatArray

if TYPE_CHECKING:
    from .refine import RefinedSolution

__all__ = ["PhaseFlow", "PhaseMotion", "dop853_flow", "integrate_phases", "phase_law", "sample_dense", "point_dense"]

#: ``flow(p, t_start, t_end, x) -> (x(t_end), dense output on [t_start, t_end] or None)``: the
#: motion during phase ``p`` from state ``x`` at ``t_start`` [s]; raises :class:`OcpError` on failure.
PhaseFlow = Callable[[int, float, float, FloatArray], "tuple[FloatArray, Any]"]


@dataclass(frozen=True)
class PhaseMotion:
    """The re-simulated motion, phase by phase.

    Attributes:
        bounds: Phase boundaries [s], shape ``(P+1,)`` (``bounds[-1]`` = t_f).
        dense: Per phase of positive duration, the flow's dense output ``t -> (q, v)`` on
            ``[bounds[p], bounds[p+1]]`` (absent when the flow gives none).
        end_state: ``(q, v)`` at t_f [rad or m, rad/s or m/s].
    """

    bounds: FloatArray
    dense: dict[int, Any]
    end_state: FloatArray

    def tau(self, ref: RefinedSolution, p: int, t: float) -> FloatArray:
        """Control of ``ref`` in phase ``p`` at time ``t`` [s], N*m or N (one call; :meth:`law` for many)."""
        return phase_law(ref, self.bounds)(p, t)

    def law(self, ref: RefinedSolution) -> Callable[[int, float], FloatArray]:
        """``ref``'s control as ``tau = control(p, t)`` on these phase boundaries (:func:`phase_law`)."""
        return phase_law(ref, self.bounds)


def phase_law(ref: RefinedSolution, bounds: FloatArray) -> Callable[[int, float], FloatArray]:
    """``ref``'s control as ``tau = control(p, t)`` on the phase boundaries ``bounds`` [s], N*m or N."""
    starts = [float(b) for b in bounds[:-1]]
    lengths = [float(b) for b in np.diff(bounds)]
    phase_control = ref.phase_control

    def control(p: int, t: float) -> FloatArray:
        # the normalized phase time clipped to [0, 1] (as np.clip: NaN stays NaN; a phase of zero
        # length divides as NumPy does, to +-inf or NaN)
        d = lengths[p]
        s = (t - starts[p]) / d if d != 0.0 else float(np.divide(t - starts[p], d))
        return phase_control(p, min(max(s, 0.0), 1.0))

    return control


def sample_dense(dense: Any, t: FloatArray) -> FloatArray:
    """A phase's dense output ``t -> (q, v)`` at the times ``t`` [s], shape ``(2n, len(t))``: one call
    for SciPy's :class:`~scipy.integrate.OdeSolution` (the same values as one call per time), else one
    call per time."""
    t = np.asarray(t, dtype=float)
    if isinstance(dense, OdeSolution):
        return np.asarray(dense(t))
    return np.column_stack([dense(x) for x in t])


#: Up to this many state components :func:`point_dense` evaluates the polynomial in Python floats, one
#: component at a time (on more, one NumPy operation per row of all components is cheaper).
POINT_DENSE_FLOATS = 16


def point_dense(dense: Any) -> Callable[[float], FloatArray]:
    """``dense`` (a phase's dense output) as ``t -> (q, v)`` for one time ``t`` [s] at a time, for
    right-hand sides that read it at every stage (the costates of :mod:`ocp.pontryagin`).

    For SciPy's :class:`~scipy.integrate.OdeSolution` of DOP853 the segment search and the
    interpolant are evaluated here, with SciPy's arithmetic in SciPy's order (the same values to the
    bit): up to :data:`POINT_DENSE_FLOATS` components in Python floats (3.1 against 15.7 us for
    ``dense(t)`` on a 2-joint arm, whose array checks cost more than the polynomial for a few
    joints), above that with one NumPy operation per row; other dense outputs are called as they are."""
    if not (isinstance(dense, OdeSolution) and dense.interpolants
            and all(type(f) is Dop853DenseOutput and len(f.F) == 7 for f in dense.interpolants)):
        return dense
    ts = [float(x) for x in dense.ts_sorted]
    find = bisect.bisect_left if dense.side == "left" else bisect.bisect_right
    last = dense.n_segments - 1
    ascending = dense.ascending

    def segment(t: float) -> int:
        k = min(max(find(ts, t) - 1, 0), last)
        return k if ascending else last - k

    if dense.interpolants[0].y_old.size <= POINT_DENSE_FLOATS:
        # per segment: t_old, h and, per state component, the rows of F in SciPy's evaluation order
        # (reversed) and y_old, as Python floats
        segs = [(float(f.t_old), float(f.h), list(zip(*[r.tolist() for r in f.F[::-1]], f.y_old.tolist())))
                for f in dense.interpolants]

        def at(t: float) -> FloatArray:
            t_old, h, cols = segs[segment(t)]
            x = (t - t_old) / h
            u = 1.0 - x
            # SciPy: y = 0; then y += F[i]; y *= x or 1 - x in turn; y += y_old (IEEE double, element by element)
            return np.array([(((((((0.0 + r0) * x + r1) * u + r2) * x + r3) * u + r4) * x + r5) * u + r6) * x + y0
                             for r0, r1, r2, r3, r4, r5, r6, y0 in cols])

        return at
    rows_of = [(float(f.t_old), float(f.h), [np.array(r) for r in f.F[::-1]], f.y_old) for f in dense.interpolants]

    def at_rows(t: float) -> FloatArray:
        t_old, h, rows, y_old = rows_of[segment(t)]
        x = (t - t_old) / h
        y = rows[0] + 0.0  # (SciPy: zeros, then += the first row; -0.0 becomes +0.0 either way)
        y *= x
        for i in range(1, len(rows)):
            y += rows[i]
            y *= x if i % 2 == 0 else 1.0 - x
        y += y_old
        return y

    return at_rows


def integrate_phases(flow: PhaseFlow, x0: FloatArray, bounds: FloatArray) -> PhaseMotion:
    """Chain ``flow`` over the phases ``[bounds[p], bounds[p+1]]`` from ``x0``, skipping empty ones."""
    bounds = np.asarray(bounds, dtype=float)
    x = np.asarray(x0, dtype=float)
    dense: dict[int, Any] = {}
    for p in range(len(bounds) - 1):
        if not bounds[p + 1] > bounds[p]:
            continue
        x, out = flow(p, float(bounds[p]), float(bounds[p + 1]), x)
        if out is not None:
            dense[p] = out
    return PhaseMotion(bounds, dense, x)


def dop853_flow(accel: Callable[[FloatArray, FloatArray, FloatArray], FloatArray],
                control: Callable[[int, float], FloatArray],
                rtol: float = 1e-11, atol: float = 1e-12) -> PhaseFlow:
    """The DOP853 flow of ``v' = accel(q, v, control(p, t))`` with dense output.

    Args:
        accel: Forward dynamics ``a = accel(q, v, tau)`` on NumPy arrays [unit/s^2].
        control: ``tau = control(p, t)`` in phase ``p`` at time ``t`` [s], N*m or N.
        rtol, atol: Tolerances of :func:`scipy.integrate.solve_ivp`.
    """

    def flow(p: int, t_start: float, t_end: float, x: FloatArray) -> tuple[FloatArray, Any]:
        n = x.shape[0] // 2

        def rhs(t: float, y: FloatArray) -> FloatArray:
            return np.concatenate([y[n:], accel(y[:n], y[n:], control(p, t))])

        sol = solve_ivp(rhs, (t_start, t_end), x, method="DOP853", rtol=rtol, atol=atol, dense_output=True)
        if not sol.success:
            raise OcpError(f"re-simulation failed in phase {p} [{t_start:.4f}, {t_end:.4f}] s: {sol.message}")
        return sol.y[:, -1], sol.sol

    return flow
