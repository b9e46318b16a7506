"""Trajectory error against reference poses: ATE, RPE and pose NEES, on plain arrays.

A trajectory is an ``(N, 3)`` array of planar poses ``(x, y, theta)``
(metres, radians), row i estimating the same instant as row i of the
reference. Alignment is a separate, named step (:func:`align`) and every
metric says whether it applies it, as in evo: *aligned* ATE removes the
rigid SE(2) transform that best lays the estimate onto the reference (the
gauge freedom of SLAM); *unaligned* ATE only moves the estimate so that its
first pose is the reference's first pose, so drift from the start counts.
A reference of positions only (GPS) takes :func:`ate_positions`, after
:func:`interpolate` has put the estimate at the reference's times.
"""

from __future__ import annotations

import numpy as np

__all__ = ["align", "apply_transform", "ate", "ate_positions", "interpolate", "rpe",
           "pose_nees", "path_length"]


def _poses(poses, name: str) -> np.ndarray:
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} holds non-finite values")
    return p


def _pair(estimate, reference):
    est, ref = _poses(estimate, "estimate"), _poses(reference, "reference")
    if len(est) != len(ref):
        raise ValueError(f"estimate has {len(est)} poses but reference has {len(ref)}")
    if not len(est):
        raise ValueError("empty trajectory")
    return est, ref


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def apply_transform(transform, poses) -> np.ndarray:
    """Poses moved by the rigid transform ``(x, y, theta)``: ``T * pose`` for every row.

    Examples
    --------
    >>> apply_transform([1.0, 0.0, np.pi / 2], [[1.0, 0.0, 0.0]]).round(6).tolist()
    [[1.0, 1.0, 1.570796]]
    """
    x, y, th = (float(v) for v in transform)
    p = _poses(poses, "poses")
    c, s = np.cos(th), np.sin(th)
    return np.column_stack((c * p[:, 0] - s * p[:, 1] + x, s * p[:, 0] + c * p[:, 1] + y,
                            _wrap(p[:, 2] + th)))


def align(estimate, reference) -> np.ndarray:
    """The rigid transform ``(x, y, theta)`` that best lays `estimate` onto `reference`.

    Least squares over the positions (Horn/Umeyama without scale): the
    rotation comes from the cross-covariance of the centred positions, the
    translation from the centroids. Apply it with :func:`apply_transform`.

    Examples
    --------
    >>> ref = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    >>> est = apply_transform([2.0, -1.0, 0.3], ref)
    >>> t = align(est, ref)
    >>> round(float(t[2]), 6), bool(np.allclose(apply_transform(t, est), ref))
    (-0.3, True)
    """
    est, ref = _pair(estimate, reference)
    ce, cr = est[:, :2].mean(axis=0), ref[:, :2].mean(axis=0)
    a, b = est[:, :2] - ce, ref[:, :2] - cr
    # The angle maximising sum(b . R a): atan2 of the cross and dot sums.
    th = np.arctan2(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a * b))
    if len(est) == 1:  # no spread: align the single pose exactly
        th = float(_wrap(ref[0, 2] - est[0, 2]))
    c, s = np.cos(th), np.sin(th)
    t = cr - np.array([[c, -s], [s, c]]) @ ce
    return np.array([t[0], t[1], th])


def _start_transform(est, ref):
    """The transform that puts the first estimated pose on the first reference pose."""
    th = float(_wrap(ref[0, 2] - est[0, 2]))
    c, s = np.cos(th), np.sin(th)
    t = ref[0, :2] - np.array([[c, -s], [s, c]]) @ est[0, :2]
    return np.array([t[0], t[1], th])


def ate(estimate, reference, *, aligned: bool = True) -> float:
    """Absolute trajectory error: RMS distance between estimated and reference positions, m.

    Parameters
    ----------
    estimate, reference : array_like, shape (N, 3)
    aligned : bool, default True
        True: after the best rigid alignment (:func:`align`). False: after
        only putting the first estimated pose on the first reference pose.

    Examples
    --------
    >>> ref = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    >>> est = ref + [0.0, 0.1, 0.0]
    >>> round(ate(est, ref), 6), round(ate(est, ref, aligned=False), 6)
    (0.0, 0.0)
    >>> est = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.3, 0.0]])
    >>> round(ate(est, ref, aligned=False), 4)
    0.1732
    """
    est, ref = _pair(estimate, reference)
    moved = apply_transform(align(est, ref) if aligned else _start_transform(est, ref), est)
    return float(np.sqrt(np.mean(np.sum((moved[:, :2] - ref[:, :2]) ** 2, axis=1))))


def ate_positions(estimate, reference) -> float:
    """ATE against a reference of positions only (GPS), after the best SE(2) fit, metres.

    The rotation and translation that best lay the estimated positions onto
    the reference's (:func:`align`) are removed, then the RMS distance is
    taken; headings, where given, are not used.

    Parameters
    ----------
    estimate : array_like, shape (N, 2) or (N, 3)
    reference : array_like, shape (N, 2)
        Positions at the same instants; N >= 2.

    Examples
    --------
    >>> ref = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    >>> est = np.array([[5.0, 5.0], [5.0, 6.0], [5.0, 7.0]])  # the same path, rotated and moved
    >>> round(ate_positions(est, ref), 9)
    0.0
    """
    est, ref = (np.asarray(a, dtype=np.float64) for a in (estimate, reference))
    if est.ndim != 2 or est.shape[1] not in (2, 3) or ref.ndim != 2 or ref.shape[1] != 2:
        raise ValueError(f"estimate must have shape (N, 2) or (N, 3) and reference (N, 2), "
                         f"got {est.shape} and {ref.shape}")
    if len(est) < 2:
        raise ValueError(f"positions alone fix no rotation: need 2 or more, got {len(est)}")
    # Zero headings: with two or more positions align() uses the positions alone.
    est, ref = (np.column_stack((a[:, :2], np.zeros(len(a)))) for a in (est, ref))
    return ate(est, ref)


def interpolate(stamps, poses, times) -> np.ndarray:
    """The poses at `times`, linear in position and along the shorter arc in heading.

    Parameters
    ----------
    stamps : array_like, shape (K,)
        Times of `poses`, increasing (seconds).
    poses : array_like, shape (K, 3)
    times : array_like, shape (M,)
        Within ``[stamps[0], stamps[-1]]``.

    Raises
    ------
    ValueError
        If `stamps` do not increase or a time lies outside them.

    Examples
    --------
    >>> poses = np.array([[0.0, 0.0, 3.0], [2.0, 0.0, -3.0]])
    >>> interpolate([0.0, 1.0], poses, [0.5]).round(4).tolist()  # heading through pi
    [[1.0, 0.0, -3.1416]]
    """
    t = np.asarray(stamps, dtype=np.float64).ravel()
    p = _poses(poses, "poses")
    at = np.asarray(times, dtype=np.float64).ravel()
    if len(t) != len(p) or not len(t):
        raise ValueError(f"{len(t)} stamps for {len(p)} poses")
    if np.any(np.diff(t) <= 0):
        raise ValueError("stamps must increase")
    if len(at) and (at.min() < t[0] or at.max() > t[-1]):
        raise ValueError(f"times {at.min():g}..{at.max():g} reach outside the stamps "
                         f"{t[0]:g}..{t[-1]:g}")
    heading = np.unwrap(p[:, 2])
    return np.column_stack((np.interp(at, t, p[:, 0]), np.interp(at, t, p[:, 1]),
                            _wrap(np.interp(at, t, heading))))


def path_length(poses) -> np.ndarray:
    """Distance travelled up to each pose, metres (0 at the first).

    Examples
    --------
    >>> path_length([[0, 0, 0], [3, 4, 0], [3, 5, 0]]).tolist()
    [0.0, 5.0, 6.0]
    """
    p = _poses(poses, "poses")
    return np.r_[0.0, np.cumsum(np.hypot(*np.diff(p[:, :2], axis=0).T))]


def _between(a, b):
    """Pose of each `b` row in the frame of the matching `a` row, (K, 3)."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    d = b[:, :2] - a[:, :2]
    return np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1],
                            _wrap(b[:, 2] - a[:, 2])))


def rpe(estimate, reference, delta: float = 1.0) -> tuple[float, float]:
    """Relative pose error over `delta` metres of reference path: (translation m, rotation deg).

    Every pose i is paired with the first later pose j at least `delta`
    metres further along the reference path; the error is the difference of
    the relative motions ``(ref_i^-1 ref_j)^-1 (est_i^-1 est_j)``. Returns the
    RMS of its translation and of its rotation; no alignment is needed.
    NaN for both when the path is shorter than `delta`.

    Examples
    --------
    >>> ref = np.column_stack((np.arange(5.0), np.zeros(5), np.zeros(5)))
    >>> est = ref.copy(); est[:, 0] *= 1.1
    >>> [round(v, 6) for v in rpe(est, ref, delta=1.0)]
    [0.1, 0.0]
    """
    est, ref = _pair(estimate, reference)
    if not delta > 0:
        raise ValueError(f"delta must be > 0, got {delta}")
    s = path_length(ref)
    j = np.searchsorted(s, s + delta - 1e-9)
    i = np.flatnonzero(j < len(s))
    if not len(i):
        return float("nan"), float("nan")
    j = j[i]
    rel_ref, rel_est = _between(ref[i], ref[j]), _between(est[i], est[j])
    err = _between(rel_ref, rel_est)
    return (float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1)))),
            float(np.degrees(np.sqrt(np.mean(err[:, 2] ** 2)))))


def pose_nees(estimate, covariance, reference) -> np.ndarray:
    """NEES of each estimated pose against its 3x3 covariance: 3 on average when consistent.

    The error is the reference pose in the frame of the estimate,
    ``(R^T (t_ref - t_est), theta_ref - theta_est)``: the local coordinates
    in which GTSAM states a ``Pose2`` marginal covariance. No alignment:
    use it where the estimate is anchored to the reference frame (a prior
    on the first pose) and the truth is exact (simulation).

    Parameters
    ----------
    estimate, reference : array_like, shape (N, 3)
    covariance : array_like, shape (N, 3, 3)
        In the estimate's frame, order (x, y, theta).

    Returns
    -------
    ndarray, shape (N,)

    Examples
    --------
    >>> est = np.zeros((1, 3)); ref = np.array([[0.1, 0.0, 0.0]])
    >>> cov = np.diag([0.01, 0.01, 0.01])[None]
    >>> pose_nees(est, cov, ref).round(6).tolist()
    [1.0]
    """
    est, ref = _pair(estimate, reference)
    cov = np.asarray(covariance, dtype=np.float64)
    if cov.shape != (len(est), 3, 3):
        raise ValueError(f"covariance must have shape ({len(est)}, 3, 3), got {cov.shape}")
    err = _between(est, ref)
    return np.einsum("ni,ni->n", err, np.linalg.solve(cov, err[:, :, None])[:, :, 0])
