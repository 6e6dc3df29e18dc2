"""Compiled lifted-RK4 NLP kernels (:mod:`ocp.core.lifted`) with the ZNW engine's cache and compiler.

Importing this module registers :func:`znw_pin.compiled.cache_dir` and
:func:`znw_pin.compiled.compile_library` with :mod:`ocp.core.lifted` (the core itself imports
nothing above NumPy/SciPy/CasADi), so kernels are compiled to C once per system and cached on disk.
"""

from __future__ import annotations

from znw_pin.compiled import cache_dir, compile_library

from .core.lifted import (  # noqa: F401 - re-exports
    LiftedNlp,
    StepKernel,
    StepMap,
    compiled_enabled,
    kernel_stats,
    lifted_nlp,
    register_compiler,
    stage_guess,
    step_kernel,
)

register_compiler(cache_dir, compile_library)

__all__ = ["LiftedNlp", "StepKernel", "StepMap", "compiled_enabled", "kernel_stats", "lifted_nlp", "stage_guess",
           "step_kernel"]
