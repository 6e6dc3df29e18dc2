"""Fast ZNW rollout: the position law integrated by compiled fixed-step DOP853 stages, events located.

This is the engine the root finder calls (the scipy/``pin.aba`` rollout of :mod:`znw_pin.rollout`
stays the independent verifier). Route, measured on this machine (see ``benchmarks/znw_speed.py``):

* dynamics: CasADi SX of an ABA with *locked* joints (:mod:`znw_pin.compiled`), compiled to C once
  per model and cached on disk; called through ctypes (~2 µs per call instead of CasADi's ~40 µs);
* integration: the 8th-order DOP853 stages at a fixed step h (default ``t_est/steps``), in folds of
  ``FOLD_STEPS`` steps per call (a loop in C, not an unrolled horizon). Events — switch
  (q_i crosses qsw_i), cruise entry (|q̇_i| reaches its velocity limit), stop (q̇_i reaches 0) —
  are detected between steps and located to ~1e-14 s by Newton on the sub-step length (one
  compiled step per iteration);
* law, per joint i (s_i = sign(qf_i − q0_i)): ``ACCEL`` τ_i = s_i·τmax_i; ``CRUISE`` (s_i·q̇_i at
  the limit) and ``HELD`` (arrived) q̈_i = 0 by the locked-joint ABA, their torques from RNEA are
  checked against the bound, never clipped; ``DECEL`` τ_i = −s_i·τmax_i until q̇_i = 0. The rollout
  does *not* stop a joint at its target: it decelerates to rest wherever that is, so the arrival
  residual s_i·(q_stop,i − qf_i) is a smooth function of the switching positions (the root finder
  drives it to −margin; there the exact law and this rollout coincide).

Measured accuracy: the step is chosen so that the fixed-step error in the stop position is
≤ 1e-12 rad on the thesis and URDF arms (h⁸ convergence; see tests/test_znw_engine.py).
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass, field

import numpy as np

from .compiled import CompiledDynamics

__all__ = ["FastMode", "FastRollout", "fast_rollout", "BatchResiduals"]

logger = logging.getLogger(__name__)


class FastMode(enum.IntEnum):
    """Control phase of one joint in the fast rollout."""

    ACCEL = 0
    DECEL = 1
    HELD = 2
    CRUISE = 3


@dataclass
class FastRollout:
    """Outcome of one fast rollout (times s, positions rad or m, torques as ratios of the bound).

    Attributes:
        status: ``"arrived"`` (every joint at rest) or ``"timeout"`` (t_max reached).
        stop_time, stop_position: per joint, when and where it came to rest (nan: never).
        residual: s_i·(q_stop,i − qf_i) (negative: short of the target).
        switch_time: per joint (nan: never; t0 when decelerating from the start).
        cruise: per joint [t_enter, t_leave] or None.
        peak_locked_ratio, peak_locked_time: per joint, max |τ_i|/τmax_i while held or cruising.
        peak_locked_kind: per joint, "hold" or "cruise" for that peak ("" if never locked).
        q_min, q_max, t_q_min, t_q_max: per joint extremes of the position and when.
        v_peak: per joint max |q̇_i|.
        tf: last stop time.
        n_steps: integrator steps taken.
    """

    status: str
    stop_time: np.ndarray
    stop_position: np.ndarray
    residual: np.ndarray
    switch_time: np.ndarray
    cruise: list
    peak_locked_ratio: np.ndarray
    peak_locked_time: np.ndarray
    peak_locked_kind: list
    q_min: np.ndarray
    q_max: np.ndarray
    t_q_min: np.ndarray
    t_q_max: np.ndarray
    v_peak: np.ndarray
    tf: float
    final_x: np.ndarray
    n_steps: int = 0
    samples: list = field(default_factory=list)


def fast_rollout(
    eng: CompiledDynamics,
    q0: np.ndarray,
    v0: np.ndarray,
    qf: np.ndarray,
    direction: np.ndarray,
    switch_position: np.ndarray,
    effort_limit: np.ndarray,
    velocity_limit: np.ndarray,
    h: float,
    t_max: float,
    modes0: list[FastMode] | None = None,
    t0: float = 0.0,
    record: bool = False,
) -> FastRollout:
    """Simulate the ZNW law from (q0, v0) at time t0 until every joint is at rest (or t_max).

    Args:
        eng: Compiled engine of the arm.
        q0, v0: Start state (rad, rad/s or m, m/s).
        qf: Targets.
        direction: s_i ∈ {−1, 0, +1}; 0: the joint is held (it must be at rest).
        switch_position: qsw_i.
        effort_limit: τmax_i.
        velocity_limit: vmax_i (inf: none).
        h: Fixed step, s.
        t_max: Give up at this time, s.
        modes0: Initial modes (default: ACCEL for moving joints, DECEL where the start is at or
            past the switching position, HELD where direction is 0).
        record: Keep the (t, x, τ) samples at every step (for plotting / checks).
    """
    if eng.c_rollout is not None and not record:
        return _c_fast_rollout(eng, q0, v0, qf, direction, switch_position, effort_limit, velocity_limit, h, t_max, modes0, t0)
    if eng.fold is None:  # the Python reference driver needs the VM functions
        raise RuntimeError("record=True needs the VM engine: compiled_dynamics(model, compile=False)")
    n = eng.n
    K = eng.fold_steps
    s = np.asarray(direction, dtype=float)
    qsw = np.asarray(switch_position, dtype=float)
    tau_max = np.asarray(effort_limit, dtype=float)
    vmax = np.asarray(velocity_limit, dtype=float)
    x = np.concatenate([np.asarray(q0, float), np.asarray(v0, float)])
    t = float(t0)
    if modes0 is None:
        modes = []
        for i in range(n):
            if s[i] == 0:
                modes.append(FastMode.HELD)
            elif s[i] * (x[i] - qsw[i]) >= 0:
                modes.append(FastMode.DECEL)
            elif np.isfinite(vmax[i]) and s[i] * x[n + i] >= vmax[i]:
                modes.append(FastMode.CRUISE)
            else:
                modes.append(FastMode.ACCEL)
    else:
        modes = list(modes0)
    nan = np.full(n, np.nan)
    stop_time, stop_pos, switch_time = nan.copy(), nan.copy(), nan.copy()
    cruise: list = [None] * n
    for i in range(n):
        if modes[i] == FastMode.HELD:
            stop_time[i] = t
            stop_pos[i] = x[i]
        elif modes[i] == FastMode.DECEL and modes0 is None:
            switch_time[i] = t
        elif modes[i] == FastMode.CRUISE:
            cruise[i] = [t, np.nan]
    peak = np.zeros(n)
    peak_t = np.full(n, np.nan)
    peak_kind = [""] * n
    q_min = x[:n].copy()
    q_max = x[:n].copy()
    t_qmin = np.full(n, t)
    t_qmax = np.full(n, t)
    v_peak = np.abs(x[n:]).copy()
    samples: list = []
    n_steps = 0
    status = "arrived"
    H = np.full((1, K), h)
    fin_v = np.isfinite(vmax)

    def params() -> np.ndarray:
        tau = np.zeros(n)
        w = np.zeros(n)
        for i, m in enumerate(modes):
            if m == FastMode.ACCEL:
                tau[i], w[i] = s[i] * tau_max[i], 1.0
            elif m == FastMode.DECEL:
                tau[i], w[i] = -s[i] * tau_max[i], 1.0
        return np.concatenate([tau, w])

    def event_values(X: np.ndarray) -> np.ndarray:
        """Event functions (rows: 3 per joint: switch, cruise, stop), each crossing 0 from below."""
        q, v = X[:n], X[n:]
        G = np.full((3 * n,) + X.shape[1:], -np.inf)
        for i, m in enumerate(modes):
            if m in (FastMode.ACCEL, FastMode.CRUISE):
                G[3 * i] = s[i] * (q[i] - qsw[i])
                if m == FastMode.ACCEL and fin_v[i]:
                    G[3 * i + 1] = s[i] * v[i] - vmax[i]
            elif m == FastMode.DECEL:
                G[3 * i + 2] = -s[i] * v[i]
        return G

    def bookkeeping(ts: np.ndarray, X: np.ndarray, T: np.ndarray) -> None:
        q = X[:n]
        lo = np.argmin(q, axis=1)
        hi = np.argmax(q, axis=1)
        for i in range(n):
            if q[i, lo[i]] < q_min[i]:
                q_min[i], t_qmin[i] = q[i, lo[i]], ts[lo[i]]
            if q[i, hi[i]] > q_max[i]:
                q_max[i], t_qmax[i] = q[i, hi[i]], ts[hi[i]]
        np.maximum(v_peak, np.max(np.abs(X[n:]), axis=1), out=v_peak)
        for i, m in enumerate(modes):
            if m in (FastMode.HELD, FastMode.CRUISE):
                r = np.abs(T[i]) / tau_max[i]
                k = int(np.argmax(r))
                if r[k] > peak[i]:
                    peak[i], peak_t[i] = r[k], ts[k]
                    peak_kind[i] = "hold" if m == FastMode.HELD else "cruise"

    while any(m != FastMode.HELD for m in modes):
        if t >= t_max:
            status = "timeout"
            break
        p = params()
        P = np.repeat(p[:, None], K, axis=1)
        X, T = eng.fold(x, H, P)
        n_steps += K
        ts = t + h * np.arange(1, K + 1)
        G = event_values(X)
        g_prev = event_values(x[:, None])[:, 0]
        fired = np.flatnonzero(np.any(G >= 0.0, axis=1) | (g_prev >= 0.0))
        if fired.size == 0:
            bookkeeping(ts, X, T)
            if record:
                samples.append((ts, X, T, tuple(modes)))
            x = X[:, -1].copy()
            t = float(ts[-1])
            continue
        # first step index at which any event function becomes >= 0
        hit = np.argmax(G[fired] >= 0.0, axis=1)
        hit = np.where(g_prev[fired] >= 0.0, -1, hit)
        kstep = int(np.min(hit))
        if kstep >= 0:
            # accept the steps before it
            if kstep > 0:
                bookkeeping(ts[:kstep], X[:, :kstep], T[:, :kstep])
                if record:
                    samples.append((ts[:kstep], X[:, :kstep], T[:, :kstep], tuple(modes)))
                x = X[:, kstep - 1].copy()
                t = float(ts[kstep - 1])
            g_a = event_values(x[:, None])[:, 0]
            g_b = G[:, kstep]
            cand = [e for e in fired if g_b[e] >= 0.0 and g_a[e] < 0.0]
            # linear estimate of each candidate's crossing, pick the earliest, refine by Newton
            est = {e: h * (-g_a[e]) / (g_b[e] - g_a[e]) for e in cand}
            e_first = min(cand, key=lambda e: est[e])
            theta = float(np.clip(est[e_first], 0.0, h))
            xe, dxe, taue = None, None, None
            for _it in range(8):
                xe, dxe, taue = eng.step(x, theta, p)
                xe, dxe, taue = xe[:, 0], dxe[:, 0], taue[:, 0]
                i, kind = divmod(e_first, 3)
                if kind == 0:
                    g, dg = s[i] * (xe[i] - qsw[i]), s[i] * dxe[i]
                elif kind == 1:
                    g, dg = s[i] * xe[n + i] - vmax[i], s[i] * dxe[n + i]
                else:
                    g, dg = -s[i] * xe[n + i], -s[i] * dxe[n + i]
                if dg == 0.0:
                    break
                d = g / dg
                theta_new = float(np.clip(theta - d, 0.0, h))
                if abs(theta_new - theta) <= 1e-15 * max(1.0, t):
                    theta = theta_new
                    break
                theta = theta_new
            if _it > 0 or xe is None:
                xe, dxe, taue = eng.step(x, theta, p)
                xe, dxe, taue = xe[:, 0], dxe[:, 0], taue[:, 0]
            n_steps += 1
            te = t + theta
            bookkeeping(np.array([te]), xe[:, None], taue[:, None])
            if record:
                samples.append((np.array([te]), xe[:, None], taue[:, None], tuple(modes)))
            x = xe.copy()
            t = te
            events = [e_first]
        else:
            # an event function is already >= 0 at the start of the fold (e.g. decelerating from rest)
            events = [e for e in fired if g_prev[e] >= 0.0]
        # apply events (all of those already satisfied at x)
        g_now = event_values(x[:, None])[:, 0]
        events = sorted(set(events) | {e for e in range(3 * n) if g_now[e] >= 0.0})
        for e in events:
            i, kind = divmod(e, 3)
            if kind == 0 and modes[i] in (FastMode.ACCEL, FastMode.CRUISE):
                if modes[i] == FastMode.CRUISE:
                    cruise[i][1] = t
                modes[i] = FastMode.DECEL
                switch_time[i] = t
                x[i] = qsw[i] if abs(x[i] - qsw[i]) < 1e-9 else x[i]
            elif kind == 1 and modes[i] == FastMode.ACCEL:
                modes[i] = FastMode.CRUISE
                cruise[i] = [t, np.nan]
                x[n + i] = s[i] * vmax[i]
            elif kind == 2 and modes[i] == FastMode.DECEL:
                modes[i] = FastMode.HELD
                stop_time[i] = t
                x[n + i] = 0.0
                stop_pos[i] = x[i]
    residual = s * (stop_pos - np.asarray(qf, float))
    residual[s == 0] = 0.0
    done = stop_time[np.isfinite(stop_time)]
    tf = float(np.max(done)) if status == "arrived" and done.size else float("nan")
    return FastRollout(status, stop_time, stop_pos, residual, switch_time, cruise, peak, peak_t, peak_kind,
                       q_min, q_max, t_qmin, t_qmax, v_peak, tf, x, n_steps, samples)


_C_STATUS = {0: "arrived", 1: "timeout"}
_KINDS = {0: "", 1: "hold", 2: "cruise"}


def _c_fast_rollout(eng, q0, v0, qf, direction, switch_position, effort_limit, velocity_limit, h, t_max, modes0, t0):
    n = eng.n
    arrs = [np.ascontiguousarray(a, dtype=float) for a in (q0, v0, qf, direction, switch_position, effort_limit, velocity_limit)]
    modes = None if modes0 is None else np.ascontiguousarray([int(m) for m in modes0], dtype=np.intc)
    out = np.zeros(3 + 15 * n)
    eng.c_rollout(n, arrs[0].ctypes.data, arrs[1].ctypes.data, arrs[2].ctypes.data, arrs[3].ctypes.data,
                  arrs[4].ctypes.data, arrs[5].ctypes.data, arrs[6].ctypes.data, None if modes is None else modes.ctypes.data,
                  float(h), float(t0), float(t_max), out.ctypes.data)
    status = _C_STATUS.get(int(out[0]), "integration_failed")
    b = out[3:3 + 13 * n].reshape(13, n)  # views of the fresh buffer (no copies)
    stop_time, stop_pos, switch_time, cr0, cr1, peak, peak_t, peak_k, qmin, tqmin, qmax, tqmax, vpeak = b
    x = out[3 + 13 * n:3 + 15 * n]
    s = arrs[3]
    residual = s * (stop_pos - arrs[2])
    residual[s == 0] = 0.0
    c0, c1, pk = cr0.tolist(), cr1.tolist(), peak_k.tolist()
    cruise = [None if c0[i] != c0[i] or abs(c0[i]) == float("inf") else [c0[i], c1[i]] for i in range(n)]
    kinds = [_KINDS[int(k)] for k in pk]
    return FastRollout(status, stop_time, stop_pos, residual, switch_time, cruise, peak, peak_t, kinds,
                       qmin, qmax, tqmin, tqmax, vpeak, float(out[1]), x, int(out[2]))


class BatchResiduals:
    """Stop positions of many rollouts that differ only in the switching positions (the grid scan of
    :mod:`znw_pin.switch_scan`): one C call for the batch (``znw_rollout_batch``; one call per
    rollout on buffers allocated once with an older library), no
    :class:`FastRollout` built (~12 µs per 2R rollout at 5× the fine step instead of ~60 µs through
    :func:`fast_rollout`). Falls back to :func:`fast_rollout` on the VM engine.

    ``__call__(qsw_batch)`` (N × n) returns (residual N × n, status N: 0 arrived, 1 timeout, 2 failure);
    residual s_i·(q_stop,i − qf_i), nan for a joint that never came to rest.
    """

    def __init__(self, eng, q0, v0, qf, direction, effort_limit, velocity_limit, h, t_max, modes0=None, t0=0.0):
        self.eng, self.n = eng, eng.n
        self.args = (q0, v0, qf, direction, effort_limit, velocity_limit, h, t_max, modes0, t0)
        n = self.n
        self._bufs = [np.ascontiguousarray(a, dtype=float).copy() for a in (q0, v0, qf, direction)]
        self._qsw = np.zeros(n)
        self._tail = [np.ascontiguousarray(a, dtype=float).copy() for a in (effort_limit, velocity_limit)]
        self._modes = None if modes0 is None else np.ascontiguousarray([int(m) for m in modes0], dtype=np.intc)
        self._out = np.zeros(3 + 15 * n)
        self._ptrs = [b.ctypes.data for b in self._bufs] + [self._qsw.ctypes.data] + [b.ctypes.data for b in self._tail]
        self._mp = None if self._modes is None else self._modes.ctypes.data
        self._h, self._t0, self._tmax = float(h), float(t0), float(t_max)
        self._s = self._bufs[3]
        self._qf = self._bufs[2]

    def __call__(self, qsw_batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Q = np.atleast_2d(np.asarray(qsw_batch, float))
        N, n = Q.shape[0], self.n
        res = np.empty((N, n))
        st = np.empty(N, dtype=int)
        fn = self.eng.c_rollout
        if fn is None:
            q0, v0, qf, d, tau, vmax, h, tmax, modes0, t0 = self.args
            for k in range(N):
                r = fast_rollout(self.eng, q0, v0, qf, d, Q[k], tau, vmax, h, tmax, modes0=modes0, t0=t0)
                res[k] = r.residual
                st[k] = {"arrived": 0, "timeout": 1}.get(r.status, 2)
            return res, st
        bfn = getattr(self.eng, "c_rollout_batch", None)
        if bfn is not None:
            Qc = np.ascontiguousarray(Q)
            outb = np.zeros((N, 3 + 15 * n))
            p = self._ptrs
            bfn(n, N, p[0], p[1], p[2], p[3], Qc.ctypes.data, p[5], p[6], self._mp, self._h, self._t0, self._tmax,
                outb.ctypes.data)
            st[:] = outb[:, 0].astype(int)
            res[:] = outb[:, 3 + n:3 + 2 * n]
        else:
            out = self._out
            op = out.ctypes.data
            sp = slice(3 + n, 3 + 2 * n)
            for k in range(N):
                self._qsw[:] = Q[k]
                fn(n, *self._ptrs, self._mp, self._h, self._t0, self._tmax, op)
                st[k] = int(out[0])
                res[k] = out[sp]
        res = self._s * (res - self._qf)
        res[:, self._s == 0] = 0.0
        return res, st
