"""Compiled shooting of a bang-bang control: phases of constant torque, fixed-step DOP853 in C.

The planner's rollouts reuse the ZNW engine's generated one-step function ``znw_step``
(:func:`znw_pin.compiled.compiled_dynamics`: 12-stage DOP853 on the CasADi ABA, compiled to C and
cached on disk) with every joint driven (``w = 1``). A small model-independent C driver (compiled
once, < 0.2 s, cached next to the engine libraries in :func:`znw_pin.compiled.cache_dir`) loops over
the phases and steps; it receives the address of ``znw_step`` of the arm's library, so no symbol is
shared between models. Without a C compiler (or with the VM engine) the same loop runs in Python
on :attr:`znw_pin.compiled.CompiledDynamics.step`.

Units: times s, states ``x = (q, v)`` rad or m and rad/s or m/s, torques N·m or N.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import threading
from dataclasses import dataclass

import numpy as np

from znw_pin.compiled import CompiledDynamics, cache_dir, compiled_dynamics

__all__ = ["PhaseRollout", "Shooter", "DRIVER_SOURCE"]

logger = logging.getLogger(__name__)

#: C source of the phase driver: ``nmt_rollout(step, work, n, P, dur, tau, wmask, nsteps, x0, xs, taus)``.
DRIVER_SOURCE = r"""/* near-minimum-time planner: fixed-step rollout of constant-torque phases; joints with w = 0 are
   locked (cruise arcs); taus receives the applied torque at every step's new state. */
#include <stdlib.h>
#include <string.h>
typedef long long int casadi_int;
typedef int (*step_fn)(const double**, double**, casadi_int*, double*, int);
typedef int (*work_fn)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);
int nmt_rollout(void* stepv, void* workv, int n, int P, const double* dur, const double* tau,
                const double* wmask, const int* nst, const double* x0, double* xs, double* taus,
                double* tstart) {
  step_fn step = (step_fn)stepv;
  work_fn work = (work_fn)workv;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const double** arg = (const double**)calloc(sz_arg > 3 ? sz_arg : 3, sizeof(double*));
  double** res = (double**)calloc(sz_res > 3 ? sz_res : 3, sizeof(double*));
  casadi_int* iw = (casadi_int*)calloc(sz_iw > 1 ? sz_iw : 1, sizeof(casadi_int));
  double* w = (double*)calloc(sz_w > 1 ? sz_w : 1, sizeof(double));
  int nx = 2 * n, p, k, i, rc = 0;
  double* p_buf = (double*)calloc(nx, sizeof(double));
  double* dx = (double*)calloc(nx, sizeof(double));
  double* xtmp = (double*)calloc(nx, sizeof(double));
  double h0 = 0.0;
  double h;
  memcpy(xs, x0, nx * sizeof(double));
  double* x = xs;
  double* tn = taus;
  for (p = 0; p < P && !rc; ++p) {
    for (i = 0; i < n; ++i) { p_buf[i] = tau[p * n + i]; p_buf[n + i] = wmask[p * n + i]; }
    h = nst[p] > 0 ? dur[p] / nst[p] : 0.0;
    /* the torque at the phase's first state under the phase's control (a zero-length step) */
    arg[0] = x; arg[1] = &h0; arg[2] = p_buf;
    res[0] = xtmp; res[1] = dx; res[2] = tstart + p * n;
    if (step(arg, res, iw, w, 0)) { rc = 1; break; }
    for (k = 0; k < nst[p]; ++k) {
      arg[0] = x; arg[1] = &h; arg[2] = p_buf;
      res[0] = x + nx; res[1] = dx; res[2] = tn;
      if (step(arg, res, iw, w, 0)) { rc = 1; break; }
      x += nx; tn += n;
    }
  }
  free(arg); free(res); free(iw); free(w); free(p_buf); free(dx); free(xtmp);
  return rc;
}
"""

_LOCK = threading.Lock()
_DRIVER: ctypes.CDLL | None = None
_DRIVER_TRIED = False


def _driver() -> ctypes.CDLL | None:
    """The compiled phase driver (None without a C compiler)."""
    global _DRIVER, _DRIVER_TRIED
    with _LOCK:
        if _DRIVER_TRIED:
            return _DRIVER
        _DRIVER_TRIED = True
        if os.environ.get("ZNW_PIN_NO_COMPILE"):
            return None
        key = hashlib.sha256(DRIVER_SOURCE.encode()).hexdigest()[:16]
        lib = cache_dir() / f"nmt_driver_{key}.so"
        if not lib.exists():
            cc = next((shutil.which(c) for c in (os.environ.get("CC"), "cc", "gcc", "clang") if c and shutil.which(c)), None)
            if cc is None:
                return None
            lib.parent.mkdir(parents=True, exist_ok=True)
            try:
                with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
                    src = os.path.join(tmp, "nmt.c")
                    out = os.path.join(tmp, "nmt.so")
                    with open(src, "w") as fh:
                        fh.write(DRIVER_SOURCE)
                    subprocess.run([cc, "-O2", "-fPIC", "-shared", src, "-o", out], check=True, capture_output=True,
                                   timeout=120)
                    os.replace(out, lib)
            except (OSError, subprocess.SubprocessError) as exc:
                logger.warning("near-min-time driver: C compilation failed (%s); using Python", exc)
                return None
        cdll = ctypes.CDLL(str(lib))
        fn = cdll.nmt_rollout
        vp = ctypes.c_void_p
        fn.argtypes = [vp, vp, ctypes.c_int, ctypes.c_int, vp, vp, vp, vp, vp, vp, vp, vp]
        fn.restype = ctypes.c_int
        _DRIVER = cdll
        return cdll


@dataclass
class PhaseRollout:
    """A shot bang-bang motion.

    Attributes:
        bounds: Phase boundaries, s, shape (P+1,).
        tau: Torque per phase, shape (P, n) (the bang-bang value; see ``w``).
        t: Step instants, s, shape (K+1,).
        x: States at the step instants, shape (K+1, 2n).
        ok: False when a step failed (non-finite state).
        w: Drive mask per phase, shape (P, n): 0 where the joint is locked (cruise arc).
        tau_steps: Torque applied at the step instants ``t[1:]``, shape (K, n) (for a locked joint
            the torque that keeps q̈_i = 0, from the engine's RNEA).
        first_step: Index into ``t``/``x`` of every phase boundary, shape (P+1,).
        tau_start: Torque applied at every phase's first state under that phase's control, shape (P, n)
            (where a locked joint's torque jumps, when another joint switches).
    """

    bounds: np.ndarray
    tau: np.ndarray
    t_given: np.ndarray | None
    x: np.ndarray
    ok: bool
    w: np.ndarray | None = None
    tau_steps: np.ndarray | None = None
    first_step: np.ndarray | None = None
    tau_start: np.ndarray | None = None

    @functools.cached_property
    def t(self) -> np.ndarray:
        """Step instants, s, shape (K+1,) (computed on first use)."""
        if self.t_given is not None:
            return self.t_given
        dur = np.diff(self.bounds)
        nst = np.diff(self.first_step)
        pidx = np.repeat(np.arange(len(dur)), nst)
        local = np.arange(1, int(nst.sum()) + 1) - self.first_step[pidx]
        hstep = np.where(nst > 0, dur / np.maximum(nst, 1), 0.0)
        return np.concatenate([[self.bounds[0]], self.bounds[pidx] + local * hstep[pidx]])

    @property
    def end_state(self) -> np.ndarray:
        """(q, v) at t_f."""
        return self.x[-1]


class Shooter:
    """Rollouts of constant-torque phases on the compiled ZNW step (see module docstring).

    Args:
        model: Pinocchio model of the arm.
        step_size: Nominal fixed step, s (each phase gets ``ceil(d/step_size)`` equal steps).
    """

    def __init__(self, eng: CompiledDynamics, step_size: float):
        self.eng = eng
        self.n = eng.n
        self.h = float(step_size)
        self._c = None
        if eng.backend == "c" and eng.library is not None:
            drv = _driver()
            if drv is not None:
                lib = ctypes.CDLL(eng.library)
                self._lib = lib  # keep the library loaded
                self._step_addr = ctypes.cast(lib.znw_step, ctypes.c_void_p).value
                self._work_addr = ctypes.cast(lib.znw_step_work, ctypes.c_void_p).value
                self._c = drv.nmt_rollout
        self.backend = "c" if self._c is not None else "python"

    @classmethod
    def for_model(cls, model, step_size: float) -> Shooter:
        """A shooter on the (cached) compiled engine of ``model``."""
        return cls(compiled_dynamics(model), step_size)

    def steps(self, durations: np.ndarray) -> np.ndarray:
        """Fixed steps per phase: ``ceil(d / h)`` (0 for an empty phase)."""
        d = np.maximum(np.asarray(durations, float), 0.0)
        return np.where(d > 0, np.maximum(1, np.ceil(d / self.h - 1e-9)), 0).astype(np.int32)

    def rollout(self, x0: np.ndarray, bounds: np.ndarray, tau: np.ndarray, w: np.ndarray | None = None) -> PhaseRollout:
        """Integrate from ``x0`` through the phases ``[bounds[p], bounds[p+1]]`` with torques ``tau[p]``
        (joints with ``w[p, i] = 0`` locked: q̈_i = 0)."""
        n = self.n
        bounds = np.asarray(bounds, float)
        dur = np.ascontiguousarray(np.maximum(np.diff(bounds), 0.0))
        if not (np.all(np.isfinite(dur)) and dur.sum() <= 1e4 * self.h):  # a runaway iterate: no rollout
            P = len(dur)
            return PhaseRollout(bounds, np.zeros((P, n)), bounds[:1], np.full((1, 2 * n), np.nan), False,
                                np.ones((P, n)), np.zeros((0, n)), np.zeros(P + 1, int), np.zeros((P, n)))
        nst = np.ascontiguousarray(self.steps(dur))
        tau = np.ascontiguousarray(np.asarray(tau, float).reshape(len(dur), n))
        w = np.ones_like(tau) if w is None else np.ascontiguousarray(np.asarray(w, float).reshape(len(dur), n))
        K = int(nst.sum())
        xs = np.zeros((K + 1, 2 * n))
        taus = np.zeros((max(K, 1), n))
        tstart = np.zeros((max(len(dur), 1), n))
        x0 = np.ascontiguousarray(np.asarray(x0, float))
        if self._c is not None:
            rc = self._c(self._step_addr, self._work_addr, n, len(dur), dur.ctypes.data, tau.ctypes.data,
                         w.ctypes.data, nst.ctypes.data, x0.ctypes.data, xs.ctypes.data, taus.ctypes.data,
                         tstart.ctypes.data)
            ok = rc == 0
        else:
            xs[0] = x0
            k = 0
            ok = True
            for p in range(len(dur)):
                if nst[p] == 0:
                    continue
                h = dur[p] / nst[p]
                par = np.concatenate([tau[p], w[p]])
                tstart[p] = np.asarray(self.eng.step(xs[k], 0.0, par)[2]).reshape(-1)
                for _ in range(nst[p]):
                    res = self.eng.step(xs[k], h, par)
                    xs[k + 1] = np.asarray(res[0]).reshape(-1)
                    taus[k] = np.asarray(res[2]).reshape(-1)
                    k += 1
        start = np.zeros(len(dur) + 1, int)
        np.cumsum(nst, out=start[1:])
        ok = ok and bool(np.isfinite(xs[-1]).all())
        return PhaseRollout(bounds, tau, None, xs, ok, w, taus[:K], start, tstart[:len(dur)])
