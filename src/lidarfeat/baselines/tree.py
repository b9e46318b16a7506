"""Tree-trunk baseline for outdoor scans, after Guivant & Nebot's Victoria Park detector.

A trunk is a short cluster of consecutive returns standing in front of
whatever lies beside it: the scan is cut at range jumps, and a cluster is
kept when it is closer than both neighbours (or borders a no-return or the
end of the sweep), is shallow, and its angular width times its range fits a
trunk narrower than ``max_diameter``. The trunk diameter is that width; the
centre lies one radius behind the middle of the visible arc, on its bearing.
"""

from __future__ import annotations

import numpy as np

from ..features import Features
from ..scan import Scan

__all__ = ["TreeDetector"]


class TreeDetector:
    """Trunk centres and diameters from range-jump clusters.

    Parameters
    ----------
    max_range : float, default 75.0
        Returns at or beyond this range (metres) are ignored.
    jump : float, default 0.5
        Range difference (metres) between consecutive returns that starts a
        new cluster; a no-return between them does too.
    min_diameter, max_diameter : float, default 0.05, 1.0
        Accepted trunk diameters, metres.
    min_points : int, default 2
        Fewest returns on a trunk.
    max_depth : float, default 0.5
        Largest range spread inside a cluster, in trunk diameters (plus
        `jump`/4): a trunk is round, so its visible arc is shallow; a wall
        seen edge-on is deep.

    Notes
    -----
    ``scale`` of each feature is the trunk radius (half the diameter),
    ``strength`` its number of returns, ``kind`` is ``"tree"``. The
    diameter is ``range * (angular width + one beam)``: a trunk covering
    ``m`` beams spans about ``m`` beam intervals. Defaults were checked on
    simulated parks (:func:`lidarfeat.simulate.park_world`); see
    ``docs/evaluation.md``.

    Examples
    --------
    A trunk of 0.4 m diameter 5 m ahead, in front of a wall 10 m away:

    >>> import numpy as np
    >>> from lidarfeat import simulate
    >>> world = simulate.World(simulate.polygon([(10, -20), (10, 20)], closed=False),
    ...                        [[5.0, 0.0, 0.2]])
    >>> scan = simulate.scan(world, (0, 0, 0), resolution=np.radians(0.5), noise=0.0)
    >>> f = TreeDetector().detect(scan)
    >>> np.round(f.xy, 1).tolist(), bool(abs(2 * f.scale[0] - 0.4) < 0.05)
    ([[5.0, 0.0]], True)
    """

    name = "tree"

    def __init__(self, max_range: float = 75.0, jump: float = 0.5, min_diameter: float = 0.05,
                 max_diameter: float = 1.0, min_points: int = 2, max_depth: float = 0.5):
        if not 0 < min_diameter < max_diameter:
            raise ValueError(f"need 0 < min_diameter < max_diameter, got "
                             f"{min_diameter}, {max_diameter}")
        self.max_range = max_range
        self.jump = jump
        self.min_diameter = min_diameter
        self.max_diameter = max_diameter
        self.min_points = min_points
        self.max_depth = max_depth

    def detect(self, scan: Scan) -> Features:
        """Trunks of `scan`, sensor frame; ``scale`` is the radius."""
        inc = scan.angle_increment
        # The full sweep, with no-returns (and returns past max_range) as +inf,
        # so that "next to a no-return" is a range jump like any other.
        r = np.full(scan.n_beams, np.inf)
        keep = scan.ranges < self.max_range
        r[scan.beam[keep]] = scan.ranges[keep]
        if not np.isfinite(r).any() or inc <= 0:
            return Features.from_xy(np.empty((0, 2)), kind="tree")
        with np.errstate(invalid="ignore"):
            cut = ~(np.abs(np.diff(r)) <= self.jump)   # inf - inf is NaN: a cut too
        starts = np.r_[0, np.flatnonzero(cut) + 1]
        stops = np.r_[starts[1:], len(r)]
        valid = np.isfinite(r[starts])
        starts, stops = starts[valid], stops[valid]
        count = stops - starts
        # Closer than both neighbours: the beams just outside are further
        # (inf for a no-return or the sweep's end).
        padded = np.r_[np.inf, r, np.inf]
        before, after = padded[starts], padded[stops + 1]
        ranges = [r[a:b] for a, b in zip(starts, stops)]
        near = np.array([x.min() for x in ranges])
        far = np.array([x.max() for x in ranges])
        front = (before > far + self.jump) & (after > far + self.jump)
        mid = np.array([np.median(x) for x in ranges])
        diameter = mid * count * inc
        ok = (front & (count >= self.min_points) & (diameter >= self.min_diameter)
              & (diameter <= self.max_diameter)
              & (far - near <= self.max_depth * diameter + self.jump / 4))
        if not ok.any():
            return Features.from_xy(np.empty((0, 2)), kind="tree")
        bearing = scan.angle_min + inc * 0.5 * (starts[ok] + stops[ok] - 1)
        centre = near[ok] + diameter[ok] / 2
        xy = np.column_stack((centre * np.cos(bearing), centre * np.sin(bearing)))
        return Features.from_xy(xy, scale=diameter[ok] / 2, strength=count[ok].astype(float),
                                kind="tree")
