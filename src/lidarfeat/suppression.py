"""Suppression: scale-space non-maximum suppression of feature candidates.

Candidates are visited best first (:func:`rank_kernel`: by score; equal
scores, windows that hold the same segments, by scale and then by the range
of the window centre, an order that does not depend on which way the scan
turns). One survives when no better candidate
that survived, at any scale, has its window centre within ``CENTRE_RADIUS``
of the candidate's own radius rho, or its feature point within
``POINT_RADIUS`` of it. Two windows that found the same trunk or corner from
different centres thus give one feature, and two corners further apart than
the smaller window both survive.

Only survivors suppress (greedy non-maximum suppression). When a weaker
candidate could silence others too, a strong corner that silenced a window
next to it took every candidate within reach of that window with it, a
second corner 0.2-0.5 m further on included: Intel repeatability at k = 1
went 0.778 -> 0.801 at 4.85 -> 5.47 features per scan with survivors only,
0.768 -> 0.785 when both are thinned to one feature per 0.3 m
(docs/tuning.md).
"""

from __future__ import annotations

import numpy as np

from ._kernel import kernel

__all__ = ["suppress", "rank_kernel", "CENTRE_RADIUS", "POINT_RADIUS"]

#: A better survivor suppresses a candidate whose window centre lies within this
#: many of the candidate's radii. The paper's rule is 1: then a strong
#: corner silenced every weaker window whose disk reached it, also those
#: centred on another corner half a radius further on, and which of two
#: neighbours survived flipped from scan to scan. 0.5 (with
#: ``POINT_RADIUS`` 0.75) gave Intel 0.768 / 0.709 -> 0.777 / 0.718 at
#: 4.51 -> 4.75 features per scan, still 0.768 / 0.703 when thinned to one
#: feature per 0.3 m (docs/tuning.md).
CENTRE_RADIUS = 0.5

#: A better survivor suppresses a candidate whose feature point lies within this
#: many of the candidate's radii: two windows on one trunk or corner.
POINT_RADIUS = 0.75


def suppress(centre: np.ndarray, position: np.ndarray, scale: np.ndarray,
             score: np.ndarray) -> np.ndarray:
    """Indices of the candidates that survive, best first (see :func:`rank_kernel`).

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
    centre = np.asarray(centre, dtype=np.float64)
    scale = np.asarray(scale, dtype=np.float64)
    order = rank_kernel(np.asarray(score, dtype=np.float64), scale, centre)
    return order[suppress_kernel(centre[order], np.asarray(position, dtype=np.float64)[order],
                                 scale[order])]


@kernel
def rank_kernel(score, scale, centre):
    """Candidates by decreasing score; equal scores by increasing scale, then by increasing
    range of the window centre, then by index.

    One stable merge sort on the three keys at once: the same order as a
    stable argsort by each key in turn, but numba's own sort cost about 4 %
    of the first run's compile time.
    """
    k = score.shape[0]
    range2 = centre[:, 0] ** 2 + centre[:, 1] ** 2
    order = np.empty(k, dtype=np.int64)
    for i in range(k):
        order[i] = i
    spare = np.empty(k, dtype=np.int64)
    width = 1
    while width < k:
        # Merge the sorted runs [lo, mid) and [mid, hi), the left one first on ties.
        for lo in range(0, k, 2 * width):
            mid, hi = min(lo + width, k), min(lo + 2 * width, k)
            i, j = lo, mid
            for out in range(lo, hi):
                if j < hi and (i == mid or _ranks_before(order[j], order[i], score, scale,
                                                         range2)):
                    spare[out] = order[j]
                    j += 1
                else:
                    spare[out] = order[i]
                    i += 1
        order, spare = spare, order
        width *= 2
    return order


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _ranks_before(a, b, score, scale, range2):
    """Whether candidate `a` ranks strictly before candidate `b` (see :func:`rank_kernel`)."""
    if _less(-score[a], -score[b]):
        return True
    if _less(-score[b], -score[a]):
        return False
    if _less(scale[a], scale[b]):
        return True
    if _less(scale[b], scale[a]):
        return False
    return _less(range2[a], range2[b])


@kernel
def _less(x, y):
    """``x < y`` with NaN after every number, as NumPy sorts."""
    return x < y or (np.isnan(y) and not np.isnan(x))


@kernel
def suppress_kernel(centre, position, scale):
    """Mask of the candidates (sorted best first) with no better survivor near them."""
    k = scale.shape[0]
    keep = np.zeros(k, dtype=np.bool_)
    # Survivors are few (tens per scan, candidates hundreds): compare with
    # them only.
    survivors = np.empty(k, dtype=np.int64)
    n = 0
    for i in range(k):
        centre2 = (CENTRE_RADIUS * scale[i]) ** 2
        point2 = (POINT_RADIUS * scale[i]) ** 2
        near = False
        for s in range(n):
            j = survivors[s]
            if ((centre[i, 0] - centre[j, 0]) ** 2 + (centre[i, 1] - centre[j, 1]) ** 2 < centre2
                    or (position[i, 0] - position[j, 0]) ** 2
                    + (position[i, 1] - position[j, 1]) ** 2 < point2):
                near = True
                break
        if not near:
            keep[i] = True
            survivors[n] = i
            n += 1
    return keep
