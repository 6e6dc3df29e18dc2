"""IPOPT options and one guarded NLP solve shared by the direct and the refinement stages."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .problem import FloatArray

__all__ = ["NlpOutcome", "WARM_START_OPTIONS", "solve_nlp", "solver_options"]

#: IPOPT return statuses that count as a converged solve.
SUCCESS_STATUSES = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})

#: Interior-point "warm start" from a near-optimal primal point: a small barrier parameter and
#: small bound pushes, so that a near-optimal bang-bang guess (controls on their bounds, active
#: state constraints) is not pushed into the interior of its boxes and towards another optimum.
#: Used by the warm direct solves of :func:`ocp.core.multistart.mesh_study` and by the first
#: attempt of :func:`ocp.core.refine.refine`.  (These were the refinement's settings; the direct
#: solves had ``mu_init = 1e-4`` and pushes of 1e-6.  That set in the refinement moves the
#: switching times of a singular arc by 1e-11 relative; this one in the direct solves moves a
#: mesh-study t_f by 2e-16.)
WARM_START_OPTIONS: dict[str, Any] = {
    "ipopt.mu_init": 1e-6,
    "ipopt.bound_push": 1e-8,
    "ipopt.bound_frac": 1e-8,
    "ipopt.slack_bound_push": 1e-8,
    "ipopt.slack_bound_frac": 1e-8,
}

_BASE_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "show_eval_warnings": False,
}

#: Plugin options that are passed through without an ``"ipopt."`` prefix.
_PLUGIN_KEYS = ("print_time", "error_on_fail", "expand", "record_time")


def solver_options(defaults: dict[str, Any], user: dict[str, Any] | None) -> dict[str, Any]:
    """Silent IPOPT options: ``defaults`` overridden by ``user``.

    Keys of ``user`` without an ``"ipopt."`` prefix (other than CasADi plugin
    options such as ``"print_time"``) are taken as IPOPT options:
    ``{"max_iter": 500}`` -> ``{"ipopt.max_iter": 500}``.
    """
    opts: dict[str, Any] = dict(_BASE_OPTIONS)
    opts.update(defaults)
    opts["error_on_fail"] = False
    for key, value in (user or {}).items():
        opts[key if key in _PLUGIN_KEYS or key.startswith("ipopt.") else "ipopt." + key] = value
    return opts


@dataclass
class NlpOutcome:
    """One IPOPT solve.

    Attributes:
        found: Converged (:data:`SUCCESS_STATUSES`) to a finite point.
        status: IPOPT return status, or ``"exception: ..."`` if CasADi raised.
        iterations: IPOPT iteration count (-1 on exception).
        x: Primal solution (the initial point on exception).
        lam_g: Constraint multipliers (``None`` on exception).
        solve_time_s: Wall time of the solver call [s] (excluding its construction).
    """

    found: bool
    status: str
    iterations: int
    x: FloatArray
    lam_g: FloatArray | None
    solve_time_s: float = 0.0


def _overdetermined(nlp: dict[str, Any], x0: FloatArray, bounds: dict[str, Any]) -> str:
    """``"overconstrained: ..."`` when the NLP has more equality constraints (``lbg == ubg``) than
    free variables (``lbx < ubx``), else ``""``."""
    g = nlp.get("g")
    ng = int(g.numel()) if g is not None else 0
    nx = int(np.size(x0))
    if ng == 0:
        return ""
    lbg = np.broadcast_to(np.asarray(bounds.get("lbg", -np.inf), float), (ng,))
    ubg = np.broadcast_to(np.asarray(bounds.get("ubg", np.inf), float), (ng,))
    lbx = np.broadcast_to(np.asarray(bounds.get("lbx", -np.inf), float), (nx,))
    ubx = np.broadcast_to(np.asarray(bounds.get("ubx", np.inf), float), (nx,))
    n_eq = int(np.sum(lbg == ubg))
    n_free = int(np.sum(lbx < ubx))
    if n_eq > n_free:
        return f"overconstrained: {n_eq} equality constraints, {n_free} free variables (not solved)"
    return ""


def solve_nlp(name: str, nlp: dict[str, ca.MX], opts: dict[str, Any], x0: FloatArray,
              **bounds: Any) -> NlpOutcome:
    """Build and run an IPOPT solver on ``nlp`` from ``x0``; never raises.

    ``bounds`` are the ``lbx``/``ubx``/``lbg``/``ubg`` arguments of the CasADi solver. An NLP with
    more equality constraints than free variables is not run (status ``"overconstrained: ..."``).
    """
    t_start = time.perf_counter()
    over = _overdetermined(nlp, x0, bounds)
    if over:
        # more equations than free variables: no constraint qualification anywhere (IPOPT would crawl
        # and CasADi warn on the console); reported, not run
        return NlpOutcome(False, over, 0, np.array(x0, dtype=float), None, 0.0)
    try:
        solver = ca.nlpsol(name, "ipopt", nlp, opts)
        t_start = time.perf_counter()
        res = solver(x0=x0, **bounds)
        stats = solver.stats()
    except Exception as exc:  # noqa: BLE001 - report, never raise
        return NlpOutcome(False, f"exception: {exc}", -1, np.array(x0, dtype=float), None,
                          time.perf_counter() - t_start)
    elapsed = time.perf_counter() - t_start
    status = str(stats.get("return_status", "unknown"))
    x = np.asarray(res["x"], dtype=float).reshape(-1)
    found = (bool(stats.get("success", False)) or status in SUCCESS_STATUSES) and bool(np.all(np.isfinite(x)))
    return NlpOutcome(found, status, int(stats.get("iter_count", -1)), x,
                      np.asarray(res["lam_g"], dtype=float).reshape(-1), elapsed)
