"""Registration of two sets of features: the pose of one scan in another's frame.

A stage above the detector: it takes the features of two scans (or plain
keypoint arrays from another detector) and finds the rigid motion between
them, in three steps.

1. *Candidate pairs.* Features pair only with features of the same kind
   whose strengths agree within :attr:`~RegistrationConfig.strength_ratio`.
   Without a prior, a pair must also share a distance to a nearby feature
   (a cheap constellation descriptor: the distances to the
   :attr:`~RegistrationConfig.descriptor_neighbours` nearest other features
   of the same scan); with a prior pose, it must pass a chi-square gate on
   the Mahalanobis distance under both features' covariances and the
   prior's.
2. *Consensus.* Two-point hypotheses (RANSAC over pairs of candidate pairs
   whose two distances agree) are scored by the number of source features
   that land near a target feature of their kind. The best one wins only
   if no hypothesis elsewhere (farther than twice the inlier radius, or
   more than 0.2 rad off) has nearly as much support: a symmetric corridor
   or a row of equal pillars gives several, and then registration says
   "no match" rather than pick one.
3. *Estimate.* Covariance-weighted Gauss-Newton on SE(2) over the
   Mahalanobis-gated mutual nearest pairs, each weighted by the inverse of
   the summed covariances of its two features; the inverse of the final
   information matrix is the pose covariance.

The prior only gates association; it is not part of the estimate, so a
registration can be combined with the odometry that gave the prior without
counting it twice.

Failure modes, each reported as ``success=False`` with a ``reason``: fewer
than :attr:`~RegistrationConfig.min_pairs` features on either side or in the
consensus ("too few"), a second hypothesis with nearly as much support
("ambiguous": symmetric corridors, repeated structure), a residual too large
for the covariances ("inconsistent").

Examples
--------
>>> import numpy as np
>>> target = np.array([[2.0, 0.0], [3.1, 1.7], [0.4, 2.2], [4.6, -1.3], [1.2, 4.1]])
>>> pose = np.array([0.3, -0.2, 0.1])
>>> c, s = np.cos(pose[2]), np.sin(pose[2])
>>> source = (target - pose[:2]) @ np.array([[c, -s], [s, c]])
>>> r = register(source, target)
>>> bool(r.success), np.round(r.pose, 6).tolist(), len(r.pairs)
(True, [0.3, -0.2, 0.1], 5)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .features import Features

__all__ = ["Registration", "RegistrationConfig", "mahalanobis2", "pose_jacobian", "refine",
           "register"]

#: Chi-square quantiles at 99 % for 2 and 3 degrees of freedom.
CHI2_2 = 9.21
CHI2_3 = 11.34


@dataclass(frozen=True)
class RegistrationConfig:
    """Parameters of :func:`register`, metres and radians.

    Parameters
    ----------
    default_sigma : float, default 0.05
        Isotropic position sigma, metres, of features without a usable
        covariance (plain arrays, external keypoints).
    min_sigma : float, default 0.01
        Floor on every feature's position sigma, metres: no feature is
        trusted to better than this (it bounds the weight of one pair).
    descriptor_neighbours : int, default 4
        Nearest other features whose distances form the descriptor.
    descriptor_tolerance : float, default 0.15
        Two distances agree within this, metres (descriptors and the
        two-point consistency test).
    min_separation : float, default 0.5
        The two points of a hypothesis lie at least this far apart, metres
        (closer ones give a poorly determined heading).
    inlier_radius : float, default 0.3
        A source feature supports a hypothesis when a target feature of its
        kind lies within this, metres.
    hypotheses : int, default 300
        Two-point hypotheses scored at most (sampled when there are more).
    min_pairs : int, default 3
        Pairs the final estimate needs.
    ambiguity_ratio : float, default 0.6
        No match when a distinct hypothesis has at least this share of the
        best one's support (and at least `min_pairs`). At 0.8, a corridor
        seen over a few door spacings let through shifts of one spacing
        (loop closures that are wrong by a door): over odometry seeds 1-3
        the SLAM ATE on ACES was 10.1 m at 0.8, 4.3 m at 0.6 and 5.5 m at
        0.5 (Intel 1.19 / 1.07 / 1.12 m).
    strength_ratio : float, default 2.0
        Two features pair only if the larger strength is at most this many
        times the smaller (``inf`` turns the test off). Features without a
        positive strength (plain arrays, external keypoints, sparse
        objects) are not tested. A junction's strength follows its angle
        and how much of its window its arms fill, a trunk's how much of the
        window it fills, and a small motion changes either little: pairs of
        unlike structures then no longer seed the two-point hypotheses.
        Compared with no test, without a prior, on consecutive keyframes of
        every shared log (``benchmarks/slam.py``), the share registered
        within 5 cm and 1 degree rose on each (Intel 0.154 -> 0.185, CSAIL
        0.044 -> 0.064), and 97-100 % of the pairs more than 0.5 m wrong
        were reported as failures (flirtlib Intel 0.947 -> 0.968). With a
        prior, in the SLAM front-end's alignments and loop closures against
        landmarks that keep the mean strength of their observations, the
        mean aligned ATE over odometry seeds 1-12 went from 0.25 to 0.21 m
        on Intel, 2.80 to 1.66 m on ACES and 3.39 to 2.89 m on CSAIL.
    gate_chi2 : float, default 9.21
        Chi-square gate of a pair (2 degrees of freedom, 99 %).
    max_rmse : float, default 0.2
        Largest RMS residual of an accepted registration, metres.
    iterations : int, default 8
        Gauss-Newton iterations.
    seed : int, default 0
        Seed of the hypothesis sampling (results are reproducible).

    Examples
    --------
    >>> RegistrationConfig(inlier_radius=0.2).inlier_radius
    0.2
    >>> RegistrationConfig(min_pairs=1)
    Traceback (most recent call last):
    ...
    ValueError: RegistrationConfig.min_pairs must be an integer >= 2, got 1
    """

    default_sigma: float = 0.05
    min_sigma: float = 0.01
    descriptor_neighbours: int = 4
    descriptor_tolerance: float = 0.15
    min_separation: float = 0.5
    inlier_radius: float = 0.3
    hypotheses: int = 300
    min_pairs: int = 3
    ambiguity_ratio: float = 0.6
    strength_ratio: float = 2.0
    gate_chi2: float = CHI2_2
    max_rmse: float = 0.2
    iterations: int = 8
    seed: int = 0

    def __post_init__(self):
        for name in ("default_sigma", "min_sigma", "descriptor_tolerance", "min_separation",
                     "inlier_radius", "gate_chi2", "max_rmse"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"RegistrationConfig.{name} must be a finite number > 0, "
                                 f"got {value!r}")
        for name, low in (("descriptor_neighbours", 1), ("hypotheses", 1), ("min_pairs", 2),
                          ("iterations", 1), ("seed", 0)):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= low):
                raise ValueError(f"RegistrationConfig.{name} must be an integer >= {low}, "
                                 f"got {value!r}")
        if isinstance(self.strength_ratio, bool) or not (
                isinstance(self.strength_ratio, (int, float)) and self.strength_ratio >= 1):
            raise ValueError("RegistrationConfig.strength_ratio must be a number >= 1 (inf "
                             f"for no test), got {self.strength_ratio!r}")
        if not 0 < self.ambiguity_ratio <= 1:
            raise ValueError("RegistrationConfig.ambiguity_ratio must be in (0, 1], "
                             f"got {self.ambiguity_ratio!r}")


@dataclass(frozen=True)
class Registration:
    """The result of :func:`register`.

    Attributes
    ----------
    pose : ndarray, shape (3,)
        ``(x, y, theta)`` of the source frame in the target frame (metres,
        radians); the best hypothesis, or the prior, when not successful.
    cov : ndarray, shape (3, 3)
        Covariance of `pose` (order x, y, theta; m^2, rad^2), stated in
        the target frame's axes; infinite diagonal when not successful.
    pairs : ndarray of int, shape (K, 2)
        Indices ``(source, target)`` of the matched features.
    success : bool
        False means "no match": see `reason`.
    rmse : float
        RMS distance of the matched pairs after registration, metres.
    reason : str
        Why it failed; empty on success.
    """

    pose: np.ndarray
    cov: np.ndarray
    pairs: np.ndarray
    success: bool
    rmse: float
    reason: str = field(default="")


@dataclass(frozen=True)
class _Set:
    xy: np.ndarray
    cov: np.ndarray
    kind: np.ndarray
    strength: np.ndarray


def _as_set(features, config: RegistrationConfig, name: str) -> _Set:
    if isinstance(features, Features):
        xy, cov, kind = features.xy, features.cov.copy(), features.kind
        strength = features.strength
    else:
        try:
            xy = np.asarray(features, dtype=np.float64)
        except TypeError:
            xy = np.empty(())
        except ValueError as error:  # ragged, or not numbers
            raise ValueError(f"{name} must be Features or an (N, 2) array: {error}") from None
        if xy.ndim == 0:
            raise TypeError(f"{name} must be Features or an (N, 2) array, got "
                            f"{type(features).__name__}")
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"{name} must be Features or an (N, 2) array, got shape {xy.shape}")
        cov = np.full((len(xy), 2, 2), np.nan)
        kind = np.full(len(xy), "keypoint")
        strength = np.full(len(xy), np.nan)
    if not np.all(np.isfinite(xy)):
        raise ValueError(f"{name} holds non-finite positions")
    bad = ~np.all(np.isfinite(cov.reshape(-1, 4)), axis=1)
    cov[bad] = config.default_sigma ** 2 * np.eye(2)
    cov = cov + config.min_sigma ** 2 * np.eye(2)
    return _Set(xy, cov, np.asarray(kind).astype(str), strength)


def _rot(th):
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s], [s, c]])


def _apply(pose, xy):
    return xy @ _rot(pose[2]).T + pose[:2]


def _descriptor(xy: np.ndarray, k: int) -> np.ndarray:
    """Sorted distances to the k nearest other points, NaN-padded, shape (N, k)."""
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    np.fill_diagonal(d, np.inf)
    d = np.sort(d, axis=1)[:, :k]
    out = np.full((len(xy), k), np.nan)
    out[:, :d.shape[1]] = d
    out[~np.isfinite(out)] = np.nan
    return out


def _candidates(src: _Set, tgt: _Set, config, prior, prior_cov):
    """Candidate pairs (indices into source and target) by kind, strength, and descriptor or
    gate."""
    ok = src.kind[:, None] == tgt.kind[None, :]
    if prior is None:
        k = config.descriptor_neighbours
        ds, dt = _descriptor(src.xy, k), _descriptor(tgt.xy, k)
        with np.errstate(invalid="ignore"):
            close = np.abs(ds[:, None, :, None] - dt[None, :, None, :]) < \
                config.descriptor_tolerance
        ok &= close.any(axis=(2, 3))
    else:
        ok &= mahalanobis2(src.xy, src.cov, tgt.xy, tgt.cov, prior,
                           prior_cov) < config.gate_chi2
    ls, lt = _log_strength(src.strength), _log_strength(tgt.strength)
    with np.errstate(invalid="ignore"):
        ratio = np.abs(ls[:, None] - lt[None, :])
    # Not "ratio <= bound": NaN, a strength missing on either side (or inf on
    # both), must pass.
    ok &= ~(ratio > math.log(config.strength_ratio))
    return np.nonzero(ok)


def _log_strength(strength: np.ndarray) -> np.ndarray:
    """Log of each positive strength, NaN for the others (no strength to compare)."""
    strength = np.asarray(strength, dtype=np.float64)
    out = np.full(strength.shape, np.nan)
    positive = strength > 0
    out[positive] = np.log(strength[positive])
    return out


def mahalanobis2(source_xy, source_cov, target_xy, target_cov, pose, pose_cov) -> np.ndarray:
    """Squared Mahalanobis distance of every (source, target) pair, shape (N, M).

    The source points are moved by `pose` into the target frame; the
    innovation covariance sums the rotated source covariance, the target
    covariance and the pose covariance through the Jacobian of
    ``R p + t`` with respect to ``(x, y, theta)``.

    Examples
    --------
    >>> d2 = mahalanobis2([[1.0, 0.0]], [np.eye(2) * 0.01], [[1.0, 0.2]], [np.eye(2) * 0.01],
    ...                   [0.0, 0.0, 0.0], np.zeros((3, 3)))
    >>> round(float(d2[0, 0]), 6)
    2.0
    """
    sxy = np.asarray(source_xy, dtype=np.float64).reshape(-1, 2)
    scov = np.asarray(source_cov, dtype=np.float64).reshape(-1, 2, 2)
    txy = np.asarray(target_xy, dtype=np.float64).reshape(-1, 2)
    tcov = np.asarray(target_cov, dtype=np.float64).reshape(-1, 2, 2)
    pose = np.asarray(pose, dtype=np.float64)
    rot = _rot(pose[2])
    rp = sxy @ rot.T
    jac = pose_jacobian(rp)
    s_src = rot @ scov @ rot.T + jac @ np.asarray(pose_cov, dtype=np.float64) @ \
        jac.transpose(0, 2, 1)
    e = txy[None] - (rp + pose[:2])[:, None]
    inv = np.linalg.inv(s_src[:, None] + tcov[None])
    return np.einsum("nmi,nmij,nmj->nm", e, inv, e)


def _hypotheses(src: _Set, tgt: _Set, ci, cj, config, rng):
    """Two-point poses from pairs of candidate pairs whose two distances agree, (H, 3)."""
    c = len(ci)
    if c < 2:
        return np.empty((0, 3))
    n_all = c * (c - 1) // 2
    if n_all <= 4 * config.hypotheses:
        a, b = np.triu_indices(c, 1)
    else:
        a = rng.integers(0, c, 8 * config.hypotheses)
        b = rng.integers(0, c, 8 * config.hypotheses)
    s1, s2, t1, t2 = src.xy[ci[a]], src.xy[ci[b]], tgt.xy[cj[a]], tgt.xy[cj[b]]
    ds, dt = np.linalg.norm(s2 - s1, axis=1), np.linalg.norm(t2 - t1, axis=1)
    keep = ((ci[a] != ci[b]) & (cj[a] != cj[b]) & (ds > config.min_separation)
            & (np.abs(ds - dt) < config.descriptor_tolerance))
    s1, s2, t1, t2 = s1[keep], s2[keep], t1[keep], t2[keep]
    if len(s1) > config.hypotheses:
        pick = rng.choice(len(s1), config.hypotheses, replace=False)
        s1, s2, t1, t2 = s1[pick], s2[pick], t1[pick], t2[pick]
    vs, vt = s2 - s1, t2 - t1
    th = np.arctan2(vt[:, 1], vt[:, 0]) - np.arctan2(vs[:, 1], vs[:, 0])
    c_, s_ = np.cos(th), np.sin(th)
    ms, mt = (s1 + s2) / 2, (t1 + t2) / 2
    tx = mt[:, 0] - (c_ * ms[:, 0] - s_ * ms[:, 1])
    ty = mt[:, 1] - (s_ * ms[:, 0] + c_ * ms[:, 1])
    return np.column_stack((tx, ty, np.arctan2(s_, c_)))


def _support(src: _Set, tgt: _Set, poses, radius):
    """Per hypothesis: source features within `radius` of a target of their kind, and cost."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    x = c[:, None] * src.xy[None, :, 0] - s[:, None] * src.xy[None, :, 1] + poses[:, 0, None]
    y = s[:, None] * src.xy[None, :, 0] + c[:, None] * src.xy[None, :, 1] + poses[:, 1, None]
    d2 = (x[:, :, None] - tgt.xy[None, None, :, 0]) ** 2 + \
        (y[:, :, None] - tgt.xy[None, None, :, 1]) ** 2
    d2 = np.where(src.kind[:, None] == tgt.kind[None, :], d2, np.inf)
    # One to one: a target counts once however many source features land near it.
    nearest = d2.argmin(axis=2)
    best = np.take_along_axis(d2, nearest[:, :, None], axis=2)[:, :, 0]
    inlier = best < radius ** 2
    taken = np.full((len(poses), tgt.xy.shape[0] + 1), np.inf)
    h = np.broadcast_to(np.arange(len(poses))[:, None], nearest.shape)
    np.minimum.at(taken, (h, np.where(inlier, nearest, tgt.xy.shape[0])), best)
    taken = taken[:, :-1]
    hit = np.isfinite(taken)
    return hit.sum(axis=1), np.where(hit, taken, 0.0).sum(axis=1) + \
        radius ** 2 * (src.xy.shape[0] - hit.sum(axis=1))


def _associate(src: _Set, tgt: _Set, pose, chi2) -> np.ndarray:
    """Mutual Mahalanobis-nearest pairs within the gate at `pose` (no pose uncertainty)."""
    d2 = mahalanobis2(src.xy, src.cov, tgt.xy, tgt.cov, pose, np.zeros((3, 3)))
    d2 = np.where(src.kind[:, None] == tgt.kind[None, :], d2, np.inf)
    if not d2.size:
        return np.empty((0, 2), dtype=np.int64)
    j = d2.argmin(axis=1)
    i = np.arange(len(j))
    mutual = d2.argmin(axis=0)[j] == i
    ok = mutual & (d2[i, j] < chi2)
    return np.column_stack((i[ok], j[ok])).astype(np.int64)


def pose_jacobian(rotated) -> np.ndarray:
    """Jacobian of ``R p + t`` with respect to ``(x, y, theta)`` at ``R p = rotated``, (N, 2, 3).

    Examples
    --------
    >>> pose_jacobian(np.array([[1.0, 2.0]]))[0].tolist()
    [[1.0, 0.0, -2.0], [0.0, 1.0, 1.0]]
    """
    rotated = np.asarray(rotated, dtype=np.float64).reshape(-1, 2)
    jac = np.zeros((len(rotated), 2, 3))
    jac[:, 0, 0] = jac[:, 1, 1] = 1.0
    jac[:, 0, 2], jac[:, 1, 2] = -rotated[:, 1], rotated[:, 0]
    return jac


def refine(source_xy, source_cov, target_xy, target_cov, pose, *, prior_cov=None,
           iterations: int = 8):
    """Covariance-weighted Gauss-Newton of ``R s + t - t'`` over matched points, from `pose`.

    Parameters
    ----------
    source_xy, source_cov : ndarray, shapes (K, 2), (K, 2, 2)
        Matched source points (their frame) and covariances.
    target_xy, target_cov : ndarray, shapes (K, 2), (K, 2, 2)
        The points they match, target frame.
    pose : array_like, shape (3,)
        Start of the iterations.
    prior_cov : array_like, shape (3, 3), optional
        With it, `pose` is also a prior with this covariance (world axes):
        the result is the iterated Kalman update of the pose by the matches.
    iterations : int, default 8

    Returns
    -------
    pose : ndarray, shape (3,)
    cov : ndarray, shape (3, 3)
        Inverse of the information matrix, world axes.
    rmse : float
        RMS distance of the matches at `pose`, metres.

    Examples
    --------
    One match fixes the position, not the heading: the prior keeps it.

    >>> c = np.eye(2)[None] * 1e-4
    >>> p, cov, rmse = refine([[1.0, 0.0]], c, [[1.5, 0.0]], c, [0.0, 0.0, 0.0],
    ...                       prior_cov=np.diag([1.0, 1.0, 1e-6]))
    >>> np.round(p, 3).tolist(), round(float(np.sqrt(cov[0, 0])), 3)
    ([0.5, 0.0, 0.0], 0.014)
    """
    s_xy = np.asarray(source_xy, dtype=np.float64).reshape(-1, 2)
    t_xy = np.asarray(target_xy, dtype=np.float64).reshape(-1, 2)
    s_cov = np.asarray(source_cov, dtype=np.float64).reshape(-1, 2, 2)
    t_cov = np.asarray(target_cov, dtype=np.float64).reshape(-1, 2, 2)
    start = np.array(pose, dtype=np.float64)
    prior_info = np.zeros((3, 3)) if prior_cov is None else np.linalg.inv(prior_cov)
    pose = start.copy()
    for _ in range(iterations):
        rot = _rot(pose[2])
        rp = s_xy @ rot.T
        e = rp + pose[:2] - t_xy
        w = np.linalg.inv(rot @ s_cov @ rot.T + t_cov)
        jac = pose_jacobian(rp)
        jtw = jac.transpose(0, 2, 1) @ w
        h = prior_info + (jtw @ jac).sum(axis=0)
        d = pose - start
        d[2] = (d[2] + np.pi) % (2 * np.pi) - np.pi
        g = prior_info @ d + np.einsum("nij,nj->i", jtw, e)
        step = np.linalg.solve(h, -g)
        pose += step
        if np.max(np.abs(step)) < 1e-10:
            break
    rot = _rot(pose[2])
    e = s_xy @ rot.T + pose[:2] - t_xy
    rmse = float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))
    pose[2] = math.atan2(math.sin(pose[2]), math.cos(pose[2]))
    return pose, np.linalg.inv(h), rmse


def _gauss_newton(src: _Set, tgt: _Set, pairs, pose, iterations):
    """:func:`refine` over `pairs` of two feature sets, without a prior."""
    return refine(src.xy[pairs[:, 0]], src.cov[pairs[:, 0]], tgt.xy[pairs[:, 1]],
                  tgt.cov[pairs[:, 1]], pose, iterations=iterations)


def _fail(pose, reason, pairs=None, rmse=float("nan")):
    return Registration(np.asarray(pose, dtype=np.float64), np.diag([np.inf] * 3),
                        np.empty((0, 2), np.int64) if pairs is None else pairs, False, rmse,
                        reason)


def register(source, target, *, prior=None, prior_cov=None,
             config: RegistrationConfig | None = None) -> Registration:
    """The pose of `source`'s frame in `target`'s, from their features.

    Parameters
    ----------
    source, target : Features or array_like, shape (N, 2)
        Features (their own covariances and kinds) or plain keypoint
        positions (isotropic :attr:`~RegistrationConfig.default_sigma`,
        all of one kind), metres.
    prior : array_like, shape (3,), optional
        Predicted pose ``(x, y, theta)`` (e.g. from odometry). Without it
        the search is global.
    prior_cov : array_like, shape (3, 3), optional
        Covariance of `prior`; required with it.
    config : RegistrationConfig, optional

    Returns
    -------
    Registration
        ``success=False`` ("no match") when the features are too few, the
        match is ambiguous or the residual is inconsistent with the
        covariances; `reason` says which.

    Examples
    --------
    A row of identical, equally spaced points matches itself shifted by one
    step as well as by none: registration refuses to choose.

    >>> row = np.column_stack((np.arange(8.0), np.zeros(8)))
    >>> r = register(row, row + [0.05, 0.0])
    >>> bool(r.success), r.reason.split(":")[0]
    (False, 'ambiguous')
    """
    config = config or RegistrationConfig()
    src, tgt = _as_set(source, config, "source"), _as_set(target, config, "target")
    if prior is not None:
        prior = np.asarray(prior, dtype=np.float64).reshape(3)
        if prior_cov is None:
            raise ValueError("prior_cov is required with a prior")
        prior_cov = np.asarray(prior_cov, dtype=np.float64).reshape(3, 3)
    start = np.zeros(3) if prior is None else prior
    if min(len(src.xy), len(tgt.xy)) < config.min_pairs:
        return _fail(start, f"too few features: {len(src.xy)} source, {len(tgt.xy)} target "
                     f"(need {config.min_pairs})")
    rng = np.random.default_rng(config.seed)
    ci, cj = _candidates(src, tgt, config, prior, prior_cov)
    poses = _hypotheses(src, tgt, ci, cj, config, rng)
    if prior is not None and len(poses):
        d = poses - prior
        d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi
        poses = poses[np.einsum("ni,ij,nj->n", d, np.linalg.inv(prior_cov), d) < CHI2_3]
    if not len(poses):
        return _fail(start, f"too few consistent candidate pairs ({len(ci)})")
    count, cost = _support(src, tgt, poses, config.inlier_radius)
    order = np.lexsort((cost, -count))
    best = poses[order[0]]
    n_best = int(count[order[0]])
    if n_best < config.min_pairs:
        return _fail(best, f"too few: best hypothesis has {n_best} supporting pairs "
                     f"(need {config.min_pairs})")
    # A rival is a hypothesis far from the best one (another place, not the same place
    # estimated from other points) with nearly its support.
    diff = poses - best
    diff[:, 2] = (diff[:, 2] + np.pi) % (2 * np.pi) - np.pi
    far = (np.hypot(diff[:, 0], diff[:, 1]) > 2 * config.inlier_radius) | \
        (np.abs(diff[:, 2]) > 0.2)
    rival = far & (count >= max(config.min_pairs, config.ambiguity_ratio * n_best))
    if rival.any():
        k = int(np.flatnonzero(rival)[np.argmax(count[rival])])
        return _fail(best, f"ambiguous: {int(count[k])} pairs support a pose "
                     f"{np.hypot(*diff[k, :2]):.2f} m, {np.degrees(abs(diff[k, 2])):.0f} deg "
                     f"from the best ({n_best} pairs)")
    pose = best
    pairs = _associate(src, tgt, pose, config.gate_chi2)
    for _ in range(2):  # re-associate once at the refined pose
        if len(pairs) < config.min_pairs:
            return _fail(pose, f"too few: {len(pairs)} gated pairs (need {config.min_pairs})",
                         pairs)
        pose, cov, rmse = _gauss_newton(src, tgt, pairs, pose, config.iterations)
        pairs = _associate(src, tgt, pose, config.gate_chi2)
    if len(pairs) < config.min_pairs:
        return _fail(pose, f"too few: {len(pairs)} gated pairs (need {config.min_pairs})", pairs)
    pose, cov, rmse = _gauss_newton(src, tgt, pairs, pose, config.iterations)
    if rmse > config.max_rmse:
        return _fail(pose, f"inconsistent: residual {rmse:.3f} m over {len(pairs)} pairs "
                     f"exceeds {config.max_rmse} m", pairs, rmse)
    return Registration(pose, cov, pairs, True, rmse)
