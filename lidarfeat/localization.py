"""Localization: position and kind of each candidate (Förstner's two estimates).

From the window sums of a candidate, two least-squares points are solved in
closed form:

- the junction (``"corner"``) minimises sum l_k (n_k . (x - m_k))^2: the
  point closest to every tangent line, i.e. ``A x = sum l n n^T m``. It
  recovers a corner's vertex although no beam hit it;
- the circle centre (``"circle"``) minimises sum l_k (t_k . (x - m_k))^2:
  the point closest to every normal line, ``B x = sum l t t^T m`` with
  ``B = (sum l) I - A``: the centre of a trunk or pillar.

The feature is a circle when the circle's residual is less than
``1 / CIRCLE_EVIDENCE`` of the junction's, a corner otherwise. Candidates whose
point lies further than ``MAX_OFFSET`` radii from the window centre, or
whose system is singular, are not features: their position is not
determined by the data in the window.
"""

from __future__ import annotations

import numba
import numpy as np

from .tensor import Candidates

__all__ = ["localize", "solve_window", "MAX_OFFSET", "CIRCLE_EVIDENCE"]

#: How many times better the circle must fit than the junction for a feature
#: to be a circle. Smoothing rounds a corner into a short arc that fits a
#: circle nearly as well; without this margin such features flip kind (and
#: position, by the arc's radius) from scan to scan. 2 raised Intel k=1
#: repeatability from 0.762 to 0.773 and office corner recall to 1.0, at a
#: cost of 0.003 in park trunk recall (docs/tuning.md).
CIRCLE_EVIDENCE = 2.0

#: A feature's point may lie at most this many window radii from the window
#: centre: a trunk's centre lies a radius behind its surface, and a point
#: further out is not determined by the data in the window.
MAX_OFFSET = 1.5


def localize(candidates: Candidates):
    """Positions and kinds of `candidates`.

    Parameters
    ----------
    candidates : Candidates

    Returns
    -------
    xy : ndarray, shape (K, 2)
        Positions, metres (NaN where not valid).
    corner : ndarray of bool, shape (K,)
        True for a junction (``"corner"``), False for a circle centre.
    valid : ndarray of bool, shape (K,)
        Whether the candidate's position is determined by its window.

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import Config
    >>> from lidarfeat.normals import segment_normals
    >>> from lidarfeat.tensor import window_candidates
    >>> a = np.radians(np.arange(-60.0, 60.5, 1.0))
    >>> ring = np.c_[3.0 - 0.3 * np.cos(a), 0.3 * np.sin(a)]  # front of a trunk
    >>> bounds = np.array([[0, len(ring)]])
    >>> c = window_candidates(ring, segment_normals(ring), bounds, Config(scales=(0.3,)))
    >>> xy, corner, valid = localize(c)
    >>> np.round(xy[valid], 3).tolist(), corner[valid].tolist()
    ([[3.0, 0.0]], [False])
    """
    xy, corner, valid = localize_kernel(candidates.centre, candidates.scale, candidates.sums,
                                  MAX_OFFSET)
    return xy, corner, valid


@numba.njit(cache=True)
def solve_window(sums, corner):
    """The junction (`corner`) or circle point of window `sums`, relative to their origin.

    Returns ``(x, y, residual, ok)``; see :data:`lidarfeat.tensor.N_SUMS`
    for the layout of `sums`.
    """
    arc, a, b, d = sums[0], sums[1], sums[2], sums[3]
    if corner:
        ma, mb, md = a, b, d
        ux, uy, c0 = sums[6], sums[7], sums[8]
    else:
        ma, mb, md = arc - a, -b, arc - d
        ux, uy, c0 = sums[4] - sums[6], sums[5] - sums[7], sums[9] - sums[8]
    det = ma * md - mb * mb
    if not det > 1e-12 * max(ma * md, 1e-300):
        return np.nan, np.nan, np.inf, False
    x = (md * ux - mb * uy) / det
    y = (ma * uy - mb * ux) / det
    # At the optimum x^T M x = x^T u, so the residual is c0 - x^T u.
    return x, y, max(c0 - (x * ux + y * uy), 0.0), True


@numba.njit(cache=True)
def localize_kernel(centre, scale, sums, max_offset):
    k = scale.shape[0]
    xy = np.full((k, 2), np.nan)
    corner = np.zeros(k, dtype=np.bool_)
    valid = np.zeros(k, dtype=np.bool_)
    for i in range(k):
        cx, cy, cres, cok = solve_window(sums[i], True)
        ox, oy, ores, ook = solve_window(sums[i], False)
        is_corner = cok and (not ook or cres <= CIRCLE_EVIDENCE * ores)
        x, y = (cx, cy) if is_corner else (ox, oy)
        corner[i] = is_corner
        if (cok or ook) and x * x + y * y < (max_offset * scale[i]) ** 2:
            valid[i] = True
            xy[i, 0] = centre[i, 0] + x
            xy[i, 1] = centre[i, 1] + y
    return xy, corner, valid
