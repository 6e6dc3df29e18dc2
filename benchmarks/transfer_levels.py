"""Whether the ramp stage's shape fits within its bounds once the helpers' transitions are interior torques.

The planner's ramp stage (:mod:`ocp.near_min_time.ramps`) puts the bottleneck joint ``b`` on its velocity
limit between two ramps in which the other joints (the helpers) push it up to speed. Between the ramps
every helper makes a transition from its speed at the end of the up-ramp to a coast, and another one
into the down-ramp. The stage makes the transitions bangs at full torque (or one helper's a mixed arc).
On the UR5-6 moves where the planner is several % above EMTC those bangs need more than ``b``'s bound to
hold ``b`` on its limit, or more than a wrist's bound to hold the wrist's coast, so the stage has no plan.

This script asks whether the same shape fits with **interior transitions**: each helper ``j`` applies a
constant torque ``α1_j·τ_max,j`` for ``d1_j`` after the up-ramp, is locked (coasts) until ``d2_j`` before
the down-ramp, and applies ``α2_j·τ_max,j`` then; ``b`` is locked on its limit throughout. SLSQP over the
``4(n−1)`` unknowns (``|α| ≤ 1``) solves the helpers' states at the down-ramp's start (``2(n−1)``
equations), subject to every locked joint's torque within its bound and every speed within its limit, on
the planner's fixed-step rollouts (``--step``; one call into C per transfer where the planner's driver is
compiled), from a seed at each of the ``--level`` values in turn until a transfer fits. Then the whole
motion (up-ramp arcs, the transfer, down-ramp arcs) is simulated forward on the planner's compiled mixed
step and checked the same way ("whole fits": at rest at qf and within every bound to
:data:`WHOLE_FIT`); the last line tallies the moves. The motion's t_f is the ramp
estimate ``t_a + T_c + t_d``. ``--own`` makes the given helpers (``auto``: those whose own time
``|Δq_j|/v_max,j`` is at least ``--rho`` of ``b``'s) bang toward their own targets in the ramps instead
of helping: a helper with no time to spare cannot afford to push ``b`` the wrong way.

A probe, not the planner: the planner's level stage (:func:`ocp.near_min_time.ramps.level_stage`) solves the
same transfer on its own coarse rollouts, from one seed level, and turns it into a plan with level arcs
that it restores and verifies; this script solves it on a fine step (``--step``) from several seed
levels, does not re-simulate it independently, and checks the whole motion as simulated here, so it
shows whether the shape fits at all where the stage finds nothing. It reads the moves of
``benchmarks/near_min_time.py`` (its ``moves.jsonl``: q0, qf, EMTC's t_f)::

    python benchmarks/near_min_time.py --arms ur5-6 --n 10 --out bench_ur56 --emtc-starts 0
    python benchmarks/transfer_levels.py --arm ur5-6 --bench bench_ur56 --moves 4 5 --own auto

Units: s, rad.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

sys.path.insert(0, str(Path(__file__).resolve().parent))

from near_min_time import ARMS  # noqa: E402  (the benchmark's arms, by the same keys)

from ocp.emtc import velocity_limit  # noqa: E402
from ocp.near_min_time.nlp import StructureProblem  # noqa: E402
from ocp.near_min_time.ramps import RampError, Ramps, _transfer_rollout, ramps  # noqa: E402
from ocp.near_min_time.shooting import Shooter  # noqa: E402
from znw_pin import load_arm  # noqa: E402
from znw_pin.mass_matrix import mass_matrix  # noqa: E402


#: A transfer fits when it meets its equations to this (rad, rad/s) and its bounds to this share.
TRANSFER_FIT = 1e-6
#: The whole motion fits when it ends at rest at qf to this (rad, rad/s; the ramps' linear cuts) and keeps its
#: bounds to this share.
WHOLE_FIT = 1e-3


@dataclass
class Transfer:
    """The helpers' transitions: per helper (in joint order, ``b`` left out) ``a1``, ``d1``, ``a2``, ``d2``."""

    a1: np.ndarray
    d1: np.ndarray
    a2: np.ndarray
    d2: np.ndarray

    @classmethod
    def from_vector(cls, z: np.ndarray) -> Transfer:
        return cls(*np.split(np.asarray(z, float), 4))

    def vector(self) -> np.ndarray:
        return np.concatenate([self.a1, self.d1, self.a2, self.d2])


@dataclass
class Check:
    """A simulated stretch: its end state, and the peaks of ``|τ|/τ_max`` over the locked joints and of
    ``|v|/v_max``, per joint."""

    x: np.ndarray
    torque: np.ndarray
    speed: np.ndarray


class Probe:
    """One move's ramps and its transfer simulations (see the module docstring)."""

    def __init__(self, arm, q0: np.ndarray, qf: np.ndarray, own: list[int] | str, rho: float, step: float):
        self.arm, self.q0, self.qf = arm, np.asarray(q0, float), np.asarray(qf, float)
        n = self.n = arm.n
        self.u = np.asarray(arm.effort_limit, float)
        self.vm = velocity_limit(arm)
        if not np.isfinite(self.vm).any():
            raise ValueError("the arm has no velocity limits (the ramp stage needs them)")
        self.prob = StructureProblem(Shooter.for_model(arm.model, 1 / 60), self.q0, self.qf, self.u, self.vm,
                                     np.asarray(arm.q_lower, float), np.asarray(arm.q_upper, float), 1.0)
        own_t = np.abs(self.qf - self.q0) / self.vm
        b = int(np.argmax(own_t))
        if own == "auto":
            own = [j for j in range(n) if j != b and own_t[j] >= rho * own_t[b]]
        self.own = sorted(int(j) for j in own)
        self.r: Ramps = ramps(self.prob, arm.model, own=self.own)
        self.b = self.r.b
        self.helpers = [j for j in range(n) if j != self.b]
        self.ms = self.prob.shooter.mixed
        self.h = float(step)
        self.fine = self.prob.shooter.with_step(self.h)  # (the transfer's rollouts)
        self.fine_prob = StructureProblem(self.fine, self.q0, self.qf, self.u, self.vm, self.prob.q_lower,
                                          self.prob.q_upper, 1.0)

    def _params(self, tau: np.ndarray, w: np.ndarray) -> np.ndarray:
        return self.ms.parameters(tau, w, np.zeros(self.n))[0]

    def _run(self, x: np.ndarray, t0: float, t1: float, tau: np.ndarray, w: np.ndarray, chk: Check) -> np.ndarray:
        """Fixed steps (at most ``h``) of one phase of constant modes, updating the peaks in ``chk``."""
        m = max(1, int(np.ceil((t1 - t0) / self.h - 1e-9)))
        p = self._params(tau, w)
        for _ in range(m):
            xn, _xd, tq = self.ms.step(x, (t1 - t0) / m, p)
            x = np.asarray(xn, float).reshape(-1)
            tq = np.asarray(tq, float).reshape(-1)
            chk.torque = np.maximum(chk.torque, np.where(w == 0.0, np.abs(tq) / self.u, 0.0))
            chk.speed = np.maximum(chk.speed, np.abs(x[self.n:]) / self.vm)
        return x

    def _modes(self, tr: Transfer, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Torques and drive mask at transfer time ``t`` (from the up-ramp's end)."""
        n = self.n
        tau, w = np.zeros(n), np.ones(n)
        w[self.b] = 0.0
        for i, j in enumerate(self.helpers):
            if t < tr.d1[i]:
                tau[j] = tr.a1[i] * self.u[j]
            elif t > self.r.tc - tr.d2[i]:
                tau[j] = tr.a2[i] * self.u[j]
            else:
                w[j] = 0.0
        return tau, w

    def _transfer_events(self, tr: Transfer) -> list[float]:
        tc = self.r.tc
        ev = {0.0, tc, *np.clip(tr.d1, 0.0, tc), *np.clip(tc - tr.d2, 0.0, tc)}
        return sorted(float(e) for e in ev)

    def transfer(self, tr: Transfer) -> Check:
        """The transfer from the up-ramp's end state, for ``T_c``: one rollout of its phases on the planner's
        rollouts at most ``h`` a step (the level stage's own transfer simulation,
        :func:`ocp.near_min_time.ramps._transfer_rollout`; one call into C where the planner's driver is
        compiled)."""
        n = self.n
        r = _transfer_rollout(self.fine_prob, self.r, tr.vector())
        if r is None:
            return Check(np.full(2 * n, np.nan), np.full(n, np.inf), np.full(n, np.inf))
        _ro, x, torque, speed = r
        return Check(x.copy(), torque, speed)

    def ramp(self, which: str) -> Check:
        """One ramp's arcs (``"up"`` from rest at q0, ``"down"`` from the down-ramp's start state), simulated
        forward."""
        r, n = self.r, self.n
        arcsets, lo, hi = (r.la, 0.0, r.ta) if which == "up" else (r.ld, r.ta + r.tc, r.tf)
        ev = sorted({lo, hi, *(float(e) for arcs in arcsets for a in arcs for e in a[1:3] if lo <= e <= hi)})
        chk = Check(np.zeros(2 * n), np.zeros(n), np.zeros(n))
        x = np.concatenate([self.q0, np.zeros(n)]) if which == "up" else r.xd.copy()
        for t0, t1 in zip(ev[:-1], ev[1:]):
            if t1 > t0:
                x = self._run(x, t0, t1, *self._ramp_modes(arcsets, 0.5 * (t0 + t1)), chk)
        chk.x = x
        return chk

    def _ramp_modes(self, arcsets: list[list[tuple]], t: float) -> tuple[np.ndarray, np.ndarray]:
        """Torques and drive mask at time ``t`` of a ramp, from its arcs."""
        n = self.n
        tau, w = np.zeros(n), np.ones(n)
        for j in range(n):
            kind = next((a[0] for a in arcsets[j] if a[1] <= t <= a[2]), None)
            if kind is None:
                raise RuntimeError(f"joint {j} has no ramp arc at {t:.6f} s")
            if kind == "c":
                w[j] = 0.0
            else:
                tau[j] = float(kind) * self.u[j]
        return tau, w

    def whole(self, tr: Transfer) -> Check:
        """The whole motion from rest at q0: the up-ramp's arcs, the transfer, the down-ramp's arcs."""
        r, n = self.r, self.n
        ta, te = r.ta, r.ta + r.tc
        ev = {0.0, ta, te, r.tf}
        for arcs in (*r.la, *r.ld):
            for a in arcs:
                ev.update((float(a[1]), float(a[2])))
        ev.update(ta + e for e in self._transfer_events(tr))
        ev = sorted(e for e in ev if 0.0 <= e <= r.tf)
        chk = Check(np.zeros(2 * n), np.zeros(n), np.zeros(n))
        x = np.concatenate([self.q0, np.zeros(n)])
        for t0, t1 in zip(ev[:-1], ev[1:]):
            if t1 <= t0:
                continue
            tm = 0.5 * (t0 + t1)
            tau, w = self._modes(tr, tm - ta) if ta <= tm <= te else self._ramp_modes(r.la if tm < ta else r.ld, tm)
            x = self._run(x, t0, t1, tau, w, chk)
        chk.x = x
        return chk

    def seed(self, level: float) -> Transfer:
        """Per helper: coast at its mean speed between the ramps (within 0.99 of its limit), reached and left
        at ``level`` of its bound, with the acceleration ``level·τ_max,j·(M⁻¹)_jj`` at the ramps' ends (``b``
        locked: M without its row and column)."""
        r, n, hs = self.r, self.n, self.helpers
        data = self.arm.model.createData()
        out = []
        for x in (r.xa, r.xd):
            m = mass_matrix(self.arm.model, data, x[:n])
            out.append(np.diag(np.linalg.inv(m[np.ix_(hs, hs)])))
        vc = np.clip((r.xd[hs] - r.xa[hs]) / r.tc, -0.99 * self.vm[hs], 0.99 * self.vm[hs])
        dv1, dv2 = vc - r.xa[[n + j for j in hs]], r.xd[[n + j for j in hs]] - vc
        acc1, acc2 = level * self.u[hs] * out[0], level * self.u[hs] * out[1]
        return Transfer(np.sign(dv1) * level, np.abs(dv1) / acc1, np.sign(dv2) * level, np.abs(dv2) / acc2)

    def solve(self, level: float, maxiter: int) -> tuple[Transfer, object, float]:
        """SLSQP from :meth:`seed` (module docstring); returns the transfer, SLSQP's result and its time, s."""
        nh, n, r, hs = len(self.helpers), self.n, self.r, self.helpers
        scale = np.concatenate([np.ones(nh), 0.1 * np.ones(nh)])  # rad against rad/s
        cache: dict[bytes, Check] = {}

        def sim(z: np.ndarray) -> Check:
            key = z.tobytes()
            if key not in cache:
                cache[key] = self.transfer(Transfer.from_vector(z))
            return cache[key]

        def eq(z):
            x = sim(z).x
            return np.concatenate([x[hs] - r.xd[hs], x[[n + j for j in hs]] - r.xd[[n + j for j in hs]]]) * scale

        def ineq(z):
            c = sim(z)
            return np.concatenate([1.0 - c.torque, 1.0 - c.speed[hs]])

        def obj(z):  # a mild preference for gentle transitions
            return 1e-3 * float(np.sum(z[:nh] ** 2) + np.sum(z[2 * nh:3 * nh] ** 2))

        z0 = self.seed(level).vector()
        half = r.tc / 2
        bounds = [(-1.0, 1.0)] * nh + [(0.0, half)] * nh + [(-1.0, 1.0)] * nh + [(0.0, half)] * nh
        t0 = time.perf_counter()
        res = minimize(obj, np.clip(z0, [lo for lo, _ in bounds], [hi for _, hi in bounds]), method="SLSQP",
                       bounds=bounds, constraints=[{"type": "eq", "fun": eq}, {"type": "ineq", "fun": ineq}],
                       options={"maxiter": maxiter, "ftol": 1e-12})
        return Transfer.from_vector(res.x), res, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arm", required=True, choices=sorted(ARMS))
    ap.add_argument("--bench", required=True, help="an output directory of benchmarks/near_min_time.py")
    ap.add_argument("--moves", type=int, nargs="+", help="move numbers (default: every move)")
    ap.add_argument("--own", default="none", help="'none', 'auto' (see --rho) or joint numbers, e.g. 3,4")
    ap.add_argument("--rho", type=float, default=0.75, help="--own auto: own time at least this share of b's")
    ap.add_argument("--level", type=float, nargs="+", default=[0.4, 0.25, 0.6],
                    help="the seeds' transition levels, shares of the bound, tried in turn until a transfer fits")
    ap.add_argument("--step", type=float, default=5e-4, help="largest simulation step, s")
    ap.add_argument("--maxiter", type=int, default=150)
    args = ap.parse_args(argv)
    path = Path(args.bench) / "moves.jsonl"
    if not path.is_file():
        print(f"transfer_levels: --bench {args.bench}: no moves.jsonl there (run benchmarks/near_min_time.py "
              "with --out first)", file=sys.stderr)
        return 2
    if not all(0.0 < lv <= 1.0 for lv in args.level) or args.step <= 0.0 or args.maxiter < 1:
        print("transfer_levels: --level must be in (0, 1], --step positive, --maxiter at least 1", file=sys.stderr)
        return 2
    if args.own in ("none", "auto"):
        own: list[int] | str = [] if args.own == "none" else "auto"
    else:
        try:
            own = [int(j) for j in args.own.split(",")]
        except ValueError:
            print(f"transfer_levels: --own {args.own!r}: give 'none', 'auto' or joint numbers such as 3,4",
                  file=sys.stderr)
            return 2
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    picks = args.moves if args.moves is not None else list(range(len(rows)))
    if any(not 0 <= k < len(rows) for k in picks):
        print(f"transfer_levels: --moves: {args.bench} has moves 0..{len(rows) - 1}", file=sys.stderr)
        return 2
    name, kw = ARMS[args.arm]
    arm = load_arm(name, **kw)
    if not np.isfinite(velocity_limit(arm)).any():
        print(f"transfer_levels: --arm {args.arm} has no velocity limits; the ramp stage needs them", file=sys.stderr)
        return 2
    wrong = [k for k in picks if len(rows[k]["q0"]) != arm.n]
    if wrong:
        print(f"transfer_levels: moves {wrong} of {args.bench} do not have the {arm.n} joints of --arm {args.arm}",
              file=sys.stderr)
        return 2
    print("| move | b | own | ramp estimate s | EMTC s | gap % | seed level | SLSQP | end residual | transfer: locked "
          "τ/τ_max, v/v_max | whole motion: end error q, v | whole: locked τ/τ_max (joint), v/v_max | whole fits |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    tally = [0, 0, 0, 0]
    for k in picks:
        row = rows[k]
        try:
            pr = Probe(arm, np.array(row["q0"]), np.array(row["qf"]), own, args.rho, args.step)
        except RampError as exc:
            print(f"| {k} | — | — | no ramps: {exc} | | | | | | | | | |")
            continue
        emtc = (row.get("emtc") or {}).get("tf")
        hs, n = pr.helpers, arm.n
        best, secs = None, 0.0
        for level in args.level:  # the seeds' levels in turn, until a transfer fits
            tr, res, spent = pr.solve(level, args.maxiter)
            secs += spent
            t = pr.transfer(tr)
            end = float(np.max(np.abs(np.concatenate([t.x[hs] - pr.r.xd[hs],
                                                       t.x[[n + j for j in hs]] - pr.r.xd[[n + j for j in hs]]]))))
            fits = end <= TRANSFER_FIT and max(t.torque.max(), t.speed.max()) <= 1.0 + TRANSFER_FIT
            if best is None or fits or end < best[4]:
                best = (level, tr, res, t, end, fits)
            if fits:
                break
        level, tr, res, t, end, fits = best
        w = pr.whole(tr)
        jt = int(np.argmax(w.torque))
        whole_fits = bool(np.max(np.abs(w.x[:n] - pr.qf)) <= WHOLE_FIT and np.max(np.abs(w.x[n:])) <= WHOLE_FIT
                          and max(w.torque.max(), w.speed.max()) <= 1.0 + WHOLE_FIT)
        within = emtc is not None and pr.r.tf <= 1.01 * emtc
        tally[0] += 1
        tally[1] += int(fits)
        tally[2] += int(whole_fits)
        tally[3] += int(whole_fits and within)
        gap = f"{(pr.r.tf / emtc - 1) * 100:+.2f}" if emtc else "—"
        emtc_s = f"{emtc:.6f}" if emtc else "—"
        status = "ok" if res.success else str(res.message)
        print(f"| {k} | {pr.b} | {','.join(map(str, pr.own)) or '—'} | {pr.r.tf:.6f} | {emtc_s} | {gap} | {level:g} | "
              f"{status} ({res.nit} it, {secs:.0f} s) | {end:.1e} | {t.torque.max():.3f}, {t.speed.max():.4f} | "
              f"{np.max(np.abs(w.x[:n] - pr.qf)):.1e}, {np.max(np.abs(w.x[n:])):.1e} | "
              f"{w.torque.max():.3f} ({jt}), {w.speed.max():.4f} | {'yes' if whole_fits else 'no'} |", flush=True)
    print(f"\n{args.arm}: {len(picks)} move{'s' if len(picks) != 1 else ''}; ramps on {tally[0]}; a transfer within its bounds on {tally[1]}; the whole "
          f"motion within its bounds (to {WHOLE_FIT:g}) on {tally[2]}, {tally[3]} of them with a ramp estimate within "
          "1 % of EMTC's t_f")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
