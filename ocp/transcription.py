"""Exact minimum-time point-to-point motions under box torque bounds (façade of :mod:`ocp.core`).

The solver core now lives in the package :mod:`ocp.core`, one concept per
module (problem, guess, direct, structure, refine, multistart, ...); see its
docstring for the pipeline and the units.  This module re-exports the public
names it always had, so ``from ocp.transcription import solve, refine, ...``
keeps working; new code should import from :mod:`ocp.core`.
"""

from __future__ import annotations

from .core import (
    Arc,
    ArcKind,
    DirectSolution,
    Guess,
    LocalOptimum,
    OcpResult,
    ProblemDefinitionError,
    RefinedSolution,
    StructureError,
    TimeOptimalProblem,
    default_guess,
    detect_structure,
    estimate_tf,
    mesh_study,
    pattern,
    refine,
    solve,
    solve_direct,
)

__all__ = [
    "Arc",
    "ArcKind",
    "DirectSolution",
    "Guess",
    "LocalOptimum",
    "OcpResult",
    "ProblemDefinitionError",
    "RefinedSolution",
    "StructureError",
    "TimeOptimalProblem",
    "default_guess",
    "detect_structure",
    "estimate_tf",
    "mesh_study",
    "pattern",
    "refine",
    "solve",
    "solve_direct",
]
