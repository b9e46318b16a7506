"""Line/corner baseline: split-and-merge lines, corners where two lines meet.

The classical indoor landmark. Each breakpoint segment of the scan
(:func:`~.segmentation.breakpoint_segments`) is split recursively at the
return furthest from the chord while that distance exceeds a threshold
(iterative end-point fit), neighbouring pieces are merged back while one
line still fits them, and every piece with enough returns and length gets a
total-least-squares line. Where two consecutive lines of a segment meet at a
sharp enough angle, the corner is their intersection (which recovers the
vertex even though no beam hit it), with the covariance that the two line
fits imply.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..features import Features
from ..scan import Scan
from .segmentation import breakpoint_segments

__all__ = ["LineCornerDetector", "fit_line", "split_and_merge"]


def fit_line(xy: np.ndarray):
    """Total-least-squares line through points.

    Returns
    -------
    centroid : ndarray, shape (2,)
    direction : ndarray, shape (2,)
        Unit tangent.
    residuals : ndarray, shape (n,)
        Signed perpendicular distances of the points, metres.

    Examples
    --------
    >>> import numpy as np
    >>> c, t, res = fit_line(np.array([[0.0, 1.0], [1.0, 1.0], [2.0, 1.0]]))
    >>> c.tolist(), np.abs(t).tolist(), float(np.abs(res).max())
    ([1.0, 1.0], [1.0, 0.0], 0.0)
    """
    c = xy.mean(axis=0)
    d = xy - c
    _, vecs = np.linalg.eigh(d.T @ d)
    t = vecs[:, 1]
    normal = np.array([-t[1], t[0]])
    return c, t, d @ normal


def split_and_merge(xy: np.ndarray, threshold) -> list:
    """Pieces of a contour that a straight line fits to within `threshold`.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Consecutive points of one contour.
    threshold : float or ndarray, shape (n,)
        Largest distance (metres) of a point from its piece's line; an array
        gives each point its own (e.g. growing with range).

    Returns
    -------
    list of (int, int)
        ``[start, stop)`` of each piece, in order; consecutive pieces share
        their end point (the split point belongs to both lines).

    Examples
    --------
    An L of two arms:

    >>> import numpy as np
    >>> arm = np.linspace(0, 1, 11)
    >>> xy = np.r_[np.c_[arm, 0 * arm], np.c_[np.ones(10), arm[1:]]]
    >>> split_and_merge(xy, 0.02)
    [(0, 11), (10, 21)]
    """
    n = len(xy)
    thr = np.broadcast_to(np.asarray(threshold, dtype=np.float64), (n,))
    pieces, stack = [], [(0, n)]
    while stack:
        a, b = stack.pop()
        if b - a > 2:
            p, q = xy[a], xy[b - 1]
            e = q - p
            length = np.hypot(*e)
            d = xy[a:b] - p
            dist = (np.abs(e[0] * d[:, 1] - e[1] * d[:, 0]) / length if length > 0
                    else np.hypot(d[:, 0], d[:, 1]))
            k = int(np.argmax(dist - thr[a:b]))
            if dist[k] > thr[a + k] and 0 < k < b - a - 1:
                # Pushed right first so that pieces pop out left to right.
                stack.append((a + k, b))
                stack.append((a, a + k + 1))
                continue
        pieces.append((a, b))
    # Merge back neighbours a single line still fits (splitting at the
    # furthest point can cut a straight run that only its chord missed).
    merged = True
    while merged and len(pieces) > 1:
        merged = False
        for i in range(len(pieces) - 1):
            a, b = pieces[i][0], pieces[i + 1][1]
            _, _, res = fit_line(xy[a:b])
            if np.all(np.abs(res) <= thr[a:b]):
                pieces[i:i + 2] = [(a, b)]
                merged = True
                break
    return pieces


@dataclass(frozen=True)
class _Line:
    centroid: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray
    var_offset: float   # variance of the perpendicular offset, m^2
    var_angle: float    # variance of the direction, rad^2
    length: float
    lead: np.ndarray    # returns from the previous line's end to this one's start
    last: np.ndarray    # this line's last return


def _line(xy: np.ndarray, lead: np.ndarray, sigma_r: float) -> _Line:
    c, t, res = fit_line(xy)
    n = len(xy)
    var = max(float(res @ res) / max(n - 2, 1), sigma_r ** 2 / 4)
    along = (xy - c) @ t
    return _Line(c, t, np.array([-t[1], t[0]]), var / n, var / max(float(along @ along), 1e-12),
                 float(np.ptp(along)), lead, xy[-1])


class LineCornerDetector:
    """Corners where two split-and-merge lines meet.

    Parameters
    ----------
    split_distance : float, default 0.02
        Largest distance (metres) of a return from its line at zero range...
    split_per_metre : float, default 0.005
        ...growing by this much per metre of range (beam spacing and range
        noise both grow with range).
    min_points : int, default 3
        Fewest returns a line is fitted to (not counting the split points
        it shares with its neighbours).
    min_length : float, default 0.15
        Shortest line, metres.
    min_angle : float, default 45 degrees
        Smallest angle between the two lines of a corner (radians); nearly
        parallel lines give no corner and an ill-placed intersection.
    max_gap : float, default 0.3
        Largest distance (metres) from the intersection to the nearest
        return from the end of the first line to the start of the second:
        further means the lines do not really meet there. Consecutive lines
        of a segment are tried even when a piece too short to be a line lies
        between them (noise near a vertex often leaves one).
    grazing : float, default 10 degrees
        Breakpoint segmentation (see :func:`~.segmentation.breakpoint_segments`).
    sigma_r : float, default 0.01
        Range noise, metres: the floor of the line-fit noise and the
        segmentation allowance.

    Notes
    -----
    Defaults from a small sweep (``docs/evaluation.md``): every setting
    scored near-perfect precision and recall on the simulated offices of
    :func:`lidarfeat.evaluate.truth.demo_scenes`, so the Intel log's
    repeatability chose among them (which makes its Intel figures
    optimistic). ``scale`` of each corner is its shorter arm, ``strength``
    the sine of the angle between the lines, ``kind`` is ``"corner"``.

    Examples
    --------
    The four corners of a square room:

    >>> import numpy as np
    >>> from lidarfeat import simulate
    >>> f = LineCornerDetector().detect(simulate.square_room_scan(side=6.0, noise=0.01, rng=0))
    >>> sorted(np.round(np.abs(f.xy), 1).tolist())
    [[3.0, 3.0], [3.0, 3.0], [3.0, 3.0], [3.0, 3.0]]
    """

    name = "line-corner"

    def __init__(self, split_distance: float = 0.02, split_per_metre: float = 0.005,
                 min_points: int = 3, min_length: float = 0.15,
                 min_angle: float = np.radians(45.0), max_gap: float = 0.3,
                 grazing: float = np.radians(10.0), sigma_r: float = 0.01):
        if not 0 < min_angle <= np.pi / 2:
            raise ValueError(f"min_angle must be in (0, pi/2] radians, got {min_angle}")
        if min_points < 3:
            raise ValueError(f"min_points must be >= 3, got {min_points}")
        self.split_distance = split_distance
        self.split_per_metre = split_per_metre
        self.min_points = min_points
        self.min_length = min_length
        self.min_angle = min_angle
        self.max_gap = max_gap
        self.grazing = grazing
        self.sigma_r = sigma_r

    def lines(self, scan: Scan) -> list:
        """The fitted lines of each breakpoint segment, in order: a list of lists."""
        xy = scan.xy
        out = []
        for a, b in breakpoint_segments(scan, grazing=self.grazing, sigma_r=self.sigma_r,
                                        min_points=2 * self.min_points - 1):
            thr = self.split_distance + self.split_per_metre * scan.ranges[a:b]
            spans = split_and_merge(xy[a:b], thr)
            lines, since = [], a     # since: first return after the last line
            for i, (p, q) in enumerate(spans):
                # The split point both neighbours share lies on one of the two
                # surfaces only; in the other's fit it is an outlier that pulls
                # the line (and the corner) towards the vertex, so neither gets it.
                lo, hi = a + p + (i > 0), a + q - (i < len(spans) - 1)
                if hi - lo < self.min_points:
                    continue
                line = _line(xy[lo:hi], xy[since:lo + 1], self.sigma_r)
                if line.length >= self.min_length:
                    lines.append(line)
                    since = hi
            out.append(lines)
        return out

    def detect(self, scan: Scan) -> Features:
        """Corners of `scan` in its sensor frame."""
        xy, cov, scale, strength = [], [], [], []
        sin_min = np.sin(self.min_angle)
        for segment in self.lines(scan):
            for l1, l2 in zip(segment[:-1], segment[1:]):
                s = abs(l1.tangent[0] * l2.tangent[1] - l1.tangent[1] * l2.tangent[0])
                if s < sin_min:
                    continue
                normals = np.stack((l1.normal, l2.normal))
                x = np.linalg.solve(normals, [l1.normal @ l1.centroid, l2.normal @ l2.centroid])
                between = np.vstack((l1.last, l2.lead))
                if np.hypot(*(between - x).T).min() > self.max_gap:
                    continue
                # Each line's offset at x varies by its offset noise plus its
                # direction noise times the lever arm from its centroid.
                var = [l.var_offset + l.var_angle * float(l.tangent @ (x - l.centroid)) ** 2
                       for l in (l1, l2)]
                inv = np.linalg.inv(normals)
                xy.append(x)
                cov.append(inv @ np.diag(var) @ inv.T)
                scale.append(min(l1.length, l2.length))
                strength.append(s)
        if not xy:
            return Features.from_xy(np.empty((0, 2)), kind="corner")
        return Features.from_xy(np.array(xy), scale=np.array(scale),
                                strength=np.array(strength), cov=np.array(cov), kind="corner")
