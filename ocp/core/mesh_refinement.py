"""Mesh refinement of a direct solution: how far its mesh is from resolving it, and a finer mesh.

A direct solution (:func:`ocp.core.direct.solve_direct`) holds one constant control per interval,
integrated by one RK4 step. Its ``t_f`` is biased upwards by the mesh, and its motion between the
nodes is the discretization's, not the arm's:

* **Velocity-limit entries and exits inside an interval.** The constant torque of the interval where
  a joint reaches its limit ramps the speed over the whole interval. On a move that cruises at a
  limit for most of its duration the uniform mesh's intervals are long beside the accelerations (the
  2R arm at 0.01 rad/s: 1.27 s intervals, reaching the limit takes milliseconds), and each smeared
  start or stop costs about half an interval of cruise: 101.27 s on 80 intervals for a move whose
  velocity bound is 100 s.
* **Everything else at the resolution of the mesh**: bang-bang switches within an interval, the
  interior arcs of joints with time to spare (which change ``t_f`` only through the coupling), and
  stiff joints that reach their limit within one RK4 step and pass it between the nodes, where it is
  not imposed.

:func:`refine_mesh` bisects every interval and puts a node at every entry and exit estimated inside
an interval (:func:`junction_nodes`). :func:`mesh_errors` re-integrates every interval from its
own start node with sub-steps: the local defects and the peak speed between the nodes. The caller
solves again on the finer mesh, warm-started (:func:`ocp.velocity_emtc.solve_velocity_limited`
repeats this while ``t_f`` still moves or the speed passes a limit between nodes).

Units: s; ``q`` in rad or m, ``v`` in rad/s or m/s, ``tau`` in N·m or N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .direct import DirectSolution
from .problem import FloatArray, TimeOptimalProblem
from .rk4 import make_rk4_step

__all__ = ["MeshErrors", "junction_nodes", "mesh_errors", "refine_mesh"]


@dataclass
class MeshErrors:
    """Per-interval mesh errors of a direct solution (:func:`mesh_errors`).

    Attributes:
        defect_q: ``|q_{k+1} - Q_k|`` per interval and coordinate, shape ``(N, n)``, where ``Q_k`` is
            interval ``k`` re-integrated from node ``k`` with the sub-steps.
        defect_v: The same for the velocities, shape ``(N, n)``.
        excess: ``max |v|/v_max - 1`` over the sub-step nodes of each interval (``-1`` where no joint
            has a limit), shape ``(N,)``.
        v_scale: Per coordinate, the velocity scale of ``defect_v`` (the limit, or the largest node
            speed where there is none).
        substeps: RK4 sub-steps per interval of the re-integration.
    """

    defect_q: FloatArray
    defect_v: FloatArray
    excess: FloatArray
    v_scale: FloatArray
    substeps: int

    @property
    def relative_defect(self) -> FloatArray:
        """``max_i defect_v[k, i] / v_scale_i`` per interval, shape ``(N,)``."""
        return np.max(self.defect_v / self.v_scale, axis=1)


def mesh_errors(problem: TimeOptimalProblem, sol: DirectSolution, substeps: int = 8) -> MeshErrors:
    """The local defects and sub-step speeds of every interval of ``sol`` (see the module docstring)."""
    n, N = problem.n, sol.nodes
    step = make_rk4_step(problem).map(N)
    h = np.diff(np.asarray(sol.t, float)).reshape(1, -1) / substeps
    X = np.vstack([np.asarray(sol.q, float).T, np.asarray(sol.v, float).T])
    U = np.asarray(sol.tau, float).T
    vmax = problem.v_bound
    limited = np.isfinite(vmax)
    x = X[:, :-1]
    excess = np.full(N, -1.0)
    for _ in range(int(substeps)):
        x = np.asarray(step(x, U, U, h), dtype=float)
        if limited.any():
            excess = np.maximum(excess, np.max(np.abs(x[n:][limited]) / vmax[limited, None], axis=0) - 1.0)
    d = np.abs(X[:, 1:] - x).T
    v_peak = np.max(np.abs(np.asarray(sol.v, float)), axis=0)
    v_scale = np.where(limited, vmax, np.where(v_peak > 0, v_peak, 1.0))
    return MeshErrors(d[:, :n], d[:, n:], excess, v_scale, int(substeps))


def junction_nodes(sol: DirectSolution, v_max: FloatArray, u_max: FloatArray, min_gain: float = 1e-4,
                   v_tol: float = 1e-4) -> list[tuple[int, float, float]]:
    """``(interval, fraction of it, time gained)`` of every velocity-limit entry and exit estimated
    inside an interval where a node there would gain at least ``min_gain t_f``.

    Per joint, an **entry** interval ends at the limit and does not start there (an **exit** interval
    the reverse; ``v_tol``: relative tolerance of "at the limit"). It is read as two pieces of
    constant torque with the interval's impulse, ``p`` for the first fraction ``theta`` and ``s`` for
    the rest, ``theta = (tau_k - s) / (p - s)``: for an entry ``p`` is the bound in the direction of
    the speed change and ``s`` the next interval's torque (the boundary arc's); for an exit ``p`` is
    the previous interval's torque and ``s`` the bound. The constant torque ramps the speed over the
    whole interval instead of reaching the limit at the junction, so the joint covers
    ``|dv| h (1 - theta) / 2`` less at the limit (entry; ``theta`` instead of ``1 - theta`` for an
    exit), the time gained by a node at the junction: ``|dv| h (1 - theta) / (2 v_max)``. (On a move
    that cruises at 0.01 rad/s for 100 s the bang lasts milliseconds of a 1.27 s interval: half an
    interval gained at each end; where the interval is at full torque up to the limit, nothing. With
    ``min_gain`` 1e-5 a random UR5-3 move got a node 33 microseconds before the end of its first
    interval, where the elbow reaches its limit at full torque, and the warm-started solve on that
    mesh failed in IPOPT's restoration phase.)
    """
    tau = np.asarray(sol.tau, float)
    v = np.asarray(sol.v, float)
    h = np.diff(np.asarray(sol.t, float))
    N, n = tau.shape
    out: list[tuple[int, float, float]] = []
    for i in range(n):
        if not np.isfinite(v_max[i]):
            continue
        u, vm = float(u_max[i]), float(v_max[i])
        at = np.abs(v[:, i]) >= (1.0 - v_tol) * vm
        for k in range(N):
            dv = float(v[k + 1, i] - v[k, i])
            if dv == 0.0 or at[k] == at[k + 1]:
                continue
            entry = bool(at[k + 1])
            if entry and k + 1 < N:
                p, q = u * np.sign(dv), tau[k + 1, i]
            elif not entry and k > 0:
                p, q = tau[k - 1, i], u * np.sign(dv)
            else:
                continue
            c = tau[k, i]
            if p == q or not (min(p, q) < c < max(p, q)):
                continue
            theta = float((c - q) / (p - q))
            gain = abs(dv) * h[k] * ((1.0 - theta) if entry else theta) / (2.0 * vm)
            if gain >= min_gain * float(sol.tf):
                out.append((k, theta, gain))
    return out


def refine_mesh(problem: TimeOptimalProblem, sol: DirectSolution, *,
                min_gain: float = 1e-4) -> tuple[FloatArray, int]:
    """A finer mesh for ``sol``: every interval bisected, and a node at every velocity-limit entry and
    exit estimated inside an interval (:func:`junction_nodes`, ``min_gain``). Returns the interval
    fractions of ``t_f`` and the number of junction nodes.

    (Bisecting only the intervals with large local defects, speeds above the limit between nodes or
    torque jumps, with nodes at estimated bang-bang switches too, was measured and not kept: on a
    random UR5-3 move 165 such intervals gave t_f 1.118718 s where 160 uniform ones give 1.117070 s and
    320 give 1.116374 s; the slack joint's interior arcs, which change t_f only through the coupling,
    want the resolution everywhere, and the mesh next to an inserted switch node grew more of them at
    every round.)
    """
    frac, grid = sol.fractions, sol.grid
    junctions = junction_nodes(sol, problem.v_bound, problem.u_max, min_gain)
    cuts: dict[int, list[float]] = {}
    for k, theta, _g in junctions:
        if 1e-3 < theta < 1.0 - 1e-3 and all(abs(theta - c) > 1e-3 for c in cuts.get(k, [])):
            cuts.setdefault(k, []).append(theta)
    for k in range(frac.size):  # bisected, unless a junction node already splits it near its middle
        if not any(0.4 <= c <= 0.6 for c in cuts.get(k, [])):
            cuts.setdefault(k, []).append(0.5)
    extra = [grid[k] + c * frac[k] for k, cs in cuts.items() for c in cs]
    nodes = np.unique(np.concatenate([grid, extra]))
    out = np.diff(nodes)
    return out / float(np.sum(out)), len(junctions)
