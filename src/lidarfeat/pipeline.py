"""The whole detector: spacing, contours, smoothing, normals, structure tensor,
localization, suppression, refinement of the surviving junctions, covariance.

Each stage lives in its own module with a plain NumPy function for use on
its own (:func:`lidarfeat.contours.find_contours`, ...) around a compiled
kernel. :func:`extract` chains the kernels inside one compiled function,
so a scan costs no Python work between the stages.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import _compile_notice  # noqa: F401  (before any kernel is compiled)
from ._kernel import kernel
from .config import Config
from .contours import contour_kernel, free_ends
from .covariance import covariance_kernel
from .features import Features
from .localization import (
    MAX_OFFSET,
    isolated_kernel,
    localize_kernel,
    refine_kernel,
    surface_kernel,
)
from .normals import segment_kernel
from .params import Params, params_of, scan_noise
from .scan import MAX_RANGE, Scan
from .smoothing import smooth_scan
from .spacing import merge_kernel
from .sparse import sparse_kernel
from .suppression import rank_kernel, suppress_kernel
from .tensor import window_kernel

__all__ = ["extract", "extract_many", "Batch", "StructureTensorDetector"]

#: A Config is immutable: one default serves every call (checking a new one
#: takes about 10 us, 5 % of an Intel scan).
_DEFAULT = Config()


def extract(scan: Scan, config: Config | None = None) -> Features:
    """Features of one scan by structure tensors of surface normals (Li & Olson, 2011).

    The stages, in order: estimate the range noise (unless
    ``config.sigma_r`` is set), merge returns closer together than the
    detector resolves (:mod:`lidarfeat.spacing`: dense scans, returns
    millimetres from the sensor), group the returns into contours, smooth
    them, take the segment normals, slide the windows of every scale and
    keep the strong local maxima, place each as a junction or a circle
    centre, suppress the weaker of neighbouring candidates, place the
    surviving junctions again with robust weights, propagate the
    range noise into a covariance for each feature, add the objects too
    sparse for a window if ``config.sparse_objects`` is set
    (:mod:`lidarfeat.sparse`), and drop the features located less
    precisely than ``config.max_position_std`` and the corners too weak
    for how imprecisely they are placed (``config.min_information``).

    Parameters
    ----------
    scan : Scan
        The scan, e.g. from :meth:`Scan.from_ranges` or a loader in
        :mod:`lidarfeat.datasets`.
    config : Config, optional
        Detector parameters; the defaults of :class:`Config` if omitted.

    Returns
    -------
    Features
        Positions (sensor frame, metres), scales, strengths, kinds and
        covariances, most isotropic window first (the order suppression ranks by),
        then the sparse objects if ``config.sparse_objects`` is set.

    Raises
    ------
    TypeError
        If `scan` is not a :class:`Scan` or `config` not a :class:`Config`
        (both check their own fields when built).
    FloatingPointError
        Never on any scan a :class:`Scan` accepts; it would mean a defect of
        the detector (a non-finite position, strength or covariance), which is raised
        rather than filtered out (``benchmarks/fuzz_scans.py`` looks for it).

    Examples
    --------
    The corners of a room seen from its middle:

    >>> import numpy as np
    >>> from lidarfeat import simulate
    >>> scan = simulate.square_room_scan(side=4.0, resolution=np.radians(0.5),
    ...                                  noise=0.01, rng=1)
    >>> feats = extract(scan)
    >>> sorted(np.round(np.abs(feats.xy), 1).tolist())
    [[2.0, 2.0], [2.0, 2.0], [2.0, 2.0], [2.0, 2.0]]
    >>> feats.kind.tolist()
    ['corner', 'corner', 'corner', 'corner']
    """
    config = _DEFAULT if config is None else config
    if not isinstance(scan, Scan):
        raise TypeError(f"extract() needs a lidarfeat.Scan, got {type(scan).__name__}")
    if not isinstance(config, Config):
        raise TypeError(f"extract() needs a lidarfeat.Config, got {type(config).__name__}")
    # As a plain tuple: numba types one in under a microsecond, a NamedTuple in three.
    xy, scale, strength, cov, corner = _detect(scan.ranges, scan.angles, scan.beam,
                                               scan.n_beams, tuple(params_of(config)),
                                               _sparse_flag(config))
    return Features(xy, scale, strength, cov, _KIND_NAMES.take(corner.view(np.uint8)))


#: Kind of a feature by its corner flag (False, True).
_KIND_NAMES = np.array(["circle", "corner"])


def _sparse_flag(config: Config):
    """The `sparse` argument of :func:`_detect` for `config`."""
    return True if config.sparse_objects else None


@kernel
def _detect(ranges, angles, beam, n_beams, fields, sparse):
    """The features of one scan under the :class:`~lidarfeat.params.Params` of `fields`,
    as arrays: positions, scales, strengths, covariances and corner flags.

    `sparse` is True to add the sparse objects, None to leave them out
    (:func:`_sparse_flag`). As None it is a type, not a value: numba then
    prunes their branch and compiles neither the sparse kernel nor its
    second instance of the contours, about 6 % of the first run's compile
    time, when the option is off (the default).
    """
    p = Params(*fields)
    noise = scan_noise(p, ranges, angles, beam)
    ranges, angles, beam, n_beams, raw = merge_kernel(ranges, angles, beam, n_beams,
                                                      noise.spacing, noise.slack)
    sigma = noise.sigma
    # In one loop, each cosine and sine comes from one call of the C library's sincos.
    ux, uy = np.empty(angles.shape[0]), np.empty(angles.shape[0])
    for i in range(angles.shape[0]):
        ux[i], uy[i] = np.cos(angles[i]), np.sin(angles[i])
    bounds = contour_kernel(ranges, angles, ux, uy, beam, p, noise, p.min_contour_points)
    r_hat, band, inv = smooth_scan(ranges, angles, ux, uy, raw, bounds, p, noise)
    points = np.empty((r_hat.shape[0], 2))
    for i in range(r_hat.shape[0]):  # no slice assignment: see smoothing.smooth_scan
        points[i, 0] = r_hat[i] * ux[i]
        points[i, 1] = r_hat[i] * uy[i]
    normal, seg_length, midpoint = segment_kernel(points)
    free = free_ends(ranges, beam, n_beams, bounds)
    centre, scale_index, strength, score, count, sums, span, contour = window_kernel(
        points, normal, seg_length, midpoint, bounds, free & p.allow_free, p)
    centre_xy = points[centre]
    scale = p.scales[scale_index]
    xy, corner, valid, cut = localize_kernel(centre_xy, scale, sums, span, points, sigma,
                                             MAX_OFFSET)
    isolated_kernel(xy, corner, valid, centre_xy, scale, sums, span, contour, bounds, free,
                    ranges, angles, sigma, MAX_OFFSET, count, p.min_window_points)
    surface_kernel(xy, corner, valid, span, ranges, ux, uy, sigma)
    # Most isotropic first; suppression keeps a candidate when no better one is near.
    order = rank_kernel(score, scale, centre_xy)
    order = order[valid[order]]
    order = order[suppress_kernel(centre_xy[order], xy[order], scale[order])]
    refine_kernel(xy, corner, order, span, cut, points, centre_xy, scale, MAX_OFFSET)
    cov, judged = covariance_kernel(centre_xy[order], xy[order], span[order], contour[order],
                                    corner[order], cut[order], r_hat, ux, uy, raw, bounds, band,
                                    inv, sigma)
    xy, scale, strength, corner = xy[order], scale[order], strength[order], corner[order]
    if sparse is not None:
        s_xy, s_scale, s_cov = sparse_kernel(ranges, angles, beam, n_beams, p, noise)
        xy = np.concatenate((xy, s_xy))
        scale = np.concatenate((scale, s_scale))
        strength = np.concatenate((strength, np.zeros_like(s_scale)))
        cov = np.concatenate((cov, s_cov))
        judged = np.concatenate((judged, np.zeros_like(s_scale)))
        corner = np.concatenate((corner, np.zeros(s_scale.shape[0], dtype=np.bool_)))
    return _precise(xy, scale, strength, cov, judged, corner, p.max_position_std,
                    p.min_information)


@kernel
def _precise(xy, scale, strength, cov, judged, corner, max_std, min_information):
    """The features whose position deviation (the larger axis of the covariance ellipse)
    is at most `max_std` metres, less the corners whose strength over `judged` (the mean
    variance of their position with the whole window's fit residual, see
    :func:`lidarfeat.covariance.covariance_kernel`) is below `min_information` (1/m^2)."""
    keep = np.empty(xy.shape[0], dtype=np.bool_)
    for i in range(xy.shape[0]):
        # A comparison would drop a NaN feature silently: a defect of the
        # detector must show.
        if not (np.isfinite(xy[i, 0]) and np.isfinite(xy[i, 1]) and np.isfinite(strength[i])
                and np.isfinite(cov[i, 0, 0])
                and np.isfinite(cov[i, 0, 1]) and np.isfinite(cov[i, 1, 0])
                and np.isfinite(cov[i, 1, 1]) and np.isfinite(judged[i])):
            raise FloatingPointError("lidarfeat.extract computed a non-finite feature "
                                     "position, strength or covariance")
        # The larger eigenvalue in closed form, compared as a deviation: the
        # square of a huge max_std overflows.
        half_trace = 0.5 * (cov[i, 0, 0] + cov[i, 1, 1])
        spread = np.hypot(0.5 * (cov[i, 0, 0] - cov[i, 1, 1]), cov[i, 0, 1])
        keep[i] = np.sqrt(half_trace + spread) <= max_std and (
            not corner[i] or strength[i] >= min_information * judged[i])
    return xy[keep], scale[keep], strength[keep], cov[keep], corner[keep]


@dataclass(frozen=True)
class Batch:
    """Features of many scans, from :func:`extract_many`.

    Attributes
    ----------
    features : list of Features
        The features of each scan, in the order of the scans.
    table : Features
        Every feature of every scan in one table, scan after scan.
    scan : ndarray of int, shape (len(table),)
        Which scan (index into the input) each row of `table` comes from.
    """

    features: list
    table: Features
    scan: np.ndarray


def extract_many(scans, config: Config | None = None, *, workers: int = 1,
                 angles=None, range_min: float = 0.0, range_max: float = np.inf) -> Batch:
    """Features of many scans in one compiled call per worker: :func:`extract` of each.

    Parameters
    ----------
    scans : sequence of Scan, or array_like of shape (S, B)
        The scans; or the raw ranges (metres) of S sweeps of the same B
        beams, one row per sweep, read as :meth:`Scan.from_ranges` reads
        one (with `angles`, `range_min` and `range_max`).
    config : Config, optional
        Detector parameters; the defaults of :class:`Config` if omitted.
    workers : int, default 1
        Threads running the scans in compiled code without Python's lock,
        in shares of contiguous scans of about equal returns (one share
        with one thread, :data:`SHARES_PER_WORKER` per thread with more);
        the features do not depend on it.
    angles : array_like, shape (B,), optional
        Bearings (radians) of the beams of a range array; required with one.
    range_min, range_max : float, optional
        The valid ranges of a range array (metres), as in
        :meth:`Scan.from_ranges`.

    Returns
    -------
    Batch
        The features of each scan, and all of them in one table with the
        index of their scan.

    Raises
    ------
    TypeError
        If `scans` holds something other than :class:`Scan` objects or
        `config` is not a :class:`Config`.
    ValueError
        If `workers` is not a positive integer, or a range array is not
        two-dimensional, has no `angles` or angles that
        :meth:`Scan.from_ranges` rejects.

    Examples
    --------
    Ten sweeps of a square room, as one array of ranges:

    >>> import numpy as np
    >>> from lidarfeat import simulate
    >>> one = simulate.square_room_scan(side=4.0, resolution=np.radians(0.5), noise=0.0)
    >>> ranges = np.tile(one.ranges, (10, 1))
    >>> batch = extract_many(ranges, angles=one.angles, workers=2)
    >>> [len(f) for f in batch.features] == [4] * 10, np.bincount(batch.scan).tolist()
    (True, [4, 4, 4, 4, 4, 4, 4, 4, 4, 4])
    >>> bool(np.array_equal(batch.features[3].xy, extract(one).xy))
    True
    """
    config = _DEFAULT if config is None else config
    if not isinstance(config, Config):
        raise TypeError(f"extract_many() needs a lidarfeat.Config, got {type(config).__name__}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"extract_many(): workers must be an integer >= 1, got {workers!r}")
    if isinstance(scans, np.ndarray) or angles is not None:
        source = _Stacked(*_stacked(scans, angles, range_min, range_max))
    else:
        source = _Concatenated(scans)
    fields = tuple(params_of(config))
    sparse = _sparse_flag(config)
    n = source.n_beams.shape[0]
    # Shares of about equal returns rather than scans: the work grows with
    # them. With threads, several shares each, handed out as threads come
    # free, so that none waits at the end for another's slower scans, and
    # the returns of one share are gathered while the threads work on the
    # others.
    shares = 1 if workers == 1 else min(SHARES_PER_WORKER * int(workers), max(n, 1))
    cuts = np.searchsorted(source.start, np.linspace(0, source.start[-1], shares + 1))
    cuts[0], cuts[-1] = 0, n

    def run(first, last):
        return _detect_many(*source.returns(first, last), fields, sparse)

    if shares == 1:
        parts = [run(0, n)]
    else:
        with ThreadPoolExecutor(int(workers)) as pool:
            pending = [pool.submit(run, cuts[k], cuts[k + 1]) for k in range(shares)]
            parts = [future.result() for future in pending]
    xy, scale, strength, cov, corner, counts = (
        np.concatenate([part[k] for part in parts]) for k in range(6))
    table = Features(xy, scale, strength, cov, _KIND_NAMES.take(corner.view(np.uint8)))
    ends = np.cumsum(counts)
    features = [table._rows(e - c, e) for c, e in zip(counts.tolist(), ends.tolist())]
    return Batch(features=features, table=table, scan=np.repeat(np.arange(n), counts))


#: Shares of the scans per thread in :func:`extract_many`.
SHARES_PER_WORKER = 8


class _Concatenated:
    """The returns of a sequence of Scans end to end, share by share."""

    def __init__(self, scans):
        self.scans = list(scans)
        for i, scan in enumerate(self.scans):
            if not isinstance(scan, Scan):
                raise TypeError(f"extract_many(): scans[{i}] is a {type(scan).__name__}, "
                                "not a lidarfeat.Scan")
        sizes = np.array([len(scan.ranges) for scan in self.scans], dtype=np.int64)
        self.start = np.zeros(len(self.scans) + 1, dtype=np.int64)
        np.cumsum(sizes, out=self.start[1:])
        self.n_beams = np.array([scan.n_beams for scan in self.scans], dtype=np.int64)

    def returns(self, first: int, last: int):
        """The arguments of :func:`_detect_many` for scans first..last-1."""
        chosen = self.scans[first:last]

        def joined(name, dtype):
            return (np.concatenate([getattr(scan, name) for scan in chosen]) if chosen
                    else np.empty(0, dtype=dtype))

        return (joined("ranges", np.float64), joined("angles", np.float64),
                joined("beam", np.int64), self.start[first:last + 1] - self.start[first],
                self.n_beams[first:last])


class _Stacked:
    """Returns already laid end to end (:func:`_stacked`), share by share."""

    def __init__(self, ranges, angles, beam, start, n_beams):
        self.ranges, self.angles, self.beam = ranges, angles, beam
        self.start, self.n_beams = start, n_beams

    def returns(self, first: int, last: int):
        """The arguments of :func:`_detect_many` for scans first..last-1."""
        a, b = self.start[first], self.start[last]
        return (self.ranges[a:b], self.angles[a:b], self.beam[a:b],
                self.start[first:last + 1] - a, self.n_beams[first:last])


def _stacked(ranges, angles, range_min, range_max):
    """The returns of S sweeps of shared bearings, end to end, as :meth:`Scan.from_ranges`
    keeps them."""
    if angles is None:
        raise ValueError("extract_many(): a range array needs the beams' angles")
    r = np.asarray(ranges)
    if r.ndim != 2:
        raise ValueError(f"extract_many(): a range array must be two-dimensional (scans, "
                         f"beams), got shape {r.shape}")
    # One sweep through Scan.from_ranges checks the angles, limits and types.
    first = Scan.from_ranges(r[0] if r.shape[0] else np.zeros(r.shape[1]), angles,
                             range_min=range_min, range_max=range_max)
    r = r.astype(np.float64)
    a = np.asarray(angles, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = (np.isfinite(r) & (r > 0) & (r >= float(range_min))
              & (r < first.range_max) & (r < MAX_RANGE))
    start = np.zeros(r.shape[0] + 1, dtype=np.int64)
    np.cumsum(ok.sum(axis=1), out=start[1:])
    return (r[ok], np.broadcast_to(a, r.shape)[ok], np.nonzero(ok)[1].astype(np.int64),
            start, np.full(r.shape[0], r.shape[1], dtype=np.int64))


@kernel(nogil=True)
def _detect_many(ranges, angles, beam, start, n_beams, fields, sparse):
    """:func:`_detect` of every scan of returns laid end to end (scan i from ``start[i]``
    to ``start[i + 1]``), as one table and the count of features of each scan."""
    n = n_beams.shape[0]
    counts = np.zeros(n, dtype=np.int64)
    parts = []
    for i in range(n):
        a, b = start[i], start[i + 1]
        part = _detect(ranges[a:b], angles[a:b], beam[a:b], n_beams[i], fields, sparse)
        counts[i] = part[0].shape[0]
        parts.append(part)
    total = counts.sum()
    xy = np.empty((total, 2))
    scale = np.empty(total)
    strength = np.empty(total)
    cov = np.empty((total, 2, 2))
    corner = np.empty(total, dtype=np.bool_)
    k = 0
    for i in range(n):
        p_xy, p_scale, p_strength, p_cov, p_corner = parts[i]
        # Loops rather than slice assignments: see smoothing.smooth_scan.
        for j in range(counts[i]):
            xy[k, 0], xy[k, 1] = p_xy[j, 0], p_xy[j, 1]
            scale[k], strength[k], corner[k] = p_scale[j], p_strength[j], p_corner[j]
            cov[k, 0, 0], cov[k, 0, 1] = p_cov[j, 0, 0], p_cov[j, 0, 1]
            cov[k, 1, 0], cov[k, 1, 1] = p_cov[j, 1, 0], p_cov[j, 1, 1]
            k += 1
    return xy, scale, strength, cov, corner, counts


class StructureTensorDetector:
    """:func:`extract` behind the :class:`lidarfeat.Detector` interface.

    Parameters
    ----------
    config : Config, optional

    Examples
    --------
    >>> from lidarfeat import simulate
    >>> detector = StructureTensorDetector()
    >>> detector.name
    'structure-tensor'
    >>> len(detector.detect(simulate.square_room_scan()))
    4
    """

    name = "structure-tensor"

    def __init__(self, config: Config | None = None):
        self.config = Config() if config is None else config

    def detect(self, scan: Scan) -> Features:
        """Features of `scan` (see :func:`extract`)."""
        return extract(scan, self.config)
