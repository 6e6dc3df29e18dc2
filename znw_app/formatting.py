"""Readable summaries of the solvers' results, as the ``znw`` commands print them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ocp.emtc import VELOCITY_EXCESS_TOL, EmtcResult
from ocp.near_min_time import MultiResult
from znw_pin import ZnwResult

__all__ = ["format_znw", "format_emtc", "format_multi"]


def _t(x: float, digits: int = 6) -> str:
    return "—" if not np.isfinite(x) else f"{x:.{digits}f}"


def _compiled_note(seconds: float) -> str:
    """`` (x s of it compiling ...)`` when a solve paid a one-time compile (s), else ''."""
    if not seconds > 0.0:
        return ""
    return f" ({seconds:.2f} s of it compiling this arm's kernels, once: cached on disk)"


def format_znw(r: ZnwResult, units: Sequence[str]) -> str:
    """Multi-line summary of a :class:`znw_pin.ZnwResult` (times s, positions rad or m)."""
    lines = [f"ZNW ({r.method}) on {r.arm}: {r.status}" + (f" — {r.message}" if r.message else "")]
    lines.append(f"  t_f = {r.tf:.6f} s   peak |tau|/limit = {r.peak_torque_ratio:.4f}   solve {r.solve_time_s:.3f} s "
                 f"({r.n_rollouts} rollouts)" + _compiled_note(float((r.details or {}).get("compile_time_s") or 0.0)))
    vlim = [v for v in (r.velocity_limit or []) if v is not None]
    lines.append("  limits: torque bounds, " + ("velocity limits (" + ", ".join(f"{v:g}" for v in vlim) + ")"
                 if vlim else "no velocity limits") + ", position limits")
    rs = (r.details or {}).get("root_search")
    if rs is not None and "n_roots" in (r.details or {}):
        how = rs.get("uniqueness", "not searched")
        lines.append(f"  switching-position sets found: {r.details['n_roots']} (other sets: "
                     + ("searched by a grid scan of the switch box" if how == "grid scan" else
                        "a sampled census (Halton multi-start)" if how == "sampled census" else
                        "not searched; --all-roots looks for them") + ")")
    # the joint column as wide as its longest label; every later column starts with a space, so a value
    # wider than its column (a t_f of 1e5 s) still stands apart
    labels = [f"{name} [{units[i]}]" for i, name in enumerate(r.joint_names)]
    w = max([21, *map(len, labels)])
    lines.append(f"  {'joint':<{w}} {'q0':>9} {'qf':>9} {'q_sw':>11} {'t_sw [s]':>10} {'t_arr [s]':>10}  arrival   cruise [s]")
    for i, label in enumerate(labels):
        cr = r.cruise[i] if r.cruise and i < len(r.cruise) else None
        cruise = f"{cr[0]:.4f}-{cr[1]:.4f}" if cr else "-"
        lines.append(f"  {label:<{w}} {r.q0[i]:>9.4f} {r.qf[i]:>9.4f} {_t(r.switch_position[i]):>11}"
                     f" {_t(r.switch_time[i]):>10} {_t(r.arrival_time[i]):>10}  {r.arrival_kind[i] or '-':<9} {cruise}")
    te = r.terminal_error
    if te is not None:
        what = "re-simulation" if r.found else f"re-simulation of the returned switching positions ({r.status}: no solution)"
        lines.append(f"  {what} ({te.integrator}): |q - qf| = {te.position:.2e}, |qdot| = {te.velocity:.2e} "
                     f"at t_f = {_t(te.tf)} s")
    return "\n".join(lines)


def format_emtc(r: EmtcResult) -> str:
    """Multi-line summary of an :class:`ocp.emtc.EmtcResult`."""
    lines = [f"EMTC on {r.arm}: {r.status}" + (f" — {r.message}" if r.message else "")]
    lines.append(f"  t_f = {_t(r.tf)} s   (ZNW warm start {_t(r.znw_tf)} s)   peak |tau|/limit = {r.peak_torque_ratio:.4f}"
                 f"   solve {r.solve_time_s:.2f} s" + _compiled_note(r.compile_time_s))
    lines.append("  limits: torque bounds, " + ("velocity limits" if r.velocity_limits else "no velocity limits "
                 "(--no-velocity-limits)") + ", joint position limits")
    if r.peak_velocity_ratio > 1.0 + 1e-9:
        how = ("not imposed" if not r.velocity_limits else
               f"imposed; the independently re-simulated motion exceeds it by less than the {VELOCITY_EXCESS_TOL:g} "
               "the verification accepts" if r.peak_velocity_ratio <= 1.0 + VELOCITY_EXCESS_TOL else
               "imposed, but the independently re-simulated motion exceeds it")
        lines.append(f"  note: peak |qdot| is {r.peak_velocity_ratio:.4g}x the velocity limit ({how})")
    for i, name in enumerate(r.joint_names):
        pat = r.patterns[i] if i < len(r.patterns) else "?"
        sw = ", ".join(f"{t:.6f}" for t in (r.switch_times[i] if i < len(r.switch_times) else []))
        lines.append(f"  {name:<20} pattern {pat:<6} switches [s]: {sw or '—'}")
    if r.terminal_error is not None:
        te = r.terminal_error
        lines.append(f"  re-simulation ({te.integrator}): |q - qf| = {te.position:.2e}, |qdot| = {te.velocity:.2e}")
    if r.local_optima:
        lines.append("  local optima (direct t_f): " + ", ".join(f"{o.tf:.6f} {'/'.join(o.patterns)}" for o in r.local_optima))
    lines.append("  Pontryagin check: " + (r.pmp.message if r.pmp is not None else "not performed"))
    return "\n".join(lines)


def format_multi(r: MultiResult) -> str:
    """Multi-line summary of an :class:`ocp.near_min_time.MultiResult` (times s, positions rad or m)."""
    lines = [f"near-minimum-time (multi) on {r.arm}: {r.status}" + (f" — {r.message}" if r.message else "")]
    lines.append(f"  t_f = {_t(r.tf)} s   (ZNW seed {r.znw_status}, t_f {_t(r.znw_tf)} s)   peak |tau|/limit = "
                 f"{r.peak_torque_ratio:.4f}   solve {r.solve_time_s:.3f} s ({r.n_rollouts} rollouts)"
                 + _compiled_note(r.compile_time_s))
    for i, name in enumerate(r.joint_names):
        sw = ", ".join(f"{t:.6f}" for t in r.switch_times[i])
        pos = ", ".join(_t(x, 4) for x in r.switch_positions[i])
        lines.append(f"  {name + ' [' + r.units[i] + ']':<22} pattern {r.patterns[i] or '-':<6} switches [s]: {sw or '—'}"
                     + (f"   at [{r.units[i]}]: {pos}" if pos else ""))
    te = r.terminal_error
    if te is not None:
        lines.append(f"  re-simulation ({te.integrator}): |q - qf| = {te.position:.2e}, |qdot| = {te.velocity:.2e} "
                     f"at t_f = {te.tf:.6f} s")
    if any(set(p) & set("chsxva") for p in r.patterns):
        rest = " or rest (locked at rest, at a position limit)" if any("r" in e for e in (r.events or [])) else ""
        if any("v" in p for p in r.patterns):
            rest += ", v level arc (a constant torque inside the bound)"
        if any("a" in p for p in r.patterns):
            rest += ", a acceleration arc (locked to a prescribed constant acceleration)"
        mixed = ""
        if any(r.partners or []):
            pairs = "; ".join(f"{r.joint_names[i]} with {r.joint_names[int(b)]} at {'+' if s > 0 else '-'}tau_max"
                              for i, pj in enumerate(r.partners) for b, s in pj)
            mixed = (", x mixed arc (the torque that holds a cruising partner on its limit with the partner's "
                     f"torque at its bound: {pairs})")
        lines.append(f"  arcs: + / - torque at its bound, c cruise at the velocity limit, s coast (locked at the "
                     f"speed it has reached, below the limit){rest}, h hold at the target{mixed} (locked and mixed joints: "
                     f"torque from the dynamics, checked against the bound; peak |q̇|/limit = {r.peak_velocity_ratio:.6f})")
    if r.pmp is not None:
        lines.append(f"  Pontryagin check: {r.pmp.get('message')}")
    return "\n".join(lines)
