"""Landmark SLAM over a log: keyframes, odometry, association, iSAM2, in that order.

A scan becomes a *keyframe* when the robot has moved at least
:attr:`SlamConfig.keyframe_distance` or turned at least
:attr:`SlamConfig.keyframe_angle` since the last one (by the odometry).
The features of each keyframe are associated with the map
(:mod:`.association`); the keyframe adds a ``Pose2``, started where the
association placed it (so that observations closing a loop do not look
like outliers to the robust kernel), with an odometry factor and its
observations, and iSAM2 takes one update.

Gating uses uncertainties *relative to the local map*, not the marginals,
which hold the drift of the whole run and, without their correlations,
would open the gates metres wide after a few dozen keyframes: the pose's
covariance is the odometry accumulated since the last keyframe's
association (which resets it to the alignment's covariance, or to the
prediction's, updated by the pairs made), and a landmark's is that of the
mean of its observations (each feature covariance in the world frame).
Both iSAM2 and the odometry state a pose covariance in the robot's axes;
the gates read it in the world's.
The marginal of the pose only bounds a constellation match.

A new feature starts a *tentative* landmark, kept outside the graph; when
it has been seen :attr:`SlamConfig.confirm_observations` times (counting
the first) it is confirmed: a ``Point2`` enters the graph with all its
observations. A tentative landmark not seen again within
:attr:`SlamConfig.tentative_keyframes` keyframes is dropped, so that
clutter and one-off detections never reach the graph.

Landmarks last seen more than :attr:`SlamConfig.loop_keyframes` keyframes
before are *old*. When the robot comes back among old landmarks, the drift
of the map made since may exceed every gate, and the recent landmarks
with the keyframe's own features (a constellation of a few keyframes, far
more distinctive than one scan) are registered against the old ones
within three sigma of the drift
(:func:`.association.close_loop`); a match that the keyframe's own
features confirm (they align with the old landmarks at the corrected pose)
puts the keyframe back on the old map, associated with the old landmarks
only.
An association with an old landmark is a *loop closure* (a keyframe counts
once). After each update, two confirmed landmarks of one kind whose
estimates lie within :attr:`SlamConfig.merge_distance` and were never seen
in the same keyframe are merged (:meth:`.graph.Graph.merge`).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np

from ..evaluate.repeatability import relative_pose
from ..features import Features
from ..registration import register
from .association import AssociationConfig, associate, close_loop
from .graph import FACTORS, PRIOR_SIGMAS, ROBUST, Graph
from .odometry import (OdometryCalibration, OdometryModel, compose, increments, log_odometry,
                       noisy_reference, parse_source)

__all__ = ["SlamConfig", "SlamResult", "run"]


@dataclass(frozen=True)
class SlamConfig:
    """Parameters of :func:`run`, metres and radians.

    Parameters
    ----------
    keyframe_distance : float, default 0.3
        A scan is a keyframe after the robot moved this far since the last one...
    keyframe_angle : float, default 0.26 (15 degrees)
        ... or turned this much.
    confirm_observations : int, default 2
        Observations that confirm a landmark (the first one included).
    tentative_keyframes : int, default 5
        A tentative landmark not seen again within this many keyframes is dropped.
    loop_keyframes : int, default 30
        Landmarks unseen for more keyframes are old (loop closures).
    recent_keyframes : int, default 10
        Landmarks seen within this many keyframes form, with the keyframe's
        own features, the constellation matched against the old ones.
    merge_distance : float, default 0.15
        Confirmed landmarks of one kind closer than this (metres) merge.
    factor : {"point", "bearing-range"}, default "bearing-range"
        Observation factor (:mod:`.graph`). Over Intel seeds 1-3 the
        bearing-range factor gave the lower mean ATE (docs/slam.md) at a
        quarter of the time: the point factor's error is Python code that
        iSAM2 calls at every relinearisation.
    robust : {"huber", "cauchy", "none"}, default "cauchy"
        Robust kernel of the observation factors. Huber's weight falls off
        as one over the error and lets a wrong association of a corridor
        still pull the map; Cauchy's as one over its square. Over seeds 1-3
        (with joint compatibility) Cauchy took ACES from 6.3 to 1.3 m and
        CSAIL from 10.6 to 5.5 m mean ATE, below odometry alone on every
        seed, and the simulated office's pose NEES from 8.0 to 2.5; Intel
        went from 0.55 to 1.20 m (docs/slam.md, tuning log, steps 7 and 9).
    robust_k : float, default 2.5
        Its threshold in standard deviations.
    isotropic_sigma : float or None, default None
        Replace every feature covariance by ``sigma^2 I`` (metres): the test
        of whether the detector's covariances matter.
    default_sigma : float, default 0.05
        Position sigma (metres) of features without a covariance (external keypoints).
    min_sigma : float, default 0.03
        Added in quadrature to every feature's position sigma, metres: a
        feature re-detected from another viewpoint moves by more than its
        covariance says (the re-detection RMS on real logs is several
        centimetres), and without this floor the gates reject its return.
    max_range : float, default 20.0
        Features farther from the sensor (metres) are not used (``inf``: every one).
    odometry_model : OdometryModel
        Noise of the odometry: the covariance of every odometry factor, and
        the corruption of the ``noisy-reference`` source.
    calibrate_odometry : bool, default True
        Estimate the wheel odometry's scale error and heading bias per metre
        as the run goes (:class:`~lidarfeat.slam.odometry.OdometryCalibration`,
        refitted every ten keyframes against the current estimate) and take
        them out of the later steps; not for ``features`` odometry.
    association : AssociationConfig
    features_odometry_sigma : tuple, default (0.3, 0.3, 0.2)
        Sigmas (m, m, rad) of the constant-velocity prediction of a
        ``features`` odometry step: twice them bound its registration, and
        when that fails the scan becomes a keyframe on the previous step
        with these sigmas.

    Examples
    --------
    >>> SlamConfig(isotropic_sigma=0.03).isotropic_sigma
    0.03
    """

    keyframe_distance: float = 0.3
    keyframe_angle: float = math.radians(15.0)
    confirm_observations: int = 2
    tentative_keyframes: int = 5
    loop_keyframes: int = 30
    recent_keyframes: int = 10
    merge_distance: float = 0.15
    factor: str = "bearing-range"
    robust: str = "cauchy"
    robust_k: float = 2.5
    isotropic_sigma: float | None = None
    default_sigma: float = 0.05
    min_sigma: float = 0.03
    max_range: float = 20.0
    odometry_model: OdometryModel = field(default_factory=OdometryModel)
    calibrate_odometry: bool = True
    association: AssociationConfig = field(default_factory=AssociationConfig)
    features_odometry_sigma: tuple = (0.3, 0.3, 0.2)

    def __post_init__(self):
        # Checked like Config's fields: any real number or integer (NumPy's too) is
        # taken and stored as a Python float or int; a bool is not a number here.
        def real(value, infinite=False):
            return (isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
                    and not math.isnan(value) and (infinite or math.isfinite(value)))

        for name, strict, infinite in (("keyframe_distance", False, False),
                                       ("keyframe_angle", False, False),
                                       ("merge_distance", False, False),
                                       ("robust_k", True, False), ("default_sigma", True, False),
                                       ("min_sigma", False, False), ("max_range", True, True)):
            value = getattr(self, name)
            if name == "robust_k" and self.robust == "none":
                continue  # no kernel, no threshold
            if not (real(value, infinite) and (value > 0 if strict else value >= 0)):
                raise ValueError(f"SlamConfig.{name} must be a {'' if infinite else 'finite '}"
                                 f"number {'>' if strict else '>='} 0"
                                 f"{' (inf for no limit)' if infinite else ''}, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.isotropic_sigma is not None:
            if not (real(self.isotropic_sigma) and self.isotropic_sigma > 0):
                raise ValueError("SlamConfig.isotropic_sigma must be None or a finite number > 0, "
                                 f"got {self.isotropic_sigma!r}")
            object.__setattr__(self, "isotropic_sigma", float(self.isotropic_sigma))
        for name in ("confirm_observations", "tentative_keyframes", "loop_keyframes",
                     "recent_keyframes"):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Integral)
                    and not isinstance(value, (bool, np.bool_)) and value >= 1):
                raise ValueError(f"SlamConfig.{name} must be an integer >= 1, got {value!r}")
            object.__setattr__(self, name, int(value))
        for name, allowed in (("factor", FACTORS), ("robust", ROBUST)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"SlamConfig.{name} must be one of "
                                 f"{', '.join(map(repr, allowed))}, got {getattr(self, name)!r}")
        if not isinstance(self.calibrate_odometry, (bool, np.bool_)):
            raise TypeError("SlamConfig.calibrate_odometry must be true or false, "
                            f"got {self.calibrate_odometry!r}")
        object.__setattr__(self, "calibrate_odometry", bool(self.calibrate_odometry))
        try:
            sigmas = tuple(float(v) for v in np.asarray(self.features_odometry_sigma,
                                                        dtype=object).ravel()
                           if real(v))
        except TypeError:
            sigmas = ()
        if len(sigmas) != 3 or np.size(self.features_odometry_sigma) != 3 or min(sigmas) <= 0:
            raise ValueError("SlamConfig.features_odometry_sigma must be three finite numbers "
                             f"> 0 (m, m, rad), got {self.features_odometry_sigma!r}")
        object.__setattr__(self, "features_odometry_sigma", sigmas)
        for name, cls in (("odometry_model", OdometryModel), ("association", AssociationConfig)):
            if not isinstance(getattr(self, name), cls):
                raise TypeError(f"SlamConfig.{name} must be an {cls.__name__}, "
                                f"got {type(getattr(self, name)).__name__}")


@dataclass
class SlamResult:
    """What :func:`run` estimated.

    Attributes
    ----------
    stamps : ndarray, shape (K,)
        Time of each keyframe (seconds; the scan index where the log has no stamps).
    keyframes : ndarray of int, shape (K,)
        Index in the log of each keyframe's scan.
    poses : ndarray, shape (K, 3)
        Estimated keyframe poses ``(x, y, theta)``.
    pose_cov : ndarray, shape (K, 3, 3)
        Their marginal covariances (each pose's own frame, GTSAM's convention).
    reference : ndarray, shape (K, 3), or None
        The log's reference poses of the keyframes, where it has them.
    odometry : ndarray, shape (K, 3)
        The keyframe poses by odometry alone (dead reckoning from the start pose).
    landmarks : ndarray, shape (M, 2)
        Confirmed landmarks, world frame.
    landmark_cov : ndarray, shape (M, 2, 2)
    landmark_kind : ndarray of str, shape (M,)
    observations : ndarray of int, shape (O, 3)
        ``(scan, feature, landmark)``: feature index within its scan's features.
    observation_xy : ndarray, shape (O, 2)
        The observed feature positions, robot frame.
    loop_closures : int
        Keyframes that re-associated with landmarks unseen for a long time.
    relocalisations : int
        Keyframes placed by a constellation match beyond the odometry gate.
    seconds : float
        Wall time of the run.
    odometry_source : str
    odometry_failures : int
        ``features`` odometry: keyframes whose registration to the previous
        keyframe failed, placed on the previous step (0 for the other sources).
    """

    stamps: np.ndarray
    keyframes: np.ndarray
    poses: np.ndarray
    pose_cov: np.ndarray
    reference: np.ndarray | None
    odometry: np.ndarray
    landmarks: np.ndarray
    landmark_cov: np.ndarray
    landmark_kind: np.ndarray
    observations: np.ndarray
    observation_xy: np.ndarray
    loop_closures: int
    relocalisations: int
    seconds: float
    odometry_source: str
    odometry_failures: int = 0

    def to_tum(self, path) -> None:
        """Write the keyframe trajectory as a TUM file (:mod:`lidarfeat.tum`)."""
        from ..tum import write_tum

        write_tum(path, self.stamps, self.poses)

    def landmarks_to_csv(self, path) -> None:
        """Write the landmarks as CSV: ``landmark,x,y,kind,cov_xx,cov_xy,cov_yy,observations``."""
        from ..writers import atomic_file

        counts = np.bincount(self.observations[:, 2], minlength=len(self.landmarks))
        lines = ["landmark,x,y,kind,cov_xx,cov_xy,cov_yy,observations"]
        for j, (xy, c, k) in enumerate(zip(self.landmarks, self.landmark_cov,
                                           self.landmark_kind)):
            # repr of a Python float: the shortest text that reads back to the same
            # number (a NumPy scalar's repr is "np.float64(...)").
            values = ",".join(repr(float(v)) for v in (xy[0], xy[1]))
            spread = ",".join(repr(float(v)) for v in (c[0, 0], c[0, 1], c[1, 1]))
            lines.append(f"{j},{values},{k},{spread},{counts[j]}")
        with atomic_file(path) as f:
            f.write(("\n".join(lines) + "\n").encode("utf-8"))


@dataclass
class _Landmark:
    xy: np.ndarray                 # world position (estimate, or first sighting while tentative)
    info: np.ndarray               # summed information of the observations, world frame
    kind: str
    seen: list                     # (keyframe, scan, feature, xy, cov) of every observation
    last: int                      # keyframe of the last observation
    strength: float                # geometric mean of the positive observed strengths
    id: int = -1                   # graph index once confirmed
    cov: np.ndarray = field(init=False, repr=False)

    def __setattr__(self, name, value):
        # Every keyframe gates against every landmark nearby: invert once per change.
        super().__setattr__(name, value)
        if name == "info":
            super().__setattr__("cov", np.linalg.inv(value))


def _clean(features: Features, config: SlamConfig):
    """The features the back-end uses, and their indices in the detector's output.

    Covariances isotropic if asked, the default where missing, floored;
    features beyond :attr:`SlamConfig.max_range` left out.
    """
    cov = features.cov.copy()
    if config.isotropic_sigma is not None:
        cov[:] = config.isotropic_sigma ** 2 * np.eye(2)
    bad = ~np.all(np.isfinite(cov.reshape(-1, 4)), axis=1)
    cov[bad] = config.default_sigma ** 2 * np.eye(2)
    cov = cov + config.min_sigma ** 2 * np.eye(2)
    keep = np.hypot(features.xy[:, 0], features.xy[:, 1]) <= config.max_range
    f = Features(features.xy, features.scale, features.strength, cov, features.kind)
    return f[keep], np.flatnonzero(keep)


def _rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _propagate(pose_cov, step, step_cov):
    """Covariance of ``pose (+) step`` in the new pose's frame (GTSAM's convention)."""
    # The adjoint of the inverse step carries a perturbation of the old pose into the new frame.
    rt = _rotation(step[2]).T
    adj = np.zeros((3, 3))
    adj[:2, :2] = rt
    adj[:2, 2] = rt @ np.array([-step[1], step[0]])
    adj[2, 2] = 1.0
    return adj @ pose_cov @ adj.T + step_cov


def _axes(theta: float, cov, to_world: bool = True) -> np.ndarray:
    """A pose covariance from the robot's axes (GTSAM's convention) to the world's, or back.

    The gates and registrations perturb a pose along the world axes; the
    odometry and iSAM2 along the robot's own.
    """
    t = np.eye(3)
    t[:2, :2] = _rotation(theta)
    if not to_world:
        t = t.T
    return t @ cov @ t.T


def _world_cov(pose, pose_cov, xy, cov):
    """World covariance of a robot-frame point seen from an uncertain pose."""
    rot = _rotation(pose[2])
    jac = np.hstack((rot, rot @ np.array([[-xy[1]], [xy[0]]])))
    return rot @ cov @ rot.T + jac @ pose_cov @ jac.T


def _arrays(landmarks):
    """Positions, covariances and kinds of `landmarks` as arrays."""
    return (np.array([lm.xy for lm in landmarks]).reshape(-1, 2),
            np.array([lm.cov for lm in landmarks]).reshape(-1, 2, 2),
            np.array([lm.kind for lm in landmarks], dtype=str))


def _strengths(landmarks):
    return np.array([lm.strength for lm in landmarks], dtype=np.float64)


def _mean_strength(a, n_a, b, n_b):
    """Geometric mean of two strengths that stand for `n_a` and `n_b` observations.

    A strength that is not positive (a sparse object's 0, a missing NaN)
    says nothing about the structure: the other one is kept.
    """
    if not b > 0:
        return float(a)
    if not a > 0:
        return float(b)
    return float(np.exp((n_a * np.log(a) + n_b * np.log(b)) / (n_a + n_b)))


def _constellation(recent, pose, feats: Features, config: AssociationConfig):
    """What a loop closure registers: the recent landmarks and the keyframe's own features.

    Positions, covariances, kinds and strengths in the world frame (the features at
    `pose`). A feature within the inlier radius of a recent landmark is that
    landmark already and is left out. The features seen now are those most
    likely to lie on the old map: in a place seen again the recent
    landmarks are mostly those of the way there.
    """
    xy, cov, kind = _arrays(recent)
    strength = _strengths(recent)
    rot = _rotation(pose[2])
    fxy = _to_world(pose, feats.xy)
    if len(xy) and len(fxy):
        far = np.linalg.norm(fxy[:, None] - xy[None], axis=2).min(axis=1) > \
            config.registration.inlier_radius
    else:
        far = np.ones(len(fxy), dtype=bool)
    return (np.concatenate((xy, fxy[far])), np.concatenate((cov, rot @ feats.cov[far] @ rot.T)),
            np.concatenate((kind, feats.kind[far].astype(str))),
            np.concatenate((strength, feats.strength[far])))


def _duplicates(landmarks, distance):
    """Pairs (older, younger) of confirmed landmarks of one kind that are one landmark twice."""
    conf = [lm for lm in landmarks if lm.id >= 0]
    if len(conf) < 2:
        return []
    xy = np.array([lm.xy for lm in conf])
    kind = np.array([lm.kind for lm in conf])
    close = np.linalg.norm(xy[:, None] - xy[None], axis=2) < distance
    close &= kind[:, None] == kind[None]
    out, gone = [], set()
    for a_i, b_i in zip(*np.nonzero(np.triu(close, 1))):
        a, b = conf[a_i], conf[b_i]
        # Seen together in one keyframe: two landmarks, however close.
        if id(a) in gone or id(b) in gone or {o[0] for o in a.seen} & {o[0] for o in b.seen}:
            continue
        keep, lose = (a, b) if a.id < b.id else (b, a)
        out.append((keep, lose))
        gone.add(id(lose))
    return out


def _to_world(pose, xy):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.asarray(xy) @ np.array([[c, s], [-s, c]]) + pose[:2]


def run(scans, *, odometry: str = "auto", detector=None, config: SlamConfig | None = None,
        progress: bool = False) -> SlamResult:
    """Landmark SLAM over `scans` with GTSAM's iSAM2.

    Parameters
    ----------
    scans : iterable of Scan
        The log (read into memory).
    odometry : str, default "auto"
        ``"log"``, ``"features"``, ``"noisy-reference[:SEED]"`` or ``"auto"``
        (:func:`lidarfeat.slam.odometry.parse_source`).
    detector : Detector, optional
        Default :class:`lidarfeat.StructureTensorDetector`. An
        :class:`~lidarfeat.baselines.ExternalDetections` is read by scan index.
    config : SlamConfig, optional
    progress : bool, default False
        Show a progress bar on standard error.

    Returns
    -------
    SlamResult

    Raises
    ------
    ValueError
        Fewer than 2 scans, or an odometry source the log cannot give.

    Examples
    --------
    >>> from lidarfeat.slam import simulated_drive
    >>> scans, world = simulated_drive("office", n_scans=40)
    >>> r = run(scans)
    >>> r.poses.shape[1], len(r.landmarks) > 10
    (3, True)
    """
    config = config or SlamConfig()
    scans = list(scans)
    if len(scans) < 2:
        raise ValueError(f"SLAM needs at least 2 scans, got {len(scans)}")
    source = parse_source(odometry, scans)
    has_reference = all(s.pose is not None for s in scans)
    reference = np.array([s.pose for s in scans]) if has_reference else None
    if source.kind == "noisy-reference":
        if reference is None:
            raise ValueError("noisy-reference odometry needs reference poses in every scan")
        odo = noisy_reference(reference, source.seed, config.odometry_model)
    elif source.kind == "log":
        odo = log_odometry(scans)
    else:
        odo = None
    if detector is None:
        from ..pipeline import StructureTensorDetector

        detector = StructureTensorDetector()
    features_of = _feature_reader(detector)
    start_pose = reference[0] if reference is not None else (
        odo[0] if odo is not None else np.zeros(3))

    t0 = time.perf_counter()
    graph = Graph(config.factor, config.robust, config.robust_k)
    model = config.odometry_model
    landmarks: list[_Landmark] = []
    confirmed: list[_Landmark] = []
    keyframes, stamps, dead_reckoning = [], [], []
    loop_closures = relocalisations = odometry_failures = 0
    pose = np.asarray(start_pose, dtype=np.float64)
    pose_cov = np.diag(PRIOR_SIGMAS ** 2)   # marginal of the last pose
    local_cov = pose_cov.copy()             # relative to the local map
    last_odo = None
    last_feats = None
    last_step = np.zeros(3)
    dr_pose = pose.copy()
    calibration = OdometryCalibration()
    measured = []  # the odometry's own step to each keyframe after the first
    anchored = []  # whether each keyframe's pose was tied to landmarks (enough pairs)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(scans), unit="scan", desc="slam", leave=False)
    for i, scan in enumerate(scans):
        if bar is not None:
            bar.update(1)
        k = len(keyframes)
        if k and odo is not None:
            step = relative_pose(odo[i], last_odo)
            if not _is_keyframe(step, config):
                continue
        feats, index = _clean(features_of(i, scan), config)
        if k == 0:
            step, step_cov = None, None
        elif odo is not None:
            measured.append(step)
            if config.calibrate_odometry:
                step = calibration.correct(step)
            step_cov = model.covariance(step)
        else:
            # Constant velocity as a wide prior: it rules out the aliases of a corridor.
            r = register(feats, last_feats, prior=last_step,
                         prior_cov=np.diag(np.square(config.features_odometry_sigma)) * 4.0,
                         config=config.association.registration)
            if r.success:
                step, step_cov = r.pose, r.cov
                if not _is_keyframe(step, config):
                    continue
            else:  # motion unknown: a keyframe, on the previous step with a wide covariance
                step, step_cov = last_step, np.diag(np.square(config.features_odometry_sigma))
                odometry_failures += 1
        if k:
            pose_cov = _propagate(pose_cov, step, step_cov)
            local_cov = _propagate(local_cov, step, step_cov)
            pose = compose(pose, step)
            # Dead reckoning: the odometry as measured.
            dr_pose = compose(dr_pose, measured[-1] if odo is not None else step)
        keyframes.append(i)
        stamps.append(float(scan.stamp) if scan.stamp is not None else float(i))
        dead_reckoning.append(dr_pose.copy())

        near = [lm for lm in landmarks
                if np.hypot(*(lm.xy - pose[:2])) < config.max_range + 3.0]
        old = [lm for lm in near if lm.id >= 0 and k - lm.last > config.loop_keyframes]
        a = None
        if len(old) >= config.association.loop_min_pairs:
            recent = [lm for lm in landmarks if lm.id >= 0 and lm.last < k
                      and k - lm.last <= config.recent_keyframes]
            *constellation, strength = _constellation(recent, pose, feats, config.association)
            fix = close_loop(*constellation, *_arrays(old), pose, pose_cov, config.association,
                             recent_strength=strength, old_strength=_strengths(old))
            if fix is not None:
                # Confirmed only if this keyframe's own features align with the old map too.
                a = associate(feats.xy, feats.cov, feats.kind, *_arrays(old), fix.pose,
                              _axes(fix.pose[2], local_cov + fix.cov), config.association,
                              drift_cov=_axes(fix.pose[2], pose_cov),
                              feature_strength=feats.strength,
                              landmark_strength=_strengths(old))
                a, near = (a, old) if a.aligned else (None, near)
        looped = a is not None
        if a is None:
            a = associate(feats.xy, feats.cov, feats.kind, *_arrays(near), pose,
                          _axes(pose[2], local_cov), config.association,
                          drift_cov=_axes(pose[2], pose_cov), feature_strength=feats.strength,
                          landmark_strength=_strengths(near))
        relocalisations += a.relocalised
        pose, local_cov = a.pose, _axes(a.pose[2], a.pose_cov, to_world=False)
        # iSAM2 starts the pose where the association put it: at the odometry's
        # prediction, the observations that close a loop would sit many sigma off
        # and the robust kernel would all but ignore them.
        graph.add_pose(k, pose, step, step_cov)
        anchored.append(len(a.pairs) >= CALIBRATION_PAIRS)
        rot = _rotation(pose[2])
        closed = False
        for f, j in a.pairs:
            lm = near[j]
            closed |= lm.id >= 0 and k - lm.last > config.loop_keyframes
            lm.strength = _mean_strength(lm.strength, len(lm.seen), feats.strength[f], 1)
            lm.seen.append((k, i, int(index[f]), feats.xy[f], feats.cov[f]))
            lm.info = lm.info + np.linalg.inv(rot @ feats.cov[f] @ rot.T)
            lm.last = k
            if lm.id >= 0:
                graph.observe(k, lm.id, feats.xy[f], feats.cov[f])
            elif len(lm.seen) >= config.confirm_observations:
                lm.id = len(confirmed)
                confirmed.append(lm)
                graph.add_landmark(lm.id, lm.xy)
                for kk, _, _, xy, cov in lm.seen:
                    graph.observe(kk, lm.id, xy, cov)
        loop_closures += closed
        for f in a.new if not looped else ():
            landmarks.append(_Landmark(
                _to_world(pose, feats.xy[f]),
                np.linalg.inv(_world_cov(pose, local_cov, feats.xy[f], feats.cov[f])),
                str(feats.kind[f]), [(k, i, int(index[f]), feats.xy[f], feats.cov[f])], k,
                float(feats.strength[f])))
        landmarks = [lm for lm in landmarks
                     if lm.id >= 0 or k - lm.last <= config.tentative_keyframes]

        graph.update()
        pose = graph.pose(k)
        pose_cov = graph.pose_cov(k)
        if odo is not None and config.calibrate_odometry and k and k % 10 == 0:
            tied = np.array(anchored)
            calibration.fit(measured, increments(graph.estimate(k + 1, 0)[0]),
                            tied[1:] & tied[:-1])
        for lm in near:
            if lm.id >= 0:
                lm.xy = graph.landmark(lm.id)
        for keep, gone in _duplicates(near, config.merge_distance):
            graph.merge(keep.id, gone.id)
            keep.strength = _mean_strength(keep.strength, len(keep.seen), gone.strength,
                                           len(gone.seen))
            keep.seen += gone.seen
            keep.info = keep.info + gone.info
            keep.last = max(keep.last, gone.last)
            gone.id = -2
        landmarks = [lm for lm in landmarks if lm.id != -2]
        if odo is not None:
            last_odo = odo[i]
        else:
            last_step = step if step is not None else last_step
            last_feats = feats
    if bar is not None:
        bar.close()
    graph.update(extra_iterations=3)
    n = len(keyframes)
    poses, points = graph.estimate(n, len(confirmed))
    pose_cov = np.array([graph.pose_cov(k) for k in range(n)]).reshape(-1, 3, 3)
    kept = [lm for lm in confirmed if lm.id >= 0]
    points = points[[lm.id for lm in kept]].reshape(-1, 2)
    lm_cov = np.array([graph.landmark_cov(lm.id) for lm in kept]).reshape(-1, 2, 2)
    obs = [(scan_i, feat_i, out) for out, lm in enumerate(kept)
           for (_, scan_i, feat_i, _, _) in lm.seen]
    obs_xy = [xy for lm in kept for (_, _, _, xy, _) in lm.seen]
    confirmed = kept
    kf = np.array(keyframes, dtype=np.int64)
    return SlamResult(
        stamps=np.array(stamps), keyframes=kf, poses=poses, pose_cov=pose_cov,
        reference=None if reference is None else reference[kf],
        odometry=np.array(dead_reckoning).reshape(-1, 3), landmarks=points, landmark_cov=lm_cov,
        landmark_kind=np.array([lm.kind for lm in confirmed], dtype=str),
        observations=np.array(obs, dtype=np.int64).reshape(-1, 3),
        observation_xy=np.array(obs_xy, dtype=np.float64).reshape(-1, 2),
        loop_closures=int(loop_closures), relocalisations=int(relocalisations),
        seconds=time.perf_counter() - t0, odometry_source=str(source),
        odometry_failures=int(odometry_failures))


#: The odometry calibration learns from the steps between keyframes that both paired
#: at least this many features with landmarks: elsewhere the estimate follows the
#: odometry, and would teach the calibration what it already assumes.
CALIBRATION_PAIRS = 3


def _is_keyframe(step, config: SlamConfig) -> bool:
    return (math.hypot(step[0], step[1]) >= config.keyframe_distance
            or abs(step[2]) >= config.keyframe_angle)


def _feature_reader(detector):
    """``features(i, scan)``: by index for file detections, else by detection (bad scan: none)."""
    if hasattr(detector, "features") and hasattr(detector, "scans"):
        return lambda i, scan: detector.features(i)

    def detect(i, scan):
        try:
            return detector.detect(scan)
        except ValueError:
            return Features.empty()

    return detect
