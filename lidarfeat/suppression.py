"""Suppression: scale-space non-maximum suppression of feature candidates.

A candidate survives when no stronger candidate, at any scale, has its
window centre within the candidate's own radius rho. Neighbouring features
that would confuse matching are thus reduced to the strongest one, while
two strong corners further apart than the smaller window both survive.
"""

from __future__ import annotations

import numpy as np

__all__ = ["suppress"]


def suppress(centre: np.ndarray, scale: np.ndarray, strength: np.ndarray) -> np.ndarray:
    """Indices of the candidates that survive, strongest first.

    Parameters
    ----------
    centre : ndarray, shape (K, 2)
        Window centres, metres.
    scale : ndarray, shape (K,)
        Window radii rho, metres.
    strength : ndarray, shape (K,)
        Feature strengths.

    Returns
    -------
    ndarray of int

    Examples
    --------
    >>> import numpy as np
    >>> c = np.array([[0.0, 0.0], [0.1, 0.0], [2.0, 0.0]])
    >>> suppress(c, np.array([0.2, 0.2, 0.2]), np.array([0.3, 0.5, 0.4])).tolist()
    [1, 2]
    """
    order = np.argsort(-strength, kind="stable")
    c = centre[order]
    d2 = np.sum((c[:, None, :] - c[None, :, :]) ** 2, axis=-1)
    stronger = np.tri(len(order), k=-1, dtype=bool)  # row i: candidates ranked above i
    beaten = np.any(stronger & (d2 < scale[order, None] ** 2), axis=1)
    return order[~beaten]
