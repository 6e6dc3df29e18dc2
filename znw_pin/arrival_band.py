"""When a motion enters a joint-space arrival band: the effect of the thesis' 1e-4 rad arrival test.

The thesis (listing A.7) declares a joint arrived once ``|q − qf| < 1e-4`` rad and stops its clock
there. :func:`band_entry_time` measures, on our exact ZNW motion, the instant after which every
joint stays inside such a band for good; a printed t_f between that instant and the exact t_f is
explained by the arrival test alone.
"""

from __future__ import annotations

import numpy as np

from .arm import Arm
from .motion import simulate_policy

__all__ = ["band_entry_time"]


def band_entry_time(
    arm: Arm,
    q0: np.ndarray,
    qf: np.ndarray,
    switch_position: np.ndarray,
    tol: float = 1e-4,
    samples_per_segment: int = 4001,
) -> float:
    """Time, s, after which every joint of the ZNW motion stays within ``tol`` (rad or m) of ``qf``.

    Args:
        arm: The arm.
        q0, qf: Start and target configurations, rad or m.
        switch_position: ZNW switching positions, rad or m (nan: joint held, replaced by ``qf``).
        tol: Half-width of the arrival band, rad or m.
        samples_per_segment: Dense-output samples per integration segment.
    """
    q0 = np.asarray(q0, float)
    qf = np.asarray(qf, float)
    sw = np.where(np.isfinite(switch_position), switch_position, qf)
    r = simulate_policy(arm, q0, qf, sw, dense=True)
    t_enter = 0.0
    for seg in r.segments:
        tt = np.linspace(seg.t0, seg.t1, int(samples_per_segment))
        err = np.abs(seg.sol(tt)[: arm.n] - qf[:, None])
        outside = np.any(err >= tol, axis=0)
        if outside.any():
            t_enter = max(t_enter, float(tt[np.flatnonzero(outside)[-1]]))
    return t_enter
