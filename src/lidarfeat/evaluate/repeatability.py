"""Repeatability of features between scans with known poses, and its chance level.

The protocol of ``METHOD.md`` ("Evaluation protocol"): for every pair of scans
``(i, i + k)``, map the features of scan ``i`` into the sensor frame of scan
``i + k`` with the reference poses; keep those predicted visible there (inside
the field of view and the maximum range and, optionally, not hidden behind
what scan ``i + k`` measured at that bearing); the repeatability is the
fraction of them that have a feature of scan ``i + k`` within ``epsilon``.
Counts are pooled over all pairs, so every feature weighs the same.

A detector that fires everywhere is trivially repeatable, so the same
protocol run on the same number of random scan points per scan gives the
*chance* figure, and ``lift = repeatability / chance`` is what the detector
adds over it.

A detector that fires several times on one structure is favoured in the
same way: a feature of scan ``i`` then has several chances to find a
partner, and the cluster counts several times. :func:`clustered_share`
measures this, and :func:`thin` reduces each scan to one feature per
``epsilon`` disc so that the protocol can be run on distinct features.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..features import Features
from ..scan import Scan

__all__ = ["Repeatability", "repeatability", "chance", "random_points",
           "predicted_visible", "relative_pose", "epsilon_key", "thin", "clustered_share"]

#: How far (metres) behind the range scan j measured at its bearing a mapped
#: feature may lie and still count as visible: features sit on or near the
#: surface, so this absorbs pose error and corner points placed slightly
#: behind the last return, while a wall in front hides what lies behind it.
OCCLUSION_TOLERANCE = 0.3


def epsilon_key(epsilon: float) -> str:
    """The string an epsilon (metres) is keyed by in results: ``0.3 -> "0.3"``.

    Examples
    --------
    >>> epsilon_key(0.3), epsilon_key(0.25), epsilon_key(1)
    ('0.3', '0.25', '1')
    """
    return f"{float(epsilon):g}"


@dataclass(frozen=True)
class Repeatability:
    """Pooled counts of one repeatability run; rates derive from them.

    Counts are kept rather than rates so that runs can be added (``a + b``
    pools two runs with the same gaps and epsilons, as :func:`chance` does
    over its random draws).

    Attributes
    ----------
    gaps : tuple
        Scan gaps ``k`` of the pairs ``(i, i + k)``, or the labels of the
        sets of pairs given to :func:`repeatability` (``pairs=``).
    epsilons : tuple of float
        Match radii in metres, increasing.
    pairs : ndarray of int, shape (G,)
        Number of scan pairs per gap (or per set of pairs).
    visible : ndarray of int, shape (G,)
        Features of the first scan of each pair predicted visible in the
        second, summed over pairs.
    matched : ndarray of int, shape (G, E)
        Of those, how many have a feature of the second scan within epsilon.
    sq_error : ndarray of float, shape (G, E)
        Sum of the squared distances of the matched ones (m^2).
    features : int
        Features over all scans.
    scans : int
        Number of scans.

    Examples
    --------
    >>> r = Repeatability((1,), (0.3,), np.array([2]), np.array([10]),
    ...                   np.array([[8]]), np.array([[0.08]]), 12, 3)
    >>> float(r.rate[0, 0]), float(r.rms[0, 0]), r.features_per_scan
    (0.8, 0.1, 4.0)
    >>> r.as_dict()
    {'1': {'0.3': 0.8}}
    """

    gaps: tuple
    epsilons: tuple
    pairs: np.ndarray
    visible: np.ndarray
    matched: np.ndarray
    sq_error: np.ndarray
    features: int
    scans: int

    @property
    def rate(self) -> np.ndarray:
        """Repeatability per gap and epsilon, shape (G, E); NaN where nothing was visible."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.matched / self.visible[:, None]

    @property
    def rms(self) -> np.ndarray:
        """RMS distance (metres) of the matched features, shape (G, E); NaN if none matched."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(self.sq_error / self.matched)

    @property
    def features_per_scan(self) -> float:
        """Mean number of features per scan."""
        return self.features / self.scans if self.scans else float("nan")

    def as_dict(self, values=None) -> dict:
        """``{gap: {epsilon: value}}`` with string keys; `values` defaults to :attr:`rate`.

        NaN becomes ``None`` so the result is valid JSON.
        """
        values = self.rate if values is None else np.asarray(values)
        return {_label_key(k): {epsilon_key(e): _finite_or_none(values[g, j])
                         for j, e in enumerate(self.epsilons)}
                for g, k in enumerate(self.gaps)}

    def __add__(self, other: "Repeatability") -> "Repeatability":
        if (self.gaps, self.epsilons) != (other.gaps, other.epsilons):
            raise ValueError("can only pool repeatability runs with the same gaps and epsilons")
        return Repeatability(self.gaps, self.epsilons, self.pairs + other.pairs,
                             self.visible + other.visible, self.matched + other.matched,
                             self.sq_error + other.sq_error, self.features + other.features,
                             self.scans + other.scans)


def relative_pose(pose_from, pose_to) -> np.ndarray:
    """The pose of frame `pose_from` expressed in frame `pose_to`.

    Both are world poses ``(x, y, theta)``; a point ``p`` in the first frame
    is at ``R(theta) p + (x, y)`` in the second, with the returned values.
    Arrays of poses, shape (..., 3), give one relative pose per row.

    Examples
    --------
    >>> np.round(relative_pose([1.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2]), 6).tolist()
    [0.0, -1.0, -1.570796]
    >>> relative_pose([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]], [0.0, 0.0, 0.0]).tolist()
    [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]]
    """
    a = np.asarray(pose_from, dtype=np.float64)
    b = np.asarray(pose_to, dtype=np.float64)
    c, s = np.cos(b[..., 2]), np.sin(b[..., 2])
    dx, dy = a[..., 0] - b[..., 0], a[..., 1] - b[..., 1]
    dth = np.arctan2(np.sin(a[..., 2] - b[..., 2]), np.cos(a[..., 2] - b[..., 2]))
    return np.stack((c * dx + s * dy, -s * dx + c * dy, dth), axis=-1)


class _Sweeps:
    """The sweeps of many scans (no-returns as +inf), for bearing lookups of many points at once."""

    def __init__(self, scans):
        self.angle_min = np.array([s.angle_min for s in scans], dtype=np.float64)
        self.angle_max = np.array([s.angle_max for s in scans], dtype=np.float64)
        self.increment = np.array([s.angle_increment for s in scans], dtype=np.float64)
        self.range_max = np.array([s.range_max for s in scans], dtype=np.float64)
        self.n_beams = np.array([s.n_beams for s in scans], dtype=np.int64)
        self.first_beam = np.concatenate(([0], np.cumsum(self.n_beams)[:-1])).astype(np.int64)
        # One more +inf at the end: every lookup index is valid, even into a sweep of no beams.
        self.ranges = np.full(int(self.n_beams.sum()) + 1, np.inf)
        for s, first in zip(scans, self.first_beam):
            self.ranges[first + s.beam] = s.ranges

    def visible(self, xy: np.ndarray, scan: np.ndarray, occlusion: bool,
                tolerance: float) -> np.ndarray:
        """Which points `xy` (sensor frame of ``scan[k]`` for point k) that scan could see."""
        rho = np.hypot(xy[:, 0], xy[:, 1])
        bearing = np.arctan2(xy[:, 1], xy[:, 0])
        lo = self.angle_min[scan]
        ok = (bearing >= lo) & (bearing <= self.angle_max[scan]) & (rho < self.range_max[scan])
        if occlusion:
            inc, n = self.increment[scan], self.n_beams[scan]
            # Sweeps without evenly spaced beams cannot be looked up: field of view only.
            lookup = (inc > 0) & (n > 0)
            beam = np.rint((bearing - lo) / np.where(lookup, inc, 1.0))
            beam = np.clip(beam, 0, np.maximum(n - 1, 0)).astype(np.int64)
            ok &= ~lookup | (rho <= self.ranges[self.first_beam[scan] + beam] + tolerance)
        return ok


def predicted_visible(xy, scan: Scan, *, occlusion: bool = True,
                      tolerance: float = OCCLUSION_TOLERANCE) -> np.ndarray:
    """Which points (in `scan`'s sensor frame) `scan` could have seen.

    A point is visible when its bearing lies between the first and last beam
    of the sweep, its range is below ``scan.range_max`` and, with `occlusion`, it is
    no more than `tolerance` behind the range measured by the nearest beam
    (a no-return hides nothing).

    Parameters
    ----------
    xy : array_like, shape (N, 2)
        Points in the sensor frame of `scan`, metres.
    scan : Scan
        The scan whose view is tested; its beams must be evenly spaced.
    occlusion : bool, default True
        Also reject points hidden behind a measured surface.
    tolerance : float, default 0.3
        Metres behind the measured range that still count as visible.

    Returns
    -------
    ndarray of bool, shape (N,)

    Examples
    --------
    A wall 2 m ahead across the whole front half-plane:

    >>> import numpy as np
    >>> from lidarfeat import Scan
    >>> angles = np.radians(np.arange(-90, 91))
    >>> scan = Scan.from_ranges(2.0 / np.maximum(np.cos(angles), 1e-3), angles,
    ...                         range_max=30.0)
    >>> pts = [[1.9, 0.0], [2.2, 0.0], [3.0, 0.0], [-1.0, 0.0]]
    >>> predicted_visible(pts, scan).tolist()
    [True, True, False, False]
    >>> predicted_visible(pts, scan, occlusion=False).tolist()
    [True, True, True, False]
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return _Sweeps([scan]).visible(xy, np.zeros(len(xy), dtype=np.int64), occlusion, tolerance)


def _positions(features, index: int) -> np.ndarray:
    f = features.xy if isinstance(features, Features) else features
    xy = np.asarray(f, dtype=np.float64)
    if xy.size == 0:
        return np.empty((0, 2))
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"features of scan {index} must have shape (N, 2), got {xy.shape}")
    if not np.all(np.isfinite(xy)):
        raise ValueError(f"features of scan {index} have non-finite positions")
    return xy


def _check_poses(poses, n: int) -> np.ndarray:
    if poses is None or any(p is None for p in poses):
        raise ValueError("every scan needs a reference pose (x, y, theta)")
    p = np.asarray(poses, dtype=np.float64)
    if p.shape != (n, 3):
        raise ValueError(f"poses must have shape ({n}, 3), one per scan; got {p.shape}")
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(p), axis=1))[0])
        raise ValueError(f"pose of scan {bad} is not finite: {p[bad].tolist()}")
    return p


def _check_gaps(gaps) -> tuple:
    gaps = tuple(int(k) for k in gaps)
    if not gaps or any(k < 1 for k in gaps):
        raise ValueError(f"gaps must be integers >= 1, got {gaps}")
    return gaps


def _check_epsilons(epsilons) -> tuple:
    epsilons = tuple(sorted(float(e) for e in epsilons))
    if not epsilons or any(not (e > 0 and np.isfinite(e)) for e in epsilons):
        raise ValueError(f"epsilons must be positive distances in metres, got {epsilons}")
    return epsilons


#: Pairs counted at once: bounds the memory of the mapped features.
_PAIR_CHUNK = 4096


class _PairCounter:
    """Counts visible and matched features over many scan pairs in a few array operations.

    Every scan's features go into one KD-tree of 3-D points ``(x, y, j S)``,
    ``j`` the scan's index and ``S`` an integer larger than the largest
    epsilon: a point mapped into scan ``j`` and placed at height ``j S``
    finds only features of scan ``j`` within epsilon, at its exact 2-D
    distance (the heights are integers, exact in floating point, and cancel),
    so one query serves every pair of a chunk.
    """

    def __init__(self, xy, poses, scans, eps, occlusion, tolerance):
        self.poses, self.eps = poses, eps
        self.occlusion, self.tolerance = occlusion, tolerance
        self.sweeps = _Sweeps(scans)
        self.counts = np.array([len(p) for p in xy], dtype=np.int64)
        self.first = np.concatenate(([0], np.cumsum(self.counts)[:-1])).astype(np.int64)
        self.xy = np.concatenate(xy) if len(xy) else np.empty((0, 2))
        self.layer = float(np.floor(eps[-1]) + 1.0)
        owner = np.repeat(np.arange(len(xy)), self.counts)
        self.tree = cKDTree(np.column_stack((self.xy, owner * self.layer))) \
            if len(self.xy) else None

    def count(self, pairs: np.ndarray):
        """(visible, matched per epsilon, summed squared error per epsilon) over `pairs`."""
        src, dst = pairs[:, 0], pairs[:, 1]
        n = self.counts[src]
        total = int(n.sum())
        zero = (0, np.zeros(len(self.eps), dtype=np.int64), np.zeros(len(self.eps)))
        if not total:
            return zero
        pair = np.repeat(np.arange(len(pairs)), n)
        row = np.arange(total) - np.repeat(np.cumsum(n) - n, n) + self.first[src][pair]
        rel = relative_pose(self.poses[src], self.poses[dst])[pair]
        c, s = np.cos(rel[:, 2]), np.sin(rel[:, 2])
        f = self.xy[row]
        q = np.column_stack((c * f[:, 0] - s * f[:, 1] + rel[:, 0],
                             s * f[:, 0] + c * f[:, 1] + rel[:, 1]))
        target = dst[pair]
        keep = self.sweeps.visible(q, target, self.occlusion, self.tolerance)
        q, target = q[keep], target[keep]
        if self.tree is None or not len(q):
            return (len(q),) + zero[1:]
        d, _ = self.tree.query(np.column_stack((q, target * self.layer)),
                               distance_upper_bound=float(self.eps[-1]))
        hit = d[:, None] <= self.eps[None, :]
        return (len(q), hit.sum(axis=0), np.where(hit, d[:, None] ** 2, 0.0).sum(axis=0))


def _gap_pairs(n: int, k: int) -> np.ndarray:
    first = np.arange(max(n - k, 0))
    return np.column_stack((first, first + k))


def _check_pairs(pairs, n: int) -> dict:
    out = {}
    for label, p in pairs.items():
        p = np.asarray(p, dtype=np.int64).reshape(-1, 2)
        if p.size and (p.min() < 0 or p.max() >= n):
            raise ValueError(f"pairs {label}: scan indices must lie in 0..{n - 1}")
        out[label] = p
    if not out:
        raise ValueError("pairs: need at least one set of scan pairs")
    return out


def repeatability(features, poses, scans, gaps=(1, 5, 10), epsilons=(0.1, 0.2, 0.3, 0.5),
                  occlusion: bool = True,
                  tolerance: float = OCCLUSION_TOLERANCE, *, pairs=None) -> Repeatability:
    """Repeatability of features over scan pairs ``(i, i + k)``, or over given pairs.

    Parameters
    ----------
    features : sequence of Features or array_like (N_i, 2)
        Features of each scan in its sensor frame, metres, one entry per scan.
    poses : array_like, shape (n, 3)
        Reference pose ``(x, y, theta)`` of the sensor for each scan.
    scans : sequence of Scan
        The scans, for their field of view, maximum range and (with
        `occlusion`) measured ranges.
    gaps : sequence of int, default (1, 5, 10)
        Gaps ``k`` between the scans of a pair.
    epsilons : sequence of float, default (0.1, 0.2, 0.3, 0.5)
        Match radii in metres.
    occlusion : bool, default True
        Count only features not hidden behind what the other scan measured
        (see :func:`predicted_visible`); ``False`` tests field of view and
        range only.
    tolerance : float, default 0.3
        Occlusion tolerance in metres.
    pairs : mapping, optional
        Instead of `gaps`: label -> array_like (P, 2) of scan indices
        ``(i, j)``, the features of scan ``i`` mapped into scan ``j``. The
        labels take the place of the gaps in the result (the revisit
        measure, :func:`lidarfeat.evaluate.revisit.revisit`, labels its
        pairs by their pose radius).

    Returns
    -------
    Repeatability
        Counts pooled over all pairs; ``.rate`` and ``.rms`` give the figures.

    Raises
    ------
    ValueError
        If the lengths of `features`, `poses` and `scans` differ, a pose is
        missing or not finite, a feature array has the wrong shape, or a
        pair names a scan that does not exist.

    Examples
    --------
    Identical features on identical scans repeat perfectly:

    >>> import numpy as np
    >>> from lidarfeat import Scan
    >>> angles = np.radians(np.arange(-90, 91))
    >>> scan = Scan.from_ranges(np.full(181, 4.0), angles, range_max=30.0)
    >>> feats = [scan.xy[::30]] * 3
    >>> r = repeatability(feats, np.zeros((3, 3)), [scan] * 3, gaps=(1, 2))
    >>> r.rate.tolist()
    [[1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0, 1.0]]
    >>> r.visible.tolist()
    [14, 7]
    >>> repeatability(feats, np.zeros((3, 3)), [scan] * 3, epsilons=(0.3,),
    ...               pairs={"both": [[0, 2], [2, 0]]}).visible.tolist()
    [14]
    """
    n = len(scans)
    epsilons = _check_epsilons(epsilons)
    sets = {k: _gap_pairs(n, k) for k in _check_gaps(gaps)} if pairs is None \
        else _check_pairs(pairs, n)
    if len(features) != n:
        raise ValueError(f"got features for {len(features)} scans but {n} scans")
    poses = _check_poses(poses, n)
    xy = [_positions(f, i) for i, f in enumerate(features)]
    counter = _PairCounter(xy, poses, scans, np.asarray(epsilons), occlusion, tolerance)
    g_n = len(sets)
    counts = np.zeros(g_n, dtype=np.int64)
    visible = np.zeros(g_n, dtype=np.int64)
    matched = np.zeros((g_n, len(epsilons)), dtype=np.int64)
    sq_error = np.zeros((g_n, len(epsilons)))
    for g, set_pairs in enumerate(sets.values()):
        counts[g] = len(set_pairs)
        for start in range(0, len(set_pairs), _PAIR_CHUNK):
            v, m, e = counter.count(set_pairs[start:start + _PAIR_CHUNK])
            visible[g] += v
            matched[g] += m
            sq_error[g] += e
    return Repeatability(tuple(sets), epsilons, counts, visible, matched, sq_error,
                         int(sum(len(p) for p in xy)), n)


def thin(xy, radius: float) -> np.ndarray:
    """The features of one scan with none of the earlier kept ones within `radius`.

    Greedy in the given order, so a detector that lists its best features
    first keeps those.

    Parameters
    ----------
    xy : array_like, shape (N, 2)
        Positions, metres.
    radius : float
        Metres.

    Returns
    -------
    ndarray of int
        Indices of the kept features, in order.

    Examples
    --------
    >>> thin([[0.0, 0.0], [0.1, 0.0], [0.5, 0.0], [0.55, 0.0]], 0.3).tolist()
    [0, 2]
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    keep = []
    for i, p in enumerate(xy):
        if not keep or np.min(np.sum((xy[keep] - p) ** 2, axis=1)) >= radius * radius:
            keep.append(i)
    return np.asarray(keep, dtype=np.int64)


def clustered_share(features, radius: float) -> float:
    """Share of all features that have another feature of their own scan within `radius`.

    Parameters
    ----------
    features : sequence of Features or array_like (N_i, 2)
        One entry per scan.
    radius : float
        Metres.

    Returns
    -------
    float
        NaN without features.

    Examples
    --------
    >>> clustered_share([[[0.0, 0.0], [0.1, 0.0], [2.0, 0.0]], [[1.0, 1.0]]], 0.3)
    0.5
    """
    close = total = 0
    for i, f in enumerate(features):
        xy = _positions(f, i)
        total += len(xy)
        if len(xy) > 1:
            d, _ = cKDTree(xy).query(xy, k=2)
            close += int(np.sum(d[:, 1] < radius))
    return close / total if total else float("nan")


def random_points(scans, counts, rng) -> list:
    """For each scan, ``counts[i]`` distinct returns drawn at random (fewer if it has fewer).

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import Scan
    >>> scan = Scan.from_ranges(np.full(10, 1.0), angle_min=0.0, angle_increment=0.1)
    >>> [p.shape for p in random_points([scan, scan], [3, 20], np.random.default_rng(0))]
    [(3, 2), (10, 2)]
    """
    out = []
    for scan, c in zip(scans, counts):
        xy = scan.xy
        pick = rng.choice(len(xy), size=min(int(c), len(xy)), replace=False)
        out.append(xy[np.sort(pick)])
    return out


def chance(counts, poses, scans, gaps=(1, 5, 10), epsilons=(0.1, 0.2, 0.3, 0.5),
           occlusion: bool = True, tolerance: float = OCCLUSION_TOLERANCE,
           draws: int = 5, seed: int = 0, *, pairs=None) -> Repeatability:
    """Repeatability of random scan points, as many per scan as a detector gave.

    This is the figure a detector scores by luck at its feature density: the
    denser the features, the higher it is.

    Parameters
    ----------
    counts : sequence of int
        Number of points to draw in each scan (a detector's feature counts).
    poses, scans, gaps, epsilons, occlusion, tolerance, pairs
        As for :func:`repeatability`.
    draws : int, default 5
        Independent draws pooled together, to steady the figure.
    seed : int, default 0
        Seed of the random generator: the figure is reproducible.

    Returns
    -------
    Repeatability

    Examples
    --------
    Every return of a scan is "drawn" when the count exceeds the scan, so on
    identical scans the chance figure is 1:

    >>> import numpy as np
    >>> from lidarfeat import Scan
    >>> scan = Scan.from_ranges(np.full(181, 4.0), np.radians(np.arange(-90, 91)))
    >>> chance([500] * 3, np.zeros((3, 3)), [scan] * 3, gaps=(1,), draws=2).rate.tolist()
    [[1.0, 1.0, 1.0, 1.0]]
    """
    if len(counts) != len(scans):
        raise ValueError(f"got counts for {len(counts)} scans but {len(scans)} scans")
    if draws < 1:
        raise ValueError(f"draws must be >= 1, got {draws}")
    rng = np.random.default_rng(seed)
    total = None
    for _ in range(draws):
        r = repeatability(random_points(scans, counts, rng), poses, scans, gaps, epsilons,
                          occlusion, tolerance, pairs=pairs)
        total = r if total is None else total + r
    return total


def _label_key(label) -> str:
    # Gaps are ints ("5"), revisit radii floats ("1.5", "3"), other labels strings.
    return label if isinstance(label, str) else epsilon_key(label)


def _finite_or_none(value):
    value = float(value)
    return value if np.isfinite(value) else None
