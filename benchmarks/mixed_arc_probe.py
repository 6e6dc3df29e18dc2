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
    python benchmarks/mixed_arc_probe.py --ramps [--emtc]
    python benchmarks/mixed_arc_probe.py --auto 2 14 [--emtc]

``--ramps``: instead, the **ramp estimate** of t_f on the 20 UR5-3 moves of ``near_min_time.py --arms ur5-3
--n 20`` (seed 0), beside the planner's t_f (and EMTC's with ``--emtc``, minutes). The bottleneck ``b``
(largest |Δq_i|/v_max,i) bangs toward its target from rest. Every other joint bangs with the sign
``σ_b·sign((M⁻¹)_ib)`` (at q0), which helps b accelerate, and is locked when it reaches its own limit.
This is simulated (RK4, 0.2 ms) until b reaches its limit, at t_a. The same is done backward in time
from rest at qf (the braking torques, signs from M⁻¹ at qf), until t_d. Then t_f = t_a + T_c + t_d, where
b cruises through T_c = (the remaining distance)/v_max,b. The helpers' motion between the ramps is left
out, so this is an estimate, not a motion. Measured 2026-12-24 against EMTC's (mesh) values: within
0.06 % on 16 of the 20 moves, among them moves 2 and 14, which the planner misses by 3.5 % and 4.2 %.

``--auto MOVE ...``: the **automatic helper plan** on those UR5-3 moves, built without EMTC's motion:

1. the two ramps above (their end states, and when each helper reached its limit);
2. between them, the bottleneck cruises and every helper makes a transition from its limit speed to a
   coast speed, coasts, and makes a transition to its limit speed at the start of the down-ramp. The
   transitions are bangs, simulated forward from the up-ramp's end and backward from the down-ramp's
   start; the coast speeds make the two coasts meet (Levenberg–Marquardt, one unknown a helper);
3. where a bang transition needs more than the bottleneck's bound to hold it on its limit, that
   transition becomes a mixed arc (for the helper with the largest coupling M_bj only: two mixed arcs with
   one partner at the same time are singular), and step 2 is repeated;
4. the plan is restored at the ramp t_f and SLSQP minimizes t_f (from slightly later t_f when it stops a
   hair outside), then the answer is re-simulated.

Measured 2026-12-24: move 2, 1.075515 s (EMTC 1.075612 s, the planner 1.113661 s); move 14, 0.809599 s
(EMTC 0.809645 s, the planner 0.843418 s); each re-simulated within 5.1e-7 rad and 3.7e-7 rad/s of rest at
the target, at peak |τ|/limit 1.0. On moves 5 and 7 the coasts do not meet (step 2), so there is no plan.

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
from znw_pin.mass_matrix import mass_matrix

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
        M = mass_matrix(self.model, self.data, q)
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


def _dop853_samples(mp: MixedPlan, z, tf, x0, rtol: float, samples: int, out: dict):
    """SciPy DOP853 on the plan, phase by phase: yields ``(arc index per joint, state, torques)`` at
    ``samples`` instants of every phase; ``out["x"]`` is the end state afterwards."""
    n = mp.n
    times, who = mp._phases(z, tf)
    cur, x = [0] * n, x0.copy()
    for p in range(len(times) - 1):
        modes = [mp.plan[j][cur[j]] for j in range(n)]
        if times[p + 1] > times[p]:
            sol = solve_ivp(lambda _t, xx, modes=modes: np.concatenate([xx[n:], mp.accel(xx[:n], xx[n:], modes)[0]]),
                            (times[p], times[p + 1]), x, method="DOP853", rtol=rtol, atol=0.1 * rtol,
                            dense_output=True)
            for t in np.linspace(times[p], times[p + 1], samples):
                y = sol.sol(t)
                yield list(cur), y, mp.accel(y[:n], y[n:], modes)[1]
            x = sol.y[:, -1]
        if p < len(who):
            cur[who[p]] += 1
    out["x"] = x


def resimulate(mp: MixedPlan, z, tf, x0, xf):
    """SciPy DOP853 (rtol 1e-11) on the same control law, phase by phase: (max |q − q_f|, max |v|,
    peak |τ|/limit, peak speed/limit)."""
    n = mp.n
    out: dict = {}
    peak_tau = peak_v = 0.0
    for _, y, tq in _dop853_samples(mp, z, tf, x0, 1e-11, 20, out):
        peak_tau = max(peak_tau, float(np.max(np.abs(tq) / mp.u)))
        peak_v = max(peak_v, float(np.max(np.abs(y[n:]) / mp.v)))
    x = out["x"]
    return float(np.max(np.abs(x[:n] - xf[:n]))), float(np.max(np.abs(x[n:]))), peak_tau, peak_v


def _rk4_step(mp: "MixedPlan", x, modes, h: float, direction: float = 1.0):
    """One classical RK4 step of size ``h`` of the dynamics under ``modes`` (``direction`` −1: reversed time)."""
    n = mp.n

    def f(xx):
        return direction * np.concatenate([xx[n:], mp.accel(xx[:n], xx[n:], modes)[0]])

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _ramp(mp: MixedPlan, x0, signs, b, backward: bool, h: float = 2e-4, t_max: float = 2.0):
    """Bang every joint with ``signs`` from ``x0``, locking each joint when it reaches its velocity limit,
    until ``b`` reaches its own; in reversed time with ``backward`` (from rest at the target). Returns
    (time, state there, per joint the time it reached its limit or None); raises ValueError when b does
    not reach its limit within ``t_max``."""
    n = mp.n
    locked = [False] * n
    lock_t: list[float | None] = [None] * n
    x, t = x0.copy(), 0.0
    direction = -1.0 if backward else 1.0
    while t < t_max:
        modes = [("c",) if locked[j] else (("+",) if signs[j] > 0 else ("-",)) for j in range(n)]
        xn = _rk4_step(mp, x, modes, h, direction)
        over = [j for j in range(n) if not locked[j] and abs(xn[n + j]) >= mp.v[j]]
        if over:  # the first joint to reach its limit in this step, cut there (linearly) and locked
            frac = {j: (mp.v[j] - abs(x[n + j])) / max(abs(xn[n + j]) - abs(x[n + j]), 1e-300) for j in over}
            j = min(over, key=lambda k: frac[k])
            xn = x + frac[j] * (xn - x)
            xn[n + j] = np.sign(xn[n + j]) * mp.v[j]
            locked[j] = True
            t += frac[j] * h
            lock_t[j] = t
            if j == b:
                return t, xn, lock_t
        else:
            t += h
        x = xn
    raise ValueError(f"joint {b} does not reach its velocity limit within {t_max} s")


def _ramps(arm, q0, qf):
    """The two ramps of the ramp estimate (module docstring): ``(mp, b, sb, (ta, xa, la), (td, xd, ld), tc)``."""
    n = arm.n
    mp = MixedPlan(arm, [["+"]] * n, 150.0)
    d = qf - q0
    b = int(np.argmax(np.abs(d) / mp.v))
    sb = float(np.sign(d[b]))

    def helping(q):
        m_inv = np.linalg.inv(mass_matrix(mp.model, mp.data, q))
        return np.array([sb * np.sign(m_inv[i, b]) if i != b else sb for i in range(n)])

    up = _ramp(mp, np.concatenate([q0, np.zeros(n)]), helping(q0), b, backward=False)
    down = _ramp(mp, np.concatenate([qf, np.zeros(n)]), -helping(qf), b, backward=True)
    tc = (down[1][b] - up[1][b]) / (sb * mp.v[b])
    if tc < 0.0:
        raise ValueError(f"joint {b} does not cruise: its ramps overlap by {-tc:.3g} s")
    return mp, b, sb, up, down, tc


def ramp_estimate(arm, q0, qf) -> tuple[float, int]:
    """The ramp estimate of t_f (see the module docstring) and the bottleneck joint."""
    _, b, _, up, down, tc = _ramps(arm, q0, qf)
    return up[0] + tc + down[0], b


def _transfer(mp: MixedPlan, b, up, down, tc, mixed: dict, h: float = 1e-4):
    """The helpers' coast speeds between the ramps: each helper leaves the up-ramp's end state at t_a with a
    transition (a bang toward its coast speed, or the mixed arc ``mixed[(j, "X1")]``) and coasts; backward
    in time from the down-ramp's start likewise ("X2"); the coast speeds make the two coasts meet
    (Levenberg–Marquardt, one unknown a helper). Returns (speeds, residual, forward and backward switch
    times after t_a and before t_a + T_c)."""
    n = mp.n
    helpers = [k for k in range(n) if k != b]
    xa, xd = up[1], down[1]

    def sim(vc, backward):
        x, t = (xd if backward else xa).copy(), 0.0
        done = {k: False for k in helpers}
        tsw, qsw = {}, {}
        direction = -1.0 if backward else 1.0
        while not all(done.values()):
            if t > tc:
                raise ValueError("a helper does not reach its coast speed")
            modes = []
            for k in range(n):
                if k == b:
                    modes.append(("c",))
                elif done[k]:
                    modes.append(("l",))
                else:
                    key = (k, "X2" if backward else "X1")
                    target = vc[helpers.index(k)]
                    # forward: toward the coast speed; backward: the forward-time torque that reaches the limit
                    up_ = (target > x[n + k]) if not backward else (x[n + k] > target)
                    modes.append(mixed[key] if key in mixed else (("+",) if up_ else ("-",)))
            xn = _rk4_step(mp, x, modes, h, direction)
            for k in helpers:
                target = vc[helpers.index(k)]
                if not done[k] and (x[n + k] - target) * (xn[n + k] - target) <= 0.0:
                    fr = (target - x[n + k]) / (xn[n + k] - x[n + k]) if xn[n + k] != x[n + k] else 0.0
                    tsw[k], qsw[k], done[k] = t + fr * h, x[k] + fr * (xn[k] - x[k]), True
                    xn[n + k] = target
            if not np.all(np.abs(xn) < 1e6):
                raise ValueError("the transfer diverged")
            x, t = xn, t + h
        return tsw, qsw

    def resid(vc):
        try:
            (tf_, qf_), (tb_, qb_) = sim(vc, False), sim(vc, True)
        except (ValueError, np.linalg.LinAlgError):
            return np.full(len(helpers), 1e2)
        return np.array([qb_[k] - qf_[k] - vc[j] * (tc - tf_[k] - tb_[k]) for j, k in enumerate(helpers)])

    vmax = mp.v[helpers] * 0.999
    vc0 = np.clip([(xd[k] - xa[k]) / tc for k in helpers], -0.99 * vmax, 0.99 * vmax)
    r = least_squares(resid, vc0, bounds=(-vmax, vmax), xtol=1e-13, ftol=1e-13)
    (tf_, _), (tb_, _) = sim(r.x, False), sim(r.x, True)
    return r.x, float(np.max(np.abs(r.fun))), tf_, tb_


def _assemble(mp: MixedPlan, b, sb, up, down, tc, speeds, tsw_f, tsw_b, mixed: dict):
    """The plan (bottleneck ``± c ∓``; helpers ``σ c X1 coast X2 c −σ'``) and its arc ends."""
    n = mp.n
    (ta, xa, la), (td, xd, ld) = up, down
    helpers = [k for k in range(n) if k != b]
    plan, z = [], []
    for k in range(n):
        if k == b:
            plan.append(["+" if sb > 0 else "-", "c", "-" if sb > 0 else "+"])
            z += [ta, ta + tc]
            continue
        vc = speeds[helpers.index(k)]
        x1 = mixed.get((k, "X1"), ("+" if vc > xa[n + k] else "-",))
        x2 = mixed.get((k, "X2"), ("+" if xd[n + k] > vc else "-",))
        plan.append([("+" if xa[n + k] > 0 else "-",), ("c",), x1, ("l",), x2, ("c",), ("-" if xd[n + k] > 0 else "+",)])
        eps = 1e-6 if any(j == k for j, _ in mixed) else 0.0  # a mixed arc strictly inside b's cruise
        z += [la[k] if la[k] is not None else 0.5 * ta, ta + eps, ta + tsw_f[k], ta + tc - tsw_b[k], ta + tc - eps,
              ta + tc + td - (ld[k] if ld[k] is not None else 0.0)]
    return plan, np.array(z), ta + tc + td


def _bottleneck_torque_peaks(mp: MixedPlan, z, tf, x0, b):
    """Per helper transition ("X1"/"X2") of a plan with bang transitions, b's torque/limit of largest
    magnitude over it (SciPy DOP853 on the plan, 6 samples a phase)."""
    peaks: dict = {}
    for cur, _, tq in _dop853_samples(mp, z, tf, x0, 1e-9, 6, {}):
        ratio = tq[b] / mp.u[b]
        for k in range(mp.n):
            for key, a in (("X1", 2), ("X2", 4)):
                if k != b and cur[k] == a and abs(ratio) > abs(peaks.get((k, key), 0.0)):
                    peaks[(k, key)] = ratio
    return peaks


def auto_motion(arm, q0, qf, log=print):
    """The automatic helper plan (see the module docstring's ``--auto``): ``(t_f, re-simulation)`` of the
    feasible answer, or None."""
    n = arm.n
    mp0, b, sb, up, down, tc = _ramps(arm, q0, qf)
    x0, xf = np.concatenate([q0, np.zeros(n)]), np.concatenate([qf, np.zeros(n)])
    mixed: dict = {}
    speeds, res, tsw_f, tsw_b = _transfer(mp0, b, up, down, tc, mixed)
    plan, z, tf = _assemble(mp0, b, sb, up, down, tc, speeds, tsw_f, tsw_b, mixed)
    mp = MixedPlan(arm, plan, 150.0)
    peaks = _bottleneck_torque_peaks(mp, z, tf, x0, b)
    M = mass_matrix(mp.model, mp.data, q0)
    top = max((k for k in range(n) if k != b), key=lambda k: abs(M[b, k]))
    mixed = {key: ("x", b, float(np.sign(v))) for key, v in peaks.items() if abs(v) > 1.0 and key[0] == top}
    log(f"  bottleneck {arm.joint_names[b]}; ramp t_f {tf:.6f} s; bang transfer residual {res:.1e}; "
        f"its largest |tau_b|/limit {max((abs(v) for v in peaks.values()), default=0.0):.2f}; mixed arcs {sorted(mixed)}")
    if mixed:
        speeds, res, tsw_f, tsw_b = _transfer(mp0, b, up, down, tc, mixed)
        plan, z, tf = _assemble(mp0, b, sb, up, down, tc, speeds, tsw_f, tsw_b, mixed)
        mp = MixedPlan(arm, plan, 150.0)
        log(f"  transfer with the mixed arcs: residual {res:.1e}")
    if res > 1e-8:
        log("  no transfer: the helpers' coasts do not meet")
        return None
    zr, rr = restore(mp, z, tf, x0, xf)
    if rr < 1e-3:  # a second pass from there (its phase steps re-counted at the restored arc ends)
        zr, rr = restore(mp, zr, tf, x0, xf)
    zs, tfs, r2, marg = minimize_tf(mp, zr, tf, x0, xf)
    log(f"  restored at the ramp t_f: residual {rr:.1e}; SLSQP: t_f {tfs:.6f} s, residual {r2:.1e}, min margin {marg:.1e}")
    for k in range(1, 4):
        if r2 < 1e-8 and marg > -1e-9:
            break
        # SLSQP stuck at a point that misses by a hair: again from the plan restored a little later (the
        # ramp t_f is a limit of full effort, where its finite differences see no way to a feasible side)
        t_k = tf * (1.0 + 1e-5 * 4 ** k)
        zr, rr = restore(mp, np.where(zr > up[0] + 0.5 * tc, zr + (t_k - tf), zr), t_k, x0, xf)
        zs, tfs, r2, marg = minimize_tf(mp, zr, t_k, x0, xf)
        log(f"  from {t_k:.6f} s: restored {rr:.1e}; SLSQP: t_f {tfs:.6f} s, residual {r2:.1e}, min margin {marg:.1e}")
    if not (r2 < 1e-8 and marg > -1e-9):
        return None
    return tfs, resimulate(mp, zs, tfs, x0, xf)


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


def auto(moves: list[int], emtc: bool) -> None:
    """The automatic helper plan on UR5-3 benchmark moves, beside the planner (and EMTC)."""
    from near_min_time import random_moves  # (benchmarks/, this script's folder)

    arm = load_arm("ur5", joints=JOINTS)
    all_moves = random_moves(arm, 20, 0, 2.0)
    for i in moves:
        q0, qf = all_moves[i]
        t0 = time.perf_counter()
        m = solve_multi(arm, q0, qf)
        ref = f"planner {m.tf:.6f} s"
        if emtc:
            e = solve_emtc(arm, q0, qf)
            ref += f", EMTC {e.tf:.6f} s ({e.status})"
        print(f"move {i}: {ref}")
        try:
            out = auto_motion(arm, q0, qf)
        except ValueError as exc:
            out = None
            print(f"  {exc}")
        if out is None:
            print(f"  no feasible helper plan ({time.perf_counter() - t0:.0f} s)")
            continue
        tf, (dq, dv, pt, pv) = out
        print(f"  helper plan t_f {tf:.6f} s ({100 * (tf / m.tf - 1):+.2f} % against the planner"
              + (f", {100 * (tf / e.tf - 1):+.3f} % against EMTC" if emtc else "") + f"); re-simulated: |q - q_f| "
              f"{dq:.1e} rad, |v| {dv:.1e} rad/s, peak |tau|/limit {pt:.6f}, peak speed/limit {pv:.9f} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tf", type=float, nargs="+", default=[1.08, 1.078, 1.076], help="t_f values to restore at, s")
    ap.add_argument("--steps", type=float, default=150.0, help="RK4 steps per t_f")
    ap.add_argument("--emtc", action="store_true", help="also solve EMTC on the move (about 7 s; --ramps: every move)")
    ap.add_argument("--ramps", action="store_true", help="the ramp estimate on the 20 UR5-3 benchmark moves instead")
    ap.add_argument("--auto", type=int, nargs="+", metavar="MOVE",
                    help="the automatic helper plan on these UR5-3 benchmark moves instead")
    args = ap.parse_args()
    if args.ramps:
        ramps(args.emtc)
        return
    if args.auto:
        auto(args.auto, args.emtc)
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
