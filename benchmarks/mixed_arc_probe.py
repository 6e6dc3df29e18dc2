"""Probe: what a *mixed arc* would give the planner on a velocity-limited UR5-3 move (not part of the package).

On UR5-3 move 2 of ``benchmarks/near_min_time.py --arms ur5-3 --n 20``, the lift is the bottleneck. EMTC
puts the pan and the elbow on their own velocity limits while the lift accelerates and brakes, and lets
them leave those limits on interior arcs while the lift cruises. The planner's arcs are bangs, cruise arcs,
coasts, holds and rests. When the elbow brakes or accelerates at full torque while the lift cruises,
holding the lift on its limit needs 2.18x and 1.86x its bound, so the planner's answer is 3.54 % slower.

A **mixed arc** of joint ``j`` with partner ``b`` gives ``j`` the torque that holds ``b`` on its limit
(q̈_b = 0) with ``b``'s torque at ``s·τ_max,b``. It is the masked solve with row ``b`` in place of row
``j``: ``M[R, F] q̈_F = τ_R − h_R`` with ``R = F \\ {j} ∪ {b}``, where ``F`` is the joints not locked;
then ``τ_j = M[j, F] q̈_F + h_j``. This script solves the plan below with it and re-simulates the answer:

* pan ``+ c − coast x c +``, lift ``+ c −``, elbow ``− c x coast x c +``;
* unknowns: the 14 arc ends (t_f fixed at each value of ``--tf``);
* fixed-step RK4 (``--steps`` per t_f) on Pinocchio (CRBA, RNEA), in Python;
* Levenberg–Marquardt on the terminal and cruise-entry equations with the order kept, then SLSQP
  (minimize t_f; velocity limits, locked and mixed torques within their bounds, and every mixed arc
  inside its partner's cruise arc);
* the answer re-simulated with SciPy DOP853 (rtol 1e-11): terminal error, peak |τ|/limit, peak speed/limit.

It prints the planner's t_f for the move (``ocp.solve_multi``), and EMTC's with ``--emtc`` (about 7 s).
Measured 2026-12-24: 1.076 s is feasible (re-simulated terminal error 3.0e-7 rad, 1.0e-6 rad/s), against EMTC's
1.07561 s and the planner's 1.11366 s. It takes minutes, because the rollouts run in Python.

    python benchmarks/mixed_arc_probe.py [--tf 1.08 1.078 1.076] [--steps 150] [--emtc]

``--ramps``: instead, the **ramp estimate** of t_f on the 20 UR5-3 moves of ``near_min_time.py --arms ur5-3
--n 20`` (seed 0), beside the planner's t_f (and EMTC's with ``--emtc``, minutes). The bottleneck ``b``
(largest |Δq_i|/v_max,i) bangs toward its target from rest. Every other joint bangs with the sign
``σ_b·sign((M⁻¹)_ib)`` (at q0), which helps b accelerate, and is locked when it reaches its own limit.
This is simulated (RK4, 0.2 ms) until b reaches its limit, at t_a. The same is done backward in time
from rest at qf (the braking torques, signs from M⁻¹ at qf), until t_d. Then t_f = t_a + T_c + t_d, where
b cruises through T_c = (the remaining distance)/v_max,b. The helpers' motion between the ramps is left
out, so this is an estimate, not a motion. Measured 2026-12-24 against EMTC's (mesh) values: within
0.06 % on 16 of the 20 moves, among them moves 2 and 14, which the planner misses by 3.5 % and 4.2 %.

Units: s, rad, rad/s, N·m.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares, minimize

from ocp import solve_multi
from ocp.emtc import solve_emtc
from ocp.verification import velocity_limit
from znw_pin import load_arm

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint"]
Q0 = np.array([1.4296171063502774, -1.8656576987781426, 0.9186217857197763])
QF = np.array([-1.297377517589764, 1.4527156893995463, 0.16584488099636685])
#: Per joint its arcs: "+"/"-" bang, "c" cruise (locked; entered at the velocity limit), "l" coast
#: (locked at its entry speed), ("x", b, s) mixed arc with partner b whose torque is s·τ_max,b.
PLAN = [["+", "c", "-", "l", ("x", 1, -1.0), "c", "+"],
        ["+", "c", "-"],
        ["-", "c", ("x", 1, 1.0), "l", ("x", 1, -1.0), "c", "+"]]
#: Arc ends per joint (s), read off EMTC's mesh and a first restoration at 1.08 s.
SEED = [[0.0088, 0.0156, 0.0406, 1.0363, 1.0379, 1.0745], [0.0558, 1.0385],
        [0.0051, 0.0566, 0.0808, 1.0074, 1.0356, 1.0771]]


class MixedPlan:
    """The plan's rollouts and constraints on ``arm`` (see the module docstring)."""

    def __init__(self, arm, plan, steps: float):
        self.model, self.data = arm.model, arm.model.createData()
        self.n = arm.n
        self.u = np.asarray(arm.effort_limit, float)
        self.v = velocity_limit(arm)
        self.plan = [[m if isinstance(m, tuple) else (m,) for m in arcs] for arcs in plan]
        self.steps = steps

    def accel(self, q, v, modes):
        """(q̈, τ) with the joints' modes of one phase (locked and mixed torques from the dynamics)."""
        n = self.n
        M = pin.crba(self.model, self.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(self.model, self.data, q, v)
        locked = [j for j, m in enumerate(modes) if m[0] in "cl"]
        if any(m[0] == "x" and m[1] not in locked for m in modes):
            raise ValueError("a mixed arc outside its partner's cruise arc")
        mixed = [(j, m[1], m[2]) for j, m in enumerate(modes) if m[0] == "x"]
        free = [j for j in range(n) if j not in locked]
        tau = np.array([(1.0 if m[0] == "+" else -1.0) * self.u[j] if m[0] in "+-" else np.nan
                        for j, m in enumerate(modes)])
        for _, b, s in mixed:
            tau[b] = s * self.u[b]
        rows = [j for j in free if all(j != mj for mj, _, _ in mixed)] + [b for _, b, _ in mixed]
        qdd = np.zeros(n)
        if free:
            qdd[free] = np.linalg.solve(M[np.ix_(rows, free)], tau[rows] - h[rows])
        return qdd, M @ qdd + h

    def _split(self, z):
        out, k = [], 0
        for arcs in self.plan:
            out.append(np.asarray(z[k:k + len(arcs) - 1]))
            k += len(arcs) - 1
        return out

    def _phases(self, z, tf):
        ends = self._split(z)
        events = sorted((float(t), j) for j, e in enumerate(ends) for t in e)
        return [0.0] + [t for t, _ in events] + [tf], [j for _, j in events]

    def phase_steps(self, z, tf):
        """RK4 steps per phase at the arc ends ``z`` (kept fixed while a solver varies them: smooth rollouts)."""
        times, _ = self._phases(z, tf)
        return [max(2, int(np.ceil(max(b - a, 0.0) * self.steps / tf))) for a, b in zip(times[:-1], times[1:])]

    def rollout(self, z, tf, x0, xf, steps):
        """Terminal equations, cruise-entry equations and the margins (≥ 0 feasible) of the arc ends ``z``
        (``steps``: RK4 steps per phase, :meth:`phase_steps`)."""
        n = self.n
        times, who = self._phases(z, tf)
        cur = [0] * n
        x = x0.copy()
        entry, margin = [], {}
        for p in range(len(times) - 1):
            modes = [self.plan[j][cur[j]] for j in range(n)]
            k = steps[p]
            hh = (times[p + 1] - times[p]) / k

            def f(xx, modes=modes):
                qdd, tq = self.accel(xx[:n], xx[n:], modes)
                return np.concatenate([xx[n:], qdd]), tq

            for _ in range(k):
                k1, tq = f(x)
                for j, m in enumerate(modes):
                    if m[0] in "clx":
                        key = (j, cur[j], "torque")
                        margin[key] = min(margin.get(key, np.inf), 1.0 - abs(tq[j]) / self.u[j])
                    if m[0] != "c":
                        key = (j, cur[j], "speed")
                        margin[key] = min(margin.get(key, np.inf), self.v[j] - abs(x[n + j]))
                k2, _ = f(x + 0.5 * hh * k1)
                k3, _ = f(x + 0.5 * hh * k2)
                k4, _ = f(x + hh * k3)
                x = x + hh / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                if not np.all(np.abs(x) < 1e6):
                    raise ValueError("the rollout diverged")
            if p < len(who):
                j = who[p]
                cur[j] += 1
                if self.plan[j][cur[j]][0] == "c":
                    entry.append(abs(x[n + j]) - self.v[j])
        keys = [(j, a, kind) for j, arcs in enumerate(self.plan) for a, m in enumerate(arcs)
                for kind in (("torque",) if m[0] in "clx" else ()) + (("speed",) if m[0] != "c" else ())]
        term = np.concatenate([x[:n] - xf[:n], x[n:] * tf / 2.0])
        return term, np.array(entry), np.array([margin.get(k_, 0.0) for k_ in keys])

    def order(self, z, tf):
        """Arc lengths (≥ 0) and, per mixed arc, its distance inside its partner's cruise arc."""
        ends = self._split(z)
        out = []
        for e in ends:
            if len(e):
                out += [e[0], *np.diff(e), tf - e[-1]]
        for j, arcs in enumerate(self.plan):
            for a, m in enumerate(arcs):
                if m[0] == "x":
                    c = next(k for k, mm in enumerate(self.plan[m[1]]) if mm[0] == "c")
                    x_in = ends[j][a - 1] if a > 0 else 0.0
                    x_out = ends[j][a] if a < len(arcs) - 1 else tf
                    out += [x_in - ends[m[1]][c - 1], ends[m[1]][c] - x_out]
        return np.array(out)


def restore(mp: MixedPlan, z0, tf, x0, xf):
    """Levenberg–Marquardt (SciPy ``least_squares``) on the terminal and cruise-entry equations at ``tf``,
    the order as a penalty; returns the arc ends and the largest residual."""

    steps = mp.phase_steps(z0, tf)
    n_res = 2 * mp.n + sum(m[0] == "c" for arcs in mp.plan for m in arcs) + mp.order(z0, tf).size

    def res(z):
        o = np.minimum(mp.order(z, tf), 0.0)
        try:
            term, entry, _ = mp.rollout(z, tf, x0, xf, steps)
        except (ValueError, np.linalg.LinAlgError):  # a mixed arc outside its partner's cruise
            return np.full(n_res, 1e3)
        return np.concatenate([term, entry, 10.0 * o])

    r = least_squares(res, np.clip(z0, 0.0, tf), bounds=(0.0, tf), xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=400)
    return r.x, float(np.max(np.abs(r.fun)))


def minimize_tf(mp: MixedPlan, z0, tf0, x0, xf):
    """SLSQP over the arc ends and t_f from a restored plan; returns ``(z, tf, residual, min margin)``."""
    steps = mp.phase_steps(z0, tf0)
    sizes = [v.size for v in mp.rollout(z0, tf0, x0, xf, steps)]

    def ev(w):
        try:
            return mp.rollout(w[:-1], w[-1], x0, xf, steps)
        except (ValueError, np.linalg.LinAlgError):  # an iterate with a mixed arc outside its partner's cruise
            return np.full(sizes[0], 1e3), np.full(sizes[1], 1e3), np.full(sizes[2], -1e3)

    cons = [{"type": "eq", "fun": lambda w: np.concatenate(ev(w)[:2])},
            {"type": "ineq", "fun": lambda w: ev(w)[2]},
            {"type": "ineq", "fun": lambda w: mp.order(w[:-1], w[-1])}]
    w0 = np.concatenate([z0, [tf0]])
    r = minimize(lambda w: w[-1], w0, jac=lambda w: np.eye(w.size)[-1], constraints=cons, method="SLSQP",
                 options={"maxiter": 150, "ftol": 1e-12})
    term, entry, marg = ev(r.x)
    return r.x[:-1], float(r.x[-1]), float(np.max(np.abs(np.concatenate([term, entry])))), float(np.min(marg))


def resimulate(mp: MixedPlan, z, tf, x0, xf):
    """SciPy DOP853 (rtol 1e-11) on the same control law, phase by phase: (max |q − q_f|, max |v|,
    peak |τ|/limit, peak speed/limit)."""
    n = mp.n
    times, who = mp._phases(z, tf)
    cur = [0] * n
    x = x0.copy()
    peak_tau = peak_v = 0.0
    for p in range(len(times) - 1):
        modes = [mp.plan[j][cur[j]] for j in range(n)]
        if times[p + 1] > times[p]:
            sol = solve_ivp(lambda _t, xx: np.concatenate([xx[n:], mp.accel(xx[:n], xx[n:], modes)[0]]),
                            (times[p], times[p + 1]), x, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
            for t in np.linspace(times[p], times[p + 1], 20):
                xx = sol.sol(t)
                tq = mp.accel(xx[:n], xx[n:], modes)[1]
                peak_tau = max(peak_tau, float(np.max(np.abs(tq) / mp.u)))
                peak_v = max(peak_v, float(np.max(np.abs(xx[n:]) / mp.v)))
            x = sol.y[:, -1]
        if p < len(who):
            cur[who[p]] += 1
    return float(np.max(np.abs(x[:n] - xf[:n]))), float(np.max(np.abs(x[n:]))), peak_tau, peak_v


def _ramp(mp: MixedPlan, x0, signs, b, backward: bool, h: float = 2e-4, t_max: float = 2.0):
    """Bang every joint with ``signs`` from ``x0``, locking each joint when it reaches its velocity limit,
    until ``b`` reaches its own; in reversed time with ``backward`` (from rest at the target). Returns
    (time, state there); raises ValueError when b does not reach its limit within ``t_max``."""
    n = mp.n
    locked = [False] * n
    x, t = x0.copy(), 0.0
    direction = -1.0 if backward else 1.0
    while t < t_max:
        modes = [("c",) if locked[j] else (("+",) if signs[j] > 0 else ("-",)) for j in range(n)]

        def f(xx, modes=modes):
            return direction * np.concatenate([xx[n:], mp.accel(xx[:n], xx[n:], modes)[0]])

        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        xn = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        over = [j for j in range(n) if not locked[j] and abs(xn[n + j]) >= mp.v[j]]
        if over:  # the first joint to reach its limit in this step, cut there (linearly) and locked
            frac = {j: (mp.v[j] - abs(x[n + j])) / max(abs(xn[n + j]) - abs(x[n + j]), 1e-300) for j in over}
            j = min(over, key=lambda k: frac[k])
            xn = x + frac[j] * (xn - x)
            xn[n + j] = np.sign(xn[n + j]) * mp.v[j]
            locked[j] = True
            t += frac[j] * h
            if j == b:
                return t, xn
        else:
            t += h
        x = xn
    raise ValueError(f"joint {b} does not reach its velocity limit within {t_max} s")


def ramp_estimate(arm, q0, qf) -> tuple[float, int]:
    """The ramp estimate of t_f (see the module docstring) and the bottleneck joint."""
    n = arm.n
    mp = MixedPlan(arm, [["+"]] * n, 150.0)
    d = qf - q0
    b = int(np.argmax(np.abs(d) / mp.v))
    sb = float(np.sign(d[b]))

    def helping(q):
        M = pin.crba(mp.model, mp.data, q)
        m_inv = np.linalg.inv(np.triu(M) + np.triu(M, 1).T)
        return np.array([sb * np.sign(m_inv[i, b]) if i != b else sb for i in range(n)])

    ta, xa = _ramp(mp, np.concatenate([q0, np.zeros(n)]), helping(q0), b, backward=False)
    td, xd = _ramp(mp, np.concatenate([qf, np.zeros(n)]), -helping(qf), b, backward=True)
    tc = (xd[b] - xa[b]) / (sb * mp.v[b])
    if tc < 0.0:
        raise ValueError(f"joint {b} does not cruise: its ramps overlap by {-tc:.3g} s")
    return ta + tc + td, b


def ramps(emtc: bool) -> None:
    """The ramp estimate beside the planner (and EMTC) on the 20 UR5-3 moves of the planner benchmark."""
    from near_min_time import random_moves  # (benchmarks/, this script's folder)

    arm = load_arm("ur5", joints=JOINTS)
    print("| move | bottleneck | ramp t_f | planner t_f | " + ("EMTC t_f | ramp / EMTC − 1 | planner / EMTC − 1 |" if emtc else ""))
    print("|---|---|---|---|" + ("---|---|---|" if emtc else ""))
    for i, (q0, qf) in enumerate(random_moves(arm, 20, 0, 2.0)):
        m = solve_multi(arm, q0, qf)
        try:
            tr, b = ramp_estimate(arm, q0, qf)
            ramp_s, b_s = f"{tr:.5f}", arm.joint_names[b]
        except ValueError as exc:
            tr, ramp_s, b_s = float("nan"), f"({exc})", ""
        row = f"| {i} | {b_s} | {ramp_s} | {m.tf:.5f} |"
        if emtc:
            e = solve_emtc(arm, q0, qf)
            row += f" {e.tf:.5f} | {100 * (tr / e.tf - 1):+.3f} % | {100 * (m.tf / e.tf - 1):+.3f} % |"
        print(row, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tf", type=float, nargs="+", default=[1.08, 1.078, 1.076], help="t_f values to restore at, s")
    ap.add_argument("--steps", type=float, default=150.0, help="RK4 steps per t_f")
    ap.add_argument("--emtc", action="store_true", help="also solve EMTC on the move (about 7 s; --ramps: every move)")
    ap.add_argument("--ramps", action="store_true", help="the ramp estimate on the 20 UR5-3 benchmark moves instead")
    args = ap.parse_args()
    if args.ramps:
        ramps(args.emtc)
        return
    arm = load_arm("ur5", joints=JOINTS)
    x0, xf = np.concatenate([Q0, np.zeros(3)]), np.concatenate([QF, np.zeros(3)])
    m = solve_multi(arm, Q0, QF)
    print(f"planner (ocp.solve_multi): {m.status}, t_f {m.tf:.6f} s, patterns {m.patterns}")
    if args.emtc:
        e = solve_emtc(arm, Q0, QF)
        print(f"EMTC: {e.status}, t_f {e.tf:.6f} s")
    mp = MixedPlan(arm, PLAN, args.steps)
    z = np.concatenate([np.asarray(s, float) for s in SEED])
    best = None
    t0 = time.perf_counter()
    for tf in args.tf:
        zr, rr = restore(mp, z * tf / 1.08, tf, x0, xf)
        print(f"restored at t_f {tf:.6f} s: residual {rr:.1e} ({time.perf_counter() - t0:.0f} s)")
        if rr > 1e-8:
            continue
        zs, tfs, res, marg = minimize_tf(mp, zr, tf, x0, xf)
        ok = res < 1e-8 and marg > -1e-9
        print(f"  SLSQP: t_f {tfs:.6f} s, residual {res:.1e}, min margin {marg:.1e}, {'feasible' if ok else 'infeasible'}"
              f" ({time.perf_counter() - t0:.0f} s)")
        z = zs if ok else zr
        if ok and (best is None or tfs < best[1]):
            best = (zs, tfs)
    if best is None:
        print("no feasible plan")
        return
    dq, dv, pt, pv = resimulate(mp, best[0], best[1], x0, xf)
    print(f"best t_f {best[1]:.6f} s ({100 * (best[1] / m.tf - 1):+.2f} % against the planner); re-simulated "
          f"(DOP853 rtol 1e-11): |q - q_f| {dq:.1e} rad, |v| {dv:.1e} rad/s, peak |tau|/limit {pt:.6f}, "
          f"peak speed/limit {pv:.9f}")


if __name__ == "__main__":
    main()
