"""Suppression: scale-space non-maximum suppression of feature candidates.

A candidate survives when no better-scoring candidate, at any scale, has its
window centre within the candidate's own radius rho, or its feature point
within half that radius. Neighbouring features that would confuse matching
are thus reduced to the best one, two windows that found the same trunk or
corner from different centres give one feature, and two strong corners
further apart than the smaller window both survive.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["suppress"]


def suppress(centre: np.ndarray, position: np.ndarray, scale: np.ndarray,
             score: np.ndarray) -> np.ndarray:
    """Indices of the candidates that survive, best score first.

    Parameters
    ----------
    centre : ndarray, shape (K, 2)
        Window centres, metres.
    position : ndarray, shape (K, 2)
        Feature points (junction or circle centre), metres.
    scale : ndarray, shape (K,)
        Window radii rho, metres.
    score : ndarray, shape (K,)
        What candidates are ranked by (the isotropy, see
        :mod:`lidarfeat.tensor`).

    Returns
    -------
    ndarray of int

    Examples
    --------
    >>> import numpy as np
    >>> c = np.array([[0.0, 0.0], [0.1, 0.0], [2.0, 0.0]])
    >>> suppress(c, c, np.array([0.2, 0.2, 0.2]), np.array([0.3, 0.5, 0.4])).tolist()
    [1, 2]
    """
    order = np.argsort(-np.asarray(score, dtype=np.float64), kind="stable")
    return order[suppress_kernel(np.asarray(centre, dtype=np.float64)[order],
                                 np.asarray(position, dtype=np.float64)[order],
                                 np.asarray(scale, dtype=np.float64)[order])]


@numba.njit(cache=True)
def suppress_kernel(centre, position, scale):
    """Mask of the candidates (sorted best first) with no better one within their radius."""
    k = scale.shape[0]
    keep = np.ones(k, dtype=np.bool_)
    for i in range(k):
        r2 = scale[i] * scale[i]
        for j in range(i):
            if ((centre[i, 0] - centre[j, 0]) ** 2 + (centre[i, 1] - centre[j, 1]) ** 2 < r2
                    or (position[i, 0] - position[j, 0]) ** 2
                    + (position[i, 1] - position[j, 1]) ** 2 < 0.25 * r2):
                keep[i] = False
                break
    return keep
