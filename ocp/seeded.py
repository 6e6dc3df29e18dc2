"""The extremal nearest to a printed switching structure (e.g. the thesis' EMTC switch times).

A published minimum-time solution usually gives, per joint, only its switching instants and the
final time. :func:`seeded_extremal` turns them into bang-bang structures (every admissible choice
of first sign per joint; the signs then alternate), simulates each as an initial guess, refines its
switching times (structure fixed: only the arc durations move) and keeps the converged candidate whose switching times lie closest to the printed ones.
The result is re-simulated and checked against the minimum principle, so the report can say
whether the printed solution is the global optimum, another local extremal, or a value the model
cannot reach.

The refinement is :func:`ocp.bang_refine.refine_bang_bang` (exact end-state sensitivities, Newton
on the arc durations: measured on the 12 thesis cases, the same extremals as the multiple-shooting
refinement to 3e-10 s in 0.3 of its time); where it does not converge within the state bounds, the
multiple-shooting refinement :func:`ocp.transcription.refine` (seeded with the simulated guess).

It also re-simulates the printed control itself (printed switch instants, printed t_f) and reports
how far from rest at the target it ends: :attr:`SeededExtremal.printed_terminal_error`.

Units: rad or m, s, N·m or N.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from znw_pin import Arm
from znw_pin.result import StrEnum, TerminalError, joint_record, result_envelope

from .bang_refine import refine_bang_bang
from .emtc import build_problem, resimulate
from .verification import VERIFY_POSITION_TOL, VERIFY_VELOCITY_TOL
from .exceptions import OcpError
from .core.resimulation import dop853_flow, integrate_phases
from .phase_simulation import aba_acceleration, simulate_phases
from .pontryagin import PontryaginCheck, check_pontryagin
from .transcription import Arc, DirectSolution, RefinedSolution, pattern, refine

__all__ = ["SeededExtremal", "SeededStatus", "seeded_extremal", "bang_bang_structure", "simulate_bang_bang"]

logger = logging.getLogger("ocp")


@dataclass
class SeededExtremal:
    """Outcome of :func:`seeded_extremal`.

    Attributes:
        found: True if a candidate structure refined to a converged, re-simulated solution.
        status: ``"solved"``, ``"not_converged"`` (no candidate converged) or ``"rejected"``
            (converged but fails re-simulation).
        message: What happened, in one sentence.
        tf: Final time of the extremal, s (nan if not found).
        patterns: Per joint, its arc pattern (e.g. ``"+-+"``).
        switch_times: Per joint, its switching instants, s.
        printed_tf: The seed's final time, s.
        printed_switch_times: The seed's switching instants, s.
        max_switch_shift: max |refined − printed| over all switching instants, s (nan if the
            structure changed, i.e. an arc collapsed).
        printed_terminal_error: End-state error of the printed control (printed switches and t_f)
            re-simulated, max |q − qf| (rad or m) and max |q̇| (rad/s or m/s), for the sign choice
            that ends closest to the target.
        printed_patterns: That sign choice.
        terminal_error: Re-simulation of the extremal (None if not found).
        pmp: Minimum-principle check of the extremal (None if not found).
        candidates: Every tried sign choice: ``{"patterns", "status", "tf", "max_switch_shift"}``.
        solve_time_s: Wall time, s.
        refined: The refined solution (not serialized).
    """

    found: bool
    status: str
    message: str
    tf: float
    patterns: list[str]
    switch_times: list[list[float]]
    printed_tf: float
    printed_switch_times: list[list[float]]
    max_switch_shift: float
    printed_terminal_error: dict[str, float]
    printed_patterns: list[str]
    terminal_error: TerminalError | None
    pmp: PontryaginCheck | None
    candidates: list[dict[str, Any]]
    solve_time_s: float
    refined: RefinedSolution | None = field(default=None, repr=False)
    arm: str = ""
    joint_names: tuple[str, ...] = ()
    q0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qf: np.ndarray = field(default_factory=lambda: np.zeros(0))
    effort_limit: np.ndarray = field(default_factory=lambda: np.zeros(0))
    units: tuple[str, ...] = ()
    peak_torque_ratio: float = float("nan")
    method: str = "seeded"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict in the common result shape (:func:`znw_pin.result.result_envelope`); the
        seed's printed data, the Pontryagin check and the tried sign choices are nested under
        ``"seeded"``, the printed switching instants also per joint (``printed_switch_times``)."""
        joints = []
        for i, name in enumerate(self.joint_names):
            joints.append(joint_record(
                name, self.units[i] if self.units else None, self.q0[i], self.qf[i], self.effort_limit[i],
                switch_times=self.switch_times[i] if i < len(self.switch_times) else [],
                switch_positions=None,
                pattern=self.patterns[i] if i < len(self.patterns) else None,
                printed_switch_times=self.printed_switch_times[i] if i < len(self.printed_switch_times) else [],
                printed_pattern=self.printed_patterns[i] if i < len(self.printed_patterns) else None,
            ))
        return result_envelope(
            method=self.method, arm=self.arm, status=self.status, found=self.found, message=self.message,
            tf=self.tf, solve_time_s=self.solve_time_s, terminal_error=self.terminal_error,
            peak_torque_ratio=self.peak_torque_ratio, joints=joints,
            specific={"seeded": {
                "printed_tf": self.printed_tf,
                "max_switch_shift": self.max_switch_shift,
                "printed_terminal_error": dict(self.printed_terminal_error),
                "pmp_ok": self.pmp.passed if self.pmp is not None else None,
                "pmp": self.pmp.to_dict() if self.pmp is not None else None,
                "candidates": list(self.candidates),
            }},
        )


class SeededStatus(StrEnum):
    """Status of :func:`seeded_extremal`.

    * ``solved``: a sign choice of the printed structure refined to an extremal that re-simulates
      to rest at the target (``found``).
    * ``rejected``: it refined, but the independent re-simulation misses the target.
    * ``not_converged``: no sign choice refined to a solution.
    """

    SOLVED = "solved"
    REJECTED = "rejected"
    NOT_CONVERGED = "not_converged"


def bang_bang_structure(switch_times: Sequence[Sequence[float]], first_signs: Sequence[str], tf: float) -> list[list[Arc]]:
    """Per joint, alternating ``'+'``/``'-'`` arcs starting with ``first_signs[j]``, cut at its switches, s."""
    out: list[list[Arc]] = []
    for sw, first in zip(switch_times, first_signs):
        edges = [0.0, *[float(t) for t in sw], float(tf)]
        kind = first
        arcs = []
        for a, b in zip(edges[:-1], edges[1:]):
            arcs.append(Arc(kind, a, b))
            kind = "-" if kind == "+" else "+"
        out.append(arcs)
    return out


def _control(structure: list[list[Arc]], u_max: np.ndarray, t: float) -> np.ndarray:
    out = np.empty(len(structure))
    for j, arcs in enumerate(structure):
        kind = arcs[-1].kind
        for arc in arcs:
            if t < arc.t_end:
                kind = arc.kind
                break
        out[j] = u_max[j] if kind == "+" else -u_max[j]
    return out


def simulate_bang_bang(
    arm: Arm, q0: np.ndarray, structure: list[list[Arc]], tf: float, nodes: int = 200
) -> DirectSolution:
    """Simulate a bang-bang structure on ``pinocchio.aba`` (DOP853, each arc separately).

    Returns the motion on a uniform mesh of ``nodes`` intervals as a :class:`DirectSolution`
    (controls sampled at the interval midpoints), the form :func:`ocp.core.refine.refine`
    takes as its initial guess. Raises :class:`OcpError` if an arc fails to integrate.
    """
    n = arm.model.nv
    u_max = np.asarray(arm.effort_limit, dtype=float)
    cuts = sorted({0.0, float(tf), *[a.t_end for arcs in structure for a in arcs[:-1] if 0.0 < a.t_end < tf]})
    taus = [_control(structure, u_max, 0.5 * (a + b)) for a, b in zip(cuts[:-1], cuts[1:])]
    x0 = np.concatenate([np.asarray(q0, float), np.zeros(n)])
    try:
        motion = integrate_phases(dop853_flow(aba_acceleration(arm.model), lambda p, t: taus[p]), x0, cuts)
    except OcpError as exc:
        raise OcpError(f"simulation of the seed failed: {exc}") from exc
    grid = np.linspace(0.0, float(tf), int(nodes) + 1)
    states = np.empty((grid.size, 2 * n))
    states[0] = x0
    for p, dense in motion.dense.items():
        inside = (grid > cuts[p]) & (grid <= cuts[p + 1])
        if np.any(inside):
            states[inside] = dense(grid[inside]).T
    mid = 0.5 * (grid[:-1] + grid[1:])
    tau = np.array([_control(structure, u_max, t) for t in mid])
    return DirectSolution(found=True, status="seed", tf=float(tf), t=grid, q=states[:, :n], v=states[:, n:],
                          tau=tau, multipliers=np.zeros((int(nodes), 2 * n)), iterations=0, solve_time_s=0.0,
                          nodes=int(nodes))


def _refine(arm: Arm, problem, structure: list[list[Arc]], guess: DirectSolution) -> RefinedSolution:
    """Switching-time refinement of a bang-bang ``structure``: exact sensitivities first, the
    multiple-shooting refinement when that fails or leaves the state bounds."""
    try:
        ref = refine_bang_bang(arm.model, problem, structure)
    except (ValueError, np.linalg.LinAlgError, OcpError) as exc:
        logger.debug("seeded: sensitivity refinement failed (%s); multiple shooting", exc)
    else:
        if ref.found and math.isfinite(ref.terminal_defect) and ref.terminal_defect <= 1e-6 and ref.path_violation <= 1e-6:
            return ref
    return refine(problem, structure, guess)


def seeded_extremal(
    arm: Arm,
    q0: Sequence[float],
    qf: Sequence[float] | None,
    switch_times: Sequence[Sequence[float]],
    tf: float,
    *,
    first_signs: Sequence[str] | None = None,
    nodes: int = 200,
) -> SeededExtremal:
    """Refine the bang-bang extremal seeded with printed switching instants and final time.

    Args:
        arm: The arm.
        q0, qf: Start and target configurations (rest), rad or m; qf default zeros.
        switch_times: Per joint, the printed switching instants, s (may be empty for a joint).
        tf: The printed final time, s.
        first_signs: Per joint, ``"+"`` or ``"-"`` for the first arc; default: try every choice.
        nodes: Mesh of the simulated initial guess.

    Returns:
        A :class:`SeededExtremal`.
    """
    t_start = time.perf_counter()
    problem = build_problem(arm, q0, qf)
    n = problem.n
    sw = [sorted(float(t) for t in s) for s in switch_times]
    if len(sw) != n:
        raise OcpError(f"switch_times: expected one list per joint ({n}), got {len(sw)}")
    if not (math.isfinite(tf) and tf > 0):
        raise OcpError(f"tf: must be a positive final time in s, got {tf}")
    for j, s in enumerate(sw):
        if any(not (0.0 < t < tf) for t in s):
            raise OcpError(f"switch_times[{j}]: every switching instant must lie in (0, tf = {tf}) s, got {s}")
    if first_signs is not None:
        if len(first_signs) != n or any(c not in "+-" for c in first_signs):
            raise OcpError(f"first_signs: expected {n} of '+'/'-', got {first_signs!r}")
        choices = [tuple(first_signs)]
    else:
        choices = list(itertools.product("+-", repeat=n))

    best: tuple[float, float, RefinedSolution, list[list[Arc]]] | None = None
    candidates: list[dict[str, Any]] = []
    seeds: list[tuple[float, list[list[Arc]], DirectSolution, dict[str, float]]] = []
    for signs in choices:
        structure = bang_bang_structure(sw, signs, tf)
        try:
            guess = simulate_bang_bang(arm, problem.q0, structure, tf, nodes)
        except OcpError as exc:
            candidates.append({"patterns": [pattern(a) for a in structure], "status": f"seed simulation failed: {exc}",
                               "tf": float("nan"), "max_switch_shift": float("nan")})
            continue
        miss = {"position": float(np.max(np.abs(guess.q[-1] - problem.qf))), "velocity": float(np.max(np.abs(guess.v[-1])))}
        scale = np.concatenate([np.maximum(np.abs(problem.q0 - problem.qf), 1e-3), np.full(n, np.inf)])
        end = np.concatenate([guess.q[-1] - problem.qf, guess.v[-1] * tf])  # velocity miss as a distance
        seeds.append((float(np.max(np.abs(end[:n]) / scale[:n]) + np.max(np.abs(end[n:]) / scale[:n])), structure, guess, miss))
    seeds.sort(key=lambda s: s[0])
    printed_err = seeds[0][3] if seeds else {"position": float("nan"), "velocity": float("nan")}
    printed_pats = [pattern(a) for a in seeds[0][1]] if seeds else []
    # refine the sign choices in order of how close the printed control ends to the target; stop at
    # the first converged one whose switching instants moved by less than 5 % of t_f
    for _, structure, guess, _miss in seeds:
        pats = [pattern(a) for a in structure]
        ref = _refine(arm, problem, structure, guess)
        shift = float("nan")
        if ref.found and [len(s) for s in ref.switching_times] == [len(s) for s in sw]:
            shift = max((abs(a - b) for ra, pa in zip(ref.switching_times, sw) for a, b in zip(ra, pa)), default=0.0)
        candidates.append({"patterns": pats, "status": ref.status if ref.found else f"not converged ({ref.status})",
                           "tf": float(ref.tf) if ref.found else float("nan"), "max_switch_shift": shift,
                           "refined_patterns": list(ref.patterns)})
        if not ref.found or not math.isfinite(ref.terminal_defect) or ref.terminal_defect > 1e-6:
            continue
        key = shift if math.isfinite(shift) else math.inf
        if best is None or (key, ref.tf) < (best[0], best[1]):
            best = (key, float(ref.tf), ref, structure)
        if key < 0.05 * tf:
            break

    elapsed = time.perf_counter() - t_start
    common = dict(arm=arm.name, joint_names=tuple(arm.joint_names), q0=problem.q0, qf=problem.qf,
                  effort_limit=np.asarray(arm.effort_limit, dtype=float).copy(), units=tuple(arm.units()))
    if best is None:
        return SeededExtremal(False, SeededStatus.NOT_CONVERGED, "no sign choice of the printed switching structure "
                              "refined to a solution", float("nan"), [], [], float(tf), sw, float("nan"), printed_err,
                              printed_pats, None, None, candidates, elapsed, **common)
    shift, tf_ref, ref, _ = best
    motion = simulate_phases(arm.model, ref, problem.q0)
    te = resimulate(arm, ref, problem.q0, problem.qf, motion)
    pmp = check_pontryagin(arm.model, ref, problem.q0, problem.u_max, q_lower=arm.q_lower, q_upper=arm.q_upper,
                           motion=motion)
    ok = te.position <= VERIFY_POSITION_TOL and te.velocity <= VERIFY_VELOCITY_TOL
    status = SeededStatus.SOLVED if ok else SeededStatus.REJECTED
    msg = (f"extremal {'/'.join(ref.patterns)} with t_f = {tf_ref:.6f} s, switches within "
           f"{shift:.2g} s of the printed ones" if math.isfinite(shift) else
           f"extremal {'/'.join(ref.patterns)} with t_f = {tf_ref:.6f} s (an arc of the printed structure collapsed)")
    if not ok:
        msg += f"; re-simulation misses the target by {max(te.position, te.velocity):.2g}"
    elapsed = time.perf_counter() - t_start
    logger.info("seeded extremal: %s (%.2f s)", msg, elapsed)
    return SeededExtremal(ok, status, msg, tf_ref, list(ref.patterns), [list(map(float, s)) for s in ref.switching_times],
                          float(tf), sw, shift, printed_err, printed_pats, te, pmp, candidates, elapsed, refined=ref,
                          peak_torque_ratio=float(np.max(np.abs(ref.tau) / arm.effort_limit)), **common)
