"""Compiled ZNW dynamics: a masked ABA, one fixed-step integrator step and a K-step fold, as C.

The fast ZNW engine (:mod:`znw_pin.fast_rollout`) integrates phases of constant joint modes with
a fixed-step explicit Runge–Kutta scheme. This module builds, from a :class:`pinocchio.Model`, the
*small* CasADi functions it calls, generates C for them once, compiles it with the system C
compiler and caches the shared library on disk, keyed by a hash of the model:

* ``f(x, p)``: ZNW dynamics, ``x = (q, v)``, ``p = (τ, w)``. ``w_i = 1``: joint i is driven by
  τ_i (full bang-bang torque); ``w_i = 0``: joint i is *locked* (q̈_i = 0: held at rest or cruising
  at its velocity limit). The articulated-body algorithm with locked joints is exact and O(n): a
  locked joint passes its whole articulated inertia to its parent (no ``U D⁻¹ Uᵀ`` projection)
  and gets q̈_i = 0. This is the masked solve M_FF q̈_F = τ_F − h_F, q̈_H = 0 of
  :mod:`znw_pin.holding` without forming M.
* ``step(x, h, p) -> (x⁺, ẋ⁺, τ⁺)``: one step of the scheme; τ⁺ is the torque the law applies at
  x⁺ (RNEA of the resulting acceleration: the holding/cruise torques of locked joints).
* ``fold(x, h, p) -> (X, T)``: ``K`` steps (``casadi.Function.mapaccum``: a loop in the C, never
  an unrolled horizon), every intermediate state and torque returned so that events can be
  located between steps.

The scheme is the 12-stage, 8th-order Dormand–Prince stage set of DOP853 (scipy's coefficients)
used at a *fixed* step: its h⁸ error reaches the 1e-10 rad arrival target with steps of a few ms
(measured: see ``benchmarks/znw_speed.py``), where RK4 needs ~10⁴ steps per second of motion.

Cache: ``$ZNW_PIN_CACHE`` or ``$XDG_CACHE_HOME/znw-pin`` or ``~/.cache/znw-pin``. Without a C
compiler (``$CC``, ``cc``, ``gcc``, ``clang``) the same functions run in CasADi's SX virtual
machine (slower, same numbers).
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import ctypes

import casadi as ca
import numpy as np
import pinocchio as pin
from scipy.integrate._ivp import dop853_coefficients as _dop

from .casadi_dynamics import _parse, inverse_dynamics, masked_forward_dynamics

from .rollout_c import SOURCE as DRIVER_SOURCE

__all__ = ["CompiledDynamics", "compiled_dynamics", "cache_dir", "compile_seconds", "reporting_compile_time",
           "FOLD_STEPS"]

logger = logging.getLogger(__name__)

#: Steps per fold call.
FOLD_STEPS = 16
#: Largest masked ABA (CasADi instructions) that the compiled step inlines; larger ones are called
#: (:func:`_build_functions`). Measured (``znw_speed.py``, 3 runs of 9 alternating with the inlined
#: engine): the calls cost 2R (84 instructions) 11 % of its cold solve (4.1 against 3.7 ms) and gain
#: Panda-7 (3874) 12 % (66.6 against 75.3 ms), UR5-6 (1715) within the noise. Inlined, the thesis arms
#: (at most 84) compile in 0.2-0.5 s; UR5-3 (753) in 2.2 s inlined, 0.6 s with the calls.
INLINE_MAX_INSTRUCTIONS = 500
#: Bump when the generated functions change (part of the cache key).
ENGINE_VERSION = "znw-engine-5"

_LOCK = threading.Lock()
_MEMO: dict[str, CompiledDynamics] = {}
_COMPILE_S = threading.local()  # .seconds: spent in _build by this thread


def compile_seconds() -> float:
    """Seconds the calling thread has spent generating and compiling C libraries so far (the engines,
    the slew engine and every :func:`compile_library` caller, such as the ``ocp`` kernels; the compiler
    processes it waits for included, other threads' solves not). A solver reports the one-time cost it
    paid as the difference across its solve (0 when every library it needs was cached on disk)."""
    return getattr(_COMPILE_S, "seconds", 0.0)


def reporting_compile_time(solver: Callable[..., Any]) -> Callable[..., Any]:
    """``solver`` (a function returning a result with a ``compile_time_s`` attribute) that sets that
    attribute to the compile time it spent, s (:func:`compile_seconds` across the call)."""

    @functools.wraps(solver)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        c0 = compile_seconds()
        result = solver(*args, **kwargs)
        result.compile_time_s = compile_seconds() - c0
        return result

    return wrapper


def cache_dir() -> Path:
    """Directory of the compiled-library cache."""
    env = os.environ.get("ZNW_PIN_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "znw-pin"


def masked_aba(model: pin.Model) -> ca.Function:
    """``a = aba_w(q, v, tau, w)``: ABA with joints where ``w_i = 0`` locked (q̈_i = 0); see
    :func:`znw_pin.casadi_dynamics.masked_forward_dynamics`."""
    return masked_forward_dynamics(model)


def dop853_fixed_step(f: Callable[[Any], Any], x: Any, h: Any, fx: Any | None = None) -> Any:
    """One fixed step ``x + h Σ b_s k_s`` of ``ẋ = f(x)`` with the 12 stages of DOP853 (scipy's 8th-order
    tableau, no error estimate); ``fx``: ``f(x)`` when the caller has it already."""
    A, B = _dop.A, _dop.B
    ks = []
    for s in range(_dop.N_STAGES):
        xs = x
        for j in range(s):
            if A[s, j] != 0.0:
                xs = xs + h * A[s, j] * ks[j]
        ks.append(fx if s == 0 and fx is not None else f(xs))
    xn = x
    for s in range(_dop.N_STAGES):
        if B[s] != 0.0:
            xn = xn + h * B[s] * ks[s]
    return xn


def _build_functions(model: pin.Model, fold_steps: int, *, calls: bool = False) -> list[ca.Function]:
    """``[znw_f, znw_step, znw_fold]`` of ``model``. ``calls=False``: SX expressions, the masked ABA and
    RNEA inlined at every stage (the VM's form). ``calls=True`` (compiled for the larger arms): an MX graph
    that *calls* the SX functions ``aba_w`` and ``rnea`` (13 ABA and one RNEA per step), so the generated
    C holds each of them once instead of 13 inlined copies, for arms whose ABA exceeds
    :data:`INLINE_MAX_INSTRUCTIONS`. Same operations in the same order: the outputs are the same to the bit
    (tested). Measured (``cc -O2``, this 2-core machine): UR5 0.52 MB of C compiled in 8.8 s -> 0.08 MB in
    1.0 s; Panda 1.12 MB in 37.3 s -> 0.14 MB in 1.3 s."""
    n = model.nv
    aba = masked_aba(model)
    rnea = inverse_dynamics(model, backend="native")
    sym = ca.MX.sym if calls else ca.SX.sym
    x = sym("x", 2 * n)
    p = sym("p", 2 * n)
    h = sym("h")
    tau, w = p[:n], p[n:]

    def f(xx):
        return ca.vertcat(xx[n:], aba(xx[:n], xx[n:], tau, w))

    fx = f(x)
    xn = dop853_fixed_step(f, x, h, fx)
    # torque applied at the new state: driven joints their τ, locked joints the RNEA torque that
    # keeps q̈ = 0 (RNEA of the masked acceleration).
    an = aba(xn[:n], xn[n:], tau, w)
    taun = rnea(xn[:n], xn[n:], an)
    dyn = ca.Function("znw_f", [x, p], [fx], ["x", "p"], ["xdot"])
    step = ca.Function("znw_step", [x, h, p], [xn, ca.vertcat(xn[n:], an), taun], ["x", "h", "p"], ["xn", "xdotn", "taun"])
    step2 = ca.Function("znw_step2", [x, h, p], [xn, taun])
    fold = step2.mapaccum("znw_fold", fold_steps, [0], [0])
    return [dyn, step, fold]


def _model_key(model: pin.Model, fold_steps: int) -> str:
    joints = _parse(model)
    hsh = hashlib.sha256()
    hsh.update(f"{ENGINE_VERSION}|{ca.__version__}|{fold_steps}|{model.nv}".encode())
    hsh.update(DRIVER_SOURCE.encode())  # a changed C driver is a new library
    for j in joints:
        for arr in (j.R_place, j.p_place, j.S, j.Y, np.array([j.parent, j.idx_q, j.armature, j.aligned], float), j.axis):
            hsh.update(np.ascontiguousarray(np.asarray(arr, dtype=float)).tobytes())
    g = model.gravity
    hsh.update(np.concatenate([np.asarray(g.linear, float), np.asarray(g.angular, float)]).tobytes())
    return hsh.hexdigest()[:24]


def _find_compiler() -> str | None:
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


class RawFunction:
    """Low-overhead caller of a generated C function (ctypes on pre-allocated numpy buffers).

    CasADi's Python call costs ~40 µs; this one ~1–2 µs. Inputs and outputs are dense, column-major.
    Without a library it falls back to the CasADi function (VM).
    """

    def __init__(self, fn: ca.Function, lib: ctypes.CDLL | None):
        self.fn = fn
        self.n_in = fn.n_in()
        self.n_out = fn.n_out()
        for i in range(self.n_in):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"{fn.name()}: input {i} is not dense")
        self.shape_out = [(fn.size1_out(i), fn.size2_out(i)) for i in range(self.n_out)]
        self.dense_out = [fn.sparsity_out(i).is_dense() for i in range(self.n_out)]
        self.lib_fn = None
        if lib is not None and all(self.dense_out):
            name = fn.name()
            cf = getattr(lib, name)
            cf.restype = ctypes.c_int
            work = getattr(lib, name + "_work")
            sz = [ctypes.c_longlong() for _ in range(4)]
            work(*[ctypes.byref(x) for x in sz])
            sz_arg, sz_res, sz_iw, sz_w = (max(1, x.value) for x in sz)
            self._in = [np.zeros(fn.nnz_in(i)) for i in range(self.n_in)]
            self._out = [np.zeros(fn.nnz_out(i)) for i in range(self.n_out)]
            self._iw = np.zeros(sz_iw, dtype=np.int64)
            self._w = np.zeros(sz_w)
            self._arg = (ctypes.c_void_p * sz_arg)(*([b.ctypes.data for b in self._in] + [None] * (sz_arg - self.n_in)))
            self._res = (ctypes.c_void_p * sz_res)(*([b.ctypes.data for b in self._out] + [None] * (sz_res - self.n_out)))
            self._iw_p = ctypes.c_void_p(self._iw.ctypes.data)
            self._w_p = ctypes.c_void_p(self._w.ctypes.data)
            self.lib_fn = cf

    def __call__(self, *args) -> list[np.ndarray]:
        """Evaluate; returns fresh arrays shaped like the outputs (column-major)."""
        if self.lib_fn is None:
            res = self.fn(*args)
            res = res if isinstance(res, (list, tuple)) else [res]
            return [np.array(ca.DM(r)).reshape(self.shape_out[k]) for k, r in enumerate(res)]
        for b, a in zip(self._in, args):
            b[:] = np.ravel(a, order="F") if np.ndim(a) > 1 else a
        if self.lib_fn(self._arg, self._res, self._iw_p, self._w_p, 0):
            raise RuntimeError(f"{self.fn.name()} failed")
        return [o.reshape(self.shape_out[k], order="F").copy() for k, o in enumerate(self._out)]


@dataclass
class CompiledDynamics:
    """The engine's functions for one model (see module docstring).

    Attributes:
        n: Number of joints.
        dyn, step, fold: CasADi functions (compiled externals or SX VM).
        fold_steps: Steps per ``fold`` call.
        backend: ``"c"`` (compiled, possibly loaded from the cache) or ``"vm"``.
        compile_time_s: Time spent generating and compiling in this process (0 when cached), s.
        library: Path of the shared library (None for the VM).
    """

    n: int
    dyn: RawFunction
    step: RawFunction
    fold: RawFunction | None  # VM fold for the Python driver (None in the C engine)
    fold_steps: int
    backend: str
    compile_time_s: float = 0.0
    build_time_s: float = 0.0
    library: str | None = None
    key: str = ""
    stats: dict = field(default_factory=dict)
    c_rollout: object | None = None  # ctypes znw_rollout of the library (None for the VM)
    c_rollout_batch: object | None = None  # ctypes znw_rollout_batch (N rollouts, one call; None for the VM)


def compiled_dynamics(model: pin.Model, *, compile: bool | None = None, fold_steps: int = FOLD_STEPS) -> CompiledDynamics:
    """Functions for ``model``, compiled to C and cached on disk (memoised per process).

    Args:
        model: Pinocchio model (1-DoF revolute/prismatic joints only).
        compile: True: require C (raise when no compiler); False: use the VM; None (default):
            C when a compiler is found, else the VM. ``ZNW_PIN_NO_COMPILE=1`` forces the VM.
        fold_steps: Steps per fold call.
    """
    if compile is None and os.environ.get("ZNW_PIN_NO_COMPILE"):
        compile = False
    hit = _ID_MEMO.get((id(model), compile, fold_steps))
    if hit is not None and hit[0] is model:
        return hit[1]
    out = _compiled_dynamics(model, compile, fold_steps)
    _ID_MEMO[(id(model), compile, fold_steps)] = (model, out)  # the model is kept alive: its id stays unique
    return out


_ID_MEMO: dict = {}


def _compiled_dynamics(model: pin.Model, compile: bool | None, fold_steps: int) -> CompiledDynamics:
    key = _model_key(model, fold_steps)
    memo_key = f"{key}|{compile}"
    with _LOCK:
        if memo_key in _MEMO:
            return _MEMO[memo_key]
        t0 = time.perf_counter()
        cc = _find_compiler() if compile is not False else None
        if compile is True and cc is None:
            raise RuntimeError("no C compiler found (set $CC)")
        out: CompiledDynamics | None = None
        if cc is not None:
            lib = cache_dir() / f"znw_{key}.so"
            names = ["znw_f", "znw_step"]
            compile_time = 0.0
            if not lib.exists():
                calls = masked_aba(model).n_instructions() > INLINE_MAX_INSTRUCTIONS
                funcs = _build_functions(model, fold_steps, calls=calls)[:2]  # the C driver needs no fold
                tc = time.perf_counter()
                try:
                    _compile(funcs, lib, cc)
                    compile_time = time.perf_counter() - tc
                except (OSError, subprocess.SubprocessError) as exc:
                    logger.warning("C compilation failed (%s); using the CasADi VM", exc)
                    lib = None
            if lib is not None:
                fs = [ca.external(nm, str(lib)) for nm in names]
                cdll = ctypes.CDLL(str(lib))
                raw = [RawFunction(fn, cdll) for fn in fs] + [None]
                out = CompiledDynamics(model.nv, *raw, fold_steps, "c", compile_time,
                                       time.perf_counter() - t0, str(lib), key)
                out.c_rollout = _c_rollout(cdll)
                out.c_rollout_batch = _c_rollout_batch(cdll)
        if out is None:
            fs = _build_functions(model, fold_steps)
            raw = [RawFunction(fn, None) for fn in fs]
            out = CompiledDynamics(model.nv, *raw, fold_steps, "vm", 0.0, time.perf_counter() - t0, None, key)
        logger.info("znw engine for nv=%d: %s (build %.3f s, compile %.3f s)", model.nv, out.backend, out.build_time_s, out.compile_time_s)
        _MEMO[memo_key] = out
        return out


def _c_rollout(cdll: ctypes.CDLL):
    fn = cdll.znw_rollout
    dp = ctypes.c_void_p
    fn.argtypes = [ctypes.c_int, dp, dp, dp, dp, dp, dp, dp, dp, ctypes.c_double, ctypes.c_double, ctypes.c_double, dp]
    fn.restype = ctypes.c_int
    return fn


def _c_rollout_batch(cdll: ctypes.CDLL):
    fn = getattr(cdll, "znw_rollout_batch", None)
    if fn is None:
        return None
    dp = ctypes.c_void_p
    fn.argtypes = [ctypes.c_int, ctypes.c_int, dp, dp, dp, dp, dp, dp, dp, dp, ctypes.c_double, ctypes.c_double,
                   ctypes.c_double, dp]
    fn.restype = ctypes.c_int
    return fn


def _build(funcs: list[ca.Function], lib: Path, cc: str, *, name: str, opt: str, timeout: float,
           extra: dict[str, str] | None = None) -> None:
    """Generate each of ``funcs`` as its own translation unit (``name`` with the function's index),
    compile them and the ``extra`` C sources to objects side by side (one compiler process per CPU,
    largest function first), link them into a temporary directory next to ``lib`` and replace ``lib``
    atomically (concurrent processes see a whole library or none). Raises on failure.

    A function's generated C is the same alone as beside the others (SX functions have no shared
    dependencies), so the library computes the same bits; on 2 CPUs the UR5's lifted step kernel
    (Jacobian 7.7 s, Hessian 11.4 s at ``-O1`` one after the other) then takes about the Hessian's time."""
    t0 = time.perf_counter()
    try:
        _build_in(funcs, lib, cc, name=name, opt=opt, timeout=timeout, extra=extra)
    finally:
        _COMPILE_S.seconds = compile_seconds() + (time.perf_counter() - t0)


def _build_in(funcs: list[ca.Function], lib: Path, cc: str, *, name: str, opt: str, timeout: float,
              extra: dict[str, str] | None) -> None:
    lib.parent.mkdir(parents=True, exist_ok=True)
    stem = Path(name).stem
    with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
        sources: list[Path] = []
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            for k, fn in enumerate(funcs):
                cg = ca.CodeGenerator(f"{stem}_{k}.c", {"with_header": False})
                cg.add(fn)
                cg.generate()
                sources.append(Path(tmp) / f"{stem}_{k}.c")
        finally:
            os.chdir(cwd)
        for fname, text in (extra or {}).items():
            (Path(tmp) / fname).write_text(text)
            sources.append(Path(tmp) / fname)
        sources.sort(key=lambda src: -src.stat().st_size)  # the largest first

        def cc_object(src: Path) -> Path:
            obj = src.with_suffix(".o")
            subprocess.run([cc, opt, "-fPIC", "-c", str(src), "-o", str(obj)], check=True, capture_output=True,
                           timeout=timeout)
            return obj

        with ThreadPoolExecutor(max_workers=max(1, min(len(sources), os.cpu_count() or 1))) as pool:
            objects = list(pool.map(cc_object, sources))
        so_tmp = Path(tmp) / "out.so"
        subprocess.run([cc, "-shared", *map(str, objects), "-o", str(so_tmp), "-lm"], check=True,
                       capture_output=True, timeout=timeout)
        os.replace(so_tmp, lib)


def _compile(funcs: list[ca.Function], lib: Path, cc: str) -> None:
    _build(funcs, lib, cc, name="znw_gen.c", opt="-O2", timeout=600, extra={"znw_driver.c": DRIVER_SOURCE})


def compile_library(funcs: list[ca.Function], lib: Path, *, opt: str = "-O1", timeout: float = 1800.0) -> bool:
    """Generate C for ``funcs`` (one translation unit each, compiled side by side) and link the shared library ``lib``.

    A public helper for other compiled-function caches (e.g. :mod:`ocp.compiled_nlp`): same
    compiler search (``$CC``, ``cc``, ``gcc``, ``clang``), temporary directory next to ``lib`` and
    atomic replace as the engine's own cache. Returns False (nothing written) when there is no
    compiler or the compilation fails.
    """
    cc = _find_compiler()
    if cc is None:
        return False
    lib = Path(lib)
    try:
        _build(funcs, lib, cc, name="gen.c", opt=opt, timeout=timeout)
    except (OSError, subprocess.SubprocessError) as exc:
        logger.warning("C compilation of %s failed: %s", lib.name, exc)
        return False
    return True
