"""Contours: runs of consecutive returns that lie on one surface.

Consecutive returns join when the distance between them is below what a
surface seen at the grazing angle ``join_angle`` would give at that range
(the adaptive breakpoint rule of Borges & Aldon, 2004), plus five range
noise deviations. A fixed threshold would break distant walls, whose
returns spread apart with range, or merge separate objects close by. A
no-return between two returns always breaks the contour.
"""

from __future__ import annotations

import numpy as np

from .config import Config
from .scan import Scan

__all__ = ["find_contours"]


def find_contours(scan: Scan, config: Config) -> np.ndarray:
    """Split the valid returns of `scan` into contours.

    Parameters
    ----------
    scan : Scan
    config : Config
        Uses `join_angle`, `join_min`, `sigma_r` and `min_contour_points`.

    Returns
    -------
    ndarray of int, shape (C, 2)
        ``[start, stop)`` indices into the scan's valid returns, one row per
        contour of at least `min_contour_points` returns, in beam order.

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import Config, Scan
    >>> r = np.r_[np.full(10, 2.0), np.full(10, 4.0), np.nan, np.full(10, 4.0)]
    >>> scan = Scan.from_ranges(r, angle_min=-0.3, angle_increment=0.01)
    >>> find_contours(scan, Config(sigma_r=0.01)).tolist()
    [[0, 10], [10, 20], [20, 30]]
    """
    n = len(scan)
    if n == 0:
        return np.empty((0, 2), dtype=np.int64)
    xy = scan.xy
    gap = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    dphi = np.diff(scan.angles)
    near = np.minimum(scan.ranges[:-1], scan.ranges[1:])
    with np.errstate(invalid="ignore"):
        limit = near * np.sin(dphi) / np.sin(np.maximum(config.join_angle - dphi, 1e-6))
    limit = np.maximum(limit + 5.0 * config.sigma_r, config.join_min)
    joined = (gap <= limit) & (np.diff(scan.beam) == 1)
    cuts = np.flatnonzero(~joined) + 1
    starts = np.r_[0, cuts]
    stops = np.r_[cuts, n]
    keep = stops - starts >= config.min_contour_points
    return np.column_stack((starts[keep], stops[keep])).astype(np.int64)
