"""ZNW with slew-rate-limited actuators: a switch is a ramp |τ̇_i| ≤ R_i, not a step.

The law of moving joint i (s_i = sign(qf_i − q0_i)), applied torque τ_i a state:

* ``ACCEL``: τ_i ramps (rate R_i) from its rest value (the holding torque at q0) to +s_i·τmax_i;
* ``DECEL``: from the switching position qsw_i on, τ_i ramps to −s_i·τmax_i;
* ``FINAL``: from the final-ramp position qr_i on (or where the joint stops before it), τ_i ramps
  toward the holding torque (which keeps q̈_i = 0 given the others' torques), reached at rest at the
  target;
* ``HELD``: the holding torque (joints with q0_i = qf_i are held from the start; their holding torque
  is not rate limited by the law: its peak rate is checked against R_i, status ``rate_limit_exceeded``).

Unknowns per moving joint: qsw_i and qr_i; equations: q_i − qf_i = 0 and q̇_i = 0 when τ_i reaches the
holding torque. Solved by MINPACK (``scipy.optimize.root``, hybr) on a fixed-step rollout (the
8th-order DOP853 stage set) whose steps end on every phase change (located inside its step, including
an event that crosses twice within one step). The rollout's dynamics are one compiled CasADi function (a step of (q, q̇, τ)
with the locked-joint ABA and the final-ramp targets, C through
:func:`znw_pin.compiled.compile_library`, cached on disk). The search runs on the final-ramp *speed*
instead of qr (smooth residuals: a position trigger has a flat region where the joint stops short of
it), from the step-switch ZNW answer shifted by the ramps of the rate-limited double integrator
(:func:`rate_limited_double_integrator`, exact for one joint of constant inertia without gravity);
continuation in the rate only when that fails. The final-ramp positions are read from the solved
motion. Verified by re-simulating with Radau (independent integrator, event-located, on ``pin.aba``).
With R → ∞ it tends to the step-switch ZNW.

Units: positions rad or m, velocities rad/s or m/s, torques N·m or N, rates N·m/s or N/s, times s.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.optimize import root

from .arm import Arm
from .exceptions import ConfigurationError
from .holding import holding_torque
from .solver import solve_znw

__all__ = ["SlewZnwResult", "solve_slew_znw", "simulate_slew_policy", "slew_znw_trajectory", "rate_limited_double_integrator"]

ACCEL, DECEL, FINAL, HELD = 0, 1, 2, 3
ARM = -2  # event code of the search rollout: the speed trigger of a decelerating joint is armed


@dataclass
class SlewRollout:
    """One rollout: status, final time (s), final state and the per-joint event times (s)."""

    status: str
    tf: float
    q: np.ndarray
    v: np.ndarray
    switch_time: np.ndarray
    final_ramp_time: np.ndarray
    arrival_time: np.ndarray
    peak_hold_rate_ratio: float
    final_ramp_position: np.ndarray | None = None


@dataclass
class SlewZnwResult:
    """Slew-rate ZNW answer (times s, positions rad or m).

    ``status``: ``solved`` (``found``: at rest at the target in the search rollout and in the Radau
    re-simulation, torques and rates within their bounds), ``not_converged``, ``holding_torque_exceeded``
    (a held joint needs more than its torque bound) or ``rate_limit_exceeded`` (a held joint's holding
    torque changes faster than its rate bound); ``message`` says which joint. ``peak_torque_ratio`` and
    ``peak_rate_ratio``: max over joints of max |τ_i|/τmax_i and |τ̇_i|/R_i, from the applied torques at
    the search rollout's steps and events (finite differences between them for the rate).
    """

    status: str
    found: bool
    tf: float
    tf_step: float
    rate: np.ndarray
    switch_position: np.ndarray
    final_ramp_position: np.ndarray
    terminal_error: float
    terminal_velocity: float
    verify_error: float
    verify_velocity: float
    solve_time_s: float
    verify_time_s: float = 0.0
    stages: int = 1
    rollouts: int = 0
    verifier: str | None = None
    message: str = ""
    peak_torque_ratio: float = float("nan")
    peak_rate_ratio: float = float("nan")

    def to_dict(self) -> dict:
        """JSON-ready dict."""
        f = lambda a: [None if not np.isfinite(x) else float(x) for x in np.atleast_1d(a)]  # noqa: E731
        return {"status": self.status, "found": self.found, "tf": self.tf, "tf_step": self.tf_step,
                "tf_increase_percent": 100 * (self.tf / self.tf_step - 1), "rate": f(self.rate),
                "switch_position": f(self.switch_position), "final_ramp_position": f(self.final_ramp_position),
                "terminal_error": self.terminal_error, "verify_error": self.verify_error,
                "verify_velocity": self.verify_velocity, "solve_time_s": self.solve_time_s,
                "verify_time_s": self.verify_time_s, "stages": self.stages, "rollouts": self.rollouts,
                "verifier": self.verifier, "message": self.message, "peak_torque_ratio": self.peak_torque_ratio,
                "peak_rate_ratio": self.peak_rate_ratio}


def simulate_slew_policy(arm: Arm, q0: np.ndarray, qf: np.ndarray, qsw: np.ndarray, qr: np.ndarray, rate: np.ndarray,
                         t_max: float, method: str = "DOP853", rtol: float = 1e-11, atol: float = 1e-12) -> SlewRollout:
    """Roll out the slew-rate ZNW law (module docstring) from rest at q0: the independent verifier
    (``pin.aba``, SciPy ``method``, event-located phase changes). Each segment between events keeps its
    ramp directions (a ramp ends at its target, which is an event), so the right-hand side is smooth
    inside a segment and an implicit integrator (Radau) does not see a direction flip in its stages."""
    model, data = arm.model, arm.new_data()
    n = arm.n
    s = np.sign(qf - q0)
    s[np.abs(qf - q0) <= 1e-12] = 0.0
    lim = arm.effort_limit
    phase = np.where(s == 0, HELD, ACCEL)
    tau0 = np.array(pin.computeGeneralizedGravity(model, data, q0))
    y = np.concatenate([q0, np.zeros(n), tau0])
    t = 0.0
    sw_t, fr_t, arr_t = np.full(n, np.nan), np.full(n, np.nan), np.where(s == 0, 0.0, np.nan)
    peak_rate = 0.0

    def torques(yy, ph):
        q, v, ta = yy[:n], yy[n:2 * n], yy[2 * n:]
        held = ph == HELD
        tau = holding_torque(model, data, q, v, held, ta) if held.any() else ta.copy()
        return q, v, ta, tau, held

    def target(i, ph_i, yy, ph):
        if ph_i == ACCEL:
            return s[i] * lim[i]
        if ph_i == DECEL:
            return -s[i] * lim[i]
        q, v, ta, tau, held = torques(yy, ph)
        h2 = held.copy()
        h2[i] = True
        return holding_torque(model, data, q, v, h2, tau)[i]

    reached = np.zeros(n, dtype=bool)
    while np.any(phase != HELD):
        ph = phase.copy()
        rc = reached.copy()

        # the ramp direction of each joint over this segment: it holds until the ramp reaches its target,
        # which ends the segment (an event), so the right-hand side is smooth inside the segment (an
        # implicit integrator's stages past the crossing would otherwise see the direction flip)
        dta = np.zeros(n)
        for i in np.flatnonzero((ph != HELD) & ~rc):
            dta[i] = rate[i] * np.sign(target(i, ph[i], y, ph) - y[2 * n + i])

        def rhs(_t, yy, ph=ph, dta=dta):
            q, v, ta, tau, held = torques(yy, ph)
            a = np.array(pin.aba(model, data, q, v, tau))
            a[held] = 0.0
            return np.concatenate([v, a, dta])

        events, owners = [], []
        for i in np.flatnonzero(ph != HELD):
            if ph[i] == ACCEL:
                ev = lambda _t, yy, i=i: s[i] * (yy[i] - qsw[i])  # noqa: E731
                owners.append((i, DECEL))
            elif ph[i] == DECEL:
                ev = lambda _t, yy, i=i: s[i] * (yy[i] - qr[i])  # noqa: E731
                owners.append((i, FINAL))
                ev.terminal, ev.direction = True, 1.0
                events.append(ev)
                # the joint stops before qr: the final ramp starts there
                ev = lambda _t, yy, i=i: -s[i] * yy[n + i]  # noqa: E731
                owners.append((i, FINAL))
            else:
                ev = lambda _t, yy, i=i, ph=ph: s[i] * (target(i, FINAL, yy, ph) - yy[2 * n + i])  # noqa: E731
                owners.append((i, HELD))
            ev.terminal, ev.direction = True, 0.0 if ph[i] == FINAL else 1.0
            events.append(ev)
            if ph[i] in (ACCEL, DECEL) and not rc[i]:
                tgt = (s[i] if ph[i] == ACCEL else -s[i]) * lim[i]
                ev2 = lambda _t, yy, i=i, tgt=tgt: yy[2 * n + i] - tgt  # noqa: E731
                ev2.terminal, ev2.direction = True, 0.0
                events.append(ev2)
                owners.append((i, -1))
        sol = solve_ivp(rhs, (t, t_max), y, method=method, rtol=rtol, atol=atol, events=events, max_step=t_max / 200)
        if sol.status != 1:
            return SlewRollout("timeout", np.nan, sol.y[:n, -1], sol.y[n:2 * n, -1], sw_t, fr_t, arr_t, peak_rate)
        te = [float(e[0]) if e.size else np.inf for e in sol.t_events]
        k = int(np.argmin(te))
        t, y = te[k], sol.y_events[k][0].copy()
        i, new = owners[k]
        if new == -1:  # ramp complete: the torque stays at its bound
            reached[i] = True
            y[2 * n + i] = (s[i] if phase[i] == ACCEL else -s[i]) * lim[i]
            continue
        reached[i] = False
        phase[i] = new
        (sw_t if new == DECEL else fr_t if new == FINAL else arr_t)[i] = t
        # a joint passing both positions at once (qr behind qsw) goes straight to FINAL
        if new == DECEL and s[i] * (y[i] - qr[i]) >= 0:
            phase[i] = FINAL
            fr_t[i] = t
    return SlewRollout("arrived", float(np.nanmax(arr_t)), y[:n], y[n:2 * n], sw_t, fr_t, arr_t, peak_rate)


# --------------------------------------------------------------------------- #
# Compiled slew engine: one fixed step (DOP853 stages) of (q, q̇, τ) and the holding targets, as C
# --------------------------------------------------------------------------- #
#: Bump when the generated slew functions change (part of the cache key).
SLEW_ENGINE_VERSION = "slew-engine-4"
_ENGINES: dict[int, tuple[pin.Model, "_SlewEngine"]] = {}


def _calls(model: pin.Model) -> bool:
    """Whether the compiled slew engine calls the ABA and hold functions (as
    :func:`znw_pin.compiled._build_functions`, by the same :data:`~znw_pin.compiled.INLINE_MAX_INSTRUCTIONS`)."""
    from .compiled import INLINE_MAX_INSTRUCTIONS, masked_aba  # noqa: PLC0415

    return masked_aba(model).n_instructions() > INLINE_MAX_INSTRUCTIONS


class _SlewEngine:
    """``step(y, h, p) -> (y⁺, H⁺)`` and ``hold(y, p) -> H`` for one model (compiled C, or CasADi's VM
    without a compiler). ``y = (q, q̇, τ)``, ``p = (w, d, rate)``: w_i = 1 joint i driven by τ_i, 0 held
    (q̈_i = 0, locked-joint ABA); τ̇_i = d_i·rate_i; ``H_i``: the torque that would keep q̈_i = 0 with
    joint i held too (RNEA of the locked ABA), the target of a final ramp."""

    def __init__(self, model: pin.Model):
        from .compiled import RawFunction, cache_dir, compile_library  # noqa: PLC0415 - casadi only when used
        from .compiled import _model_key  # noqa: PLC0415

        n = model.nv
        self.n = n
        funcs = self._functions(model)
        key = hashlib.sha256(f"{_model_key(model, 1)}|{SLEW_ENGINE_VERSION}|{ca.__version__}".encode()).hexdigest()[:24]
        lib = cache_dir() / f"slew_{key}.so"
        cdll = None
        if os.environ.get("ZNW_PIN_NO_COMPILE") is None and (
                lib.exists() or compile_library(self._functions(model, calls=_calls(model)), lib, opt="-O2")):
            try:
                cdll = ctypes.CDLL(str(lib))
            except OSError:
                cdll = None
        self.backend = "c" if cdll is not None else "vm"
        self._step = RawFunction(funcs[0], cdll)
        self._hold = RawFunction(funcs[1], cdll)

    @staticmethod
    def _functions(model: pin.Model, calls: bool = False) -> list[ca.Function]:
        """``[slew_step, slew_hold]``: SX with the ABA and RNEA inlined (the VM's form), or, ``calls=True``
        (compiled for the larger arms, :func:`_calls`), an MX graph calling the masked ABA and one hold
        function per joint, whose C holds each once: the outputs are the same to the bit (tested; see
        :func:`znw_pin.compiled._build_functions`). Measured (``cc -O2``): the Panda's C 2.19 -> 0.78 MB,
        compiled in 56 -> 10 s; the UR5's 0.89 -> 0.31 MB, 17 -> 3.8 s."""
        from .casadi_dynamics import inverse_dynamics, masked_forward_dynamics  # noqa: PLC0415
        from .compiled import dop853_fixed_step  # noqa: PLC0415

        n = model.nv
        aba = masked_forward_dynamics(model)
        rnea = inverse_dynamics(model, backend="native")
        sym = ca.MX.sym if calls else ca.SX.sym
        y = sym("y", 3 * n)
        p = sym("p", 3 * n)
        h = sym("h")
        w, d, rate = p[:n], p[n:2 * n], p[2 * n:]

        def f(yy):
            return ca.vertcat(yy[n:2 * n], aba(yy[:n], yy[n:2 * n], yy[2 * n:], w), rate * d)

        def hold_sx(yy, ww, i):
            # joint i held too: its mask entry a constant 0, which the SX graph folds
            wi = ca.vertcat(*[0 if k == i else ww[k] for k in range(n)])
            a = aba(yy[:n], yy[n:2 * n], yy[2 * n:], wi)
            return rnea(yy[:n], yy[n:2 * n], a)[i]

        if calls:
            ys, ws = ca.SX.sym("y", 3 * n), ca.SX.sym("w", n)
            holds = [ca.Function(f"slew_hold_{i}", [ys, ws], [hold_sx(ys, ws, i)]) for i in range(n)]

            def hold(yy):
                return ca.vertcat(*[hf(yy, w) for hf in holds])
        else:
            def hold(yy):
                return ca.vertcat(*[hold_sx(yy, w, i) for i in range(n)])

        # the 12-stage, 8th-order stage set of DOP853 at a fixed step (as the step-switch engine): RK4's
        # h⁴ error reaches 1e-2 rad on 2R with two moving joints at 60 steps per t_f
        yn = dop853_fixed_step(f, y, h)
        step = ca.Function("slew_step", [y, h, p], [yn, hold(yn)])
        yh = sym("y", 3 * n)
        holdf = ca.Function("slew_hold", [yh, p], [hold(yh)])
        return [step, holdf]

    def step(self, y: np.ndarray, h: float, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        yn, hn = self._step(y, h, p)
        return yn.reshape(-1), hn.reshape(-1)

    def hold(self, y: np.ndarray, p: np.ndarray) -> np.ndarray:
        return self._hold(y, p)[0].reshape(-1)


def _engine(model: pin.Model) -> _SlewEngine:
    """The slew engine of ``model`` (memoised per model object; compiled once per model, cached on disk)."""
    hit = _ENGINES.get(id(model))
    if hit is not None and hit[0] is model:
        return hit[1]
    eng = _SlewEngine(model)
    _ENGINES[id(model)] = (model, eng)  # the model is kept alive: its id stays unique
    return eng


def _fast_rollout(arm: Arm, q0: np.ndarray, qf: np.ndarray, qsw: np.ndarray, qr: np.ndarray, rate: np.ndarray,
                  t_max: float, h: float, *, final_speed: np.ndarray | None = None,
                  record: list | None = None) -> SlewRollout:
    """The law of :func:`simulate_slew_policy` on fixed steps h (s) of the compiled slew engine (DOP853
    stages), every phase change located inside its step (Illinois regula falsi on the event function of
    a partial step), so that the steps end on the kinks of the torque ramps. The answer is verified by the
    independent Radau re-simulation on ``pin.aba``.

    ``final_speed`` (the search's parametrisation, rad/s or m/s per joint): the final ramp of joint i
    starts when s_i·q̇_i falls to ``final_speed[i]`` instead of at the position ``qr[i]`` (ignored then);
    the trigger is armed once the joint decelerates (τ_i past H_i, the torque of q̈_i = 0), since
    q̇_i still rises early in the switching ramp.
    The arrival residual is then smooth in the unknowns everywhere (a position trigger has a flat
    region where the joint stops short of qr); the position where it starts is
    :attr:`SlewRollout.final_ramp_position`, and the position law with that qr is the same motion.

    ``record``: a list to which ``(t, q, q̇, τ applied)`` is appended at the start and after every step
    and event (held joints: their holding torque).
    """
    eng = _engine(arm.model)
    n = arm.n
    s = np.sign(qf - q0)
    s[np.abs(qf - q0) <= 1e-12] = 0.0
    lim = np.asarray(arm.effort_limit, dtype=float)
    phase = np.where(s == 0, HELD, ACCEL)
    reached = np.zeros(n, dtype=bool)
    tau0 = np.array(pin.computeGeneralizedGravity(arm.model, arm.new_data(), q0))
    y = np.concatenate([q0, np.zeros(n), tau0])
    sw_t, fr_t, arr_t = np.full(n, np.nan), np.full(n, np.nan), np.where(s == 0, 0.0, np.nan)
    fr_q = np.full(n, np.nan)
    speed = final_speed is not None
    armed = np.zeros(n, dtype=bool)
    p = np.zeros(3 * n)
    p[2 * n:] = rate

    def set_params(ph, rc, yy, H):
        """w (driven mask) and the ramp direction per joint, fixed over the coming step so that a ramp
        crosses its target inside the step instead of chattering about it."""
        p[:n] = ph != HELD
        p[n:2 * n] = 0.0
        for i in np.flatnonzero((ph != HELD) & ~rc):
            tgt = s[i] * lim[i] if ph[i] == ACCEL else -s[i] * lim[i] if ph[i] == DECEL else H[i]
            p[n + i] = np.sign(tgt - yy[2 * n + i])

    def events(yy, H, ph, rc, y_ref, H_ref):
        """(value, owner, new phase) of every event; an event fires when its value crosses to >= 0.
        Torque-reaching events take their direction from the step start ``y_ref``."""
        out = []
        for i in np.flatnonzero(ph != HELD):
            if ph[i] == ACCEL:
                out.append((s[i] * (yy[i] - qsw[i]), i, DECEL))
            elif ph[i] == DECEL:
                if speed and not armed[i]:  # the speed trigger waits for the deceleration (τ_i past H_i)
                    out.append((-s[i] * (yy[2 * n + i] - H[i]), i, ARM))
                elif speed:
                    out.append((final_speed[i] - s[i] * yy[n + i], i, FINAL))
                else:
                    out.append((s[i] * (yy[i] - qr[i]), i, FINAL))
                    out.append((-s[i] * yy[n + i], i, FINAL))  # stopped before qr: the final ramp starts there
            else:
                sg = np.sign(H_ref[i] - y_ref[2 * n + i])
                out.append((sg * (yy[2 * n + i] - H[i]), i, HELD))
            if ph[i] in (ACCEL, DECEL) and not rc[i]:
                tgt = (s[i] if ph[i] == ACCEL else -s[i]) * lim[i]
                sg = np.sign(tgt - y_ref[2 * n + i])
                out.append((sg * (yy[2 * n + i] - tgt), i, -1))
        return out

    p[:n] = phase != HELD
    H = eng.hold(y, p)
    t = 0.0

    def rec():
        if record is not None:
            w = p[:n] > 0.5
            record.append((t, y[:n].copy(), y[n:2 * n].copy(), np.where(w, y[2 * n:], H)))

    rec()
    while np.any(phase != HELD):
        if t > t_max:
            return SlewRollout("timeout", np.nan, y[:n], y[n:2 * n], sw_t, fr_t, arr_t, 0.0, fr_q)
        ph, rc = phase.copy(), reached.copy()
        set_params(ph, rc, y, H)
        ev0 = events(y, H, ph, rc, y, H)
        y1, H1 = eng.step(y, h, p)
        ev1 = events(y1, H1, ph, rc, y, H)
        fired = [k for k in range(len(ev1)) if ev1[k][0] >= 0.0 and ev0[k][0] < 0.0]
        if not fired:
            y, H, t = y1, H1, t + h
            rec()
            continue
        def locate(k, th_hi, g_hi, stop_at=np.inf):
            """Where event k crosses 0 in [0, th_hi] (fraction of the step; Illinois regula falsi)."""
            lo, hi, glo, ghi = 0.0, th_hi, ev0[k][0], g_hi
            side = 0
            th = th_hi
            for _ in range(60):
                th = lo - glo * (hi - lo) / (ghi - glo) if ghi != glo else 0.5 * (lo + hi)
                th = min(max(th, lo), hi)
                if th >= stop_at:  # an earlier event already fires before this one can
                    break
                yy, HH = eng.step(y, th * h, p)
                g = events(yy, HH, ph, rc, y, H)[k][0]
                if abs(g) < 1e-15 or hi - lo < 1e-14:
                    break
                if g < 0:
                    lo, glo = th, g
                    if side == -1:
                        ghi *= 0.5
                    side = -1
                else:
                    hi, ghi = th, g
                    if side == 1:
                        glo *= 0.5
                    side = 1
            return th

        best_th, best_k = np.inf, -1
        for k in fired:
            th = locate(k, 1.0, ev1[k][0], best_th)
            if th < best_th:
                best_th, best_k = th, k
        while True:
            # an event that crossed twice inside the step (e.g. a joint passing qr, stopping and coming
            # back within one step) is negative again at the step end: look for it before the located one
            y_ev, H_ev = eng.step(y, best_th * h, p)
            evs = events(y_ev, H_ev, ph, rc, y, H)
            earlier = [k for k in range(len(evs)) if k != best_k and evs[k][0] > 0.0 and ev0[k][0] < 0.0]
            if not earlier:
                break
            th, k = min((locate(k, best_th, evs[k][0]), k) for k in earlier)
            if th >= best_th:
                break
            best_th, best_k = th, k
        y, H = y_ev, H_ev
        t = t + best_th * h
        rec()
        _, i, new = ev1[best_k]
        if new == -1:  # ramp complete: the torque stays at its bound
            reached[i] = True
            y[2 * n + i] = (s[i] if phase[i] == ACCEL else -s[i]) * lim[i]
            continue
        if new == ARM:
            armed[i] = True
            if final_speed[i] - s[i] * y[n + i] >= 0:  # already slower than the trigger speed
                phase[i] = FINAL
                fr_t[i], fr_q[i] = t, y[i]
            continue
        reached[i] = False
        phase[i] = new
        (sw_t if new == DECEL else fr_t if new == FINAL else arr_t)[i] = t
        if new == FINAL:
            fr_q[i] = y[i]
        if new == DECEL and speed and -s[i] * (y[2 * n + i] - H[i]) >= 0:  # decelerating already: armed
            armed[i] = True
        # a joint passing both trigger points at once goes straight to FINAL
        if new == DECEL and (armed[i] and final_speed[i] - s[i] * y[n + i] >= 0 if speed
                             else s[i] * (y[i] - qr[i]) >= 0):
            phase[i] = FINAL
            fr_t[i], fr_q[i] = t, y[i]
        if new == HELD:  # the mask changed: the final-ramp targets of the others change with it
            p[:n] = phase != HELD
            H = eng.hold(y, p)
            rec()
    return SlewRollout("arrived", float(np.nanmax(arr_t)), y[:n], y[n:2 * n], sw_t, fr_t, arr_t, 0.0, fr_q)


def slew_znw_trajectory(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None, result: SlewZnwResult,
                        steps: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The motion of a slew ZNW answer: times (K,) s, q, q̇ (K, n) rad(/s) or m(/s) and the applied torque
    τ (K, n) N·m or N (held joints: their holding torque), from the rollout of the search (fixed
    steps, ``steps`` per step-switch t_f, events located; sample instants are not uniform)."""
    q0a = arm.as_configuration(q0, "q0")
    qfa = arm.as_configuration(np.zeros(arm.n) if qf is None else qf, "qf")
    moving = np.abs(qfa - q0a) > 1e-12
    qsw = np.where(moving, result.switch_position, qfa)
    qr = np.where(moving, result.final_ramp_position, qfa)
    if not np.all(np.isfinite(qsw)) or not np.all(np.isfinite(qr)):
        raise ConfigurationError("result: the slew ZNW answer has no switching/final-ramp positions (not solved)")
    rate = np.asarray(result.rate, dtype=float)
    lim = np.asarray(arm.effort_limit, dtype=float)
    t_max = 4.0 * max(result.tf_step, 1e-3) + 4.0 * float(np.max(lim / rate)) + 1.0
    rec: list = []
    _fast_rollout(arm, q0a, qfa, qsw, qr, rate, t_max, max(result.tf_step, 1e-3) / steps, record=rec)
    t = np.array([r[0] for r in rec])
    keep = np.append(np.diff(t) > 1e-12, True)
    return t[keep], np.array([r[1] for r in rec])[keep], np.array([r[2] for r in rec])[keep], np.array([r[3] for r in rec])[keep]


def rate_limited_double_integrator(distance: float, accel: float, ramp_time: float) -> dict[str, float]:
    """Time-optimal rest-to-rest motion of q̈ = u/J, |u| ≤ U, |u̇| ≤ R, u = 0 at both ends (the jerk-limited
    double integrator; the slew ZNW law and the slew EMTC of one link without gravity).

    With A = U/J (``accel``, rad/s² or m/s²), T = U/R (``ramp_time``, s) and D (``distance``, rad or m):
    the acceleration ramps up (T), stays at A (t1), ramps to −A (2T), stays (t1), ramps to 0 (T);
    the motion is point-symmetric about its midpoint, so D = V·(2T + t1) with V = A(T + t1), giving
    t1 = (−3T + √(T² + 4D/A))/2 and t_f = T + √(T² + 4D/A), valid when D ≥ 2AT². Below that the
    acceleration never saturates: ramps τ, 2τ, τ with τ = (DT/(2A))^(1/3), t_f = 4τ.

    Returns ``tf`` (s), ``hold`` (t1, s; 0 when unsaturated), ``peak_accel`` (rad/s²), ``switch_distance``
    (distance covered when the decelerating ramp starts) and ``final_speed`` (speed when the final
    ramp starts, rad/s or m/s), ``final_ramp_distance`` (distance to go then).
    """
    D, A, T = float(distance), float(accel), float(ramp_time)
    if D <= 0 or A <= 0 or T < 0:
        raise ConfigurationError(f"rate_limited_double_integrator: need distance > 0, accel > 0, ramp_time >= 0, "
                                 f"got {distance!r}, {accel!r}, {ramp_time!r}")
    if D >= 2.0 * A * T * T:
        root_ = np.sqrt(T * T + 4.0 * D / A)
        t1 = 0.5 * (root_ - 3.0 * T)
        Ap, Tr, tf = A, T, T + root_
    else:
        Tr = (D * T / (2.0 * A)) ** (1.0 / 3.0)
        t1, Ap, tf = 0.0, A * Tr / T, 4.0 * Tr
    V = Ap * (Tr + t1)
    return {"tf": tf, "hold": t1, "peak_accel": Ap, "switch_distance": 0.5 * D - V * Tr + Ap * Tr * Tr / 6.0,
            "final_speed": 0.5 * Ap * Tr, "final_ramp_distance": Ap * Tr * Tr / 6.0}


def _guess(step, q0: np.ndarray, qf: np.ndarray, moving: np.ndarray, lim: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """(qsw, final speed) of the moving joints: the step-switch ZNW answer shifted as the ramps shift the
    rate-limited double integrator (:func:`rate_limited_double_integrator`) with the step motion's mean
    acceleration 4D/t_arrival²; exact when the joint is one (e.g. 2R case 1: the held joint makes joint 1
    a constant inertia without gravity)."""
    s = np.sign(qf - q0)
    qsw, vr = [], []
    for i in np.flatnonzero(moving):
        D = abs(qf[i] - q0[i])
        ta = float(step.arrival_time[i]) if np.isfinite(step.arrival_time[i]) and step.arrival_time[i] > 0 else step.tf
        A = 4.0 * D / ta**2
        c = rate_limited_double_integrator(D, A, lim[i] / rate[i])
        base = step.switch_position[i] if np.isfinite(step.switch_position[i]) else q0[i] + s[i] * 0.5 * D
        qsw.append(base + s[i] * (c["switch_distance"] - 0.5 * D))
        vr.append(c["final_speed"])
    return np.array(qsw + vr)


def solve_slew_znw(arm: Arm, q0: Sequence[float], qf: Sequence[float] | None, rate: float | Sequence[float], *,
                   steps: int = 60, continuation: float = 4.0, start: "SlewZnwResult | None" = None,
                   verify: bool = True) -> SlewZnwResult:
    """Switching and final-ramp positions of the slew-rate ZNW law (module docstring).

    The search runs on the final-ramp *speed* (:func:`_fast_rollout` ``final_speed``: smooth residuals)
    from the step-switch ZNW answer shifted by the ramps (:func:`_guess`), MINPACK hybr at the target rate
    at once; when that does not converge, by continuation in the rate from a rate whose ramps last 1 % of
    the step t_f, down by factors ``continuation``. ``start`` (an answer at another rate): one hybr
    solve on the positions from it. The final-ramp positions are those of the solved motion; the
    position law with them is rolled out again (and polished by hybr if it is not at rest). Rollouts:
    fixed steps (``steps`` per step-switch t_f) with the phase changes located inside the steps;
    the answer is verified by the Radau re-simulation (``verify``), timed apart.

    Raises:
        ConfigurationError: a rate that is not a finite positive number per joint (N·m/s or N/s), or
            bad ``steps``/``continuation``.
    """
    t_start = time.perf_counter()
    q0a = arm.as_configuration(q0, "q0")
    qfa = arm.as_configuration(np.zeros(arm.n) if qf is None else qf, "qf")
    r = np.asarray(rate, dtype=float).reshape(-1)
    r = np.full(arm.n, float(r[0])) if r.size == 1 else r
    if r.size != arm.n or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ConfigurationError(f"rate: expected 1 or {arm.n} slew-rate bounds > 0 (N·m/s or N/s), got {rate!r}")
    if int(steps) != steps or steps < 10:
        raise ConfigurationError(f"steps: {steps!r} must be a whole number >= 10")
    if not (np.isfinite(continuation) and continuation > 1):
        raise ConfigurationError(f"continuation: {continuation!r} must be a rate factor > 1")
    step = solve_znw(arm, q0a, qfa, velocity_limits=False, trajectory=False, resimulate=False)
    moving = np.abs(qfa - q0a) > 1e-12
    m = int(moving.sum())
    lim = np.asarray(arm.effort_limit, dtype=float)
    h = max(step.tf, 1e-3) / steps
    scale = max(step.tf, 1e-3)
    nfev = [0]

    def t_max_of(rr):
        return 4.0 * step.tf + 4.0 * float(np.max(lim / rr)) + 1.0

    def full(x):
        out = qfa.copy()
        out[moving] = x
        return out

    def residual(ro):
        if ro.status != "arrived":
            return np.ones(2 * m)
        return np.concatenate([(ro.q - qfa)[moving], (ro.v * scale)[moving]])

    def hybr(G, x0):
        sol = root(G, x0, method="hybr", options={"xtol": 1e-12, "maxfev": 60})
        nfev[0] += sol.nfev
        ok = bool(np.all(np.isfinite(sol.fun)) and np.max(np.abs(sol.fun)) < 1e-10)
        return sol.x, ok, sol

    def speed_solve(rr, x0):
        def G(x):
            vr = np.zeros(arm.n)
            vr[moving] = x[m:]
            return residual(_fast_rollout(arm, q0a, qfa, full(x[:m]), qfa, rr, t_max_of(rr), h, final_speed=vr))
        return hybr(G, x0)

    def position_solve(rr, x0):
        def G(x):
            return residual(_fast_rollout(arm, q0a, qfa, full(x[:m]), full(x[m:]), rr, t_max_of(rr), h))
        x, ok, sol = hybr(G, x0)
        if not ok:
            sol2 = root(G, x0, method="lm", options={"xtol": 1e-13, "ftol": 1e-15, "maxiter": 400})
            nfev[0] += sol2.nfev
            if np.max(np.abs(sol2.fun)) < np.max(np.abs(sol.fun)):
                x = sol2.x
        return x

    stages = 1
    if start is not None and start.found:
        xp = position_solve(r, np.concatenate([start.switch_position[moving], start.final_ramp_position[moving]]))
    else:
        x, ok, _ = speed_solve(r, _guess(step, q0a, qfa, moving, lim, r))
        if not ok:  # continuation in the rate
            r_hi = np.maximum(r, 2.0 * lim / (0.01 * max(step.tf, 1e-3)))
            f = float(np.max(r_hi / r))
            path = []
            while f > 1.0 + 1e-12:
                path.append(np.maximum(r * f, r))
                f /= continuation
            path.append(r)
            x = _guess(step, q0a, qfa, moving, lim, path[0])
            for rr in path:
                x, ok, _ = speed_solve(rr, x)
            stages = 1 + len(path)
        vr = np.zeros(arm.n)
        vr[moving] = x[m:]
        ro = _fast_rollout(arm, q0a, qfa, full(x[:m]), qfa, r, t_max_of(r), h, final_speed=vr)
        nfev[0] += 1
        qr = ro.final_ramp_position if ro.final_ramp_position is not None else np.full(arm.n, np.nan)
        xp = np.concatenate([x[:m], np.where(np.isfinite(qr), qr, qfa)[moving]])
        # the position law with the final-ramp positions of that motion: the same motion, or polished
        if np.max(np.abs(residual(_fast_rollout(arm, q0a, qfa, full(xp[:m]), full(xp[m:]), r, t_max_of(r), h)))) >= 1e-10:
            xp = position_solve(r, xp)
        nfev[0] += 1
    qsw, qr = full(xp[:m]), full(xp[m:])
    t_max = t_max_of(r)
    rec: list = []
    ro = _fast_rollout(arm, q0a, qfa, qsw, qr, r, t_max, h, record=rec)
    nfev[0] += 1
    # the applied torques at the rollout's steps and events: held joints get their holding torque,
    # which is not rate limited by the law, so its bound and rate are checked here
    tt = np.array([x[0] for x in rec])
    taus = np.array([x[3] for x in rec])
    dt = np.diff(tt)
    ok_dt = dt > 1e-12
    tau_ratio = np.max(np.abs(taus), axis=0) / lim
    rate_ratio = (np.max(np.abs(np.diff(taus, axis=0)[ok_dt]) / dt[ok_dt, None], axis=0) / r
                  if ok_dt.any() else np.zeros(arm.n))
    solve_s = time.perf_counter() - t_start
    err = float(np.max(np.abs(ro.q - qfa)))
    verr = vvel = float("nan")
    verify_s = 0.0
    verifier = None
    if verify:
        tv = time.perf_counter()
        for method, rtol in (("Radau", 1e-10), ("DOP853", 1e-12)):  # Radau can fail at a ramp kink: then DOP853
            vr_ = simulate_slew_policy(arm, q0a, qfa, qsw, qr, r, t_max, method=method, rtol=rtol, atol=1e-12)
            if vr_.status == "arrived":
                verifier = method
                break
        verr, vvel = float(np.max(np.abs(vr_.q - qfa))), float(np.max(np.abs(vr_.v)))
        verify_s = time.perf_counter() - tv
    found = ro.status == "arrived" and err < 1e-8 and (not verify or (verr < 1e-6 and vvel < 1e-5))
    status, message = ("solved", "") if found else ("not_converged", "the search or its re-simulation does not end at rest "
                                                    "at the target")
    names = arm.joint_names
    if found and tau_ratio.max() > 1 + 1e-9:
        i = int(np.argmax(tau_ratio))
        status, found = "holding_torque_exceeded", False
        message = f"joint {names[i]}: the torque that holds it needs {tau_ratio[i]:.6f} x its bound"
    elif found and rate_ratio.max() > 1 + 1e-6:
        i = int(np.argmax(rate_ratio))
        status, found = "rate_limit_exceeded", False
        message = (f"joint {names[i]}: its holding torque changes at {rate_ratio[i]:.4f} x its rate bound "
                   f"(the others' ramps push it); raise its rate bound")
    res = SlewZnwResult(status, found, ro.tf, step.tf, r,
                        np.where(moving, qsw, np.nan), np.where(moving, qr, np.nan), err,
                        float(np.max(np.abs(ro.v))), verr, vvel, solve_s)
    res.message = message
    res.peak_torque_ratio = float(tau_ratio.max())
    res.peak_rate_ratio = float(rate_ratio.max())
    res.verify_time_s = verify_s
    res.stages = stages
    res.rollouts = nfev[0]
    res.verifier = verifier
    return res
