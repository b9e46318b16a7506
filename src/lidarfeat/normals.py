"""Normals: unit normal, length and midpoint of every segment of the smoothed contours."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._kernel import kernel

__all__ = ["Segments", "segment_normals", "line_residual"]


@dataclass(frozen=True)
class Segments:
    """The segments between consecutive points of the contours.

    Segment k joins point k to point k+1; only those with both points in
    one contour are used. All arrays have n-1 rows for n points.

    Attributes
    ----------
    normal : ndarray, shape (n-1, 2)
        Unit normal, on the sensor's side of the surface.
    length : ndarray, shape (n-1,)
        Segment length, metres.
    midpoint : ndarray, shape (n-1, 2)
        Segment midpoint, metres.
    """

    normal: np.ndarray
    length: np.ndarray
    midpoint: np.ndarray


def segment_normals(points: np.ndarray) -> Segments:
    """Normals of the segments between consecutive `points`.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        Smoothed points in beam order, metres.

    Returns
    -------
    Segments

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.array([[2.0, -1.0], [2.0, 0.0], [2.0, 1.0]])
    >>> seg = segment_normals(pts)
    >>> seg.normal.tolist(), seg.length.tolist()
    ([[-1.0, 0.0], [-1.0, 0.0]], [1.0, 1.0])
    """
    return Segments(*segment_kernel(np.ascontiguousarray(points, dtype=np.float64)))


@kernel
def segment_kernel(points):
    m = max(points.shape[0] - 1, 0)
    normal = np.zeros((m, 2))
    length = np.zeros(m)
    midpoint = np.empty((m, 2))
    for k in range(m):
        dx = points[k + 1, 0] - points[k, 0]
        dy = points[k + 1, 1] - points[k, 1]
        # A square root and one division, not hypot and two: coordinates of
        # a scan are far from overflowing, and hypot costs several times more.
        length[k] = np.sqrt(dx * dx + dy * dy)
        # Beams sweep counter-clockwise, so the tangent turned left faces the
        # sensor. A segment of zero length (two identical returns) weighs
        # nothing in a window and keeps a zero normal.
        if length[k] > 0:
            per = 1.0 / length[k]
            normal[k, 0] = -dy * per
            normal[k, 1] = dx * per
        midpoint[k, 0] = points[k, 0] + 0.5 * dx
        midpoint[k, 1] = points[k, 1] + 0.5 * dy
    return normal, length, midpoint


@kernel
def line_residual(sxx, sxy, syy):
    """Residual sum of squares of the total-least-squares line of points with centred
    second moments `sxx`, `sxy`, `syy`: the scatter's smaller eigenvalue, at least 0.

    Examples
    --------
    >>> round(line_residual(2.0, 0.0, 0.5), 6)
    0.5
    """
    return max(0.5 * (sxx + syy) - np.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy), 0.0)
