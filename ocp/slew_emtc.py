"""Exact minimum-time control with slew-rate-limited actuators: τ is a state and τ̇ the control.

The problem (the actuator of :mod:`znw_pin.slew`): states (q, q̇, τ), control u = τ̇,

    q̈ = ABA(q, q̇, τ),   τ̇ = u,   |u_i| ≤ R_i,   |τ_i| ≤ τmax_i,   q_lower ≤ q ≤ q_upper,

from rest at q0 to rest at qf, minimising t_f (free). Boundary torques: τ(0) = g(q0) and τ(t_f) = g(qf),
the holding torques at rest (gravity; zero on the horizontal thesis arms). That is the only choice
consistent with "rest" at both ends: with q̇ = 0, q̈ = 0 holds iff τ = g(q); a torque that has to ramp
from 0 at t = 0 would let the arm fall before the motion starts, and one left at another value at
t_f would move it away at once. It is also where the slew ZNW law starts and ends (its ramps start
from the holding torque at q0 and its final ramps end on the holding torque at rest at qf), so the
two compare like for like. Velocity limits are not imposed (the thesis' torque-only problem, as
``solve_emtc(velocity_limits=False)``).

Transcription (written here, on :func:`znw_pin.casadi_dynamics.forward_dynamics`): direct multiple
shooting, u piecewise constant (so τ is piecewise linear: exactly the class of the ZNW ramps), RK4
sub-steps, scaled variables (τ/τmax, u/R), IPOPT.

1. Uniform mesh of N intervals, t_f free, seeded from the slew ZNW motion
   (:func:`znw_pin.slew.solve_slew_znw`); then 2N intervals from the N answer (the mesh check,
   :attr:`SlewEmtcResult.mesh`). A uniform mesh puts the ramp kinks on mesh points only
   approximately, so these t_f are upper bounds that converge like O(h).
2. Switching-time refinement: the τ̇ arcs (+R, −R, 0) of the 2N answer (:func:`_arcs`), cut into
   phases at every joint's switches, each phase with free duration and ~2N·d/t_f RK4 intervals;
   minimise the sum of the durations. The switches are then placed exactly; t_f differs from the
   continuous optimum of that structure only by the RK4 error (``mesh["refined_tf"]``). If the 2N
   answer has a singular arc (intermediate τ̇ over several intervals) or the refinement fails, the
   2N answer is returned and the message says so.

Verification, independent of the transcription: the piecewise-linear τ of the answer applied on
``pinocchio.aba`` interval by interval with SciPy's DOP853 (rtol 1e-11): terminal error, peak
|τ_i|/τmax_i and |u_i|/R_i (exact: τ is linear between nodes).

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, rates N·m/s or N/s, times s.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from znw_pin import Arm, load_arm, solve_znw
from znw_pin.casadi_dynamics import forward_dynamics
from znw_pin.exceptions import ZnwError
from znw_pin.result import StrEnum, TerminalError, joint_record, result_envelope
from znw_pin.slew import SlewZnwResult, slew_znw_trajectory, solve_slew_znw

from .exceptions import OcpError
from .verification import VERIFY_POSITION_TOL, VERIFY_VELOCITY_TOL

__all__ = ["SlewEmtcStatus", "SlewEmtcResult", "solve_slew_emtc", "resimulate_slew", "slew_comparison",
           "CASE1_Q0", "CASE1_QF"]

logger = logging.getLogger(__name__)

#: 2R case 1 of the thesis (``two_link_ibm7535``), rad.
CASE1_Q0 = (0.975, 0.0)
CASE1_QF = (0.0, 0.0)
#: Bounds are met when the peaks are within this relative margin of 1 (IPOPT's bound tolerance).
BOUND_TOL = 1e-6
INTEGRATOR = "DOP853"
#: slew EMTC ≤ slew ZNW is checked within this relative margin (the RK4 error of the transcription, ~1e-9
#: on the thesis arms; the two are equal on one link, where the ZNW law has the optimal structure).
INVARIANT_RTOL = 1e-7


class SlewEmtcStatus(StrEnum):
    """Status of :func:`solve_slew_emtc`.

    * ``solved``: IPOPT converged on both meshes and the answer re-simulates (independently) to rest
      at the target within the bounds (``found``).
    * ``not_converged``: IPOPT stopped without a solution (its return status in the message).
    * ``resimulation_failed``: the re-simulated answer misses rest at the target (joint and amount in
      the message).
    * ``bound_exceeded``: the answer exceeds a torque or rate bound (joint and ratio in the message).
    * ``holding_torque_exceeded``: the holding torque at q0 or qf exceeds a bound: no rest-to-rest
      motion exists under that bound (joint in the message).
    """

    SOLVED = "solved"
    NOT_CONVERGED = "not_converged"
    RESIMULATION_FAILED = "resimulation_failed"
    BOUND_EXCEEDED = "bound_exceeded"
    HOLDING_TORQUE_EXCEEDED = "holding_torque_exceeded"


@dataclass
class SlewEmtcResult:
    """Outcome of :func:`solve_slew_emtc` (times s, positions rad or m, torques N·m or N).

    Attributes:
        status, found, message: See :class:`SlewEmtcStatus`; ``found``: verified.
        tf: Minimum time on the finer mesh, s (nan when not converged).
        rate: Slew-rate bounds, N·m/s or N/s per joint.
        nodes: Intervals of the answer's mesh.
        mesh: ``{"nodes": [N, 2N], "tf": [t_f(N), t_f(2N)]}`` (one entry without the mesh check).
        t: Node times (nodes + 1,); q, v, tau: node states (nodes + 1, n); u: τ̇ per interval (nodes, n).
        terminal_error: Independent re-simulation's end-state error (None when not re-simulated).
        peak_torque_ratio: max_i max_t |τ_i|/τmax_i; peak_rate_ratio: max_i max_t |τ̇_i|/R_i.
        seed_tf: t_f of the slew ZNW motion it was seeded from, s (nan: a straight-line seed). A ZNW motion
            that arrives at rest seeds it even when a held joint breaks a bound (its status says so).
        solve_time_s: Wall time (the re-simulation included; the seed too when not given as ``znw``), s.
        ipopt_iterations: IPOPT iterations per mesh.
    """

    status: SlewEmtcStatus
    found: bool
    message: str
    tf: float
    rate: np.ndarray
    nodes: int
    mesh: dict[str, list[float]]
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    u: np.ndarray
    terminal_error: TerminalError | None
    peak_torque_ratio: float
    peak_rate_ratio: float
    seed_tf: float
    solve_time_s: float
    ipopt_iterations: list[int] = field(default_factory=list)
    arm: str = ""
    joint_names: tuple[str, ...] = ()
    q0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qf: np.ndarray = field(default_factory=lambda: np.zeros(0))
    effort_limit: np.ndarray = field(default_factory=lambda: np.zeros(0))
    units: tuple[str, ...] = ()
    method: str = "slew_emtc"

    def rate_patterns(self) -> tuple[list[str], list[list[float]]]:
        """Per joint, the sign pattern of τ̇ (``+``/``-`` at its bound, ``0`` still, ``s`` in between)
        and the instants between its arcs, s."""
        pats, times = [], []
        if self.u.size == 0:
            return [""] * len(self.joint_names), [[] for _ in self.joint_names]
        for i in range(self.u.shape[1]):
            x = self.u[:, i] / self.rate[i]
            sym = np.where(x > 0.99, "+", np.where(x < -0.99, "-", np.where(np.abs(x) < 0.01, "0", "s")))
            pat, sw = sym[0], []
            for k in range(1, sym.size):
                if sym[k] != pat[-1]:
                    pat += sym[k]
                    sw.append(float(self.t[k]))
            pats.append(str(pat))
            times.append(sw)
        return pats, times

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict in the common result shape (:func:`znw_pin.result.result_envelope`); the
        slew-specific fields under ``"slew_emtc"``; per joint, the τ̇ pattern and its arc instants."""
        pats, times = self.rate_patterns()
        joints = []
        for i, name in enumerate(self.joint_names):
            joints.append(joint_record(
                name, self.units[i] if self.units else None, self.q0[i], self.qf[i], self.effort_limit[i],
                switch_times=times[i], switch_positions=None, pattern=None,
                rate_limit=float(self.rate[i]), rate_pattern=pats[i]))
        return result_envelope(
            method=self.method, arm=self.arm, status=self.status, found=self.found, message=self.message,
            tf=self.tf, solve_time_s=self.solve_time_s, terminal_error=self.terminal_error,
            peak_torque_ratio=self.peak_torque_ratio, joints=joints,
            specific={"slew_emtc": {"rate": [float(x) for x in self.rate], "nodes": self.nodes, "mesh": self.mesh,
                                    "peak_rate_ratio": self.peak_rate_ratio, "seed_tf": self.seed_tf,
                                    "ipopt_iterations": list(self.ipopt_iterations)}})


def _rates(arm: Arm, rate: float | Sequence[float]) -> np.ndarray:
    r = np.asarray(rate, dtype=float).reshape(-1)
    r = np.full(arm.n, float(r[0])) if r.size == 1 else r
    if r.size != arm.n or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise OcpError(f"rate: expected 1 or {arm.n} slew-rate bounds > 0 (N·m/s or N/s), got {rate!r}")
    return r


def _interval_map(arm: Arm, rate: np.ndarray, substeps: int) -> ca.Function:
    """F(x, û, h) -> x⁺: RK4 (``substeps`` steps) over one interval of length h (s), x = (q, q̇, τ/τmax)."""
    n = arm.n
    aba = forward_dynamics(arm.model)
    lim = np.asarray(arm.effort_limit, dtype=float)
    x = ca.SX.sym("x", 3 * n)
    u = ca.SX.sym("u", n)
    h = ca.SX.sym("h")
    inv_T = ca.DM(rate / lim)  # 1 / ramp time of a full torque bound, 1/s

    def f(xx):
        return ca.vertcat(xx[n:2 * n], aba(xx[:n], xx[n:2 * n], ca.DM(lim) * xx[2 * n:]), inv_T * u)

    dt = h / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk)
        k2 = f(xk + 0.5 * dt * k1)
        k3 = f(xk + 0.5 * dt * k2)
        k4 = f(xk + dt * k3)
        xk = xk + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("slew_interval", [x, u, h], [xk])


def _nlp_opts(ipopt_options: dict[str, Any] | None) -> dict[str, Any]:
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-10,
            "ipopt.acceptable_tol": 1e-8, "ipopt.max_iter": 1000, "ipopt.mu_strategy": "adaptive"}
    opts.update({k if k.startswith("ipopt.") or k == "print_time" else f"ipopt.{k}": v
                 for k, v in (ipopt_options or {}).items()})
    return opts


def _state_bounds(arm: Arm, K: int, x0: np.ndarray, xf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the node states (3n, K+1): joint limits, |τ/τmax| ≤ 1 (τ is linear between nodes, so
    this bounds it everywhere), the first and last node fixed."""
    n = arm.n
    xlo = np.concatenate([arm.q_lower, np.full(n, -np.inf), -np.ones(n)])
    xhi = np.concatenate([arm.q_upper, np.full(n, np.inf), np.ones(n)])
    XLO, XHI = np.tile(xlo[:, None], (1, K + 1)), np.tile(xhi[:, None], (1, K + 1))
    XLO[:, 0] = XHI[:, 0] = x0
    XLO[:, -1] = XHI[:, -1] = xf
    return XLO, XHI


def _unpack(wv: np.ndarray, nh: int, n: int, K: int) -> tuple[np.ndarray, np.ndarray]:
    return wv[:nh], wv[nh:nh + 3 * n * (K + 1)].reshape((3 * n, K + 1), order="F")


def _direct(arm: Arm, F: ca.Function, N: int, x0: np.ndarray, xf: np.ndarray, tf0: float, X0: np.ndarray,
            U0: np.ndarray, ipopt_options: dict[str, Any] | None
            ) -> tuple[bool, str, np.ndarray, np.ndarray, np.ndarray, int]:
    """One direct multiple-shooting solve on N uniform intervals of length t_f/N (t_f free) from
    (tf0 s, X0 (3n, N+1), U0 (n, N)): (converged, IPOPT status, interval lengths, X, U, iterations)."""
    n = arm.n
    X = ca.MX.sym("X", 3 * n, N + 1)
    U = ca.MX.sym("U", n, N)
    tf = ca.MX.sym("tf")
    g = ca.vec(X[:, 1:] - F.map(N)(X[:, :N], U, ca.repmat(tf / N, 1, N)))
    w = ca.vertcat(tf, ca.vec(X), ca.vec(U))
    XLO, XHI = _state_bounds(arm, N, x0, xf)
    lbw = np.concatenate([[1e-3 * tf0], XLO.ravel(order="F"), -np.ones(n * N)])
    ubw = np.concatenate([[20.0 * tf0], XHI.ravel(order="F"), np.ones(n * N)])
    w0 = np.concatenate([[tf0], np.clip(X0, XLO, XHI).ravel(order="F"), np.clip(U0, -1, 1).ravel(order="F")])
    solver = ca.nlpsol("slew_emtc", "ipopt", {"x": w, "f": tf, "g": g}, _nlp_opts(ipopt_options))
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    st = solver.stats()
    wv = np.array(sol["x"]).reshape(-1)
    hv, Xs = _unpack(wv, 1, n, N)
    Us = wv[1 + 3 * n * (N + 1):].reshape((n, N), order="F")
    return (bool(st.get("success", False)), str(st.get("return_status", "")), np.full(N, hv[0] / N), Xs, Us,
            int(st.get("iter_count", -1)))


def _arcs(t: np.ndarray, U: np.ndarray, tol: float = 0.02, max_run: int = 3) -> list[list[tuple[float, float]]] | None:
    """Per joint, its arcs of constant τ̇/R ∈ {+1, −1, 0} as [(start time s, value), ...], read from a
    uniform-mesh answer (t: N+1 node times, U: n × N scaled τ̇). A run of intermediate values (at most
    ``max_run`` intervals) holds what the mesh cannot resolve, placed so that the time integral of τ̇
    over the run is kept: between two different arcs, the switch; between two equal ones (or at either
    end), a ramp at ±1 (a joint whose ramps are shorter than an interval). None when a run is longer (a
    singular arc) or the joint has no definite interval."""
    h = np.diff(t)
    out = []
    for i in range(U.shape[0]):
        u = U[i]
        sym = np.where(u > 1 - tol, 1.0, np.where(u < -1 + tol, -1.0, np.where(np.abs(u) < tol, 0.0, np.nan)))
        runs: list[tuple[float, int, int]] = []
        k = 0
        while k < u.size:
            k1 = k + 1
            while k1 < u.size and (sym[k1] == sym[k] or (np.isnan(sym[k1]) and np.isnan(sym[k]))):
                k1 += 1
            runs.append((float(sym[k]), k, k1))
            k = k1
        arcs: list[tuple[float, float]] = []

        def add(ts: float, v: float) -> None:
            if not arcs or arcs[-1][1] != v:
                arcs.append((float(ts), float(v)))

        for j, (v, k0, k1) in enumerate(runs):
            if not np.isnan(v):
                add(t[k0], v)
                continue
            if k1 - k0 > max_run:
                return None
            a = runs[j - 1][0] if j > 0 else None
            b = runs[j + 1][0] if j + 1 < len(runs) else None
            I, L, T0 = float(np.sum(u[k0:k1] * h[k0:k1])), float(np.sum(h[k0:k1])), float(t[k0])
            if a is not None and b is not None and a != b:
                add(T0 + min(max((I - b * L) / (a - b), 0.0), L), b)
                continue
            ref = b if a is None else a
            if ref is None:
                return None
            c = float(np.sign(I - ref * L))
            delta = min(max((I - ref * L) / (c - ref), 0.0), L) if c != 0 else 0.0
            if a is None:  # at the start: the ramp first
                add(T0, c)
                add(T0 + delta, b)
            elif b is None:  # at the end: the ramp last
                add(T0 + L - delta, c)
            else:
                add(T0 + 0.5 * (L - delta), c)
                add(T0 + 0.5 * (L + delta), b)
        if not arcs:
            return None
        out.append(arcs)
    return out


def _refine(arm: Arm, F: ca.Function, arcs: list[list[tuple[float, float]]], tf0: float, t0: np.ndarray,
            X0: np.ndarray, x0: np.ndarray, xf: np.ndarray, K: int, ipopt_options: dict[str, Any] | None
            ) -> tuple[bool, str, np.ndarray, np.ndarray, np.ndarray, int]:
    """The structure ``arcs`` (from :func:`_arcs`) with free phase durations: the phases are cut at every
    joint's switches, each phase has its constant scaled τ̇ per joint and ≈ K·d/t_f sub-intervals of
    equal length; minimise Σ d (s). Returns (converged, status, interval lengths, X, U, iterations)."""
    n = arm.n
    cuts = sorted({ts for a in arcs for ts, _ in a[1:] if 0.0 < ts < tf0})
    bounds = np.array([0.0, *cuts, tf0])
    d0 = np.diff(bounds)
    P = d0.size
    mid = 0.5 * (bounds[:-1] + bounds[1:])
    val = np.array([[next(v for ts, v in reversed(a) if ts <= m) for m in mid] for a in arcs])  # n × P
    m_p = np.maximum(1, np.round(K * d0 / tf0)).astype(int)
    Ksum = int(m_p.sum())
    phase = np.repeat(np.arange(P), m_p)
    S = np.zeros((Ksum, P))
    S[np.arange(Ksum), phase] = 1.0 / m_p[phase]
    Uk = val[:, phase]
    d = ca.MX.sym("d", P)
    X = ca.MX.sym("X", 3 * n, Ksum + 1)
    Hrow = ca.transpose(ca.mtimes(ca.DM(S), d))
    g = ca.vec(X[:, 1:] - F.map(Ksum)(X[:, :Ksum], ca.DM(Uk), Hrow))
    w = ca.vertcat(d, ca.vec(X))
    XLO, XHI = _state_bounds(arm, Ksum, x0, xf)
    tk = np.concatenate([[0.0], np.cumsum(S @ d0)])
    Xg = np.array([np.interp(tk, t0, X0[j]) for j in range(3 * n)])
    lbw = np.concatenate([np.zeros(P), XLO.ravel(order="F")])
    ubw = np.concatenate([np.full(P, 2.0 * tf0), XHI.ravel(order="F")])
    w0 = np.concatenate([d0, np.clip(Xg, XLO, XHI).ravel(order="F")])
    solver = ca.nlpsol("slew_emtc_refine", "ipopt", {"x": w, "f": ca.sum1(d), "g": g}, _nlp_opts(ipopt_options))
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    st = solver.stats()
    wv = np.array(sol["x"]).reshape(-1)
    dv, Xs = _unpack(wv, P, n, Ksum)
    return (bool(st.get("success", False)), str(st.get("return_status", "")), S @ dv, Xs, Uk,
            int(st.get("iter_count", -1)))


def resimulate_slew(arm: Arm, t: np.ndarray, q0: np.ndarray, tau: np.ndarray, u: np.ndarray,
                    rtol: float = 1e-11, atol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """The piecewise-linear torque τ(t) = τ_k + u_k (t − t_k) applied from rest at q0 on ``pinocchio.aba``,
    interval by interval (DOP853): the end state (q, q̇)."""
    model, data = arm.model, arm.new_data()
    n = arm.n
    y = np.concatenate([np.asarray(q0, float), np.zeros(n)])
    for k in range(t.size - 1):
        t0, tau0, uk = float(t[k]), tau[k], u[k]

        def rhs(tt, yy, t0=t0, tau0=tau0, uk=uk):
            return np.concatenate([yy[n:], pin.aba(model, data, yy[:n], yy[n:], tau0 + uk * (tt - t0))])

        sol = solve_ivp(rhs, (t0, float(t[k + 1])), y, method=INTEGRATOR, rtol=rtol, atol=atol)
        y = sol.y[:, -1]
    return y[:n], y[n:]


def _seed(arm: Arm, znw: SlewZnwResult, q0: np.ndarray, qf: np.ndarray, N: int) -> tuple[float, np.ndarray, np.ndarray]:
    """(t_f, X, U) on N uniform intervals from the slew ZNW motion (τ scaled by τmax, u by R)."""
    lim = np.asarray(arm.effort_limit, dtype=float)
    ts, qs, vs, taus = slew_znw_trajectory(arm, q0, qf, znw)
    tn = np.linspace(0.0, znw.tf, N + 1)
    interp = lambda a: np.array([np.interp(tn, ts, a[:, i]) for i in range(a.shape[1])])  # noqa: E731
    X = np.vstack([interp(qs), interp(vs), interp(taus) / lim[:, None]])
    tau = interp(taus)
    U = np.diff(tau, axis=1) / (znw.tf / N) / np.asarray(znw.rate, float)[:, None]
    return float(znw.tf), X, U


def solve_slew_emtc(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None, rate: float | Sequence[float], *,
                    nodes: int = 100, substeps: int = 4, mesh_check: bool = True, refine: bool = True,
                    znw: SlewZnwResult | None = None,
                    ipopt_options: dict[str, Any] | None = None) -> SlewEmtcResult:
    """Minimum-time rest-to-rest motion under |τ_i| ≤ τmax_i and |τ̇_i| ≤ R_i (module docstring).

    Args:
        arm: The arm (:func:`znw_pin.load_arm`).
        q0, qf: Start and target configurations (rest), rad or m; qf None: zeros.
        rate: Slew-rate bounds R_i, N·m/s or N/s (one for every joint, or one per joint).
        nodes: Intervals N of the first mesh (the answer's mesh is 2N with ``mesh_check``).
        substeps: RK4 steps per interval of the refined answer (~2·``nodes`` intervals); the uniform
            meshes use half as many (at least 1).
        mesh_check: Solve again on 2N intervals from the N answer; :attr:`SlewEmtcResult.mesh`.
        refine: Read the τ̇ arcs (±R, 0) of the finest uniform answer and solve again with that
            structure and free arc durations (the switches exactly placed; ~``nodes`` RK4 intervals).
        znw: A slew ZNW answer of the same motion and rates to seed from (default: solved here).
        ipopt_options: Extra IPOPT options (``"tol"``, ``"max_iter"``...).

    Raises:
        OcpError: bad ``rate``, ``nodes`` or ``substeps`` (one line naming the field).
    """
    t_start = time.perf_counter()
    q0a = arm.as_configuration(q0, "q0")
    qfa = arm.as_configuration(np.zeros(arm.n) if qf is None else qf, "qf")
    r = _rates(arm, rate)
    if int(nodes) != nodes or nodes < 4:
        raise OcpError(f"nodes: {nodes!r} must be a whole number >= 4 (mesh intervals)")
    if int(substeps) != substeps or substeps < 1:
        raise OcpError(f"substeps: {substeps!r} must be a whole number >= 1 (RK4 steps per interval)")
    nodes, substeps = int(nodes), int(substeps)
    n = arm.n
    lim = np.asarray(arm.effort_limit, dtype=float)
    data = arm.new_data()
    g0 = np.array(pin.computeGeneralizedGravity(arm.model, data, q0a))
    gf = np.array(pin.computeGeneralizedGravity(arm.model, data, qfa))
    common = dict(rate=r, arm=arm.name, joint_names=tuple(arm.joint_names), q0=q0a, qf=qfa, effort_limit=lim.copy(),
                  units=tuple(arm.units()))
    empty = dict(t=np.zeros(0), q=np.zeros((0, n)), v=np.zeros((0, n)), tau=np.zeros((0, n)), u=np.zeros((0, n)))

    def fail(status, msg, tf=math.nan, mesh=None, seed_tf=math.nan, its=()):
        return SlewEmtcResult(status, False, msg, tf, nodes=0, mesh=mesh or {"nodes": [], "tf": []},
                              terminal_error=None, peak_torque_ratio=math.nan, peak_rate_ratio=math.nan,
                              seed_tf=seed_tf, solve_time_s=time.perf_counter() - t_start, ipopt_iterations=list(its),
                              **empty, **common)

    for name, g in (("q0", g0), ("qf", gf)):
        over = np.flatnonzero(np.abs(g) > lim * (1 + BOUND_TOL))
        if over.size:
            i = int(over[0])
            return fail(SlewEmtcStatus.HOLDING_TORQUE_EXCEEDED,
                        f"joint {arm.joint_names[i]}: holding torque {g[i]:.4g} at {name} exceeds its bound {lim[i]:.4g}")
    if np.all(np.abs(qfa - q0a) <= 1e-12):
        raise OcpError("qf: equals q0 (nothing to move); give a different target")
    x0 = np.concatenate([q0a, np.zeros(n), g0 / lim])
    xf = np.concatenate([qfa, np.zeros(n), gf / lim])
    if znw is None:
        znw = solve_slew_znw(arm, q0a, qfa, r)
    F = _interval_map(arm, r, max(1, substeps // 2))  # the uniform meshes: their answer seeds the refinement
    F_ref = _interval_map(arm, r, substeps) if refine else F
    seeded = False
    if znw.found or znw.status in ("rate_limit_exceeded", "holding_torque_exceeded"):  # a motion to rest: a guess
        try:
            tf0, X0, U0 = _seed(arm, znw, q0a, qfa, nodes)
            seeded = True
        except ZnwError as exc:
            logger.info("slew emtc: no seed from the slew ZNW answer: %s", exc)
    if not seeded:  # a straight line at the step ZNW time plus the ramps, τ at the holding torques
        tf0 = float(znw.tf_step if math.isfinite(znw.tf_step) else 1.0) + float(np.max(lim / r))
        s = np.linspace(0.0, 1.0, nodes + 1)
        X0 = np.vstack([q0a[:, None] + np.outer(qfa - q0a, s), np.outer(qfa - q0a, np.ones(nodes + 1)) / tf0,
                        (x0[2 * n:, None] * (1 - s) + xf[2 * n:, None] * s)])
        U0 = np.zeros((n, nodes))
    seed_tf = float(znw.tf) if seeded else math.nan
    mesh: dict[str, Any] = {"nodes": [], "tf": [], "refined_tf": math.nan, "phases": 0}
    its: list[int] = []
    notes: list[str] = []
    N = nodes
    X, U, H = X0, U0, np.full(nodes, tf0 / nodes)
    for k, NN in enumerate([N, 2 * N] if mesh_check else [N]):
        if k:  # the N answer on 2N intervals: exact midpoints, u repeated
            Xm = np.array(F.map(N)(X[:, :N], U, (0.5 * H)[None, :]))
            X2 = np.empty((3 * n, NN + 1))
            X2[:, 0::2], X2[:, 1::2] = X, Xm
            X, U, tf0 = X2, np.repeat(U, 2, axis=1), float(H.sum())
        ok, rs, H, X, U, it = _direct(arm, F, NN, x0, xf, tf0, X, U, ipopt_options)
        its.append(it)
        mesh["nodes"].append(NN)
        mesh["tf"].append(float(H.sum()) if ok else math.nan)
        if not ok:
            return fail(SlewEmtcStatus.NOT_CONVERGED, f"IPOPT on {NN} uniform intervals: {rs}", mesh=mesh,
                        seed_tf=seed_tf, its=its)
    if refine:
        t_u = np.concatenate([[0.0], np.cumsum(H)])
        arcs = _arcs(t_u, U)
        if arcs is None:
            notes.append("switching-time refinement skipped (a singular arc: intermediate τ̇ over several "
                         "intervals): uniform-mesh answer")
        else:
            okr, rsr, Hr, Xr, Ur, it = _refine(arm, F_ref, arcs, float(H.sum()), t_u, X, x0, xf, 2 * nodes, ipopt_options)
            its.append(it)
            if okr and Hr.sum() <= H.sum() * (1 + 1e-6):  # not worse beyond the RK4 differences of the meshes
                mesh["refined_tf"] = float(Hr.sum())
                mesh["phases"] = int(len({ts for a in arcs for ts, _ in a[1:]}) + 1)
                H, X, U = Hr, Xr, Ur
                N = Hr.size
            else:
                notes.append(f"switching-time refinement did not improve on the mesh ({rsr}, t_f "
                             f"{Hr.sum():.9f} s): uniform-mesh answer")
    tf = float(H.sum())
    t = np.concatenate([[0.0], np.cumsum(H)])
    q, v, tau = X[:n].T, X[n:2 * n].T, (X[2 * n:] * lim[:, None]).T
    u = (U * r[:, None]).T
    qe, ve = resimulate_slew(arm, t, q0a, tau, u)
    te = TerminalError.from_state(qe, ve, qfa, INTEGRATOR, tf)
    tau_ratio = np.max(np.abs(tau), axis=0) / lim
    rate_ratio = np.max(np.abs(u), axis=0) / r
    res = SlewEmtcResult(SlewEmtcStatus.SOLVED, True, "; ".join(notes), tf, nodes=N, mesh=mesh, t=t, q=q, v=v, tau=tau, u=u,
                         terminal_error=te, peak_torque_ratio=float(tau_ratio.max()),
                         peak_rate_ratio=float(rate_ratio.max()), seed_tf=seed_tf, solve_time_s=0.0,
                         ipopt_iterations=its, **common)
    bad_p = np.flatnonzero(te.per_joint_position > VERIFY_POSITION_TOL)
    bad_v = np.flatnonzero(te.per_joint_velocity > VERIFY_VELOCITY_TOL)
    if bad_p.size or bad_v.size:
        i = int(bad_p[0]) if bad_p.size else int(bad_v[0])
        res.status, res.found = SlewEmtcStatus.RESIMULATION_FAILED, False
        res.message = (f"joint {arm.joint_names[i]}: re-simulated ({INTEGRATOR}) end is {te.per_joint_position[i]:.2e} "
                       f"from the target, {te.per_joint_velocity[i]:.2e} from rest (tolerances "
                       f"{VERIFY_POSITION_TOL:g}, {VERIFY_VELOCITY_TOL:g})")
    elif tau_ratio.max() > 1 + BOUND_TOL or rate_ratio.max() > 1 + BOUND_TOL:
        i = int(np.argmax(np.maximum(tau_ratio, rate_ratio)))
        res.status, res.found = SlewEmtcStatus.BOUND_EXCEEDED, False
        res.message = (f"joint {arm.joint_names[i]}: peak |τ|/τmax = {tau_ratio[i]:.7f}, "
                       f"|τ̇|/R = {rate_ratio[i]:.7f}")
    res.solve_time_s = time.perf_counter() - t_start
    return res


def slew_comparison(rates: Sequence[float] = (1000.0, 250.0, 100.0), *, arm: Arm | str = "two_link_ibm7535",
                    q0: Sequence[float] = CASE1_Q0, qf: Sequence[float] = CASE1_QF,
                    rate_factors: Sequence[float] | None = (1.0, 10.0), nodes: int = 100) -> list[dict[str, Any]]:
    """The ZNW/EMTC comparison with slew-rate-limited actuators, one row per rate R (N·m/s).

    Joint i's bound is ``rate_factors[i]·R`` (default 2R case 1: joint 1 R, joint 2 10 R, as the
    closed-loop benchmark; None: R for every joint). Per row: the step-switch ZNW t_f and the
    torque-only EMTC t_f (both independent of R), the slew ZNW and slew EMTC t_f (each verified by
    its own re-simulation), the ZNW/EMTC gaps in % (100·(ZNW/EMTC − 1)), whether slew EMTC ≤ slew ZNW
    holds (both verified; within :data:`INVARIANT_RTOL`, the transcription's RK4 error, where the two
    coincide as on one link), the slew EMTC's mesh check, re-simulation error, peaks, and solve times (s).
    """
    from .emtc import solve_emtc  # noqa: PLC0415 - the torque-only EMTC only here

    a = load_arm(arm) if isinstance(arm, str) else arm
    t0 = time.perf_counter()
    step = solve_znw(a, q0, qf, velocity_limits=False, trajectory=False)
    step_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    emtc = solve_emtc(a, q0, qf, velocity_limits=False)
    emtc_s = time.perf_counter() - t0
    rows = []
    for R in rates:
        rr = float(R) * (np.asarray(rate_factors, float) if rate_factors is not None else np.ones(a.n))
        z = solve_slew_znw(a, q0, qf, rr)
        e = solve_slew_emtc(a, q0, qf, rr, nodes=nodes, znw=z)
        gap = 100.0 * (z.tf / e.tf - 1.0) if z.found and e.found else math.nan
        rows.append({
            "rate": float(R), "rates": [float(x) for x in rr],
            "znw_step_tf": float(step.tf), "znw_step_found": bool(step.found),
            "emtc_step_tf": float(emtc.tf), "emtc_step_found": bool(emtc.found),
            "step_gap_percent": 100.0 * (step.tf / emtc.tf - 1.0),
            "slew_znw_tf": float(z.tf), "slew_znw_found": bool(z.found), "slew_znw_status": z.status,
            "slew_znw_verify_error": z.verify_error, "slew_znw_peak_torque_ratio": z.peak_torque_ratio,
            "slew_znw_peak_rate_ratio": z.peak_rate_ratio,
            "slew_emtc_tf": float(e.tf), "slew_emtc_found": bool(e.found), "slew_emtc_status": str(e.status),
            "slew_emtc_mesh": e.mesh,
            "slew_emtc_terminal_error": e.terminal_error.position if e.terminal_error is not None else math.nan,
            "slew_emtc_terminal_velocity": e.terminal_error.velocity if e.terminal_error is not None else math.nan,
            "slew_emtc_peak_torque_ratio": e.peak_torque_ratio, "slew_emtc_peak_rate_ratio": e.peak_rate_ratio,
            "gap_percent": gap, "emtc_le_znw": bool(z.found and e.found and e.tf <= z.tf * (1 + INVARIANT_RTOL)),
            "time_s": {"znw_step": step_s, "emtc_step": emtc_s, "slew_znw": z.solve_time_s + z.verify_time_s,
                       "slew_emtc": e.solve_time_s},
        })
    return rows
