"""Localization: position, kind and covariance of each candidate (Förstner's two estimates).

From the window sums of a candidate, two least-squares points are solved in
closed form:

- the junction (``"corner"``) minimises sum l_k (n_k . (x - m_k))^2: the
  point closest to every tangent line, i.e. ``A x = sum l n n^T m``. It
  recovers a corner's vertex although no beam hit it;
- the circle centre (``"circle"``) minimises sum l_k (t_k . (x - m_k))^2:
  the point closest to every normal line, ``B x = sum l t t^T m`` with
  ``B = (sum l) I - A``: the centre of a trunk or pillar.

The feature takes the one with the smaller residual. Candidates whose
point lies further than ``MAX_OFFSET`` radii from the window centre, or
whose system is singular, are dropped: their position is not determined
by the data in the window.

The covariance is the least-squares one, ``v * l_eff * M^-1`` with M the
normal matrix (A or B), v the residual variance per unit length and l_eff
the length over which residuals are correlated: the segment length, or the
smoothing length when that is longer, since smoothing makes neighbouring
normals share their noise. ``docs/covariance.md`` shows the NEES check.
"""

from __future__ import annotations

import numpy as np

from .config import Config
from .features import Features
from .smoothing import smoothing_length
from .tensor import Candidates

__all__ = ["localize", "CORRELATION_FACTOR", "MAX_OFFSET"]

#: A feature's point may lie at most this many window radii from the window
#: centre: a trunk's centre lies a radius behind its surface, and a point
#: further out is not determined by the data in the window.
MAX_OFFSET = 1.5

#: Residuals of smoothed contours are correlated over about this many
#: smoothing lengths (calibrated by NEES on simulated corners, see
#: docs/covariance.md).
CORRELATION_FACTOR = 2.0


def localize(candidates: Candidates, config: Config):
    """Positions, kinds and covariances of `candidates`.

    Parameters
    ----------
    candidates : Candidates
    config : Config
        Uses `sigma_r` and `beta` (the smoothing length).

    Returns
    -------
    features : Features
        One per candidate kept, in the same order.
    kept : ndarray of int
        Indices of the kept candidates.
    """
    s = candidates.sums
    rho = candidates.scale
    arc = s[:, 0]
    a, b, d = s[:, 1], s[:, 2], s[:, 3]
    corner, corner_res = _solve2(a, b, d, s[:, 6], s[:, 7], s[:, 8])
    circle, circle_res = _solve2(arc - a, -b, arc - d, s[:, 4] - s[:, 6], s[:, 5] - s[:, 7],
                                 s[:, 9] - s[:, 8])
    is_corner = corner_res <= circle_res
    x = np.where(is_corner[:, None], corner, circle)
    res = np.where(is_corner, corner_res, circle_res)
    ma = np.where(is_corner, a, arc - a)
    mb = np.where(is_corner, b, -b)
    md = np.where(is_corner, d, arc - d)

    n_pts = candidates.points
    spacing = arc / np.maximum(n_pts - 1, 1)
    l_eff = np.maximum(spacing, CORRELATION_FACTOR * smoothing_length(config, config.sigma_r))
    # Two coordinates are fitted; a noise floor keeps noise-free data finite.
    dof = np.maximum(n_pts - 2, 1) / np.maximum(n_pts, 1)
    v = np.maximum(res / (arc * dof), (0.1 * config.sigma_r) ** 2)
    det = ma * md - mb * mb
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = v * l_eff / det
    cov = np.empty((len(candidates), 2, 2))
    cov[:, 0, 0] = scale * md
    cov[:, 0, 1] = cov[:, 1, 0] = -scale * mb
    cov[:, 1, 1] = scale * ma

    ok = (np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(cov), axis=(1, 2))
          & (np.einsum("ij,ij->i", x, x) < (MAX_OFFSET * rho)**2) & (det > 0))
    kept = np.flatnonzero(ok)
    feats = Features(xy=candidates.centre[kept] + x[kept], scale=rho[kept].copy(),
                     strength=candidates.strength[kept].copy(), cov=cov[kept],
                     kind=np.where(is_corner[kept], "corner", "circle"))
    return feats, kept


def _solve2(a, b, d, ux, uy, c0):
    """Solve [[a, b], [b, d]] x = u per row; also the residual x^T M x - 2 x^T u + c0."""
    det = a * d - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        x0 = (d * ux - b * uy) / det
        x1 = (a * uy - b * ux) / det
    res = c0 - (x0 * ux + x1 * uy)  # at the optimum x^T M x = x^T u
    return np.column_stack((x0, x1)), np.maximum(res, 0.0)
