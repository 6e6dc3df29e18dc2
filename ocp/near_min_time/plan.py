"""A bang-bang plan: per joint a first torque sign and its switching instants, and the final time.

Joint ``i`` applies ``τ_i(t) = σ_i·(−1)^{k(t)}·τ_max,i`` on ``[0, t_f]``, where ``k(t)`` is the number of
its switching instants ``≤ t`` and ``σ_i = ±1`` its first sign: every joint is saturated all the time
and all joints arrive together at ``t_f`` (the structure of the exact minimum-time motions of the
thesis arms). The phases of the plan are the intervals between consecutive instants of the union of
all joints' switches.

Units: times s, torques N·m or N.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["BangBangPlan"]


@dataclass
class BangBangPlan:
    """See the module docstring.

    Attributes:
        first_sign: σ_i = ±1 per joint, shape (n,).
        switches: Per joint, its switching instants in [0, t_f], s (sorted).
        tf: Final time, s.
    """

    first_sign: np.ndarray
    switches: list[np.ndarray]
    tf: float
    notes: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.switches)

    @property
    def sizes(self) -> list[int]:
        """Number of switches per joint."""
        return [len(s) for s in self.switches]

    def copy(self) -> BangBangPlan:
        """A deep copy."""
        return BangBangPlan(self.first_sign.copy(), [s.copy() for s in self.switches], float(self.tf), list(self.notes))

    # -- vector of unknowns ---------------------------------------------------------------------
    def to_vector(self) -> np.ndarray:
        """The unknowns ``z = (switches of joint 0, ..., of joint n−1, t_f)``, s."""
        return np.concatenate([np.asarray(s, float) for s in self.switches] + [[self.tf]])

    def with_vector(self, z: np.ndarray) -> BangBangPlan:
        """The plan of the same structure with the unknowns ``z``."""
        out, k = [], 0
        for m in self.sizes:
            out.append(np.sort(np.asarray(z[k:k + m], float)))
            k += m
        return BangBangPlan(self.first_sign.copy(), out, float(z[-1]), list(self.notes))

    def order_constraints(self) -> np.ndarray:
        """Matrix ``A`` with ``A z ≥ 0`` ⇔ ``0 ≤ t_i1 ≤ t_i2 ≤ … ≤ t_f`` for every joint."""
        m = sum(self.sizes) + 1
        rows, k = [], 0
        for size in self.sizes:
            for j in range(size):
                r = np.zeros(m)
                r[k + j] = 1.0
                if j > 0:
                    r[k + j - 1] = -1.0
                rows.append(r)
            if size:
                r = np.zeros(m)
                r[-1] = 1.0
                r[k + size - 1] = -1.0
                rows.append(r)
            k += size
        return np.array(rows) if rows else np.zeros((0, m))

    # -- phases ---------------------------------------------------------------------------------
    def phases(self, u_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Phase boundaries (P+1,) and the torque of every joint on each phase (P, n)."""
        tf = float(self.tf)
        pts = sorted({0.0, tf, *(min(max(float(t), 0.0), tf) for sw in self.switches for t in sw)})
        bounds = np.array(pts)
        mids = 0.5 * (bounds[:-1] + bounds[1:])
        tau = np.empty((len(mids), self.n))
        for i, sw in enumerate(self.switches):
            cnt = (np.asarray(sw)[:, None] <= mids[None, :]).sum(axis=0) if len(sw) else np.zeros(len(mids), int)
            tau[:, i] = (self.first_sign[i] * u_max[i]) * (1.0 - 2.0 * (cnt % 2))
        return bounds, tau

    def patterns(self) -> list[str]:
        """Per joint, the torque signs of its arcs in time order (arcs of zero length dropped)."""
        out = []
        for i, s in enumerate(self.switches):
            edges = np.concatenate([[0.0], np.clip(np.sort(s), 0.0, self.tf), [self.tf]])
            sign = self.first_sign[i]
            pat = ""
            for k in range(len(edges) - 1):
                if edges[k + 1] > edges[k]:
                    c = "+" if sign > 0 else "-"
                    if not pat or pat[-1] != c:
                        pat += c
                sign = -sign
            out.append(pat)
        return out

    # -- structure edits ------------------------------------------------------------------------
    def cleaned(self, tol: float) -> BangBangPlan:
        """Arcs shorter than ``tol`` (s) removed: an inner arc takes its two switches with it, a first
        arc flips σ_i, a last arc drops its switch."""
        sig = self.first_sign.copy()
        out = []
        for i, s in enumerate(self.switches):
            s = list(np.clip(np.sort(s), 0.0, self.tf))
            changed = True
            while changed and s:
                changed = False
                if s[0] <= tol:
                    s.pop(0)
                    sig[i] = -sig[i]
                    changed = True
                    continue
                if self.tf - s[-1] <= tol:
                    s.pop()
                    changed = True
                    continue
                for k in range(len(s) - 1):
                    if s[k + 1] - s[k] <= tol:
                        del s[k:k + 2]
                        changed = True
                        break
            out.append(np.array(s, float))
        return BangBangPlan(sig, out, float(self.tf), list(self.notes))

    def with_arc(self, joint: int, t: float, width: float) -> BangBangPlan:
        """The plan with an arc of the opposite sign, ``width`` s wide, centred on ``t`` in joint's control."""
        out = self.copy()
        a = float(np.clip(t - width / 2, 0.0, self.tf))
        b = float(np.clip(t + width / 2, 0.0, self.tf))
        if a <= 0.0:  # at the start: flip the first sign, switch back at b
            out.first_sign[joint] = -out.first_sign[joint]
            out.switches[joint] = np.sort(np.concatenate([[b], out.switches[joint]]))
        elif b >= self.tf:
            out.switches[joint] = np.sort(np.concatenate([out.switches[joint], [a]]))
        else:
            out.switches[joint] = np.sort(np.concatenate([out.switches[joint], [a, b]]))
        return out
