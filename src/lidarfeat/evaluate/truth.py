"""Accuracy against exact truth on simulated scans: precision, recall, RMSE, NEES.

The simulator knows every corner and trunk, so here a detector's features
are scored against the truth: features and truth points are paired one to
one (closest pairs first) within a match radius. *Recall* is the fraction of
the truth points a scan can show (:func:`lidarfeat.simulate.visible_corners`,
:func:`~lidarfeat.simulate.visible_trees`) that are paired, per class.
*Precision* is the fraction of features paired with some true corner or
trunk centre of the world, visible by that strict test or not (a corner
seen along one arm only is still a corner). The position errors of the
precision pairs give the RMSE, and the feature covariances their mean NEES
``e^T Sigma^-1 e``, which is 2 for consistent 2-D covariances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .. import simulate
from ..features import Features

__all__ = ["match_points", "truth_scores", "scan_truth", "simulated_truth", "demo_scenes",
           "evaluate_truth", "procedural_nees", "NeesSample", "MATCH_RADIUS", "CLASSES",
           "DEMO_REGIONS", "NEES_MATCH_RADIUS"]

#: Distance (metres) within which a feature counts as finding a truth point.
MATCH_RADIUS = 0.3
#: Classes of truth point.
CLASSES = ("corner", "tree")
#: Distance (metres) within which a feature is paired with a visible truth
#: point for :func:`procedural_nees`: a few deviations of the worst located
#: features, well inside the spacing of the truth points.
NEES_MATCH_RADIUS = 0.10
#: Parts of :func:`lidarfeat.simulate.demo_world` where sensor poses are drawn:
#: name -> (lower, upper) corner of the positions, metres.
DEMO_REGIONS = {"office": ((0.0, 0.0), (24.0, 14.0)), "park": ((0.0, 15.0), (40.0, 54.0))}


def match_points(a, b, radius: float = MATCH_RADIUS):
    """One-to-one pairs of points of `a` and `b` closer than `radius`.

    The pairing minimises the summed distance among pairs within `radius`
    (an assignment problem), so a feature between two truth points cannot
    take both.

    Returns
    -------
    ia, ib : ndarray of int
        Indices of the paired points of `a` and of `b`.

    Examples
    --------
    >>> ia, ib = match_points([[0, 0], [1, 0], [5, 5]], [[1.1, 0], [0.05, 0]])
    >>> ia.tolist(), ib.tolist()
    ([0, 1], [1, 0])
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    if not len(a) or not len(b):
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    # Pairs beyond the radius cost more than any set of pairs within it, so
    # the assignment only takes them when forced; they are dropped after.
    big = radius * (len(a) + len(b) + 1)
    ia, ib = linear_sum_assignment(np.where(d <= radius, d, big))
    ok = d[ia, ib] <= radius
    return ia[ok].astype(np.int64), ib[ok].astype(np.int64)


def _nees(error: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """NEES of each error against its covariance; NaN where the covariance is unusable."""
    out = np.full(len(error), np.nan)
    det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] * cov[:, 1, 0]
    ok = np.all(np.isfinite(cov.reshape(-1, 4)), axis=1) & (det > 0) & (cov[:, 0, 0] > 0)
    if ok.any():
        inv = np.linalg.inv(cov[ok])
        out[ok] = np.einsum("ni,nij,nj->n", error[ok], inv, error[ok])
    return out


def truth_scores(features, truths, radius: float = MATCH_RADIUS) -> dict:
    """Score features against truth points, pooled over scans.

    Parameters
    ----------
    features : sequence of Features or (N, 2) arrays
        One per scan, sensor frame.
    truths : sequence of dict
        One per scan, in the same frame: ``{class: (M, 2) array}`` of the
        visible truth for each class of :data:`CLASSES` (missing ones are
        empty), and optionally ``"all"``: every true point in the world,
        for precision (default: the visible ones).
    radius : float, default 0.3
        Match radius, metres.

    Returns
    -------
    dict
        ``features``, ``matched`` and ``precision``; per class ``truth``,
        ``found`` and ``recall``; ``rmse_m``, ``nees_mean`` (mean NEES of the
        matched features with usable covariances, ``None`` without any) and
        ``nees_count``. Undefined ratios are ``None``.

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import Features
    >>> f = Features.from_xy([[1.0, 0.1], [3.0, 3.0]], cov=np.tile(np.eye(2) * 0.01, (2, 1, 1)))
    >>> s = truth_scores([f], [{"corner": np.array([[1.0, 0.0]])}])
    >>> s["precision"], s["corner"]["recall"], round(s["rmse_m"], 3), round(s["nees_mean"], 3)
    (0.5, 1.0, 0.1, 1.0)
    >>> s["tree"]["recall"] is None
    True
    """
    n_feat = n_matched = 0
    truth_count = dict.fromkeys(CLASSES, 0)
    found = dict.fromkeys(CLASSES, 0)
    sq, nees = [], []
    for feats, truth in zip(features, truths):
        xy = feats.xy if isinstance(feats, Features) else np.asarray(feats).reshape(-1, 2)
        visible = [np.asarray(truth.get(c, ()), dtype=np.float64).reshape(-1, 2)
                   for c in CLASSES]
        label = np.concatenate([np.full(len(p), c) for c, p in zip(CLASSES, visible)])
        _, ib = match_points(xy, np.concatenate(visible), radius)
        for c, p in zip(CLASSES, visible):
            truth_count[c] += len(p)
            found[c] += int(np.sum(label[ib] == c))
        world = truth.get("all")
        world = np.concatenate(visible) if world is None else np.asarray(world).reshape(-1, 2)
        ia, ib = match_points(xy, world, radius)
        n_feat += len(xy)
        n_matched += len(ia)
        err = xy[ia] - world[ib]
        sq.append(np.sum(err ** 2, axis=1))
        if isinstance(feats, Features):
            nees.append(_nees(err, feats.cov[ia]))
    sq = np.concatenate(sq) if sq else np.empty(0)
    nees = np.concatenate(nees) if nees else np.empty(0)
    nees = nees[np.isfinite(nees)]
    out = {"features": n_feat, "matched": n_matched,
           "precision": n_matched / n_feat if n_feat else None,
           "rmse_m": float(np.sqrt(sq.mean())) if len(sq) else None,
           "nees_mean": float(nees.mean()) if len(nees) else None,
           "nees_count": int(len(nees))}
    for c in CLASSES:
        out[c] = {"truth": truth_count[c], "found": found[c],
                  "recall": found[c] / truth_count[c] if truth_count[c] else None}
    return out


def scan_truth(world, scan, pose) -> dict:
    """The truth a simulated `scan` of `world` from `pose` can show, in its sensor frame.

    Returns
    -------
    dict
        ``"corner"`` (C, 2) and ``"tree"`` (K, 2): the corners and trunk
        centres the scan shows (:func:`lidarfeat.simulate.visible_corners`,
        :func:`~lidarfeat.simulate.visible_trees`); ``"all"``: every corner
        and trunk centre of the world.

    Examples
    --------
    >>> from lidarfeat import simulate
    >>> world = simulate.office_world(0)
    >>> pose = simulate.free_poses(world, 1, seed=0)[0]
    >>> truth = scan_truth(world, simulate.scan(world, pose), pose)
    >>> sorted(truth), len(truth["all"]) == len(world.corners()) + len(world.circles)
    (['all', 'corner', 'tree'], True)
    """
    everything = np.concatenate((world.corners(), world.circles[:, :2]))
    return {"corner": simulate.to_sensor(simulate.visible_corners(world, scan), pose),
            "tree": simulate.to_sensor(simulate.visible_trees(world, scan)[:, :2], pose),
            "all": simulate.to_sensor(everything, pose)}


def simulated_truth(world=None, poses=None, *, n_scans: int = 60, seed: int = 0,
                    resolution: float = np.radians(1.0), noise: float = 0.01,
                    range_max: float = 30.0):
    """Simulated scans with the truth each one can show, in its sensor frame.

    Parameters
    ----------
    world : simulate.World, optional
        Default: :func:`lidarfeat.simulate.demo_world`, the world of
        ``lidarfeat demo`` (offices opening onto a park).
    poses : array_like (n, 3), optional
        Sensor poses; default: `n_scans` random poses clear of every surface.
    n_scans, seed, resolution, noise, range_max
        Number of random poses, seed of poses and noise, and the sensor
        (see :func:`lidarfeat.simulate.scan`).

    Returns
    -------
    scans : list of Scan
    truths : list of dict
        Per scan, sensor frame: ``"corner"`` (C, 2) and ``"tree"`` (K, 2),
        the visible truth; ``"all"``, every corner and trunk centre of the
        world.

    Examples
    --------
    >>> scans, truths = simulated_truth(n_scans=2)
    >>> len(scans), sorted(truths[0])
    (2, ['all', 'corner', 'tree'])
    """
    world = simulate.demo_world() if world is None else world
    if poses is None:
        poses = simulate.free_poses(world, n_scans, seed=seed)
    rng = np.random.default_rng(seed)
    scans, truths = [], []
    for pose in np.asarray(poses, dtype=np.float64).reshape(-1, 3):
        sc = simulate.scan(world, pose, resolution=resolution, noise=noise,
                           range_max=range_max, rng=rng)
        truths.append(scan_truth(world, sc, pose))
        scans.append(sc)
    return scans, truths


def demo_scenes(n_scans: int = 60, seed: int = 0, **sensor) -> dict:
    """Simulated scans with truth in each part of the ``lidarfeat demo`` world.

    Parameters
    ----------
    n_scans : int, default 60
        Scans per region of :data:`DEMO_REGIONS`, from random poses clear of
        every surface.
    seed : int, default 0
    **sensor
        ``resolution``, ``noise``, ``range_max`` (see :func:`simulated_truth`).

    Returns
    -------
    dict
        ``{region: (scans, truths)}``.

    Examples
    --------
    >>> scenes = demo_scenes(n_scans=2)
    >>> sorted(scenes), len(scenes["park"][0])
    (['office', 'park'], 2)
    """
    world = simulate.demo_world()
    out = {}
    for k, (name, bounds) in enumerate(DEMO_REGIONS.items()):
        poses = simulate.free_poses(world, n_scans, bounds=np.asarray(bounds), seed=seed + k)
        out[name] = simulated_truth(world, poses, seed=seed + k, **sensor)
    return out


def evaluate_truth(detector, scans, truths, radius: float = MATCH_RADIUS) -> dict:
    """Run `detector` on simulated scans and score it (see :func:`truth_scores`).

    Examples
    --------
    >>> from lidarfeat.baselines import TreeDetector
    >>> scans, truths = simulated_truth(n_scans=5, seed=1)
    >>> s = evaluate_truth(TreeDetector(), scans, truths)
    >>> s["tree"]["recall"] > 0.5
    True
    """
    from .run import run_detector

    features, seconds = run_detector(detector, scans)
    out = {"name": detector.name, "scans": len(scans),
           "time_per_scan_us": float(np.mean(seconds) * 1e6) if len(seconds) else None}
    out.update(truth_scores(features, truths, radius))
    return out


@dataclass(frozen=True)
class NeesSample:
    """NEES of features paired with the truth, from :func:`procedural_nees`.

    Attributes
    ----------
    nees : ndarray, shape (N,)
        ``e^T Sigma^-1 e`` of each paired feature.
    kind : ndarray of str, shape (N,)
        The truth's class of each: ``"corner"`` or ``"tree"``.
    resolution, noise : ndarray, shape (N,)
        Angular resolution (radians) and range noise (metres) of its scan.
    range : ndarray, shape (N,)
        Distance of the truth point from the sensor, metres.
    """

    nees: np.ndarray
    kind: np.ndarray
    resolution: np.ndarray
    noise: np.ndarray
    range: np.ndarray

    def summary(self, mask=None) -> dict:
        """Count, mean, median and share beyond the chi-square 95 % bound (5.99) of `mask`."""
        v = self.nees if mask is None else self.nees[mask]
        if not len(v):
            return {"count": 0, "mean": None, "median": None, "beyond_95": None}
        return {"count": int(len(v)), "mean": float(np.mean(v)), "median": float(np.median(v)),
                "beyond_95": float(np.mean(v > CHI2_2_95))}


#: The 95 % quantile of the chi-square distribution with two degrees of freedom.
CHI2_2_95 = -2.0 * np.log(0.05)


def procedural_nees(detector=None, *, worlds: int = 40, poses: int = 8, seed: int = 0,
                    resolutions_deg=(0.25, 0.5, 1.0), noise=(0.01, 0.03)) -> NeesSample:
    """NEES of a detector's features on procedurally generated worlds.

    Each of `worlds` worlds of :func:`lidarfeat.simulate.random_world` is seen
    from `poses` random free poses, each scan a full sweep at a resolution
    drawn from `resolutions_deg` and a range noise drawn uniformly from the
    interval `noise` (metres). Features are paired one to one with the
    corners and trunks the scan shows (:func:`scan_truth`) within
    ``NEES_MATCH_RADIUS``.

    Parameters
    ----------
    detector : Detector, optional
        Anything with ``.detect(scan) -> Features``; the structure-tensor
        detector with its defaults if omitted.
    worlds, poses, seed : int
        How many worlds and poses per world; the seed of all of them.
    resolutions_deg : sequence of float
        Angular resolutions to draw from, degrees.
    noise : (float, float)
        Range of the range noise, metres.

    Returns
    -------
    NeesSample

    Examples
    --------
    >>> sample = procedural_nees(worlds=2, poses=2)
    >>> s = sample.summary(sample.kind == "corner")
    >>> s["count"] > 0, 0.2 < s["median"] < 5
    (True, True)
    """
    if detector is None:
        from ..pipeline import StructureTensorDetector
        detector = StructureTensorDetector()
    rng = np.random.default_rng(seed)
    rows = []
    for w in range(worlds):
        world = simulate.random_world(int(rng.integers(2**31)))
        for pose in simulate.free_poses(world, poses, clearance=0.5,
                                        seed=int(rng.integers(2**31))):
            resolution = np.radians(rng.choice(np.asarray(resolutions_deg, dtype=float)))
            sigma = rng.uniform(*noise)
            scan = simulate.scan(world, pose, resolution=resolution, noise=sigma, rng=rng,
                                 fov=2 * np.pi - resolution)
            found = detector.detect(scan)
            truth = scan_truth(world, scan, pose)
            for kind in CLASSES:
                ia, ib = match_points(found.xy, truth[kind], NEES_MATCH_RADIUS)
                if not len(ia):
                    continue
                error = found.xy[ia] - truth[kind][ib]
                nees = _nees(error, found.cov[ia])
                rows += [(v, kind, resolution, sigma, float(np.hypot(*truth[kind][j])))
                         for v, j in zip(nees, ib)]
    v, kind, res, sig, dist = zip(*rows) if rows else ((),) * 5
    return NeesSample(np.array(v, dtype=float), np.array(kind, dtype=str),
                      np.array(res, dtype=float), np.array(sig, dtype=float),
                      np.array(dist, dtype=float))
