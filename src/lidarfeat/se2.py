"""Poses in the plane, ``(x, y, theta)`` in metres and radians: composition, inverse, points.

Every function takes one pose of shape (3,) or many of shape (N, 3) and
broadcasts, so that a trajectory is handled in one call. A pose ``p`` of a
frame B in a frame A maps a point ``q`` given in B to ``R(theta) q + (x, y)``
in A.

Examples
--------
>>> import numpy as np
>>> a = np.array([1.0, 0.0, np.pi / 2])
>>> np.round(compose(a, [1.0, 0.0, 0.0]), 6).tolist()
[1.0, 1.0, 1.570796]
>>> np.round(compose(a, inverse(a)), 6).tolist()
[0.0, 0.0, 0.0]
"""

from __future__ import annotations

import numpy as np

__all__ = ["between", "compose", "inverse", "transform_points", "wrap"]


def wrap(angle):
    """Angles in radians wrapped to [-pi, pi).

    Examples
    --------
    >>> float(np.round(wrap(3 * np.pi / 2), 6))
    -1.570796
    """
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


def compose(a, b) -> np.ndarray:
    """Pose `b` (given in the frame of `a`) in the frame `a` is given in: ``a * b``."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack((a[..., 0] + c * b[..., 0] - s * b[..., 1],
                     a[..., 1] + s * b[..., 0] + c * b[..., 1],
                     wrap(a[..., 2] + b[..., 2])), axis=-1)


def inverse(p) -> np.ndarray:
    """The pose of the outer frame in the frame of `p`: ``p^-1``."""
    p = np.asarray(p, dtype=np.float64)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    return np.stack((-c * p[..., 0] - s * p[..., 1], s * p[..., 0] - c * p[..., 1],
                     wrap(-p[..., 2])), axis=-1)


def between(a, b) -> np.ndarray:
    """Pose `b` in the frame of `a`, both given in one frame: ``a^-1 * b``.

    Examples
    --------
    >>> np.round(between([0.0, 0.0, np.pi / 2], [1.0, 0.0, 0.0]), 6).tolist()
    [0.0, -1.0, -1.570796]
    """
    return compose(inverse(a), b)


def transform_points(pose, xy) -> np.ndarray:
    """Points ``(N, 2)`` given in the frame of `pose`, in the frame the pose is given in.

    Examples
    --------
    >>> transform_points([1.0, 2.0, np.pi], [[1.0, 0.0]]).round(6).tolist()
    [[0.0, 2.0]]
    """
    x, y, th = (float(v) for v in pose)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    c, s = np.cos(th), np.sin(th)
    return np.column_stack((c * xy[:, 0] - s * xy[:, 1] + x, s * xy[:, 0] + c * xy[:, 1] + y))
