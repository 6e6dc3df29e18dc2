"""The joint-space mass matrix M(q) as a full symmetric array.

Pinocchio's CRBA computes the upper triangle of M; the Python binding of ``pin.crba`` in pin 4.1
also returns the lower one, the C++ routine leaves it as it was. Every caller that solves with M or
takes its blocks needs both, so the lower triangle is copied from the upper one here whatever the
binding returns.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

__all__ = ["mass_matrix", "mirror_upper"]


def mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """M(q), kg·m² / kg, shape (nv, nv), symmetric (a new array; ``data.M`` is updated by CRBA).

    The lower triangle is copied from the upper one (the same values as ``triu(M) + triu(M, 1)ᵀ``, at
    a quarter of its cost on 2-7 joints).
    """
    return mirror_upper(np.array(pin.crba(model, data, q)))


def mirror_upper(M: np.ndarray) -> np.ndarray:
    """``M`` (square, modified in place and returned) with its strict lower triangle replaced by the
    transpose of its upper one: the full matrix from Pinocchio routines that compute only the upper
    triangle (``crba``, ``computeMinverse``)."""
    lower = _strictly_lower(M.shape[0])
    M[lower] = M.T[lower]
    return M


@functools.lru_cache(maxsize=None)
def _strictly_lower(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.tril_indices(n, -1)
