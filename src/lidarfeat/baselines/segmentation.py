"""Breakpoint segmentation of a scan into runs of returns from one surface.

The classical detectors start here: the adaptive breakpoint detector of
Borges & Aldon (2004) splits the scan wherever two consecutive returns lie
further apart than a surface seen at a grazing angle ``lambda`` could put
them, plus three standard deviations of range noise:

    D_max = r_prev * sin(dphi) / sin(lambda - dphi) + 3 sigma_r

with ``dphi`` the bearing difference of the two returns (so a no-return in
between widens the allowance, and ``dphi >= lambda`` always splits).
"""

from __future__ import annotations

import numpy as np

from ..scan import Scan

__all__ = ["breakpoint_segments"]


def breakpoint_segments(scan: Scan, *, grazing: float = np.radians(10.0),
                        sigma_r: float = 0.01, min_points: int = 1) -> np.ndarray:
    """Runs of consecutive returns that belong to one surface.

    Parameters
    ----------
    scan : Scan
    grazing : float, default 10 degrees
        The shallowest angle (radians) between beam and surface at which a
        surface is still followed; larger jumps start a new run.
    sigma_r : float, default 0.01
        Range noise, metres.
    min_points : int, default 1
        Runs with fewer returns are dropped.

    Returns
    -------
    ndarray of int, shape (S, 2)
        ``[start, stop)`` indices into ``scan.ranges`` of each run, in order.

    Examples
    --------
    A wall at 2 m with a post 1 m in front of it in the middle:

    >>> import numpy as np
    >>> from lidarfeat import Scan
    >>> r = np.full(21, 2.0); r[9:12] = 1.0
    >>> scan = Scan.from_ranges(r, angle_min=-0.2, angle_increment=0.02)
    >>> breakpoint_segments(scan).tolist()
    [[0, 9], [9, 12], [12, 21]]
    """
    n = len(scan)
    if n == 0:
        return np.empty((0, 2), dtype=np.int64)
    xy = scan.xy
    gap = np.hypot(*np.diff(xy, axis=0).T)
    dphi = np.diff(scan.angles)
    with np.errstate(divide="ignore", invalid="ignore"):
        allowed = scan.ranges[:-1] * np.sin(dphi) / np.sin(grazing - dphi) + 3.0 * sigma_r
    split = (dphi >= grazing) | (gap > allowed)
    starts = np.r_[0, np.flatnonzero(split) + 1]
    stops = np.r_[starts[1:], n]
    keep = stops - starts >= min_points
    return np.column_stack((starts[keep], stops[keep])).astype(np.int64)
