"""The minimum principle on motions with velocity-limit boundary arcs (first-order state constraints).

:func:`ocp.pontryagin.check_pontryagin` hands a refined solution here when some phase holds a joint at
its velocity limit (phase kinds ``'c'``/``'k'`` of :mod:`ocp.boundary_refine`: ``q̇_b = +v_max,b`` /
``-v_max,b``, its torque interior). With the constraint ``s_b = ±q̇_b − v_max,b ≤ 0`` adjoined
indirectly (Hartl, Sethi and Vickson, SIAM Review 37 (1995), the informal theorem of Sec. 4), through
its time derivative ``ṡ_b = ±q̈_b``, the Lagrangian on a phase with the boundary joints ``B`` is
``L = H + μᵀ ṡ_B`` and

* the torques of ``B`` are interior, so ``∂L/∂τ_B = 0``: with ``W = M⁻¹`` and ``S = W λ_v``, the signed
  multipliers ``μ̃ = ±μ`` are ``μ̃ = −W_BB⁻¹ S_B``, and the switching functions of the other joints
  become ``S̃ = W (λ_v + E_B μ̃) = S − W_{:,B} W_BB⁻¹ S_B`` (``S̃_B = 0``);
* the costate obeys ``λ̇ = −∂L/∂x = −Aᵀ (λ + E_B μ̃)`` (``A = ∂f/∂x`` at the motion's torques, ``E_B``
  the columns of the velocities of ``B``), a linear equation ``λ̇ = −Aᵀ P λ`` per phase;
* at every junction (entry or exit of a boundary arc of joint ``b``) the costate may jump,
  ``λ(τ⁻) = λ(τ⁺) + η ∂s_b/∂x`` with ``η ≥ 0`` (only its ``q̇_b`` component), and ``H`` is continuous;
* ``H ≡ 0``, ``τ_j = −τ_max,j sign(S̃_j)`` on the saturated arcs of the other joints, ``S̃_j = 0`` at
  their switches and on their unsaturated arcs, and ``μ ≥ 0`` (the joint pushes against its limit).

The unknowns, ``λ(t_f)`` and one ``η ≥ 0`` per junction, are fitted by bounded linear least squares
to the equations (``L = 0`` on the samples, ``S̃_j = 0`` at switches and on unsaturated arcs). The
equations leave directions free (for the double integrator, the jumps at a boundary arc's entry and
exit trade against each other; the minimum principle puts all of it at the entry, where ``μ`` starts,
and ``μ`` falls linearly to 0 at the exit), which only the inequalities fix, so a linear program then
picks the unknowns that best meet every condition at once (:func:`_select`). ``L = H + μ̃ᵀ q̈_B`` stands
for ``H``: equal where the motion holds the limit exactly, and stationary in ``τ_B`` where a
refinement's piecewise-constant boundary torque lets it drift off by O(h²) (``H`` moves with that
torque's error at first order: 2.6e-3 on the UR5-3 reference move, ``L`` 2.6e-6). A refinement arc of
kind ``'s'`` whose control sits on one bound is a saturated arc of that sign. The measures are those
of :class:`ocp.pontryagin.PontryaginCheck` (``max_abs_hamiltonian`` that of ``L``), the switching
functions normalized by their peaks off the joint's own boundary arcs, plus ``multiplier_sign``: the
largest ``max(0, −μ_b)`` over the boundary samples relative to ``max |μ_b|`` (the check's
``switching_functions`` hold ``S̃``). Where a joint off its boundary arcs touches its limit (a contact
point, :data:`CONTACT_RTOL`; found as the peak of its speed in every phase), the costate may jump there
too: the phase is split at that instant and the jump fitted as at a junction.

Units: as :mod:`ocp.pontryagin`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp
from scipy.optimize import linprog, lsq_linear, minimize_scalar

from znw_pin.mass_matrix import mirror_upper

from .core.refine import RefinedSolution
from .core.resimulation import PhaseMotion, point_dense

__all__ = ["BOUNDARY_TOLERANCES", "check_boundary_arcs", "condition_rows", "joint_arc_kinds"]

logger = logging.getLogger(__name__)

#: Pass threshold of ``multiplier_sign`` (the other measures use the check's tolerances).
BOUNDARY_TOLERANCES: dict[str, float] = {"multiplier_sign": 1e-3}

#: Samples of the conditions in all, at most (fewer per phase on a refinement's many short phases: the
#: UR5-3 reference move with velocity limits has 300, where 40 a phase took 6.8 s, mostly the program of
#: :func:`_select`, and 8 a phase gave the same measures to 1e-6 in 1.4 s), but at least 4 a phase.
MAX_SAMPLES = 2400

#: A joint off its boundary arcs whose peak speed in a phase is within this fraction of its limit touches
#: it there: a contact point, where the costate may jump as at a junction (a random 2R move at 3 rad/s:
#: the elbow leaves its lower limit, brakes through 0 and touches its upper one at 0.8619 s, 1.5e-6 above
#: it in the re-simulation, inside a saturated arc; without that jump the fit misses H = 0 by 1.1e-2 at
#: every refinement of 160-1280 steps, with it by 2.0e-5 -> 3.0e-7, as h²).
CONTACT_RTOL = 1e-4

#: A refinement control within this fraction of its bound counts as saturated (the refinement's interior
#: point keeps an arc it labels ``'s'`` 1e-5 to 1e-4 of a bound inside it where the optimum is a bang: the
#: UR5-3 reference move with velocity limits, the elbow's reversal between its two boundary arcs).
SATURATED_RTOL = 1e-3


def joint_arc_kinds(refined: RefinedSolution, u_max: np.ndarray) -> list[list[str]]:
    """Per phase and joint: ``'c'``/``'k'`` (boundary arc at +/- v_max), ``'+'``/``'-'`` (saturated; an
    ``'s'`` arc whose control sits on one bound included) or ``'s'`` (unsaturated)."""
    out: list[list[str]] = []
    for p, kinds in enumerate(refined.phase_kinds):
        row = []
        for j, k in enumerate(kinds):
            if k == "s" and refined._phase_controls:
                c = np.asarray(refined._phase_controls[p][j], float) / float(u_max[j])
                if np.all(c >= 1.0 - SATURATED_RTOL):
                    k = "+"
                elif np.all(c <= -(1.0 - SATURATED_RTOL)):
                    k = "-"
            row.append(k)
        out.append(row)
    return out


def condition_rows(h_rows: list[np.ndarray], s_rows: list[np.ndarray],
                   zeros: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """The least-squares system of both checks: ``H = 1 + r θ = 0`` for every row ``r`` of ``h_rows``, then
    ``S_j = s_rows[i][j] θ = 0`` for every ``(i, j)`` of ``zeros``, each row scaled to unit length."""
    rows: list[np.ndarray] = []
    rhs: list[float] = []
    for r in h_rows:
        nr = float(np.linalg.norm(r)) or 1.0
        rows.append(r / nr)
        rhs.append(-1.0 / nr)
    for i, j in zeros:
        r = s_rows[i][j]
        nr = float(np.linalg.norm(r)) or 1.0
        rows.append(r / nr)
        rhs.append(0.0)
    return np.vstack(rows), np.asarray(rhs)


def _peaks(dense: Any, t_a: float, t_b: float, joints: list[int], n: int, floor: np.ndarray,
           grid: int = 65) -> list[tuple[int, float, float, int]]:
    """Per joint of ``joints`` whose speed comes above ``floor[j]`` on a grid of ``[t_a, t_b]`` (a phase's
    dense output): ``(joint, time s, max |q̇_j|, sign of q̇_j there)``, the peak from a bounded scalar
    search around the grid's best point."""
    if not joints or t_b <= t_a:
        return []
    tt = np.linspace(t_a, t_b, grid)
    vv = np.asarray(dense(tt), float)[n:, :]
    out = []
    for j in joints:
        k = int(np.argmax(np.abs(vv[j])))
        if abs(vv[j, k]) < floor[j]:
            continue
        lo, hi = tt[max(k - 1, 0)], tt[min(k + 1, grid - 1)]
        res = minimize_scalar(lambda t: -abs(float(dense(t)[n + j])), bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-12 * max(t_b, 1.0)})
        t_c, peak = (float(res.x), -float(res.fun)) if -res.fun >= abs(vv[j, k]) else (float(tt[k]), abs(float(vv[j, k])))
        out.append((j, t_c, peak, 1 if float(dense(t_c)[n + j]) > 0 else -1))
    return out


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a⁻¹ b`` (a division for one boundary joint, the usual case)."""
    return b / a[0, 0] if a.shape == (1, 1) else np.linalg.solve(a, b)


def _select(theta: np.ndarray, h_rows: list[np.ndarray], eq_rows: list[tuple[int, int, str]], kinds: list[list[str]],
            ph: list[int], s_rows: list[np.ndarray], mu_rows: list[np.ndarray], orient: Any, n: int, m: int,
            n_jumps: int, tol: dict[str, float]) -> np.ndarray:
    """The unknowns that best meet every condition at once, by a linear program: minimize the sum of the
    check's measures, each over its pass threshold, ``max |H|``, the largest ``|S̃_j|`` at the switches
    and on the unsaturated arcs, the largest sign violation on the saturated arcs and of ``μ >= 0``
    (the switching functions and multipliers relative to their peaks on the least-squares fit
    ``theta``), with ``η >= 0``. The equations alone leave directions free (the double integrator's
    costate on a boundary arc: its jumps at the entry and the exit trade against each other) that only
    the inequalities fix. ``theta`` itself when the program fails."""
    s_now = np.array([s @ theta for s in s_rows])
    mu_now = np.array([mu @ theta for mu in mu_rows])
    on_b = np.array([[orient(p, j) != 0 for j in range(n)] for p in ph])
    s_sc = np.max(np.where(on_b, 0.0, np.abs(s_now)), axis=0)
    s_sc = np.where(s_sc > 0, s_sc, 1.0)
    mu_sc = np.max(np.abs(mu_now), axis=0)
    # variables: theta (m), then one bound per measure: H, switch, singular, sign (with μ)
    nv = m + 4
    rows_ub: list[np.ndarray] = []
    b_ub: list[float] = []

    def bound_abs(r: np.ndarray, c: float, k: int) -> None:  # |r θ + c| <= t_k
        for sg in (1.0, -1.0):
            row = np.zeros(nv)
            row[:m] = sg * r
            row[m + k] = -1.0
            rows_ub.append(row)
            b_ub.append(-sg * c)

    def bound_above(r: np.ndarray, k: int) -> None:  # r θ <= t_k
        row = np.zeros(nv)
        row[:m] = r
        row[m + k] = -1.0
        rows_ub.append(row)
        b_ub.append(0.0)

    for r in h_rows:
        bound_abs(r, 1.0, 0)
    for i, j, kind in eq_rows:
        bound_abs(s_rows[i][j] / s_sc[j], 0.0, 1 if kind == "switch" else 2)
    for i, p in enumerate(ph):
        for j in range(n):
            k = kinds[p][j]
            if k in "+-":
                bound_above((1.0 if k == "+" else -1.0) * s_rows[i][j] / s_sc[j], 3)
            o = orient(p, j)
            if o and mu_sc[j] > 0:
                bound_above(-o * mu_rows[i][j] / mu_sc[j], 3)
    cost = np.zeros(nv)
    cost[m:] = [1.0 / tol["max_abs_hamiltonian"], 1.0 / tol["switch_residual"], 1.0 / tol["singular_residual"],
                1.0 / min(tol["sign_violation"], tol["multiplier_sign"])]
    var_bounds = [(None, None)] * (2 * n) + [(0.0, None)] * n_jumps + [(0.0, None)] * 4
    try:
        lp = linprog(cost, A_ub=np.vstack(rows_ub), b_ub=np.asarray(b_ub), bounds=var_bounds, method="highs")
    except ValueError as exc:  # reported, theta kept
        logger.info("pontryagin (boundary arcs): selection failed: %s", exc)
        return theta
    if lp.status != 0 or lp.x is None:
        logger.info("pontryagin (boundary arcs): selection not solved: %s", lp.message)
        return theta
    return np.asarray(lp.x[:m], float)


def check_boundary_arcs(model: pin.Model, refined: RefinedSolution, u_max: np.ndarray, motion: PhaseMotion,
                        tolerances: dict[str, float], samples_per_phase: int = 40, costate_rtol: float = 1e-10,
                        v_max: np.ndarray | None = None,
                        control: Callable[[int, float, np.ndarray], np.ndarray] | None = None) -> dict[str, Any]:
    """The minimum principle with the velocity-limit multipliers on ``refined`` (see the module docstring).

    Args:
        model: The Pinocchio model (nq == nv).
        refined: A converged refined solution with boundary phases (kinds ``'c'``/``'k'``).
        u_max: Torque bounds, N·m or N.
        motion: Its re-simulation (:func:`ocp.phase_simulation.simulate_phases`).
        tolerances: The pass thresholds (:data:`ocp.pontryagin.DEFAULT_TOLERANCES` and
            :data:`BOUNDARY_TOLERANCES`).
        samples_per_phase: Samples per phase for the conditions (at most :data:`MAX_SAMPLES` in all).
        costate_rtol: Relative tolerance of the backward integration.
        v_max: The velocity limits, rad/s or m/s (for the contact points; without them none is looked for).
        control: ``tau = control(p, t, x)``, the torques of phase ``p`` at time ``t`` s and state ``x``
            (N·m or N); default ``refined``'s control law (:meth:`PhaseMotion.law`). A motion whose
            boundary torques come from the dynamics (the near-minimum-time planner's locked joints) passes
            them this way.

    Returns:
        The fields of a :class:`ocp.pontryagin.PontryaginCheck` as a dict (``passed``, ``message``, the
        measures, ``rank``, the sample arrays), and ``multiplier_sign``, ``junction_jumps`` (η per
        junction: ``(joint, time s, η)``), ``multipliers`` (μ̃ on the samples, shape (K, n), 0 off
        the boundary arcs) and ``contacts`` (``(joint, time s, sign of its speed, at its own switch)``).
    """
    n = model.nv
    u_max = np.asarray(u_max, float)
    kinds = joint_arc_kinds(refined, u_max)
    bounds = np.concatenate([[0.0], np.cumsum(np.asarray(refined.phase_durations, float))])
    fwd = motion.dense
    phases = sorted(fwd)
    if control is None:
        law = motion.law(refined)

        def tau_of(p: int, t: float, _x: np.ndarray) -> np.ndarray:
            return law(p, t)
    else:
        tau_of = control
    vm = None if v_max is None else np.asarray(v_max, float)
    data = model.createData()

    def orient(p: int, j: int) -> int:
        k = kinds[p][j]
        return 1 if k == "c" else (-1 if k == "k" else 0)

    # segments (phase, start s, end s): the phases, split where a joint off its boundary arcs touches its
    # limit inside one (a contact point, where the costate may jump as at a junction)
    eps = 1e-9 * max(float(bounds[-1]), 1.0)
    cuts: dict[int, list[tuple[float, int, int]]] = {p: [] for p in phases}  # phase -> (time, joint, orientation)
    if vm is not None:
        for i, p in enumerate(phases):
            free = [j for j in range(n) if not orient(p, j) and np.isfinite(vm[j])]
            for j, t_c, peak, o in _peaks(fwd[p], float(bounds[p]), float(bounds[p + 1]), free, n, 0.99 * vm):
                if peak < (1.0 - CONTACT_RTOL) * vm[j]:
                    continue
                at_start, at_end = t_c - bounds[p] <= eps, bounds[p + 1] - t_c <= eps
                nb = phases[i - 1] if at_start and i > 0 else (phases[i + 1] if at_end and i + 1 < len(phases) else None)
                if (at_start or at_end) and (nb is None or orient(nb, j)):
                    continue  # the motion's end, or the joint's own entry or exit: no contact
                t_c = float(bounds[p]) if at_start else (float(bounds[p + 1]) if at_end else t_c)
                cuts[p].append((t_c, j, o))
    segs: list[tuple[int, float, float]] = []
    seg_contacts: list[list[tuple[int, int]]] = []  # per segment: (joint, orientation) touching at its start
    pending: dict[float, list[tuple[int, int]]] = {}
    for p in phases:
        edges = [float(bounds[p])] + sorted({t for t, _j, _o in cuts[p] if bounds[p] + eps < t < bounds[p + 1] - eps}) \
            + [float(bounds[p + 1])]
        for t, j, o in cuts[p]:
            pending.setdefault(min(edges, key=lambda e: abs(e - t)), []).append((j, o))
        for e0, e1 in zip(edges[:-1], edges[1:]):
            segs.append((p, e0, e1))
            seg_contacts.append(sorted(set(pending.pop(e0, []))) if segs[:-1] else [])
    contacts = [(j, segs[i][1], o) for i, cs in enumerate(seg_contacts) for j, o in cs]

    # junctions between consecutive segments: (index in segs of the later one, joint, orientation)
    junctions: list[tuple[int, int, int]] = []
    for i in range(1, len(segs)):
        a, b = segs[i - 1][0], segs[i][0]
        for j in range(n):
            oa, ob = orient(a, j), orient(b, j)
            if oa != ob:
                if oa:
                    junctions.append((i, j, oa))  # exit
                if ob:
                    junctions.append((i, j, ob))  # entry
        junctions += [(i, j, o) for j, o in seg_contacts[i]]  # contacts
    m = 2 * n + len(junctions)

    # backward: per segment Ψ̇ = −Aᵀ P Ψ from Ψ(end) = I; λ(t) = Ψ(t) G θ, θ = (λ(t_f), η)
    eye = np.eye(2 * n)
    g_end = np.zeros((2 * n, m))
    g_end[:, :2 * n] = eye
    a_mat = np.zeros((2 * n, 2 * n))
    a_mat[:n, n:] = np.eye(n)
    per_seg: dict[int, tuple[Any, np.ndarray]] = {}
    readers = {p: point_dense(fwd[p]) for p in phases}
    for i in reversed(range(len(segs))):
        p, t_a, t_b = segs[i]
        at = readers[p]
        bset = [j for j in range(n) if orient(p, j)]
        bb, vrows = np.ix_(bset, bset), [n + j for j in bset]

        def adj(t: float, y: np.ndarray, p: int = p, at: Any = at, bset: list[int] = bset, bb: Any = bb,
                vrows: list[int] = vrows) -> np.ndarray:
            xs = at(t)
            q, v = xs[:n], xs[n:]
            dq, dv, _ = pin.computeABADerivatives(model, data, q, v, tau_of(p, t, xs))
            a_mat[n:, :n] = dq
            a_mat[n:, n:] = dv
            psi = y.reshape(2 * n, 2 * n)
            if bset:
                w = mirror_upper(np.array(pin.computeMinverse(model, data, q)))
                psi = psi.copy()
                psi[vrows, :] -= _solve(w[bb], w[bset, :] @ psi[n:, :])  # + μ̃ per column
            return (-a_mat.T @ psi).reshape(-1)

        sol = solve_ivp(adj, (t_b, t_a), eye.reshape(-1), method="DOP853", rtol=costate_rtol,
                        atol=1e-2 * costate_rtol, dense_output=True)
        if not sol.success:
            raise RuntimeError(f"costate integration failed in phase {p}: {sol.message}")
        per_seg[i] = (sol.sol, g_end.copy())
        g_start = sol.y[:, -1].reshape(2 * n, 2 * n) @ g_end
        for k, (ii, j, o) in enumerate(junctions):
            if ii == i:  # λ(τ⁻) = λ(τ⁺) + η o e_{v_j}
                g_start[n + j, 2 * n + k] += o
        g_end = g_start

    # samples
    kk = max(4, min(int(samples_per_phase), -(-MAX_SAMPLES // max(len(segs), 1))))
    ts: list[float] = []
    ph: list[int] = []
    sg: list[int] = []
    h_rows, s_rows, mu_rows, lam_rows, taus = [], [], [], [], []
    for i, (p, t_a, t_b) in enumerate(segs):
        dense_b, g_p = per_seg[i]
        at_f, at_b = readers[p], point_dense(dense_b)
        bset = [j for j in range(n) if orient(p, j)]
        bb = np.ix_(bset, bset)
        for t in np.linspace(t_a, t_b, kk).tolist():
            xs = at_f(t)
            q, v = xs[:n], xs[n:]
            tau = tau_of(p, t, xs)
            acc = pin.aba(model, data, q, v, tau)
            w = mirror_upper(np.array(pin.computeMinverse(model, data, q)))
            g = at_b(t).reshape(2 * n, 2 * n) @ g_p  # λ(t) = g θ
            s = w @ g[n:, :]
            mu = np.zeros((n, m))
            if bset:
                mb = -_solve(w[bb], s[bset, :])
                s = s + w[:, bset] @ mb
                mu[bset, :] = mb
            ts.append(t)
            ph.append(p)
            sg.append(i)
            # L = H + μ̃ᵀ ṡ_B = 1 + λᵀ f + μ̃ᵀ q̈_B: equal to H where the motion holds the limit exactly, and
            # stationary in τ_B where a piecewise-constant boundary torque lets it drift off by O(h²)
            # (H is not: it moves with that torque's error at first order)
            h_rows.append(np.concatenate([v, acc]) @ g + (acc[bset] @ mu[bset, :] if bset else 0.0))
            s_rows.append(s)
            mu_rows.append(mu)
            lam_rows.append(g)
            taus.append(tau)
    switch_rows: list[tuple[int, int]] = []
    jumped = [{j for ii, j, _o in junctions if ii == i} for i in range(len(segs))]
    for i in range(len(ts) - 1):
        a, b = ph[i], ph[i + 1]
        if a == b:
            continue
        for j in range(n):
            # (a joint that switches where it touches its limit may jump across S = 0: only the signs hold)
            if {kinds[a][j], kinds[b][j]} == {"+", "-"} and j not in jumped[sg[i + 1]]:
                switch_rows.append((i, j))
    singular_rows = [(i, j) for i in range(len(ts)) for j in range(n) if kinds[ph[i]][j] == "s"]
    a_ls, b_ls = condition_rows(h_rows, s_rows, switch_rows + singular_rows)
    lb = np.concatenate([np.full(2 * n, -np.inf), np.zeros(len(junctions))])
    fit = lsq_linear(a_ls, b_ls, bounds=(lb, np.full(m, np.inf)), method="bvls", tol=1e-14)
    theta = fit.x
    rank = int(np.linalg.matrix_rank(a_ls, tol=1e-10 * float(np.linalg.norm(a_ls, 2))))
    eq_rows = [(i, j, "switch") for i, j in switch_rows] + [(i, j, "singular") for i, j in singular_rows]
    tol = {**BOUNDARY_TOLERANCES, **tolerances}
    theta = _select(theta, h_rows, eq_rows, kinds, ph, s_rows, mu_rows, orient, n, m, len(junctions), tol)
    lam = np.array([g @ theta for g in lam_rows])
    s_fun = np.array([s @ theta for s in s_rows])
    mus = np.array([mu @ theta for mu in mu_rows])
    ham = 1.0 + np.array([r @ theta for r in h_rows])
    tau_arr = np.array(taus)
    on_b = np.array([[orient(p, j) != 0 for j in range(n)] for p in ph])
    scale = np.max(np.where(on_b, 0.0, np.abs(s_fun)), axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    sn = s_fun / scale
    sw_res = max((abs(sn[i, j]) for i, j in switch_rows), default=0.0)
    sing = max((abs(sn[i, j]) for i, j in singular_rows), default=0.0)
    viol = 0.0
    for i, p in enumerate(ph):
        for j in range(n):
            if kinds[p][j] in "+-":
                viol = max(viol, (1.0 if kinds[p][j] == "+" else -1.0) * float(sn[i, j]))
    mu_scale = np.max(np.abs(mus), axis=0)
    mu_scale = np.where(mu_scale > 0, mu_scale, 1.0)
    signed = np.array([[orient(p, j) for j in range(n)] for p in ph], float) * mus / mu_scale
    mult = float(max(0.0, float(np.max(-signed)))) if signed.size else 0.0
    checks = {"max_abs_hamiltonian": float(np.max(np.abs(ham))), "switch_residual": float(sw_res),
              "sign_violation": float(viol), "singular_residual": float(sing), "multiplier_sign": mult}
    bad = [f"{k} = {v:.2g} > {tol[k]:.2g}" for k, v in checks.items() if not v <= tol[k]]
    jumps = [(j, float(segs[i][1]), float(theta[2 * n + k])) for k, (i, j, _o) in enumerate(junctions)]
    # a contact where the joint's own torque switches: only the signs hold there (no S = 0 row), and a short
    # boundary arc may be missing (the caller may refine with one)
    at_switch = []
    for j, t_c, o in contacts:
        i = next(i for i, sgm in enumerate(segs) if sgm[1] == t_c)
        at_switch.append((j, t_c, o, i > 0 and {kinds[segs[i - 1][0]][j], kinds[segs[i][0]][j]} == {"+", "-"}))
    bjoints = sorted({j for p in phases for j in range(n) if orient(p, j)})
    what = (f"with the velocity-limit multipliers (boundary arcs of joint{'s' if len(bjoints) != 1 else ''} "
            f"{', '.join(str(j) for j in bjoints)}"
            + (f"; contact{'s' if len(contacts) > 1 else ''} with the limit: "
               + ", ".join(f"joint {j} at t = {t:.4f} s" + (" (at its switch)" if sw else "") for j, t, _o, sw in
                           at_switch) if contacts else "")
            + f"; {len(junctions)} junction jump{'s' if len(junctions) != 1 else ''} fitted, η >= 0)")
    msg = ((f"minimum principle {what} satisfied: " + ", ".join(f"{k} = {v:.1e}" for k, v in checks.items()))
           if not bad else f"minimum principle {what} violated: " + "; ".join(bad))
    if rank < m:
        msg += (f" (the equations leave {m - rank} direction{'s' if m - rank > 1 else ''} of the costate free, rank "
                f"{rank} < {m}: chosen by the inequalities)")
    logger.info("pontryagin (boundary arcs): %s", msg)
    return {"passed": not bad, "message": msg, **checks, "rank": rank, "t": np.asarray(ts), "costates": lam,
            "switching_functions": s_fun, "hamiltonian": ham, "tau": tau_arr, "junction_jumps": jumps,
            "multipliers": mus, "tolerances": tol, "contacts": at_switch}
