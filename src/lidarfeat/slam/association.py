"""Data association: which landmark of the map, if any, each feature of a keyframe is.

In order, for the features of one keyframe and the landmarks near its
predicted pose:

1. *Alignment to the local map.* The features are registered
   (:func:`lidarfeat.registration.register`) against the landmarks, with the
   predicted pose and its covariance as the prior: pairs gated by Mahalanobis
   distance and by strength (a landmark keeps the mean strength of its
   observations), made jointly compatible by two-point consensus, the pose
   refined by Gauss-Newton. Its pairs are the associations, and its pose
   (far more precise than the prediction) gates the rest.
2. *Constellation match.* If that fails, the drift may exceed the gate (a
   loop closure after a long excursion): the features are registered against
   the same landmarks again, the prior's covariance now the pose's whole
   uncertainty (``drift_cov``, its marginal) widened to three sigma.
3. *Individual gating.* Features still unpaired pair with a landmark of
   their kind (whatever its strength: a strength test here left more
   features unpaired and mapped more landmarks twice) inside the chi-square
   gate (landmark marginal + feature
   covariance + pose covariance) only when the pair is unique both ways: no
   other landmark in the feature's gate, no other feature in the landmark's.
   Of those pairs, only the largest jointly compatible set is kept
   (:func:`joint_distance2`): the pose's uncertainty is shared by all of
   them, so pairs that each fit their own gate but need different poses
   (features near wrong landmarks in a corridor) cannot all be right.
   Where the alignment failed, the pairs kept then update the predicted
   pose and its covariance (:func:`lidarfeat.registration.refine`, the
   prediction as prior): one or two features still say where the robot is.
4. *New landmarks.* An unpaired feature may start a landmark only when no
   landmark of its kind lies inside its gate or within
   :attr:`~AssociationConfig.clearance`: a feature that could be an existing
   landmark is left out rather than duplicated.

Examples
--------
>>> import numpy as np
>>> lm = np.array([[2.0, 0.0], [3.0, 2.0], [0.5, 3.0], [4.0, -2.0]])
>>> cov = np.tile(np.eye(2) * 1e-4, (4, 1, 1))
>>> kinds = np.array(["corner"] * 4)
>>> pose = np.array([0.2, 0.1, 0.05])
>>> c, s = np.cos(pose[2]), np.sin(pose[2])
>>> feats = (np.vstack((lm, [[1.0, 5.0]])) - pose[:2]) @ np.array([[c, -s], [s, c]])
>>> a = associate(feats, np.tile(np.eye(2) * 1e-4, (5, 1, 1)), np.array(["corner"] * 5),
...               lm, cov, kinds, pose + [0.1, 0.0, 0.0], np.diag([0.2, 0.2, 0.05]) ** 2)
>>> a.pairs.tolist(), a.new.tolist(), bool(a.aligned)
([[0, 0], [1, 1], [2, 2], [3, 3]], [4], True)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..features import Features
from ..registration import (
    CHI2_2,
    RegistrationConfig,
    mahalanobis2,
    pose_jacobian,
    refine,
    register,
)
from .odometry import compose

__all__ = ["Association", "AssociationConfig", "associate", "close_loop", "joint_distance2"]


@dataclass(frozen=True)
class AssociationConfig:
    """Parameters of :func:`associate`.

    Parameters
    ----------
    gate_chi2 : float, default 9.21
        Chi-square gate of a feature-landmark pair (2 degrees of freedom, 99 %).
    clearance : float, default 0.5
        No new landmark within this distance (metres) of one of its kind.
    align : bool, default True
        Register the keyframe to the local map before association (step 1).
    align_min_pairs : int, default 3
        Pairs an alignment needs. Two fix a planar pose, but in a corridor
        two features near two wrong landmarks fit as well as the right pair
        (of the false associations on Intel most were made by alignments);
        a feature left over is still paired one by one, under joint
        compatibility. With the Cauchy kernel and joint compatibility, 3
        instead of 2 took Intel's mean ATE over seeds 1-3 from 1.20 to
        0.93 m and its false associations from 3.0 to 2.4 %, and ACES from
        1.33 to 2.64 m and CSAIL from 5.54 to 7.49 m (docs/slam.md, tuning
        log, step 11; the runs move by as much with far smaller changes,
        step 12).
    relocalise : bool, default True
        Try a constellation match when the alignment fails (step 2).
    relocalise_min_pairs : int, default 4
        Pairs the constellation match of step 2 needs: its search is as
        wide as the drift, and in a corridor a handful of features fits
        several places along it.
    loop_min_pairs : int, default 3
        Pairs a loop closure (:func:`close_loop`) needs; the keyframe's own
        alignment to the old landmarks must confirm it as well.
    joint : bool, default True
        Keep of the pairs made one by one (step 3) only the largest set
        that is jointly compatible (:func:`joint_distance2` under the
        chi-square quantile at 99 % for its degrees of freedom): over Intel,
        ACES and CSAIL seeds 1-3 it cut the false associations on every log
        (docs/slam.md, tuning log).
    registration : RegistrationConfig
        Parameters of the registrations.
    """

    gate_chi2: float = CHI2_2
    clearance: float = 0.5
    align: bool = True
    align_min_pairs: int = 3
    relocalise: bool = True
    relocalise_min_pairs: int = 4
    loop_min_pairs: int = 3
    joint: bool = True
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)


@dataclass(frozen=True)
class Association:
    """The result of :func:`associate`.

    Attributes
    ----------
    pairs : ndarray of int, shape (K, 2)
        ``(feature, landmark)`` indices.
    new : ndarray of int
        Features that may start new landmarks.
    pose, pose_cov : ndarray
        The pose used for gating (aligned, or the prediction updated by the
        pairs) and its covariance (world axes).
    aligned : bool
        Step 1 succeeded.
    relocalised : bool
        Step 2 succeeded.
    """

    pairs: np.ndarray
    new: np.ndarray
    pose: np.ndarray
    pose_cov: np.ndarray
    aligned: bool
    relocalised: bool


def _unique_pairs(d2: np.ndarray, gate: float) -> np.ndarray:
    """Pairs (i, j) that are each other's only candidate within the gate."""
    inside = d2 < gate
    i, j = np.nonzero(inside & (inside.sum(axis=1, keepdims=True) == 1)
                      & (inside.sum(axis=0, keepdims=True) == 1))
    return np.column_stack((i, j)).astype(np.int64)


def joint_distance2(feature_xy, feature_cov, landmark_xy, landmark_cov, pose, pose_cov, pairs):
    """Squared joint Mahalanobis distance of a set of pairs under one shared pose uncertainty.

    The innovations of all `pairs` are stacked and tested together: the
    pose's covariance correlates them, so a set in which every pair passes
    its own gate can still be one no single pose explains (a group of
    features each near a different wrong landmark).

    Parameters
    ----------
    feature_xy, feature_cov : ndarray, shapes (N, 2), (N, 2, 2)
        Features in the robot frame.
    landmark_xy, landmark_cov : ndarray, shapes (M, 2), (M, 2, 2)
        Landmarks in the world frame.
    pose, pose_cov : ndarray, shapes (3,), (3, 3)
    pairs : ndarray of int, shape (K, 2)
        ``(feature, landmark)`` indices.

    Returns
    -------
    float
        Chi-square distributed with ``2 K`` degrees of freedom when every pair is right.

    Examples
    --------
    Two features, a metre of pose uncertainty: one shift of both fits (a
    pose explains it), opposite shifts of half a metre do not, though each
    pair alone is well inside its gate.

    >>> f = np.array([[1.0, 0.0], [0.0, 1.0]])
    >>> c = np.tile(np.eye(2) * 0.01, (2, 1, 1))
    >>> loose = np.diag([1.0, 1.0, 0.0])
    >>> both = np.array([[0, 0], [1, 1]])
    >>> round(joint_distance2(f, c, f + [0.5, 0.0], c, [0.0, 0.0, 0.0], loose, both), 2)
    0.25
    >>> apart = f + [[0.5, 0.0], [-0.5, 0.0]]
    >>> round(joint_distance2(f, c, apart, c, [0.0, 0.0, 0.0], loose, both), 2)
    25.0
    >>> np.diag(mahalanobis2(f, c, apart, c, [0.0, 0.0, 0.0], loose)).round(2).tolist()
    [0.25, 0.25]
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    fxy = np.asarray(feature_xy, dtype=np.float64)[pairs[:, 0]]
    fcov = np.asarray(feature_cov, dtype=np.float64)[pairs[:, 0]]
    lxy = np.asarray(landmark_xy, dtype=np.float64)[pairs[:, 1]]
    lcov = np.asarray(landmark_cov, dtype=np.float64)[pairs[:, 1]]
    pose = np.asarray(pose, dtype=np.float64)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])
    rp = fxy @ rot.T
    e = (lxy - rp - pose[:2]).reshape(-1)
    jac = pose_jacobian(rp).reshape(-1, 3)
    cov = jac @ np.asarray(pose_cov, dtype=np.float64) @ jac.T
    k = len(pairs)
    blocks = rot @ fcov @ rot.T + lcov
    for i in range(k):
        cov[2 * i:2 * i + 2, 2 * i:2 * i + 2] += blocks[i]
    return float(e @ np.linalg.solve(cov, e))


def _largest_compatible(pairs, distance2, limit: int = 12) -> np.ndarray:
    """The largest subset of `pairs` that is jointly compatible (ties: the smaller distance).

    Branch and bound over keeping or dropping each pair (the joint
    compatibility of Neira and Tardos restricted to one candidate per
    feature); beyond `limit` pairs, pairs are dropped greedily, the one
    whose removal lowers the joint distance most first.
    """
    from scipy.stats import chi2

    def ok(sub):
        return not len(sub) or distance2(sub) < chi2.ppf(0.99, 2 * len(sub))

    if ok(pairs):
        return pairs
    if len(pairs) > limit:
        sub = pairs
        while len(sub) and not ok(sub):
            drop = min(range(len(sub)), key=lambda i: distance2(np.delete(sub, i, axis=0)))
            sub = np.delete(sub, drop, axis=0)
        return sub
    best = [pairs[:0], np.inf]

    def search(i, kept):
        if len(kept) + len(pairs) - i < len(best[0]):
            return
        if i == len(pairs):
            d = distance2(pairs[kept]) if kept else 0.0
            if len(kept) > len(best[0]) or d < best[1]:
                best[:] = [pairs[kept], d]
            return
        if ok(pairs[kept + [i]]):
            search(i + 1, kept + [i])
        search(i + 1, kept)

    search(0, [])
    return best[0]


def associate(feature_xy, feature_cov, feature_kind, landmark_xy, landmark_cov, landmark_kind,
              pose, pose_cov, config: AssociationConfig | None = None,
              drift_cov=None, feature_strength=None, landmark_strength=None) -> Association:
    """Associate the features of one keyframe with landmarks.

    Parameters
    ----------
    feature_xy : ndarray, shape (N, 2)
        Features in the robot frame, metres.
    feature_cov : ndarray, shape (N, 2, 2)
        Their covariances, robot frame, m^2 (finite).
    feature_kind, landmark_kind : ndarray of str
        Kinds; only equal kinds pair.
    landmark_xy : ndarray, shape (M, 2)
        Landmarks in the world frame.
    landmark_cov : ndarray, shape (M, 2, 2)
        Their marginal covariances.
    pose, pose_cov : ndarray, shape (3,) and (3, 3)
        Predicted pose of the robot and its covariance relative to the
        local map (what the gates use), the covariance in the world's axes.
    config : AssociationConfig, optional
    drift_cov : ndarray, shape (3, 3), optional
        Covariance of the pose relative to the whole map (its marginal):
        bounds a constellation match. Default `pose_cov`.
    feature_strength, landmark_strength : ndarray, shape (N,) and (M,), optional
        Strengths; the alignment pairs only those that agree within
        ``config.registration.strength_ratio`` (NaN or omitted: no test).

    Returns
    -------
    Association
    """
    config = config or AssociationConfig()
    fxy = np.asarray(feature_xy, dtype=np.float64).reshape(-1, 2)
    fcov = np.asarray(feature_cov, dtype=np.float64).reshape(-1, 2, 2)
    fkind = np.asarray(feature_kind).astype(str)
    lxy = np.asarray(landmark_xy, dtype=np.float64).reshape(-1, 2)
    lcov = np.asarray(landmark_cov, dtype=np.float64).reshape(-1, 2, 2)
    lkind = np.asarray(landmark_kind).astype(str)
    pose = np.asarray(pose, dtype=np.float64)
    pose_cov = np.asarray(pose_cov, dtype=np.float64)
    n, m = len(fxy), len(lxy)
    empty = np.empty((0, 2), dtype=np.int64)
    if not n or not m:
        return Association(empty, np.arange(n), pose, pose_cov, False, False)

    pairs, aligned, relocalised = empty, False, False
    if config.align:
        source = Features.from_xy(fxy, cov=fcov, kind=fkind, strength=feature_strength)
        target = Features.from_xy(lxy, cov=lcov, kind=lkind, strength=landmark_strength)
        r = register(source, target, prior=pose, prior_cov=pose_cov,
                     config=replace(config.registration, min_pairs=config.align_min_pairs))
        if not r.success and config.relocalise:
            # Three sigma of the whole drift: beyond the local gate, not beyond reason.
            drift = pose_cov if drift_cov is None else drift_cov
            g = register(source, target, prior=pose, prior_cov=9.0 * drift,
                         config=replace(config.registration,
                                        min_pairs=config.relocalise_min_pairs))
            if g.success:
                r, relocalised = g, True
        if r.success:
            pairs, aligned = r.pairs, True
            pose, pose_cov = r.pose, r.cov

    same = fkind[:, None] == lkind[None, :]
    d2 = np.where(same, mahalanobis2(fxy, fcov, lxy, lcov, pose, pose_cov), np.inf)
    free_f = np.setdiff1d(np.arange(n), pairs[:, 0])
    free_l = np.setdiff1d(np.arange(m), pairs[:, 1])
    extra = _unique_pairs(d2[np.ix_(free_f, free_l)], config.gate_chi2)
    if config.joint and len(extra) > 1:
        extra = _largest_compatible(extra, lambda sub: joint_distance2(
            fxy[free_f], fcov[free_f], lxy[free_l], lcov[free_l], pose, pose_cov, sub))
    pairs = np.concatenate((pairs, np.column_stack((free_f[extra[:, 0]],
                                                    free_l[extra[:, 1]])))).astype(np.int64)
    if not aligned and len(pairs):
        # Pairs made one by one still say where the robot is: without this, the
        # pose's uncertainty kept growing until the next alignment and opened the
        # gates metres wide in a corridor of one or two features per scan.
        pose, pose_cov, _ = refine(fxy[pairs[:, 0]], fcov[pairs[:, 0]], lxy[pairs[:, 1]],
                                   lcov[pairs[:, 1]], pose, prior_cov=pose_cov, iterations=3)
    unpaired = np.setdiff1d(np.arange(n), pairs[:, 0])
    c, s = np.cos(pose[2]), np.sin(pose[2])
    world = fxy[unpaired] @ np.array([[c, -s], [s, c]]).T + pose[:2]
    dist = np.linalg.norm(world[:, None] - lxy[None], axis=2)
    blocked = ((d2[unpaired] < config.gate_chi2) | (dist < config.clearance)) & same[unpaired]
    new = unpaired[~blocked.any(axis=1)]
    return Association(pairs[np.argsort(pairs[:, 0])], new, pose, pose_cov, aligned, relocalised)


def close_loop(recent_xy, recent_cov, recent_kind, old_xy, old_cov, old_kind, pose, drift_cov,
               config: AssociationConfig | None = None, recent_strength=None,
               old_strength=None):
    """The robot pose that lays recently mapped landmarks onto old ones, or None.

    Both sets (world frame; the recent one as drifted) are moved into the
    frame of the robot at `pose` and registered with the identity as the
    prior and ``9 drift_cov`` (three sigma of the pose's marginal, its own
    frame) as its covariance: a search as wide as the drift can be, and
    no wider, so that repeated structure elsewhere cannot answer. It needs
    :attr:`AssociationConfig.loop_min_pairs` pairs. With strengths, only
    features and landmarks of like strength pair (as in :func:`associate`).

    Returns
    -------
    Registration or None
        ``pose`` is the corrected robot pose (world frame), ``cov`` the
        covariance of the correction in the robot frame.

    Examples
    --------
    >>> old = np.array([[0.0, 0.0], [4.0, 1.0], [2.0, 5.0], [6.5, 3.0], [1.0, 8.0]])
    >>> cov = np.tile(np.eye(2) * 1e-4, (5, 1, 1))
    >>> kind = np.array(["corner"] * 5)
    >>> fix = close_loop(old + [0.8, -0.5], cov, kind, old, cov, kind, [3.8, 2.5, 0.0],
    ...                  np.eye(3) * 0.25)
    >>> (np.round(fix.pose, 6) + 0.0).tolist()
    [3.0, 3.0, 0.0]
    """
    config = config or AssociationConfig()
    if min(len(recent_xy), len(old_xy)) < config.loop_min_pairs:
        return None
    pose = np.asarray(pose, dtype=np.float64)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])

    def local(xy, cov, kind, strength):
        xy = (np.asarray(xy, dtype=np.float64) - pose[:2]) @ rot
        return Features.from_xy(xy, cov=rot.T @ np.asarray(cov, dtype=np.float64) @ rot,
                                kind=kind, strength=strength)

    r = register(local(recent_xy, recent_cov, recent_kind, recent_strength),
                 local(old_xy, old_cov, old_kind, old_strength),
                 prior=np.zeros(3), prior_cov=9.0 * np.asarray(drift_cov, dtype=np.float64),
                 config=replace(config.registration, min_pairs=config.loop_min_pairs))
    if not r.success:
        return None
    return replace(r, pose=compose(pose, r.pose))
