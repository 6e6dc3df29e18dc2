"""Levenberg–Marquardt with Broyden's updates: the planner's restorations of equations by shooting.

:func:`secant_lm` drives ``g(z) = 0`` over the free entries of ``z`` with minimum-norm steps
``Δ = Jᵀ (J Jᵀ + μ I)⁻¹ (−g)`` (μ from 1e-6, /10 after a step taken, ×10 after a step refused, up to 1e6).
The Jacobian is a fresh one (the caller's, e.g. forward differences: one shot per unknown) at the first
iterate and after a step that a secant Jacobian failed to make; after every step taken it gets
Broyden's rank-one update, for no shot beyond the step's own. Used by the NLP's restorations of the
terminal equations (:func:`ocp.near_min_time.nlp.restore_terminal`, with the plan's order projection
and steps of at most t_f/4) and by the ramp stage's transfer (:mod:`ocp.near_min_time.ramps`, the coast
speeds clipped into their box).

Residuals and Jacobians of runaway shots can pass the floating-point range: their norms are then inf, a
step from them is not finite and is refused, and nothing warns.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["secant_lm", "LM_STALL"]

#: :func:`secant_lm` stops (by default) when its residual norm has not halved over this many steps. Measured with
#: Broyden's update on the planner's random moves (seed 0: 10 UR5-6, 6 Panda-7): 20 keeps every plan; 10
#: loses two of the six Panda moves, 15 one of the first three.
LM_STALL = 20


def secant_lm(residual: Callable[[np.ndarray], np.ndarray], jacobian: Callable[[np.ndarray], np.ndarray],
              z: np.ndarray, tol: float, iterations: int, *, cols: slice = slice(None),
              project: Callable[[np.ndarray], np.ndarray] | None = None,
              max_step: Callable[[np.ndarray], float] | None = None, secant: bool = True,
              stall: int = LM_STALL) -> np.ndarray:
    """``z`` moved toward ``residual(z) = 0`` (module docstring), at most ``iterations`` steps.

    Args:
        residual: ``g(z)``.
        jacobian: A fresh ``∂g/∂z`` at ``z`` (all columns; ``cols`` are taken from it).
        z: Start.
        tol: Stops once ``max |g| <= 0.1 tol``.
        iterations: Most steps.
        cols: The free entries of ``z`` (the others are kept).
        project: Applied to every trial point (default: none).
        max_step: ``max |Δ|`` allowed at ``z`` (default: any).
        secant: Broyden's update between fresh Jacobians (False: a fresh one at every iterate).
        stall: Stops when the residual norm has not halved over this many steps (a local minimum).

    Returns:
        The last point taken (the start when no step lowered ``|g|``).
    """
    mu = 1e-6
    g = residual(z)
    J: np.ndarray | None = None
    fresh = False
    with np.errstate(over="ignore", invalid="ignore"):  # (runaway shots: module docstring)
        norms = [float(np.linalg.norm(g))]
        for _ in range(int(iterations)):
            if np.max(np.abs(g)) <= 0.1 * tol:
                break
            if len(norms) > stall and norms[-1] > 0.5 * norms[-1 - stall]:
                break
            if J is None or not secant:
                J = np.array(jacobian(z)[:, cols], float)
                fresh = True
            if not np.all(np.isfinite(J)):
                break
            try:
                free = J.T @ np.linalg.solve(J @ J.T + mu * np.eye(J.shape[0]), -g)
            except np.linalg.LinAlgError:
                break
            if not np.all(np.isfinite(free)):  # entries beyond the floating-point range (shots that failed)
                if fresh:
                    break
                J = None  # a secant Jacobian's: a fresh one
                continue
            step = np.zeros(z.size)
            step[cols] = free
            if max_step is not None:
                step *= min(1.0, max_step(z) / max(float(np.max(np.abs(step))), 1e-300))
            zn = z + step if project is None else project(z + step)
            gn = residual(zn)
            s = (zn - z)[cols]
            ss = float(s @ s)
            if secant and ss > 0.0 and np.all(np.isfinite(gn)):
                J += np.outer(gn - g - J @ s, s) / ss  # Broyden: the secant condition J s = gn - g
            if np.linalg.norm(gn) < np.linalg.norm(g):
                z, g, mu = zn, gn, max(mu / 10, 1e-12)
            elif not fresh:
                J = None  # a secant Jacobian's failed step: a fresh one, same damping
            else:
                mu *= 10
                if mu > 1e6:
                    break
            fresh = False
            norms.append(float(np.linalg.norm(g)))
    return z
