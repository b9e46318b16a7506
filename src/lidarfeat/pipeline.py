"""The whole detector: spacing, contours, smoothing, normals, structure tensor,
localization, suppression, covariance.

Each stage lives in its own module with a plain NumPy function for use on
its own (:func:`lidarfeat.contours.find_contours`, ...) around a compiled
kernel. :func:`extract` chains the kernels inside one compiled function,
so a scan costs no Python work between the stages.
"""

from __future__ import annotations

import numba
import numpy as np

from . import _compile_notice  # noqa: F401  (before any kernel is compiled)
from .config import Config
from .contours import NOISE_SLACK, contour_kernel, free_ends
from .covariance import covariance_kernel
from .features import Features
from .localization import MAX_OFFSET, isolated_kernel, localize_kernel
from .noise import noise_kernel
from .normals import segment_kernel
from .scan import Scan
from .smoothing import smooth_scan
from .spacing import merge_kernel, min_spacing
from .sparse import sparse_kernel
from .suppression import suppress_kernel
from .tensor import window_kernel

__all__ = ["extract", "StructureTensorDetector"]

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
    centre, suppress the weaker of neighbouring candidates, propagate the
    range noise into a covariance for each feature, add the objects too
    sparse for a window if ``config.sparse_objects`` is set
    (:mod:`lidarfeat.sparse`), and drop the features located less
    precisely than ``config.max_position_std``.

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
        the detector (a non-finite position or covariance), which is raised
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
    xy, scale, strength, cov, corner = _detect(
        scan.ranges, scan.angles, scan.beam, scan.n_beams, bool(config.free_ends),
        bool(config.sparse_objects),
        -1.0 if config.sigma_r is None else float(config.sigma_r),
        float(config.join_angle), float(config.join_min), int(config.min_contour_points),
        float(config.beta), config.prior == "curvature-change", config.robust == "huber",
        float(config.huber_threshold), int(config.smoothing_iterations),
        np.asarray(config.scales, dtype=np.float64), float(config.min_isotropy),
        int(config.min_window_points), float(config.min_arc))
    # A comparison below would drop a NaN feature silently: a defect of the
    # detector must show. One sum is NaN or inf if any entry is (it cannot
    # overflow: ranges are below MAX_RANGE).
    if not np.isfinite(xy.sum() + cov.sum()):
        raise FloatingPointError("lidarfeat.extract computed a non-finite feature position "
                                 "or covariance")
    features = Features(xy=xy, scale=scale, strength=strength, cov=cov,
                        kind=np.where(corner, "corner", "circle"))
    # The larger eigenvalue of each 2x2 covariance, in closed form; compared
    # as a deviation, as the square of a huge max_position_std overflows.
    half_trace = 0.5 * (cov[:, 0, 0] + cov[:, 1, 1])
    spread = np.hypot(0.5 * (cov[:, 0, 0] - cov[:, 1, 1]), cov[:, 0, 1])
    return features[np.sqrt(half_trace + spread) <= config.max_position_std]


@numba.njit(cache=True)
def _detect(ranges, angles, beam, n_beams, allow_free, sparse, sigma, join_angle, join_min,
            min_contour_points, beta,
            change, huber, huber_threshold, iterations, scales, min_isotropy,
            min_window_points, min_arc):
    if sigma < 0:
        sigma = noise_kernel(ranges, angles, beam, join_angle)
    ranges, angles, beam, n_beams, raw = merge_kernel(
        ranges, angles, beam, n_beams, min_spacing(sigma, beta, change), NOISE_SLACK * sigma)
    bounds = contour_kernel(ranges, angles, beam, join_angle, sigma, join_min, min_contour_points)
    r_hat, band, inv = smooth_scan(ranges, angles, raw, bounds, sigma, beta, change, huber,
                                   huber_threshold, iterations)
    points = np.empty((r_hat.shape[0], 2))
    points[:, 0] = r_hat * np.cos(angles)
    points[:, 1] = r_hat * np.sin(angles)
    normal, seg_length, midpoint = segment_kernel(points)
    free = free_ends(ranges, beam, n_beams, bounds)
    centre, scale_index, strength, score, count, sums, span, contour = window_kernel(
        points, normal, seg_length, midpoint, bounds, free & allow_free, scales, min_isotropy,
        min_window_points, min_arc)
    centre_xy = points[centre]
    scale = scales[scale_index]
    xy, corner, valid = localize_kernel(centre_xy, scale, sums, MAX_OFFSET)
    isolated_kernel(xy, corner, valid, centre_xy, scale, sums, span, contour, bounds, free,
                    ranges, angles, sigma, MAX_OFFSET, count, min_window_points)
    # Most isotropic first; suppression keeps a candidate when no better one is near.
    order = np.argsort(-score, kind="mergesort")
    order = order[valid[order]]
    order = order[suppress_kernel(centre_xy[order], xy[order], scale[order])]
    cov = covariance_kernel(centre_xy[order], sums[order], span[order], contour[order],
                            corner[order], r_hat, angles, raw, bounds, band, inv, sigma)
    if not sparse:
        return xy[order], scale[order], strength[order], cov, corner[order]
    s_xy, s_scale, s_cov = sparse_kernel(ranges, angles, beam, n_beams, sigma, join_angle,
                                         join_min, min_contour_points)
    none = np.zeros(s_scale.shape[0], dtype=np.bool_)
    return (np.concatenate((xy[order], s_xy)), np.concatenate((scale[order], s_scale)),
            np.concatenate((strength[order], np.zeros_like(s_scale))),
            np.concatenate((cov, s_cov)), np.concatenate((corner[order], none)))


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
