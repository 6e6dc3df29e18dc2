"""Direct multiple shooting of the minimum-time problem (:func:`solve_direct`).

Decision variables: ``t_f``, the states at the ``N + 1`` mesh nodes and one
constant control per interval (``h = t_f / N``, RK4; or ``h_k = c_k t_f`` on a
non-uniform mesh of interval fractions ``c_k``, :func:`ocp.core.mesh_refinement.refine_mesh`).  On bang-bang problems
``t_f`` converges only like ``O(h)``-``O(h^2)`` (erratically, depending on where
the switches fall in the mesh) because the switching times are tied to the
mesh; ``t_f`` is biased upwards.  :mod:`ocp.core.refine` removes that bias.

Units: times in s, ``q`` in rad or m, ``v`` in rad/s or m/s, ``tau`` in N*m or N.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .guess import Guess, default_guess, guess_on_mesh
from .ipopt import WARM_START_OPTIONS, solve_nlp, solver_options
from .problem import FloatArray, ProblemDefinitionError, TimeOptimalProblem
from .rk4 import make_interval, make_rk4_step

__all__ = ["DirectSolution", "acceleration_scale", "node_arrays", "solve_direct"]

logger = logging.getLogger(__name__)


@dataclass
class DirectSolution:
    """Result of :func:`solve_direct` on a mesh of ``N`` intervals.

    Attributes:
        found: ``True`` if IPOPT converged (``Solve_Succeeded`` or
            ``Solved_To_Acceptable_Level``).
        status: IPOPT return status, or ``"exception: ..."`` if the solver raised.
        tf: Final time [s] (last iterate if not converged, NaN on exception).
        t: Mesh times [s], shape ``(N+1,)`` (uniform unless a ``mesh`` was given).
        q: Positions at the mesh nodes, shape ``(N+1, n)``.
        v: Velocities at the mesh nodes, shape ``(N+1, n)``.
        tau: Piecewise-constant controls, ``tau[k]`` acts on ``[t[k], t[k+1])``,
            shape ``(N, n)``.
        multipliers: IPOPT multipliers of the continuity constraints
            ``x_{k+1} - F(x_k, tau_k, h) = 0``, shape ``(N, 2n)`` (row ``k`` is
            attached to node ``k+1``).  CasADi's Lagrangian is
            ``t_f + lam^T g``, so ``-multipliers[k]`` approximates the costate
            ``lambda(t[k+1])`` of the minimum principle with Hamiltonian
            ``H = 1 + lambda^T [v; f]`` (see :attr:`costates`).
        iterations: IPOPT iteration count.
        solve_time_s: Wall time of the NLP solve [s] (excluding construction).
        nodes: Number of mesh intervals ``N``.
        substeps: RK4 steps per interval.
        mesh: The interval fractions of ``t_f`` (``N`` values summing to 1), None for the uniform mesh.
    """

    found: bool
    status: str
    tf: float
    t: FloatArray
    q: FloatArray
    v: FloatArray
    tau: FloatArray
    multipliers: FloatArray
    iterations: int
    solve_time_s: float
    nodes: int
    substeps: int = 1
    mesh: FloatArray | None = None

    @property
    def fractions(self) -> FloatArray:
        """The interval fractions of ``t_f`` (``N`` values summing to 1; uniform without a ``mesh``)."""
        return np.full(self.nodes, 1.0 / self.nodes) if self.mesh is None else np.asarray(self.mesh, dtype=float)

    @property
    def grid(self) -> FloatArray:
        """The mesh nodes as fractions of ``t_f`` (``N + 1`` values, the cumulative :attr:`fractions`)."""
        return _mesh_grid(self.fractions)

    @property
    def costates(self) -> FloatArray:
        """Costate estimates ``lambda(t[1:])``, shape ``(N, 2n)`` (``H = 1 + lambda^T f``)."""
        return -self.multipliers

    def as_guess(self) -> Guess:
        """This solution as a :class:`Guess` (e.g. to warm-start a finer mesh)."""
        return Guess(tf=self.tf, t=self.t.copy(), q=self.q.copy(), v=self.v.copy(), tau=self.tau.copy())


def solve_direct(
    problem: TimeOptimalProblem,
    nodes: int = 100,
    guess: Guess | None = None,
    ipopt_options: dict[str, Any] | None = None,
    substeps: int = 1,
    warm: bool = False,
    mesh: FloatArray | None = None,
    travel_limits: bool = False,
) -> DirectSolution:
    """Direct multiple shooting for the minimum-time problem.

    Decision variables: ``t_f``, the states at the ``N + 1`` nodes and one
    constant control per interval; ``h = t_f / N``.  Each interval is
    integrated with ``substeps`` RK4 steps.  Box bounds on ``q``/``v`` are
    imposed at the nodes.

    Args:
        problem: The problem.
        nodes: Number of intervals ``N`` (>= 2).
        guess: Initial guess (any grid); ``None`` -> :func:`default_guess`.
        ipopt_options: Extra options; keys without a ``"ipopt."`` prefix are
            treated as IPOPT options (``{"max_iter": 500}``).
        substeps: RK4 steps per interval (>= 1).
        warm: The guess is a (near-)optimal solution, e.g. of a coarser mesh:
            start IPOPT with a small barrier parameter and small bound pushes.
            (With IPOPT's default start, a near-optimal bang-bang guess is
            pushed into the interior of the torque box and may end in a
            different, worse local optimum.)
        mesh: Interval fractions of ``t_f`` (``N`` positive values summing to 1, ``N == nodes``;
            ``h_k = mesh_k t_f``), None for the uniform mesh (:func:`ocp.core.mesh_refinement.refine_mesh`
            makes one).
        travel_limits: Also bound every interval's travel, ``|q_{k+1,i} - q_{k,i}| <= h_k v_max,i`` (up to
            :data:`TRAVEL_MARGIN`), for each coordinate with a finite velocity limit (linear rows, in the
            lifted, the compiled-shooting and the VM NLP alike). No motion within the limits breaks them,
            but without them the optimizer can use the RK4 stages between the nodes, where the limits are
            not imposed: on a random Panda-7 move of
            ``benchmarks/near_min_time.py`` the 80-interval t_f was 1.5738 s, below the velocity bound
            ``max_i |Δq_i|/v_max,i`` = 1.6443 s that no motion beats (with them 1.6642 s).

    Returns:
        A :class:`DirectSolution`.  Never raises for a non-converged solve:
        failure is reported in ``found``/``status``.
    """
    nodes = int(nodes)
    substeps = int(substeps)
    if nodes < 2:
        raise ProblemDefinitionError(f"nodes: need >= 2 intervals, got {nodes}")
    if substeps < 1:
        raise ProblemDefinitionError(f"substeps: need >= 1, got {substeps}")
    n = problem.n
    frac = None if mesh is None else _check_mesh(mesh, nodes)
    grid = None if frac is None else _mesh_grid(frac)
    if guess is None:
        guess = default_guess(problem, nodes)
    tf0, x0g, u0g = guess_on_mesh(problem, guess, nodes, grid)
    defaults: dict[str, Any] = {"ipopt.tol": 1e-9, "ipopt.max_iter": 3000}
    if warm:
        defaults.update(WARM_START_OPTIONS)
    lbx, ubx = _direct_bounds(problem, nodes)
    w0 = np.concatenate([[tf0], x0g.ravel(order="F"), u0g.ravel(order="F")])
    nw_base = w0.size
    lifted = substeps == 1 and _use_lifted(ipopt_options)
    if lifted:
        from .lifted import step_kernel

        kernel = step_kernel(problem)
        a_scale = acceleration_scale(problem)
        nlp_l = _lifted_direct_nlp(problem, kernel, nodes, a_scale, frac, travel_limits)
        h0 = np.full(nodes, tf0 / nodes) if frac is None else tf0 * frac
        a0 = _stage_guess(kernel, x0g[:, :-1], u0g, u0g, h0)
        ou = 1 + 2 * n * (nodes + 1)
        u_tile = np.tile(problem.u_max, nodes)
        w0[ou:] /= u_tile
        lbx[ou:] /= u_tile
        ubx[ou:] /= u_tile
        w0 = np.concatenate([w0, (a0 / np.tile(a_scale, 4)[:, None]).ravel(order="F")])
        lbx = np.concatenate([lbx, np.full(a0.size, -np.inf)])
        ubx = np.concatenate([ubx, np.full(a0.size, np.inf)])
        opts = solver_options(defaults, ipopt_options)
        opts.update(nlp_l.options)
        n_dyn = nlp_l.n_dyn
        out = solve_nlp("znw_direct", nlp_l.nlp, opts, w0, lbx=lbx, ubx=ubx, **_row_bounds(nlp_l.nlp, n_dyn))
        out.x[ou:nw_base] *= u_tile
    else:
        shoot = _shooting_nlp(problem, nodes, frac, travel_limits) if substeps == 1 else None
        n_dyn = 2 * n * nodes
        if shoot is not None:  # the same NLP, its derivatives from the compiled step kernel
            opts = solver_options(defaults, ipopt_options)
            opts.update(shoot.options)
            out = solve_nlp("znw_direct", shoot.nlp, opts, w0, lbx=lbx, ubx=ubx, **_row_bounds(shoot.nlp, n_dyn))
            if out.found:
                out = _check_shooting_defect(problem, nodes, out, frac)
        else:
            nlp = _direct_nlp(problem, nodes, substeps, frac, travel_limits)
            out = solve_nlp("znw_direct", nlp, solver_options(defaults, ipopt_options), w0,
                            lbx=lbx, ubx=ubx, **_row_bounds(nlp, n_dyn))
    if out.lam_g is not None:
        out.lam_g = out.lam_g[:n_dyn]  # the steps' multipliers (the travel rows' dropped)
    elapsed = out.solve_time_s
    wopt = out.x[:nw_base]
    if out.lam_g is None:  # the solver raised: no solution
        wopt[0] = np.nan
    if out.lam_g is not None and lifted:
        lam = out.lam_g.reshape(6 * n, nodes, order="F")[4 * n :].ravel(order="F")
    else:
        lam = out.lam_g if out.lam_g is not None else np.zeros(2 * n * nodes)
    logger.info(
        "solve_direct: N=%d status=%s tf=%.10g iter=%d time=%.3fs",
        nodes, out.status, wopt[0], out.iterations, elapsed,
    )
    return _unpack(wopt, lam, n, nodes, out.found, out.status, out.iterations, elapsed, substeps, frac)


def _check_mesh(mesh: FloatArray, nodes: int) -> FloatArray:
    """The validated interval fractions ``mesh`` (``nodes`` positive finite values, normalized to sum 1)."""
    c = np.asarray(mesh, dtype=float).reshape(-1)
    if c.size != nodes:
        raise ProblemDefinitionError(f"mesh: expected {nodes} interval fractions (one per interval), got {c.size}")
    if not np.all(np.isfinite(c)) or np.any(c <= 0.0):
        raise ProblemDefinitionError("mesh: interval fractions must be finite and > 0")
    return c / float(np.sum(c))


def _mesh_grid(frac: FloatArray) -> FloatArray:
    """The mesh nodes as fractions of ``t_f`` (``N + 1`` values, exactly 0 and 1 at the ends)."""
    grid = np.concatenate([[0.0], np.cumsum(frac)])
    grid[-1] = 1.0
    return grid


def _use_lifted(ipopt_options: dict[str, Any] | None) -> bool:
    """The compiled lifted NLP (:mod:`ocp.compiled_nlp`) unless disabled (``OCP_NO_COMPILED_NLP``,
    or ``{"lifted": False}`` in the options, which is removed)."""
    from .lifted import compiled_enabled

    if ipopt_options is not None and "lifted" in ipopt_options:
        return bool(ipopt_options.pop("lifted"))
    return compiled_enabled()


def _stage_guess(kernel: Any, X: FloatArray, UA: FloatArray, UB: FloatArray, H: FloatArray) -> FloatArray:
    from .lifted import stage_guess

    a = stage_guess(kernel, X, UA, UB, H)
    return np.where(np.isfinite(a), a, 0.0)


def acceleration_scale(problem: TimeOptimalProblem) -> FloatArray:
    """Per coordinate, the acceleration its full torque gives at rest at ``q0`` (``|f_i(q0, 0, u_max,i e_i) -
    f_i(q0, 0, 0)|``, [unit]/s^2): the scale of the lifted NLPs' stage-acceleration variables."""
    n = problem.n
    z = np.zeros(n)
    a_rest = np.asarray(problem.dynamics(problem.q0, z, z), dtype=float).reshape(-1)
    out = np.empty(n)
    for i in range(n):
        u = np.zeros(n)
        u[i] = problem.u_max[i]
        out[i] = abs(float(np.asarray(problem.dynamics(problem.q0, z, u), dtype=float).reshape(-1)[i]) - a_rest[i])
    return np.where(np.isfinite(out) & (out > 0), out, 1.0)


def _lifted_direct_nlp(problem: TimeOptimalProblem, kernel: Any, nodes: int, a_scale: FloatArray,
                       frac: FloatArray | None = None, travel_limits: bool = False) -> Any:
    """The direct NLP with lifted RK4 steps: ``w = [t_f, vec(X), vec(U / u_max), vec(A / a_scale)]``.

    The controls are scaled by ``u_max`` and the stage accelerations by ``a_scale``
    (:func:`acceleration_scale`), so that every variable is of order one: unscaled, IPOPT's inertia
    correction (one ``delta I`` for all variables) crawled on the UR5-6 velocity-limited move (3000
    iterations without convergence at N = 40; scaled: 254 iterations, 3.5 s). ``frac``: interval
    fractions of ``t_f`` (None: ``1 / N`` each).
    """
    from .lifted import StepMap, lifted_nlp

    n, N = problem.n, nodes
    nx = 2 * n
    ox, ou = 1, 1 + nx * (N + 1)
    oa = ou + n * N
    nw = oa + 4 * n * N
    k = np.arange(N)
    sm = StepMap(kernel, N, nw)
    sm.var(kernel.ix, k, ox + nx * k[:, None] + np.arange(nx)[None, :])
    sm.var(kernel.iua, k, ou + n * k[:, None] + np.arange(n)[None, :], problem.u_max)
    sm.var(kernel.iub, k, ou + n * k[:, None] + np.arange(n)[None, :], problem.u_max)
    sm.var(kernel.ih, k, np.zeros((N, 1), dtype=np.int64), 1.0 / N if frac is None else frac[:, None])
    sm.var(kernel.ia, k, oa + 4 * n * k[:, None] + np.arange(4 * n)[None, :], np.tile(a_scale, 4))
    sm.var(kernel.ixn, k, ox + nx * (k[:, None] + 1) + np.arange(nx)[None, :])
    c = np.zeros(nw)
    c[0] = 1.0
    return lifted_nlp(kernel, sm.matrix(), sm.b, c, A_lin=_travel_rows(problem, N, nw, frac) if travel_limits else None)


#: Relative margin of the travel rows (:func:`_travel_rows`): ``|Δq| <= (1 + margin) h v_max``. An interval
#: cruising at the limit travels exactly ``h v_max``, so without it its row and its nodes' velocity bounds
#: are active together (dependent constraints). Measured on the 10 random UR5-6 moves of
#: ``benchmarks/near_min_time.py``: with the margin the same verified t_f to 1e-6 on nine, and on move 0
#: the 162-interval warm solve converges (1.156071 s) where without it IPOPT stopped at its iteration
#: limit (the 80-interval value, run slower, 1.164637 s); a margin of 1e-4 stopped there too.
TRAVEL_MARGIN = 1e-6


def _row_bounds(nlp: dict[str, Any], n_dyn: int) -> dict[str, Any]:
    """``lbg``/``ubg`` of a direct NLP: its first ``n_dyn`` rows (the steps) equal 0, the rest (the travel
    rows) ``<= 0``."""
    n_lin = int(nlp["g"].shape[0]) - n_dyn
    if n_lin == 0:
        return {"lbg": 0.0, "ubg": 0.0}
    return {"lbg": np.concatenate([np.zeros(n_dyn), np.full(n_lin, -np.inf)]), "ubg": 0.0}


def _travel_rows(problem: TimeOptimalProblem, nodes: int, nw: int, frac: FloatArray | None) -> sp.csr_matrix:
    """Rows ``±(q_{k+1,i} - q_{k,i}) - (1 + TRAVEL_MARGIN) c_k v_max,i t_f <= 0`` of ``w = [t_f, vec(X), ...]``
    for every interval ``k`` and every coordinate ``i`` with a finite velocity limit (``c_k = 1/N`` or the
    mesh fraction): no motion within the limits travels farther in an interval, whatever happens between
    the nodes."""
    n, N = problem.n, nodes
    nx = 2 * n
    vb = problem.v_bound
    idx = np.flatnonzero(np.isfinite(vb))
    ck = np.full(N, 1.0 / N) if frac is None else np.asarray(frac, float)
    k, i, sgn = (a.ravel() for a in np.meshgrid(np.arange(N), idx, [1.0, -1.0], indexing="ij"))
    r = np.arange(k.size)
    rows = np.repeat(r, 3)
    cols = np.stack([1 + nx * (k + 1) + i, 1 + nx * k + i, np.zeros_like(k)], axis=1).ravel()
    vals = np.stack([sgn, -sgn, -(1.0 + TRAVEL_MARGIN) * ck[k] * vb[i]], axis=1).ravel()
    return sp.csr_matrix((vals, (rows, cols)), shape=(k.size, nw))


def _shooting_nlp(problem: TimeOptimalProblem, nodes: int, frac: FloatArray | None = None,
                  travel_limits: bool = False) -> Any | None:
    """:func:`_direct_nlp` (one RK4 step per interval) with its Jacobian and Hessian assembled from
    the compiled per-step kernel (:func:`ocp.core.lifted.shooting_kernel`: ``z_k = [x_k, u_k, t_f/N,
    x_k+1]``): the same variables, constraints (``x_k+1 - F(x_k, u_k, h)``, in the same order) and
    bounds, so IPOPT takes the same steps up to rounding. Measured on the 12 thesis cases' mesh study
    (N = 100/200/400 from the refined optimum): the same iteration counts and t_f to 3e-10 relative,
    1.7 s of CPU instead of 6.1 s (2R, N = 400: 0.12 s instead of 0.45 s; one-time compile 0.2-0.6 s
    per arm). None where there is no compiled kernel: the VM NLP."""
    from .lifted import StepMap, lifted_nlp, shooting_kernel

    kernel = shooting_kernel(problem)
    if kernel is None:
        return None
    n, N = problem.n, nodes
    nx = 2 * n
    ox, ou = 1, 1 + nx * (N + 1)
    nw = ou + n * N
    k = np.arange(N)
    sm = StepMap(kernel, N, nw)
    sm.var(kernel.ix, k, ox + nx * k[:, None] + np.arange(nx)[None, :])
    sm.var(kernel.iua, k, ou + n * k[:, None] + np.arange(n)[None, :])
    sm.var(kernel.ih, k, np.zeros((N, 1), dtype=np.int64), 1.0 / N if frac is None else frac[:, None])
    sm.var(kernel.ixn, k, ox + nx * (k[:, None] + 1) + np.arange(nx)[None, :])
    c = np.zeros(nw)
    c[0] = 1.0
    return lifted_nlp(kernel, sm.matrix(), sm.b, c, A_lin=_travel_rows(problem, N, nw, frac) if travel_limits else None)


#: Largest continuity defect of a compiled-kernel direct solution re-evaluated with the problem's own
#: RK4 step in CasADi's VM (IPOPT stops at 1e-9): above it the solution is refused.
SHOOTING_DEFECT_TOL = 1e-6


def _check_shooting_defect(problem: TimeOptimalProblem, nodes: int, out: Any, frac: FloatArray | None = None) -> Any:
    """Re-evaluate ``x_k+1 - F(x_k, u_k, h)`` of a compiled-kernel solution with the VM step built from
    ``problem`` itself (about 1 ms): a kernel that is not this problem's is refused, not returned."""
    tf, X, U = _split_w(out.x, problem.n, nodes)
    step = make_rk4_step(problem).map(nodes)
    h = np.full((1, nodes), tf / nodes) if frac is None else (tf * frac).reshape(1, -1)
    defect = float(np.max(np.abs(X[:, 1:] - np.asarray(step(X[:, :-1], U, U, h), dtype=float))))
    if not defect <= SHOOTING_DEFECT_TOL:
        logger.warning("solve_direct: compiled-kernel solution refused, continuity defect %.2e under the problem's "
                       "own dynamics", defect)
        out.found = False
        out.status = f"refused: continuity defect {defect:.2e} > {SHOOTING_DEFECT_TOL:g} under the problem's own dynamics"
    return out


def _direct_nlp(problem: TimeOptimalProblem, nodes: int, substeps: int,
                frac: FloatArray | None = None, travel_limits: bool = False) -> dict[str, ca.MX]:
    """The NLP ``min t_f`` over ``w = [t_f, vec(X), vec(U)]`` s.t. the continuity constraints ``g = 0``
    (then the travel rows ``<= 0``, :func:`_travel_rows`, with ``travel_limits``)."""
    n = problem.n
    interval = make_interval(make_rk4_step(problem), n, substeps)
    fmap = interval.map(nodes)
    tf = ca.MX.sym("tf")
    X = ca.MX.sym("X", 2 * n, nodes + 1)
    U = ca.MX.sym("U", n, nodes)
    h = ca.repmat(tf / nodes, 1, nodes) if frac is None else tf * ca.DM(frac.reshape(1, -1))
    x_next = fmap(X[:, :-1], U, h)
    g = ca.vec(X[:, 1:] - x_next)
    w = ca.vertcat(tf, ca.vec(X), ca.vec(U))
    if travel_limits:
        rows = _travel_rows(problem, nodes, int(w.numel()), frac).tocoo()
        if rows.shape[0]:
            A = ca.DM.triplet(rows.row.tolist(), rows.col.tolist(), ca.DM(rows.data), rows.shape[0], rows.shape[1])
            g = ca.vertcat(g, ca.mtimes(A, w))
    return {"x": w, "f": tf, "g": g}


def _direct_bounds(problem: TimeOptimalProblem, nodes: int) -> tuple[FloatArray, FloatArray]:
    """``(lbx, ubx)`` of ``w``: ``tf_bounds``, state boxes with fixed end states, torque boxes."""
    lo, hi = problem.q_bounds
    vb = problem.v_bound
    xlb = np.tile(np.concatenate([lo, -vb])[:, None], (1, nodes + 1))
    xub = np.tile(np.concatenate([hi, vb])[:, None], (1, nodes + 1))
    xlb[:, 0] = xub[:, 0] = problem.x0
    xlb[:, -1] = xub[:, -1] = problem.xf
    ulb = np.tile(-problem.u_max[:, None], (1, nodes))
    uub = -ulb
    lbx = np.concatenate([[problem.tf_bounds[0]], xlb.ravel(order="F"), ulb.ravel(order="F")])
    ubx = np.concatenate([[problem.tf_bounds[1]], xub.ravel(order="F"), uub.ravel(order="F")])
    return lbx, ubx


def _split_w(w: FloatArray, n: int, nodes: int) -> tuple[float, FloatArray, FloatArray]:
    """``(t_f, X, U)`` of the direct NLP's ``w = [t_f, vec(X), vec(U)]`` (``X``: 2n x (nodes + 1), ``U``: n x nodes)."""
    nx = 2 * n
    X = w[1 : 1 + nx * (nodes + 1)].reshape((nx, nodes + 1), order="F")
    U = w[1 + nx * (nodes + 1) : 1 + nx * (nodes + 1) + n * nodes].reshape((n, nodes), order="F")
    return float(w[0]), X, U


def node_arrays(x: FloatArray, u: FloatArray, n: int) -> dict[str, FloatArray]:
    """``{"q", "v", "tau"}``: one row a node (a control interval for ``tau``) of the state columns
    ``x`` (2n, nodes + 1) and the control columns ``u`` (n, nodes)."""
    return {"q": x[:n].T.copy(), "v": x[n:].T.copy(), "tau": u.T.copy()}


def _unpack(wopt: FloatArray, lam: FloatArray, n: int, nodes: int, found: bool, status: str, iterations: int,
            elapsed: float, substeps: int, frac: FloatArray | None = None) -> DirectSolution:
    """The :class:`DirectSolution` of the decision vector ``wopt`` and multipliers ``lam``."""
    nx = 2 * n
    tf_opt, xs, us = _split_w(wopt, n, nodes)
    if not math.isfinite(tf_opt):
        t_grid = np.full(nodes + 1, np.nan)
    else:
        t_grid = np.linspace(0.0, tf_opt, nodes + 1) if frac is None else tf_opt * _mesh_grid(frac)
    return DirectSolution(
        found=found,
        status=status,
        tf=tf_opt,
        t=t_grid,
        **node_arrays(xs, us, n),
        multipliers=lam.reshape((nx, nodes), order="F").T.copy(),
        iterations=iterations,
        solve_time_s=elapsed,
        nodes=nodes,
        substeps=substeps,
        mesh=None if frac is None else frac.copy(),
    )
