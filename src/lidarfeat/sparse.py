"""Sparse objects: far trunks and poles hit by two or three beams, too few for a window.

With ``Config(sparse_objects=True)`` a contour shorter than
``min_contour_points`` becomes a ``"circle"`` feature when it stands clear of
everything behind it and is the size of a trunk:

- the beams either side of it return from more than ``CLEARANCE`` further
  away, or return nothing (not the edge of the field of view; see
  :func:`lidarfeat.contours.free_ends`);
- the spacing ``s`` of its returns is at most ``MAX_SPACING``, so that it
  can be placed to about ``s / sqrt(12)``;
- its apparent radius ``n s / 2`` (``n`` returns cover a width of about
  ``n s``) is at least ``MIN_RADIUS``: a chair leg or a stray return
  nearby is smaller.

The circle centre lies behind the returns' centroid, along its bearing, by
the mean of ``sqrt(R^2 - y^2)`` over the returns (``R`` the apparent radius,
``y`` a return's offset across the bearing). Where the object's width lies
between the returns is unknown to within one spacing, so the covariance is
``s^2 / 12`` across the bearing, and along it ``s^2 / 12`` carried through
that depth plus ``sigma_r^2 / n``.
The structure tensor of two or three returns is degenerate, so these
features have strength 0; their scale is the apparent radius.

It is off by default. On Victoria Park it raised the share of the tree
detector's trunks we find from 0.20 to 0.49, and k = 5 repeatability from
0.911 to 0.950 at 2.4 -> 5.2 features per scan; in the simulated park 99 %
of these features lie within 10 cm of a trunk centre (NEES about 1), and
its precision rose from 0.948 / 0.901 to 0.960 / 0.931 at 0.5 / 1 degree.
Elsewhere most of them are clutter seen far off: Intel k = 1
0.801 -> 0.789, freiburg-campus k = 5 0.504 -> 0.456 (docs/tuning.md,
step 24).
"""

from __future__ import annotations

import numpy as np

from ._kernel import kernel
from .config import Config
from .contours import contour_kernel, free_ends
from .features import Features
from .params import params_of, scan_noise
from .scan import Scan

__all__ = ["sparse_circles", "CLEARANCE", "MAX_SPACING", "MIN_RADIUS"]

#: The beams either side of a sparse object return from more than this many
#: metres further away (or nothing): it stands clear of its background.
CLEARANCE = 1.0

#: Largest spacing of a sparse object's returns, metres.
MAX_SPACING = 0.2

#: Smallest apparent radius of a sparse object, metres.
MIN_RADIUS = 0.1


def sparse_circles(scan: Scan, config: Config) -> Features:
    """The sparse objects of `scan` as circle features (whatever ``config.sparse_objects`` says).

    Parameters
    ----------
    scan : Scan
    config : Config
        Uses `join_angle`, `join_min`, `sigma_r` (estimated from the scan if
        None) and `min_contour_points`.

    Returns
    -------
    Features

    Examples
    --------
    A trunk of radius 0.15 m, 15 m away, seen at 0.5 degrees by three
    beams, placed 6 cm off with a deviation of about 4 cm:

    >>> import numpy as np
    >>> from lidarfeat import Config, simulate
    >>> world = simulate.World(np.empty((0, 2, 2)), [(15.0, 0.0, 0.15)])
    >>> scan = simulate.scan(world, (0.0, 0.0, 0.0), resolution=np.radians(0.5), noise=0.0)
    >>> len(scan.ranges)
    3
    >>> feats = sparse_circles(scan, Config(sigma_r=0.01))
    >>> feats.kind.tolist(), np.round(feats.xy, 2).tolist()
    (['circle'], [[15.06, 0.0]])
    >>> np.round(np.sqrt(np.linalg.eigvalsh(feats.cov[0])), 2).tolist()
    [0.04, 0.05]
    """
    params = params_of(config)
    xy, scale, cov = sparse_kernel(scan.ranges, scan.angles, scan.beam, scan.n_beams, params,
                                   scan_noise(params, scan.ranges, scan.angles, scan.beam))
    return Features(xy=xy, scale=scale, strength=np.zeros(len(scale)), cov=cov,
                    kind=np.full(len(scale), "circle"))


@kernel
def sparse_kernel(r, angles, beam, n_beams, p, noise):
    sigma, min_contour_points = noise.sigma, p.min_contour_points
    bounds = contour_kernel(r, angles, np.cos(angles), np.sin(angles), beam, p, noise, 2)
    clear = free_ends(r, beam, n_beams, bounds, CLEARANCE)
    k = 0
    xy = np.empty((bounds.shape[0], 2))
    scale = np.empty(bounds.shape[0])
    cov = np.empty((bounds.shape[0], 2, 2))
    for c in range(bounds.shape[0]):
        start, stop = bounds[c, 0], bounds[c, 1]
        n = stop - start
        if n >= min_contour_points:
            continue
        if not (clear[c, 0] and clear[c, 1]):
            continue
        cx, cy, mean_r = 0.0, 0.0, 0.0
        for i in range(start, stop):
            cx += r[i] * np.cos(angles[i]) / n
            cy += r[i] * np.sin(angles[i]) / n
            mean_r += r[i] / n
        spacing = mean_r * (angles[stop - 1] - angles[start]) / (n - 1)
        radius = 0.5 * n * spacing
        if spacing > MAX_SPACING or radius < MIN_RADIUS:
            continue
        norm = np.hypot(cx, cy)
        ux, uy = cx / norm, cy / norm
        # Each return lies sqrt(R^2 - y^2) in front of the centre, y its
        # offset across the bearing: that, not R, is how far behind the
        # centroid the centre is (and how it moves with R).
        depth, gain = 0.0, 0.0
        for i in range(start, stop):
            y = r[i] * (np.sin(angles[i]) * ux - np.cos(angles[i]) * uy)
            front = np.sqrt(max(radius * radius - y * y, 0.25 * radius * radius))
            depth += front / n
            gain += radius / front / n
        along = gain * gain * spacing * spacing / 12.0 + sigma * sigma / n
        across = spacing * spacing / 12.0
        xy[k, 0] = cx + depth * ux
        xy[k, 1] = cy + depth * uy
        scale[k] = radius
        cov[k, 0, 0] = along * ux * ux + across * uy * uy
        cov[k, 0, 1] = (along - across) * ux * uy
        cov[k, 1, 0] = cov[k, 0, 1]
        cov[k, 1, 1] = along * uy * uy + across * ux * ux
        k += 1
    return xy[:k], scale[:k], cov[:k]
