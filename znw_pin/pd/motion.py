"""A simulated PD motion: the integrator's dense output, piecewise, one saturation pattern per segment.

The closed loop is integrated one saturation pattern at a time (see :mod:`znw_pin.pd.integrate`), so
the motion is a sequence of segments [t0, t1], each with its own dense output and its pattern (per
joint 0: applies the PD command, ±1: held at ±limit). :class:`PiecewiseMotion` evaluates the state
y = (q, q̇) anywhere in [0, t_end] and keeps it sampled on a grid that contains every segment
boundary (the grid the settling criterion searches for band crossings).

Units: times s, positions rad or m, velocities rad/s or m/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

__all__ = ["MotionSegment", "PiecewiseMotion", "segment_grid"]


class MotionSegment(NamedTuple):
    """One smooth piece of the motion.

    Attributes:
        t0, t1: Start and end, s.
        sol: Dense output: y(t) = (q, q̇), shape (2n,) or (2n, K) for t in [t0, t1].
        mode: Saturation pattern per joint (int, shape (n,)): 0 applies the PD command, ±1 the bound ±limit.
    """

    t0: float
    t1: float
    sol: Callable[[float | np.ndarray], np.ndarray]
    mode: np.ndarray


def segment_grid(segments: Sequence[MotionSegment], dt: float) -> np.ndarray:
    """Times over the segments, spacing ≤ dt (s), containing every segment boundary."""
    pieces = []
    for seg in segments:
        k = max(1, int(math.ceil((seg.t1 - seg.t0) / dt)))
        pieces.append(np.linspace(seg.t0, seg.t1, k + 1)[:-1])
    pieces.append(np.array([segments[-1].t1]))
    return np.concatenate(pieces)


@dataclass(frozen=True)
class PiecewiseMotion:
    """The simulated motion over [0, t_end], from the integrator's dense output.

    Attributes:
        segments: The smooth pieces, in time order, contiguous from t = 0.
        grid_dt: Largest spacing of the crossing-search grid, s.
        grid_t: That grid, shape (K,): spacing ≤ grid_dt, every segment boundary included.
        grid_y: The state on it, shape (2n, K): rows q (rad or m) then q̇ (rad/s or m/s).
    """

    segments: tuple[MotionSegment, ...]
    grid_dt: float
    grid_t: np.ndarray = field(init=False, repr=False)
    grid_y: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.segments:
            raise ValueError("no simulated segment to evaluate")
        grid_t = segment_grid(self.segments, self.grid_dt)
        object.__setattr__(self, "grid_t", grid_t)
        object.__setattr__(self, "grid_y", self.evaluate(grid_t))

    @property
    def t_end(self) -> float:
        """End of the simulation, s."""
        return float(self.segments[-1].t1)

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.segments[0].mode.size)

    def _segment_index(self, t: np.ndarray) -> np.ndarray:
        starts = np.array([seg.t0 for seg in self.segments])
        return np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.segments) - 1)

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """State y = (q, q̇) at times t (1-D array, s, within [0, t_end]); shape (2n, K).

        Raises:
            ValueError: a time outside the simulated interval.
        """
        t_end = self.segments[-1].t1
        if np.any(t < -1e-12) or np.any(t > t_end + 1e-9 * max(1.0, t_end)):
            raise ValueError(f"t outside the simulated interval [0, {t_end:g}] s")
        idx = self._segment_index(t)
        out = np.empty((2 * self.n, t.size))
        for k in np.unique(idx):
            sel = idx == k
            seg = self.segments[k]
            out[:, sel] = seg.sol(np.clip(t[sel], seg.t0, seg.t1))
        return out

    def state(self, t: float | Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) at time(s) t in [0, t_end] s; shapes (n,) each for a scalar t, else (K, n)."""
        tt = np.asarray(t, dtype=float)
        y = self.evaluate(np.atleast_1d(tt))
        n = self.n
        if tt.ndim == 0:
            return y[:n, 0].copy(), y[n:, 0].copy()
        return y[:n].T.copy(), y[n:].T.copy()

    def modes_at(self, t: np.ndarray) -> np.ndarray:
        """Saturation pattern in force at times t (1-D, s); shape (K, n)."""
        return np.array([seg.mode for seg in self.segments])[self._segment_index(t)]

    def saturated_time(self) -> np.ndarray:
        """Time each joint spends at a bound, s; shape (n,)."""
        total = np.zeros(self.n)
        for seg in self.segments:
            total += (seg.mode != 0) * (seg.t1 - seg.t0)
        return total
