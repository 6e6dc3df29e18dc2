"""A bang-bang plan with cruise arcs: per joint a first torque sign, its switching events, and t_f.

Joint ``i`` applies ``τ_i(t) = σ_i·(−1)^{k(t)}·τ_max,i`` on ``[0, t_f]``, where ``k(t)`` is the number of
its switching events before ``t`` and ``σ_i = ±1`` its first sign, and all joints arrive together at
t_f (the structure of the exact minimum-time motions of the thesis arms). An event is either

* a **switch** (``"s"``): one instant at which the torque changes sign, or
* a **cruise arc** (``"c"``): two instants, entry and exit, between which the joint is *locked*
  (``q̈_i = 0``; the velocity-limit boundary arc: the joint moves at ``±v_max,i`` with the torque
  that keeps its acceleration zero, given by the dynamics and checked against the bound, never
  clipped); the torque after the exit has the opposite sign of the one before the entry
  (accelerate, cruise, brake), or
* a **cruise arc keeping the sign** (``"k"``): the same, but the torque after the exit has the sign
  of the one before the entry (a boundary arc interrupted where holding the joint at v_max would
  need more than the bound: the joint saturates with the sign of the excess, slows below v_max,
  and rejoins the limit), or
* a **hold** (``"h"``, last event only): one instant, the arrival, from which the joint is locked
  until t_f (at rest at its target, with the holding torque; the ZNW structure: switch once, arrive,
  hold). Its rest is the terminal velocity equation itself (the velocity is constant while locked).
  A hold that is a joint's only event, on a joint whose start is its target (Δq_i = 0), is the joint
  **at rest** for the whole motion (:meth:`BangBangPlan.rest_joints`): its instant can only be 0 (a
  torque arc before it would leave the joint locked at a non-zero speed), and its terminal
  equations hold identically (the NLP pins the instant and drops them), or
* a **coast** (``"l"``, sign flipped after it, or ``"m"``, sign kept): two instants between which
  the joint is locked (``q̈_i = 0``, the torque from the dynamics, checked against the bound) at
  whatever speed it has at the entry, below its limit: no entry equation, the speed is set by the
  instants (accelerate, coast, brake; a coast at the limit is a cruise arc). Its arc letter in
  :meth:`BangBangPlan.patterns` is ``s`` (an unsaturated arc, as in the EMTC patterns), or
* a **rest** (``"r"``, sign kept): two instants between which the joint is locked *at rest*: its
  velocity at the entry is zero (an equation of the NLP, as a cruise arc's entry velocity is its
  limit), so it waits where it stopped, with the torque that holds it there (the dynamics; checked
  against the bound). The position hold of a joint at its position limit (a state constraint of
  order two, entered at rest). Its arc letter is ``s`` as well, or
* a **mixed arc** (``"x"``, sign kept): two instants between which the joint's torque is the one that
  holds a *partner* joint ``b`` (``partners[i]``: per mixed arc of joint ``i``, in time order,
  ``(b, s)``), locked on a cruise arc, with ``b``'s torque at ``s·τ_max,b`` (``s = ±1``): the masked
  solve with ``b``'s row in place of the joint's (:func:`~ocp.near_min_time.mixed_step.mixed_dynamics`).
  The joint is not locked: its acceleration comes from the dynamics. It serves where a helper joint's
  full torque would need more than the bound to hold the cruising bottleneck on its limit: the helper
  gives way just enough. In a phase where ``b`` is not locked the mixed arc has no effect (the joint
  applies its bang-bang torque there). Its arc letter is ``x``. Two mixed arcs with one partner at
  the same time are singular (the rollout fails), or
* a **level arc** (``"v"``, sign kept): three instants ``a ≤ m ≤ b``; on ``[a, b]`` the joint applies the
  constant interior torque ``α·τ_max,i`` with the level ``α = 2(m − a)/(b − a) − 1`` (0 where ``b = a``),
  so the level is an unknown of the NLP like the instants and their order keeps it in ``[−1, 1]``
  (:meth:`BangBangPlan.level_arcs`). The joint is not locked. It serves where a bang at full torque would
  drag another joint past its bound or limit (the ramp stage's transitions between the ramps). Its arc
  letter is ``v``; glued (``"V"``) it has two instants, ``m`` and ``b``. A joint with level arcs is not
  edited (:meth:`BangBangPlan.cleaned` and the structure edits leave it as it is), or
* an **acceleration arc** (``"a"``, sign kept): three instants ``a ≤ m ≤ b`` like a level arc's; on
  ``[a, b]`` the joint is locked to the constant acceleration ``α·A_i`` (``α`` from the instants as a
  level's, ``A_i = accel_scale[i]``), its torque from the dynamics (as a lock's: the masked solve with the
  locked joints' accelerations prescribed, :mod:`~ocp.near_min_time.mixed_step`) and checked against the
  bound. A coast is the acceleration arc with ``α = 0``. It serves where every joint must follow a given
  speed profile (the ramp stage's kinematic transfer between the ramps: the bottleneck cruising, the
  helpers changing speed at constant accelerations, the torques those need). Its arc letter is ``a``;
  glued (``"A"``) it has two instants. ``"e"`` is the same arc with the torque's sign flipped after it (so
  that no switch event need sit at its end). A joint with acceleration arcs is not edited either.

An arc kind in upper case (``"C"``, ``"X"``, ``"L"``, ...) is **glued** to the joint's previous event: it
starts at that event's end and has one instant of its own, its end (:data:`GLUED`), so no bang arc can
open between the two (a mixed arc between a cruise arc and a coast).

``switches[i]`` holds joint ``i``'s instants in time order (a cruise arc contributes two
consecutive ones) and ``events[i]`` the kinds (``"scs"``: a switch, a cruise arc, a switch), so
the unknowns and their order constraints are the same with or without cruise arcs. The phases of
the plan are the intervals between consecutive instants of the union of all joints' instants.

Units: times s, torques N·m or N.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["BangBangPlan", "TWO_INSTANTS", "THREE_INSTANTS", "KEEPS_SIGN", "LOCKED", "GLUED", "FROM_DYNAMICS",
           "UNEDITED", "ACCEL"]

#: Event kinds with two instants (an arc): cruise arcs, coasts, rests, mixed arcs.
TWO_INSTANTS = "cklmrx"
#: Event kinds with three instants: level and acceleration arcs (start, level instant, end).
THREE_INSTANTS = "vae"
#: Event kinds after which the torque keeps its sign.
KEEPS_SIGN = "kmrxva"
#: Event kinds during which the joint is locked (q̈ = 0; on an acceleration arc ``"a"``/``"e"`` q̈ prescribed).
LOCKED = "cklmrhae"
#: Acceleration arcs: keeping the torque's sign after them, flipping it.
ACCEL = "ae"
#: Event kinds whose joint the structure edits leave as it is (level and acceleration arcs: their events do
#: not hold their level instants).
UNEDITED = "vae"
#: A two-instant kind in upper case is *glued*: the arc starts where the joint's previous event ends and
#: has one instant of its own (its end), so the two cannot drift apart (a mixed arc between a cruise arc
#: and a coast, where any bang between them would need more than the partner's bound).
GLUED = (TWO_INSTANTS + THREE_INSTANTS).upper()
#: Event kinds during which the joint's torque comes from the dynamics (locked or mixed arcs), not a bang.
FROM_DYNAMICS = LOCKED + "x"


@dataclass
class BangBangPlan:
    """See the module docstring.

    Attributes:
        first_sign: σ_i = ±1 per joint, shape (n,).
        switches: Per joint, its instants in [0, t_f], s (sorted; a cruise arc gives two).
        tf: Final time, s.
        events: Per joint, the kinds of its events in time order (``"s"`` switch, ``"c"``/``"k"`` cruise
            arc, ``"l"``/``"m"`` coast, ``"h"`` hold); default all switches. One instant per switch or
            hold, two per cruise arc or coast.
    """

    first_sign: np.ndarray
    switches: list[np.ndarray]
    tf: float
    notes: list[str] = field(default_factory=list)
    events: list[str] | None = None
    #: Per joint, per mixed arc (``"x"``) in time order, ``(partner joint, sign of its torque)``; None: no mixed arcs.
    partners: list[list[tuple[int, float]]] | None = None
    #: Per joint, the acceleration ``A_i`` of its acceleration arcs at ``α = 1`` (n,), rad/s² or m/s²; None: no
    #: acceleration arcs.
    accel_scale: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.first_sign = np.asarray(self.first_sign, float)
        self.switches = [np.asarray(s, float) for s in self.switches]
        if self.events is None:
            self.events = ["s" * len(s) for s in self.switches]
        for s, e in zip(self.switches, self.events):
            if len(s) != e.count("s") + e.count("h") + sum(e.count(k) for k in GLUED) + sum(e.count(k) for k in "VAE") \
                    + 2 * sum(e.count(k) for k in TWO_INSTANTS) + 3 * sum(e.count(k) for k in THREE_INSTANTS) \
                    or ("h" in e and e[-1:] != "h") \
                    or e.count("h") > 1 or e[:1] in tuple(GLUED) \
                    or set(e) - set("sh" + TWO_INSTANTS + THREE_INSTANTS + GLUED):
                raise ValueError(f"events {e!r} do not match {len(s)} instants")
        if self.partners is not None or any("x" in e.lower() for e in self.events):
            parts = self.partners or [[] for _ in self.events]
            self.partners = [[(int(b), float(sg)) for b, sg in pj] for pj in parts]
            for i, (e, pj) in enumerate(zip(self.events, self.partners)):
                if len(pj) != e.lower().count("x") or any(b == i or not 0 <= b < len(self.events) or abs(sg) != 1.0
                                                  for b, sg in pj):
                    raise ValueError(f"partners {pj!r} of joint {i} do not match its events {e!r} (one (joint, ±1) "
                                     "per mixed arc, another joint)")
            if not any(self.partners):
                self.partners = None
        if self.accel_scale is not None:
            self.accel_scale = np.asarray(self.accel_scale, float).reshape(-1)
            if len(self.accel_scale) != len(self.events) or not np.all(np.isfinite(self.accel_scale)):
                raise ValueError(f"accel_scale {self.accel_scale!r}: one finite acceleration per joint")
        elif self.has_accel:
            raise ValueError("a plan with acceleration arcs needs accel_scale (one acceleration per joint)")

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.switches)

    @property
    def sizes(self) -> list[int]:
        """Number of instants per joint."""
        return [len(s) for s in self.switches]

    @property
    def has_cruise(self) -> bool:
        """True when some joint has a cruise arc, a coast, a rest, a hold (a locked joint), a mixed arc
        (a torque from the dynamics) or a level arc: not a plain bang-bang plan."""
        return any(any(k in e.lower() for k in FROM_DYNAMICS + "v") for e in self.events)

    @property
    def has_levels(self) -> bool:
        """True when some joint has a level arc."""
        return any("v" in e.lower() for e in self.events)

    @property
    def has_accel(self) -> bool:
        """True when some joint has an acceleration arc."""
        return any(k in e.lower() for e in self.events for k in ACCEL)

    @property
    def has_mixed(self) -> bool:
        """True when some joint has a mixed arc."""
        return self.partners is not None

    @property
    def has_glue(self) -> bool:
        """True when some joint has a glued arc (upper-case kind)."""
        return any(self._glued(i) for i in range(self.n))

    def _glued(self, joint: int) -> bool:
        return any(k in GLUED for k in self.events[joint])

    def rest_joints(self, q0: np.ndarray, qf: np.ndarray) -> list[int]:
        """The joints at rest for the whole motion: a hold is their only event and their start
        configuration ``q0[i]`` is their target ``qf[i]`` (rad or m); see the module docstring."""
        return [i for i in range(self.n) if self.events[i] == "h" and float(q0[i]) == float(qf[i])]

    def copy(self) -> BangBangPlan:
        """A deep copy."""
        return BangBangPlan(self.first_sign.copy(), [s.copy() for s in self.switches], float(self.tf), list(self.notes),
                            list(self.events), self._partners_copy(), self._scale_copy())

    def _scale_copy(self) -> np.ndarray | None:
        return None if self.accel_scale is None else self.accel_scale.copy()

    def _partners_copy(self) -> list[list[tuple[int, float]]] | None:
        return None if self.partners is None else [list(pj) for pj in self.partners]

    # -- vector of unknowns ---------------------------------------------------------------------
    def to_vector(self) -> np.ndarray:
        """The unknowns ``z = (instants of joint 0, ..., of joint n−1, t_f)``, s."""
        return np.concatenate([np.asarray(s, float) for s in self.switches] + [[self.tf]])

    def with_vector(self, z: np.ndarray) -> BangBangPlan:
        """The plan of the same structure with the unknowns ``z``."""
        out, k = [], 0
        for m in self.sizes:
            out.append(np.sort(np.asarray(z[k:k + m], float)))
            k += m
        return BangBangPlan(self.first_sign.copy(), out, float(z[-1]), list(self.notes), list(self.events),
                            self._partners_copy(), self._scale_copy())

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

    # -- events ---------------------------------------------------------------------------------
    def _layout(self, joint: int) -> list[tuple[str, int, int]]:
        """Joint's events as ``(kind, index of the start instant, index of the end instant)`` into its
        instants (lower-case kinds; a hold's end -1, t_f; a glued arc's start the previous event's end; a
        level arc's level instant the one before its end)."""
        out, k = [], 0
        for e in self.events[joint]:
            if e in "sh":
                out.append((e, k, k if e == "s" else -1))
                k += 1
            elif e in THREE_INSTANTS.upper():
                out.append((e.lower(), k - 1, k + 1))
                k += 2
            elif e in THREE_INSTANTS:
                out.append((e, k, k + 2))
                k += 3
            elif e in GLUED:
                out.append((e.lower(), k - 1, k))
                k += 1
            else:
                out.append((e, k, k + 1))
                k += 2
        return out

    def event_list(self, joint: int) -> list[tuple[str, float, float]]:
        """Joint's events as ``(kind, start, end)`` (``start == end`` for a switch; lower-case kinds: a glued
        arc starts at the previous event's end), s."""
        s = self.switches[joint]
        return [(kind, float(s[a]), float(self.tf) if b < 0 else float(s[b])) for kind, a, b in self._layout(joint)]

    def last_sign(self, joint: int) -> float:
        """The torque sign (±1) of ``joint``'s last arc: its first sign, flipped by every event but a
        sign-keeping cruise arc, coast, rest or mixed arc (``"k"``, ``"m"``, ``"r"``, ``"x"``)."""
        sign = float(self.first_sign[joint])
        for kind in self.events[joint].lower():
            if kind not in KEEPS_SIGN:
                sign = -sign
        return sign

    def cruise_arcs(self) -> list[tuple[int, int, float, float, float]]:
        """All cruise arcs as ``(joint, index of the entry instant in z, entry, exit, sign)``;
        ``sign`` = ±1 is the sign of the torque before the entry (the direction of the cruise)."""
        out, off = [], 0
        for i in range(self.n):
            sign = self.first_sign[i]
            for (kind, a, b), (_k, ia, _ib) in zip(self.event_list(i), self._layout(i)):
                if kind in "ck":
                    out.append((i, off + ia, a, b, float(sign)))
                if kind not in KEEPS_SIGN:
                    sign = -sign
            off += self.sizes[i]
        return out

    def entry_arcs(self) -> list[tuple[int, int, float, float, str]]:
        """The arcs with an entry equation, cruise arcs (``"c"``/``"k"``: the velocity at the limit) and
        rests (``"r"``: at rest), as ``(joint, index of the entry instant in z, entry, exit, kind)``, by
        joint and in time order (the order of the NLP's entry equations)."""
        out, off = [], 0
        for i in range(self.n):
            for (kind, a, b), (_k, ia, _ib) in zip(self.event_list(i), self._layout(i)):
                if kind in "ckr":
                    out.append((i, off + ia, a, b, kind))
            off += self.sizes[i]
        return out

    def locked_arcs(self) -> list[tuple[int, float, float]]:
        """All intervals in which a joint is locked (cruise arcs, coasts, rests and holds) as ``(joint, start, end)``, s."""
        return [(i, a, b) for i in range(self.n) for kind, a, b in self.event_list(i) if kind in LOCKED]

    def mixed_arcs(self) -> list[tuple[int, float, float, int, float]]:
        """All mixed arcs as ``(joint, start, end, partner, sign of the partner's torque)``, s."""
        out = []
        for i in range(self.n):
            pj = iter(self.partners[i] if self.partners is not None else [])
            for kind, a, b in self.event_list(i):
                if kind == "x":
                    out.append((i, a, b, *next(pj)))
        return out

    def level_arcs(self, kinds: str = "v") -> list[tuple[int, float, float, float]]:
        """All level arcs (``kinds=ACCEL``: acceleration arcs) as ``(joint, start, end, level α)`` (s;
        ``α = 2(m − a)/(b − a) − 1``, 0 where ``b = a``)."""
        out = []
        for i in range(self.n):
            s = self.switches[i]
            for k, ia, ib in self._layout(i):
                if k in kinds:
                    a, m, b = float(s[ia]), float(s[ib - 1]), float(s[ib])
                    out.append((i, a, b, float(np.clip(2.0 * (m - a) / (b - a) - 1.0, -1.0, 1.0)) if b > a else 0.0))
        return out

    def accel_indices(self) -> list[list[tuple[int, int, int]]]:
        """Per joint, its acceleration arcs' instants as indices into :meth:`to_vector`: ``(start, level instant,
        end)`` in time order (a glued arc's start is its previous event's end instant)."""
        out, off = [], 0
        for i in range(self.n):
            out.append([(off + ia, off + ib - 1, off + ib) for k, ia, ib in self._layout(i) if k in ACCEL])
            off += self.sizes[i]
        return out

    def accel_arcs(self) -> list[tuple[int, float, float, float]]:
        """All acceleration arcs as ``(joint, start, end, acceleration α·A_i)`` (s, rad/s² or m/s²)."""
        if self.accel_scale is None:
            return []
        return [(i, a, b, level * float(self.accel_scale[i])) for i, a, b, level in self.level_arcs(ACCEL)]

    def torque_arcs(self) -> list[tuple[int, float, float]]:
        """The arcs whose torque comes from the dynamics and is bounded: :meth:`locked_arcs`, then the mixed
        arcs (``(joint, start, end)``, s)."""
        return self.locked_arcs() + [(i, a, b) for i, a, b, _p, _s in self.mixed_arcs()]

    @staticmethod
    def _from_events(first_sign: float, evs: list[tuple[str, float, float]],
                     glue: bool = False) -> tuple[float, np.ndarray, str]:
        """``(first sign, instants, kinds)`` of events ``(kind, start, end)``; ``glue``: an arc that starts
        exactly where the previous event ends is glued to it (upper-case kind, one instant)."""
        evs = sorted(evs, key=lambda e: e[1])
        inst: list[float] = []
        kinds = ""
        prev_end = None
        for kind, a, b in evs:
            if glue and kind in TWO_INSTANTS and prev_end is not None and a == prev_end:
                inst += [b]
                kinds += kind.upper()
            else:
                inst += [a, b] if kind in TWO_INSTANTS else [a]
                kinds += kind
            prev_end = b
        return first_sign, np.array(inst, float), kinds

    def _with_joint(self, joint: int, first_sign: float, evs: list[tuple[str, float, float]]) -> BangBangPlan:
        if any(k in self.events[joint].lower() for k in UNEDITED):
            return self.copy()  # a joint with level or acceleration arcs is not edited (its events do not hold the level instants)
        out = self.copy()
        sig, inst, kinds = self._from_events(first_sign, evs, self._glued(joint))
        out.first_sign[joint] = sig
        out.switches[joint] = inst
        out.events[joint] = kinds
        if self.partners is not None and kinds.lower().count("x") != self.events[joint].lower().count("x"):
            raise ValueError(f"an edit of joint {joint} changes its mixed arcs ({self.events[joint]!r} -> {kinds!r})")
        return out

    # -- phases ---------------------------------------------------------------------------------
    def phases(self, u_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Phase boundaries (P+1,) and the torque of every joint on each phase (P, n); a locked
        (cruising) joint gets 0 there (its torque comes from the dynamics, see :meth:`masks`)."""
        bounds, tau, w = self.phases_masked(u_max)
        return bounds, tau * w

    def phases_masked(self, u_max: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Phase boundaries (P+1,), the bang-bang torque (P, n) and the drive mask (P, n): 1 where the
        joint applies its torque, 0 where it is locked on a cruise arc."""
        tf = float(self.tf)
        allt = np.concatenate([np.asarray(s, float) for s in self.switches] + [[0.0, tf]])
        bounds = np.unique(np.clip(allt, 0.0, tf))
        mids = 0.5 * (bounds[:-1] + bounds[1:])
        tau = np.empty((len(mids), self.n))
        w = np.ones((len(mids), self.n))
        for i in range(self.n):
            ev = self.events[i].lower()
            if not any(k in ev for k in FROM_DYNAMICS + "v"):  # plain switches
                cnt = np.searchsorted(self.switches[i], mids) if len(ev) else np.zeros(len(mids), int)
                tau[:, i] = (self.first_sign[i] * u_max[i]) * (1.0 - 2.0 * (cnt % 2))
                continue
            flips, locks = [], []
            for kind, a, b in self.event_list(i):
                if kind not in KEEPS_SIGN:
                    flips.append(b)
                if kind in LOCKED:
                    locks.append((a, b if kind != "h" else np.inf))
            cnt = np.searchsorted(np.asarray(flips), mids) if flips else np.zeros(len(mids), int)
            tau[:, i] = (self.first_sign[i] * u_max[i]) * (1.0 - 2.0 * (cnt % 2))
            for a, b in locks:
                w[(mids > a) & (mids < b), i] = 0.0
        for i, a, b, level in self.level_arcs():
            tau[(mids > a) & (mids < b), i] = level * u_max[i]
        return bounds, tau, w

    def phases_mixed(self, u_max: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """:meth:`phases_masked`, and the partner map of the mixed arcs (P, n) (``partner + 1`` where the joint
        is on a mixed arc and its partner is locked in that phase, else 0; None without mixed arcs). Where a
        mixed arc acts, the partner's torque entry is its target ``s·τ_max,b`` (unused by the locked solve
        otherwise)."""
        bounds, tau, w = self.phases_masked(u_max)
        if self.partners is None:
            return bounds, tau, w, None
        mids = 0.5 * (bounds[:-1] + bounds[1:])
        mix = np.zeros((len(mids), self.n))
        for i, a, b, partner, sign in self.mixed_arcs():
            on = (mids > a) & (mids < b) & (w[:, partner] < 0.5)
            mix[on, i] = partner + 1
            tau[on, partner] = sign * u_max[partner]
        return bounds, tau, w, mix

    def phase_accelerations(self, bounds: np.ndarray) -> np.ndarray | None:
        """Per phase of ``bounds`` (:meth:`phases_masked`) the prescribed accelerations of the locked joints
        (P, n; the acceleration arcs', 0 elsewhere), rad/s² or m/s²; None without acceleration arcs."""
        if not self.has_accel:
            return None
        mids = 0.5 * (np.asarray(bounds[:-1], float) + np.asarray(bounds[1:], float))
        acc = np.zeros((len(mids), self.n))
        for i, a, b, c in self.accel_arcs():
            acc[(mids > a) & (mids < b), i] = c
        return acc

    def patterns(self) -> list[str]:
        """Per joint, its arcs in time order: torque signs ``+``/``-``, ``c`` for a cruise arc, ``s`` for
        a coast, ``h`` for a hold, ``x`` for a mixed arc, ``v`` for a level arc, ``a`` for an acceleration arc
        (arcs of zero length dropped)."""
        out = []
        for i in range(self.n):
            sign = self.first_sign[i]
            t0 = 0.0
            pat = ""
            for kind, a, b in self.event_list(i) + [("end", self.tf, self.tf)]:
                a = min(max(a, 0.0), self.tf)
                b = min(max(b, 0.0), self.tf)
                if a > t0:
                    c = "+" if sign > 0 else "-"
                    if not pat or pat[-1] != c:
                        pat += c
                if kind in FROM_DYNAMICS + "v" and b > a:
                    pat += {"k": "c", "l": "s", "m": "s", "r": "s", "e": "a"}.get(kind, kind)
                t0 = max(t0, b)
                if kind not in KEEPS_SIGN:
                    sign = -sign
            out.append(pat)
        return out

    # -- structure edits ------------------------------------------------------------------------
    def cleaned(self, tol: float) -> BangBangPlan:
        """Arcs shorter than ``tol`` (s) removed: a cruise arc or coast that flips the sign becomes a
        switch at its middle (one that keeps it goes); of two
        switches around a short bang arc both go, a short first arc flips σ_i, a short last arc drops
        its switch (bang arcs next to a cruise arc are kept)."""
        out = self.copy()
        for i in range(self.n):
            if any(k in self.events[i].lower() for k in "x" + UNEDITED) or self._glued(i):
                continue  # a joint with mixed, level, acceleration or glued arcs is kept as it is (adjacent by design)
            sig = float(self.first_sign[i])
            evs = [(k, min(max(a, 0.0), self.tf), min(max(b, 0.0), self.tf)) for k, a, b in self.event_list(i)]
            evs = [("s", 0.5 * (a + b), 0.5 * (a + b)) if k in "cl" and b - a <= tol else (k, a, b) for k, a, b in evs]
            evs = [e for e in evs if not (e[0] == "h" and self.tf - e[1] <= tol) and not (e[0] in "kmr" and e[2] - e[1] <= tol)]
            changed = True
            while changed and evs:
                changed = False
                if evs[0][0] == "s" and evs[0][1] <= tol:
                    evs.pop(0)
                    sig = -sig
                    changed = True
                    continue
                if evs[-1][0] == "s" and self.tf - evs[-1][1] <= tol:
                    evs.pop()
                    changed = True
                    continue
                for k in range(len(evs) - 1):
                    if evs[k][0] == "s" and evs[k + 1][0] == "s" and evs[k + 1][1] - evs[k][1] <= tol:
                        del evs[k:k + 2]
                        changed = True
                        break
            out = out._with_joint(i, sig, evs)
        out.notes = list(self.notes)
        return out

    def with_arc(self, joint: int, t: float, width: float) -> BangBangPlan:
        """The plan with an arc of the opposite sign, ``width`` s wide, centred on ``t`` in joint's control."""
        a = float(np.clip(t - width / 2, 0.0, self.tf))
        b = float(np.clip(t + width / 2, 0.0, self.tf))
        evs = self.event_list(joint)
        sig = float(self.first_sign[joint])
        if any(k in FROM_DYNAMICS + "v" and ea < b and eb > a for k, ea, eb in evs):
            return self.copy()  # never inside a cruise or level arc
        if a <= 0.0:  # at the start: flip the first sign, switch back at b
            return self._with_joint(joint, -sig, evs + [("s", b, b)])
        if b >= self.tf:
            return self._with_joint(joint, sig, evs + [("s", a, a)])
        return self._with_joint(joint, sig, evs + [("s", a, a), ("s", b, b)])

    def with_cruise(self, joint: int, t: float, width: float) -> BangBangPlan:
        """The plan with joint's switch nearest to ``t`` widened into a cruise arc ``width`` s wide
        (centred on that switch); unchanged if the joint has no plain switch."""
        evs = self.event_list(joint)
        cand = [k for k, e in enumerate(evs) if e[0] == "s"]
        if not cand:
            return self.copy()
        k = min(cand, key=lambda j: abs(evs[j][1] - t))
        ts = evs[k][1]
        lo = max([evs[k - 1][2] for _ in [0] if k > 0] + [0.0])
        hi = min([evs[k + 1][1] for _ in [0] if k + 1 < len(evs)] + [self.tf])
        a = max(lo, ts - width / 2)
        b = min(hi, ts + width / 2)
        evs[k] = ("c", a, b)
        return self._with_joint(joint, float(self.first_sign[joint]), evs)

    def with_split(self, joint: int, t_lo: float, t_hi: float, sign: float) -> BangBangPlan:
        """The plan with joint's cruise arc that contains ``[t_lo, t_hi]`` split into two cruise arcs
        with a bang arc of torque sign ``sign`` between them (where holding the joint at v_max needs
        more than the bound); unchanged if no cruise arc contains it."""
        evs = self.event_list(joint)
        before = float(self.first_sign[joint])
        for k, (kind, a, b) in enumerate(evs):
            if kind in "ck" and a < t_lo and t_hi < b:
                after = -before if kind == "c" else before
                first = ("k" if sign == before else "c", a, t_lo)
                second = ("c" if after == -sign else "k", t_hi, b)
                return self._with_joint(joint, float(self.first_sign[joint]), evs[:k] + [first, second] + evs[k + 1:])
            if kind not in KEEPS_SIGN:
                before = -before
        return self.copy()

    def with_coast_split(self, joint: int, t_lo: float, t_hi: float, sign: float) -> BangBangPlan:
        """The plan with joint's coast (``"l"``/``"m"``) that overlaps ``[t_lo, t_hi]`` driven there
        with torque sign ``sign`` instead (where holding the joint's speed needs more than its bound):
        split into two coasts around it, or, when the interval reaches the coast's start (end), the
        coast entered later (left earlier) with that sign before (after) it; the joint's torques
        outside the coast are unchanged. Unchanged if no coast overlaps the interval or the coast
        would vanish."""
        evs = self.event_list(joint)
        before = float(self.first_sign[joint])
        fs = float(self.first_sign[joint])
        for k, (kind, a, b) in enumerate(evs):
            after = before if kind in KEEPS_SIGN else -before
            if kind in "lm" and t_lo < b and t_hi > a:
                lo, hi = max(t_lo, a), min(t_hi, b)
                if lo <= a and hi >= b:
                    return self.copy()
                new: list[tuple[str, float, float]] = []
                if lo <= a:  # excess at the start: drive with `sign` from a to hi, then coast
                    if sign != before:
                        new.append(("s", a, a))
                    new.append(("m" if after == sign else "l", hi, b))
                elif hi >= b:  # excess at the end: coast until lo, drive with `sign` until b
                    new.append(("m" if sign == before else "l", a, lo))
                    if sign != after:
                        new.append(("s", b, b))
                else:
                    new.append(("m" if sign == before else "l", a, lo))
                    new.append(("m" if after == sign else "l", hi, b))
                if sign != before and lo <= a and k == 0 and a <= 0.0:
                    # a coast from t = 0: the first sign is `sign` itself (no switch at 0)
                    new = new[1:]
                    fs = sign
                return self._with_joint(joint, fs, evs[:k] + new + evs[k + 1:])
            before = after
        return self.copy()
