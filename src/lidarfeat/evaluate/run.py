"""Run detectors over a log, time them, and compute every repeatability figure."""

from __future__ import annotations

import functools
import time

import numpy as np

from ..features import Features
from .agreement import agreement
from .repeatability import (OCCLUSION_TOLERANCE, _positions, chance, clustered_share,
                            epsilon_key, repeatability, thin)
from .revisit import MAX_PARTNERS, MIN_GAP, REVISIT_RADII, revisit, revisit_chance

__all__ = ["run_detector", "evaluate_features", "evaluate_detector", "evaluate_log",
           "reference_poses", "POSE_SOURCES", "GAPS", "EPSILONS", "RMS_EPSILON", "AGREEMENT_RADIUS"]

#: Scan gaps and match radii (metres) of the protocol.
GAPS = (1, 5, 10)
EPSILONS = (0.1, 0.2, 0.3, 0.5)
#: The radius whose matches give the headline re-detection RMS: the same as
#: the headline repeatability, so both figures describe the same matches.
RMS_EPSILON = 0.3
#: Radius (metres) within which another detector "finds" a tree-detector trunk.
AGREEMENT_RADIUS = 0.5


#: Where the poses of :func:`reference_poses` come from.
POSE_SOURCES = ("auto", "pose", "odometry", "static")


def reference_poses(scans, source: str = "auto") -> np.ndarray:
    """The poses to evaluate against: ``"pose"``, ``"odometry"``, ``"auto"`` or ``"static"``.

    ``"auto"`` takes the reference poses when every scan has one (CARMEN
    corrected logs) and the odometry otherwise (Victoria Park, whose loader
    integrates the dead reckoning; a ROS bag's ``/odom`` and ``/tf``).
    ``"static"`` is for a sensor that stands still: every pose is the origin.

    Raises
    ------
    ValueError
        If some scan lacks the requested pose, or (``"auto"``) the scans
        have neither.

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import Scan
    >>> s = Scan.from_ranges([1.0, 1.0], angle_min=0.0, angle_increment=0.1,
    ...                      odometry=(1.0, 2.0, 0.5))
    >>> reference_poses([s]).tolist()
    [[1.0, 2.0, 0.5]]
    >>> reference_poses([Scan.from_ranges([1.0], angle_min=0.0, angle_increment=0.1)])
    Traceback (most recent call last):
    ...
    ValueError: the log has no poses (neither reference poses nor odometry), and repeatability needs them to map features from one scan into another
    """
    if source not in POSE_SOURCES:
        raise ValueError(f"pose source must be one of {', '.join(POSE_SOURCES)}, "
                         f"got {source!r}")
    if source == "static":
        return np.zeros((len(scans), 3))
    if source == "auto":
        if all(s.pose is None and s.odometry is None for s in scans):
            raise ValueError("the log has no poses (neither reference poses nor odometry), "
                             "and repeatability needs them to map features from one scan "
                             "into another")
        source = "pose" if all(s.pose is not None for s in scans) else "odometry"
    missing = [i for i, s in enumerate(scans) if getattr(s, source) is None]
    if missing:
        raise ValueError(f"scan {missing[0]} (and {len(missing) - 1} more) has no "
                         f"{'reference pose' if source == 'pose' else 'odometry'}")
    return np.array([getattr(s, source) for s in scans], dtype=np.float64).reshape(-1, 3)


def run_detector(detector, scans, log_scans: int | None = None, progress=None):
    """Detect features in every scan, timing each call.

    A :class:`~lidarfeat.baselines.external.ExternalDetections` is not run:
    its keypoints are taken in file order (after checking it has one entry
    per scan of the log) and its times are NaN, since they were not measured
    here.

    Parameters
    ----------
    detector : Detector
    scans : sequence of Scan
        The first scans of a log (all of them by default).
    log_scans : int, optional
        Number of scans in the whole log, when `scans` are only its first
        ones: what an external detections file must match.
    progress : callable, optional
        Called as ``progress(done)`` with the number of scans done, after
        each scan (once, with all of them, for external detections).

    Returns
    -------
    features : list of Features
    seconds : ndarray, shape (n,)
        Wall-clock time of each ``detect`` call, after one untimed call on
        the first scan (which pays for JIT compilation and warms caches).

    Examples
    --------
    >>> from lidarfeat import simulate
    >>> from lidarfeat.baselines import LineCornerDetector
    >>> feats, seconds = run_detector(LineCornerDetector(), [simulate.square_room_scan()])
    >>> len(feats[0]), seconds.shape
    (4, (1,))
    """
    from ..baselines.external import ExternalDetections

    if isinstance(detector, ExternalDetections):
        detector.check_scans(len(scans) if log_scans is None else log_scans)
        features = [detector.features(i) for i in range(len(scans))]
        if progress is not None:
            progress(len(scans))
        return features, np.full(len(scans), np.nan)
    features, seconds = [], np.empty(len(scans))
    if len(scans):
        # Untimed warm-up: the first call pays for JIT compilation and caches.
        detector.detect(scans[0])
    for i, scan in enumerate(scans):
        t0 = time.perf_counter()
        f = detector.detect(scan)
        seconds[i] = time.perf_counter() - t0
        if not isinstance(f, Features):
            raise TypeError(f"{detector.name}.detect() returned {type(f).__name__}, "
                            "not lidarfeat.Features")
        features.append(f)
        if progress is not None:
            progress(i + 1)
    return features, seconds


def evaluate_features(features, scans, poses=None, *, seconds=None, gaps=GAPS,
                      epsilons=EPSILONS, occlusion: bool = True,
                      tolerance: float = OCCLUSION_TOLERANCE, chance_draws: int = 5,
                      seed: int = 0, revisit_radii=()) -> dict:
    """Every repeatability figure of one detector's features, as a JSON-ready dict.

    Parameters
    ----------
    features : sequence of Features or (N_i, 2) arrays
        One entry per scan, sensor frame.
    scans : sequence of Scan
    poses : array_like (n, 3), optional
        Reference sensor poses; by default :func:`reference_poses` ``(scans)``.
    seconds : array_like (n,), optional
        Detection time of each scan, for the timing fields.
    gaps, epsilons, occlusion, tolerance
        As for :func:`~lidarfeat.evaluate.repeatability`.
    chance_draws, seed
        As for :func:`~lidarfeat.evaluate.chance`.
    revisit_radii : sequence of float, default ()
        Pose radii (metres) of the revisit measure
        (:func:`~lidarfeat.evaluate.revisit.revisit`); none by default.

    Returns
    -------
    dict
        ``features_per_scan``, ``time_per_scan_us`` (mean) and
        ``time_median_us`` (``None`` without `seconds`), ``repeatability``,
        ``chance`` and ``lift`` (``{gap: {epsilon: value}}``),
        ``redetection_rms_m`` (``{gap: metres}`` at epsilon 0.3 m, or the
        largest epsilon if 0.3 is not among them), ``redetection_rms_by_epsilon``
        (``{gap: {epsilon: metres}}``), ``visible`` (``{gap: count}``: features
        predicted visible, the denominators), ``pairs``, ``clustered`` (share
        of features with another of their scan within 0.3 m, see
        :func:`~lidarfeat.evaluate.repeatability.clustered_share`) and
        ``thinned`` (``features_per_scan`` and ``repeatability`` of the
        features thinned to one per 0.3 m disc, in the detector's order).
        With `revisit_radii`, ``revisit``: the same ``repeatability``,
        ``chance``, ``lift``, ``redetection_rms_m``,
        ``redetection_rms_by_epsilon``, ``visible`` and ``pairs`` over the
        revisit pairs, keyed by radius (``"1.5"``, ``"3"``) instead of gap.

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import Scan
    >>> scan = Scan.from_ranges(np.full(181, 4.0), np.radians(np.arange(-90, 91)))
    >>> out = evaluate_features([scan.xy[::30]] * 4, [scan] * 4, np.zeros((4, 3)),
    ...                         gaps=(1,), epsilons=(0.3,))
    >>> out["features_per_scan"], out["repeatability"], out["redetection_rms_m"]
    (7.0, {'1': {'0.3': 1.0}}, {'1': 0.0})
    """
    if poses is None:
        poses = reference_poses(scans)
    rep = repeatability(features, poses, scans, gaps, epsilons, occlusion, tolerance)
    xy = [_positions(f, i) for i, f in enumerate(features)]
    distinct = repeatability([p[thin(p, RMS_EPSILON)] for p in xy], poses, scans, gaps,
                             epsilons, occlusion, tolerance)
    counts = [len(f) for f in features]
    luck = chance(counts, poses, scans, rep.gaps, rep.epsilons, occlusion, tolerance,
                  draws=chance_draws, seed=seed)
    secs = None if seconds is None else np.asarray(seconds, dtype=np.float64)
    timed = secs is not None and len(secs) and np.all(np.isfinite(secs))
    out = {
        "features_per_scan": rep.features_per_scan,
        "time_per_scan_us": float(np.mean(secs) * 1e6) if timed else None,
        "time_median_us": float(np.median(secs) * 1e6) if timed else None,
        **_figures(rep, luck),
        "clustered": clustered_share(xy, RMS_EPSILON),
        "thinned": {"features_per_scan": distinct.features_per_scan,
                    "repeatability": distinct.as_dict()},
    }
    if len(revisit_radii):
        options = dict(epsilons=epsilons, occlusion=occlusion, tolerance=tolerance)
        out["revisit"] = _figures(
            revisit(features, poses, scans, revisit_radii, **options),
            revisit_chance(counts, poses, scans, revisit_radii, draws=chance_draws, seed=seed,
                           **options))
    return out


def _figures(rep, luck) -> dict:
    """Repeatability, chance, lift, re-detection RMS, visible and pairs, per set of pairs."""
    with np.errstate(invalid="ignore", divide="ignore"):
        lift = rep.rate / luck.rate
    eps = rep.epsilons
    e_rms = eps.index(RMS_EPSILON) if RMS_EPSILON in eps else len(eps) - 1
    rms = rep.as_dict(rep.rms)
    keys = list(rms)
    return {"repeatability": rep.as_dict(), "chance": luck.as_dict(), "lift": rep.as_dict(lift),
            "redetection_rms_m": {k: v[epsilon_key(eps[e_rms])] for k, v in rms.items()},
            "redetection_rms_by_epsilon": rms,
            "visible": {k: int(v) for k, v in zip(keys, rep.visible)},
            "pairs": {k: int(v) for k, v in zip(keys, rep.pairs)}}


def evaluate_detector(detector, scans, poses=None, **options) -> dict:
    """Run `detector` over `scans`, time it, and compute every figure.

    Parameters
    ----------
    detector : Detector
        E.g. :class:`lidarfeat.StructureTensorDetector` or a baseline.
    scans : sequence of Scan
        Consecutive scans of one log.
    poses : array_like (n, 3), optional
        Reference sensor poses; by default each scan's ``pose`` (or its
        ``odometry`` where no scan has a pose).
    **options
        Passed to :func:`evaluate_features` (gaps, epsilons, occlusion, ...).

    Returns
    -------
    dict
        As :func:`evaluate_features`, plus ``name`` and ``scans``.

    Examples
    --------
    A square room seen from a sensor that creeps forward:

    >>> import numpy as np
    >>> from lidarfeat import simulate
    >>> from lidarfeat.baselines import LineCornerDetector
    >>> scans = [simulate.square_room_scan(position=(0.05 * i, 0.0), noise=0.01, rng=i)
    ...          for i in range(6)]
    >>> out = evaluate_detector(LineCornerDetector(), scans, gaps=(1, 5))
    >>> out["features_per_scan"], out["repeatability"]["5"]["0.1"]
    (4.0, 1.0)
    >>> out["lift"]["1"]["0.1"] > 2
    True
    """
    scans = list(scans)
    features, seconds = run_detector(detector, scans)
    out = {"name": detector.name, "scans": len(scans)}
    out.update(evaluate_features(features, scans, poses, seconds=seconds, **options))
    return out


def evaluate_log(scans, detectors, *, log: str = "", log_scans: int | None = None,
                 pose_source: str = "auto", gaps=GAPS, epsilons=EPSILONS,
                 occlusion: bool = True, tolerance: float = OCCLUSION_TOLERANCE,
                 chance_draws: int = 5, seed: int = 0, revisit_radii=REVISIT_RADII,
                 progress=None):
    """Evaluate several detectors on one log, in the same run.

    Parameters
    ----------
    scans : sequence of Scan
        Consecutive scans of the log.
    detectors : sequence of Detector
        With distinct names.
    log : str
        Name of the log, for the report.
    log_scans : int, optional
        Scans in the whole log when `scans` are only its first ones (see
        :func:`run_detector`); reported as ``log_scans``.
    pose_source : {"auto", "pose", "odometry", "static"}
        See :func:`reference_poses`.
    gaps, epsilons, occlusion, tolerance, chance_draws, seed
        The protocol (see :func:`evaluate_features`).
    revisit_radii : sequence of float, default (1.5, 3.0)
        Pose radii (metres) of the revisit measure, computed only with
        reference poses (``pose_source`` ``"pose"``, or ``"auto"`` finding
        them): dead reckoning drifts too far over a loop to tell where a
        place is met again. ``()`` leaves it out.
    progress : callable, optional
        Called as ``progress(name, done, total)``: with ``done = 0`` before
        each detector runs, then after each of its scans.

    Returns
    -------
    result : dict
        ``log``, ``scans``, ``log_scans``, ``poses`` (the pose source used), ``protocol``
        (every parameter above; ``revisit`` holds ``radii_m``, ``min_gap`` and
        ``max_partners``, or is ``None`` where the measure was not made),
        ``detectors`` (name -> the dict of
        :func:`evaluate_features`) and, when a detector is named ``"tree"``,
        ``tree_agreement`` (name of every other detector -> the dict of
        :func:`~lidarfeat.evaluate.agreement.agreement` within
        :data:`AGREEMENT_RADIUS`).
    features : dict
        Name -> list of Features per scan, e.g. for plotting.

    Raises
    ------
    ValueError
        On duplicate detector names or missing poses.

    Examples
    --------
    >>> from lidarfeat import simulate
    >>> from lidarfeat.baselines import LineCornerDetector, TreeDetector
    >>> scans = [simulate.square_room_scan(position=(0.05 * i, 0.0)) for i in range(4)]
    >>> result, feats = evaluate_log(scans, [LineCornerDetector(), TreeDetector()],
    ...                              log="room", gaps=(1,))
    >>> sorted(result["detectors"]), result["poses"], len(feats["line-corner"])
    (['line-corner', 'tree'], 'pose', 4)
    """
    scans = list(scans)
    names = [d.name for d in detectors]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"two detectors are named {dup[0]!r}; rename a detections file")
    poses = reference_poses(scans, pose_source)
    if pose_source == "auto":
        pose_source = "pose" if all(s.pose is not None for s in scans) else "odometry"
    result = {"log": log, "scans": len(scans),
              "log_scans": len(scans) if log_scans is None else log_scans, "poses": pose_source,
              "protocol": {"gaps": [int(k) for k in gaps], "epsilons": [float(e) for e in epsilons],
                           "occlusion": bool(occlusion), "occlusion_tolerance_m": tolerance,
                           "chance_draws": chance_draws, "seed": seed,
                           "rms_epsilon_m": RMS_EPSILON, "revisit": None},
              "detectors": {}}
    if pose_source != "pose":
        revisit_radii = ()
    if len(revisit_radii):
        result["protocol"]["revisit"] = {"radii_m": [float(r) for r in revisit_radii],
                                         "min_gap": MIN_GAP, "max_partners": MAX_PARTNERS}
    features = {}
    for detector in detectors:
        done = None
        if progress is not None:
            progress(detector.name, 0, len(scans))
            done = functools.partial(progress, detector.name, total=len(scans))
        feats, seconds = run_detector(detector, scans, log_scans, done)
        features[detector.name] = feats
        result["detectors"][detector.name] = evaluate_features(
            feats, scans, poses, seconds=seconds, gaps=gaps, epsilons=epsilons,
            occlusion=occlusion, tolerance=tolerance, chance_draws=chance_draws, seed=seed,
            revisit_radii=revisit_radii)
    if "tree" in features:
        result["tree_agreement"] = {name: agreement(f, features["tree"], AGREEMENT_RADIUS)
                                    for name, f in features.items() if name != "tree"}
    return result, features
