"""Piecewise integration of the saturated PD loop, one saturation pattern per segment.

Forward dynamics by ``pin.aba``, integrated by scipy's ``solve_ivp`` (DOP853). In a segment each
joint applies either u_i (unsaturated) or ±limit_i (saturated), a smooth right-hand side
(:class:`~znw_pin.pd.law.PatternDynamics`), and the instants where an unsaturated |u_i| reaches its
bound, or a saturated u_i comes back inside it, are terminal integrator **events** (root finding on
the dense output, to about 1e-15 s). Integration restarts from each one with the new pattern, so no
step straddles a kink and DOP853 keeps its accuracy; a clipped right-hand side would make the
straddling step, and the event location read from it, ~1e-10 wrong. A grid check inside every
segment (spacing ``grid_dt``) catches a switch the event finder cannot see (two crossings inside
one step) and splits the segment there, so the applied torque stays within limit_i·(1 + 1e-12).
``max_step`` is a further guard against stepping over short saturation episodes.

Units: times s, positions rad or m, velocities rad/s or m/s, torques N·m or N.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .law import PatternDynamics, SaturatedPd, SwitchEvent, SwitchKey
from .motion import MotionSegment
from .result import SaturationEvent

__all__ = ["PiecewiseIntegrator", "MAX_SATURATION_EVENTS"]

#: Saturation kinks after which the integration is abandoned (chattering: something is badly wrong).
MAX_SATURATION_EVENTS = 100000
_FORCED = 1e-300  # event value forced at a segment start, on the side the crossing went to

#: A pattern change: (joint, bound ±1, entering the bound).
_Switch = tuple[int, int, bool]


class PiecewiseIntegrator:
    """Integrates the loop from rest at q0, segment by segment, and collects the saturation kinks.

    Call :meth:`run` with increasing horizons; it continues from where the last call stopped.

    Attributes:
        law: The saturated PD law.
        rtol, atol: DOP853 tolerances.
        grid_dt: Spacing of the missed-switch check, s.
        segments: The smooth pieces so far.
        events: The saturation kinks so far, in time order.
        t: Time reached, s.
        failure: Why the integration stopped early ("" while it has not).
        repairs: Segments split by the missed-switch check.
    """

    def __init__(self, law: SaturatedPd, q0: np.ndarray, rtol: float, atol: float, grid_dt: float) -> None:
        self.law = law
        self.rtol = rtol
        self.atol = atol
        self.grid_dt = grid_dt
        self.segments: list[MotionSegment] = []
        self.events: list[SaturationEvent] = []
        self.t = 0.0
        self.failure = ""
        self.repairs = 0
        self._y = np.concatenate([q0, np.zeros(law.n)])
        self._mode = law.initial_mode(q0)
        self._forced: dict[tuple[int, int], float] = {}

    def run(self, t_end: float, max_step: float) -> bool:
        """Integrate up to ``t_end`` s with steps ≤ ``max_step`` s; False when the integration failed."""
        self._forced = {}  # a new horizon starts afresh: no crossing to suppress
        while self.t < t_end:
            if not self._segment(t_end, max_step):
                return False
        return True

    def _segment(self, t_end: float, max_step: float) -> bool:
        """One segment from ``self.t`` under the current pattern; False when the integration failed."""
        law, t = self.law, self.t
        keys = law.switch_keys(self._mode)
        events = [SwitchEvent(law, key, t, self._forced.get(key[:2])) for key in keys]
        try:
            sol = solve_ivp(PatternDynamics(law, self._mode), (t, t_end), self._y, method="DOP853", rtol=self.rtol,
                            atol=self.atol, events=events, dense_output=True, max_step=max_step)
        except Exception as exc:  # noqa: BLE001 - integrator failure is reported, not raised
            self.failure = f"integrator raised {type(exc).__name__}: {exc}"
            return False
        if sol.status == -1:
            self.failure = f"integrator failed at t = {t:.6g} s: {sol.message}"
            return False
        t1 = float(sol.t[-1])
        switches = _event_switches(sol, keys)
        missed = self._missed_switch(sol.sol, t, t1) if t1 > t else None
        if missed is not None:
            t1 = missed[0]
            switches = [missed[1:]]
            self.repairs += 1
        if t1 > t:
            self.segments.append(MotionSegment(t, t1, sol.sol, self._mode.copy()))
        self._y = sol.sol(t1) if missed is not None else sol.y[:, -1].copy()
        if not switches:
            self.t = t_end
            return True
        self._switch(t1, switches)
        self.t = t1
        if len(self.events) > MAX_SATURATION_EVENTS:
            self.failure = f"more than {MAX_SATURATION_EVENTS} saturation switches (chattering?)"
            return False
        return True

    def _switch(self, t1: float, switches: list[_Switch]) -> None:
        """Change the pattern at t1 s and record the kinks (a touch undone at once is no kink)."""
        self._forced = {}
        self._mode = self._mode.copy()
        for i, b, entering in switches:
            entering = bool(entering)
            self._mode[i] = b if entering else 0
            self._forced[(i, b)] = (b if entering else -b) * _FORCED
            prev = next((e for e in reversed(self.events) if e.joint == i), None)
            if (prev is not None and prev.bound == b and prev.entering != entering
                    and t1 - prev.t <= 1e-12 * max(1.0, t1)):
                self.events.remove(prev)  # a touch of the bound undone at once (tangency): no switch
            else:
                self.events.append(SaturationEvent(t1, i, b, entering=entering))

    def _missed_switch(self, sol: Any, t0: float, t1: float) -> tuple[float, int, int, bool] | None:
        """A pattern change the event finder missed (two crossings inside one step): (t, joint, bound, entering)."""
        law, mode = self.law, self._mode
        k = max(2, int(math.ceil((t1 - t0) / self.grid_dt)) + 1)
        tt = np.linspace(t0, t1, k)[1:-1]
        if tt.size == 0:
            return None
        uu = law.commands(sol(tt))
        slack = 1e-12 * law.limit
        bad = ((mode == 0) & (np.abs(uu) > law.limit + slack)) | ((mode != 0) & (mode * uu < law.limit - slack))
        rows = np.flatnonzero(bad.any(axis=1))
        if rows.size == 0:
            return None
        j = int(rows[0])
        i = int(np.flatnonzero(bad[j])[0])
        b = int(np.sign(uu[j, i])) if mode[i] == 0 else int(mode[i])
        ta = t0 if j == 0 else float(tt[j - 1])
        try:
            tc = float(brentq(_switch_value_at, ta, float(tt[j]), args=(sol, law, i, b), xtol=1e-15,
                              rtol=4 * np.finfo(float).eps))
        except ValueError:
            tc = ta
        return tc, i, b, bool(mode[i] == 0)


def _switch_value_at(t: float, sol: Any, law: SaturatedPd, joint: int, bound: int) -> float:
    """u_joint − bound·limit_joint at time t on a segment's dense output."""
    return law.switch_value(sol(t), joint, bound)


def _event_switches(sol: Any, keys: list[SwitchKey]) -> list[_Switch]:
    """The pattern changes at a terminal event (every event within 1e-14 relative of the first one)."""
    if sol.status != 1:
        return []
    t_ev = min(float(te[0]) for te in sol.t_events if te.size)
    switches: list[_Switch] = []
    for k, te in enumerate(sol.t_events):
        if te.size and abs(float(te[0]) - t_ev) <= 1e-14 * max(1.0, t_ev):
            i, b, d = keys[k]
            switches.append((i, b, d == b))  # entering the upper bound = upward crossing of u − lim
    return switches
