"""The time-optimal OCP core: minimum-time rest-to-rest motions of any CasADi dynamics.

Independent of robot arms (NumPy, SciPy and CasADi only).  One concept per module:

* :mod:`~ocp.core.problem` -- :class:`TimeOptimalProblem` (dynamics, bounds, end states);
* :mod:`~ocp.core.guess` -- :class:`Guess`, :func:`default_guess`, :func:`estimate_tf`;
* :mod:`~ocp.core.rk4` -- the RK4 steps every NLP is built from;
* :mod:`~ocp.core.ipopt` -- IPOPT options (one warm-start set) and a guarded NLP solve;
* :mod:`~ocp.core.direct` -- direct multiple shooting, :func:`solve_direct` (uniform or given meshes);
* :mod:`~ocp.core.mesh_refinement` -- a direct solution's mesh errors and a finer mesh for it;
* :mod:`~ocp.core.structure` -- switching structures, :class:`Arc`, :func:`detect_structure`;
* :mod:`~ocp.core.phases` -- the phases of a structure and their free controls;
* :mod:`~ocp.core.phase_shooting` -- the switching-time NLP over those phases;
* :mod:`~ocp.core.refine` -- switching-time refinement, :func:`refine`, :class:`RefinedSolution`;
* :mod:`~ocp.core.resimulation` -- phase-by-phase re-simulation, :func:`integrate_phases`;
* :mod:`~ocp.core.verification` -- the CVODES terminal check of a refinement;
* :mod:`~ocp.core.multistart` -- :func:`solve` (multi-start, local optima) and :func:`mesh_study`.

The pipeline: :func:`solve_direct` on a mesh (``t_f`` biased by the mesh),
:func:`detect_structure` reads the arcs off it, :func:`refine` optimizes the
switching times of that structure to high accuracy.

Units: times in s, ``q`` in rad or m, ``v`` in rad/s or m/s, ``tau`` in N*m or N.

The modules log to ``logging.getLogger("ocp.core.<module>")``, under the ``"ocp"`` logger.
"""

from .direct import DirectSolution, solve_direct
from .guess import Guess, default_guess, estimate_tf
from .multistart import LocalOptimum, OcpResult, mesh_study, solve
from .problem import ProblemDefinitionError, TimeOptimalProblem
from .refine import RefinedSolution, refine
from .resimulation import PhaseMotion, dop853_flow, integrate_phases
from .structure import Arc, ArcKind, StructureError, detect_structure, pattern

__all__ = [
    "Arc",
    "ArcKind",
    "DirectSolution",
    "Guess",
    "LocalOptimum",
    "OcpResult",
    "PhaseMotion",
    "ProblemDefinitionError",
    "RefinedSolution",
    "StructureError",
    "TimeOptimalProblem",
    "default_guess",
    "detect_structure",
    "dop853_flow",
    "estimate_tf",
    "integrate_phases",
    "mesh_study",
    "pattern",
    "refine",
    "solve",
    "solve_direct",
]
