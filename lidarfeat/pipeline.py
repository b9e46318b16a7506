"""The whole detector: contours, smoothing, normals, structure tensor, localization,
suppression, covariance."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .config import Config
from .contours import find_contours
from .covariance import covariances
from .features import Features
from .localization import localize
from .noise import estimate_range_noise
from .normals import segment_normals
from .scan import Scan
from .smoothing import smooth_ranges
from .suppression import suppress
from .tensor import window_candidates

__all__ = ["extract", "StructureTensorDetector"]


def extract(scan: Scan, config: Config | None = None) -> Features:
    """Features of one scan by structure tensors of surface normals (Li & Olson, 2011).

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
        covariances, strongest first.

    Examples
    --------
    The corners of a room seen from its middle:

    >>> from dataclasses import replace

import numpy as np
    >>> from lidarfeat import simulate
    >>> scan = simulate.square_room_scan(side=4.0, resolution=np.radians(0.5),
    ...                                  noise=0.01, rng=1)
    >>> feats = extract(scan)
    >>> sorted(np.round(np.abs(feats.xy), 1).tolist())
    [[2.0, 2.0], [2.0, 2.0], [2.0, 2.0], [2.0, 2.0]]
    >>> feats.kind.tolist()
    ['corner', 'corner', 'corner', 'corner']
    """
    config = Config() if config is None else config
    if not isinstance(scan, Scan):
        raise TypeError(f"extract() needs a lidarfeat.Scan, got {type(scan).__name__}")
    if not isinstance(config, Config):
        raise TypeError(f"extract() needs a lidarfeat.Config, got {type(config).__name__}")
    if config.sigma_r is None:
        config = replace(config, sigma_r=estimate_range_noise(scan, config.join_angle))
    bounds = find_contours(scan, config)
    if len(bounds) == 0:
        return Features.empty()
    ranges = smooth_ranges(scan.ranges, scan.angles, bounds, config)
    points = ranges[:, None] * np.column_stack((np.cos(scan.angles), np.sin(scan.angles)))
    segments = segment_normals(points)
    candidates = window_candidates(points, segments, bounds, config)
    xy, corner, valid = localize(candidates)
    candidates, xy, corner = candidates.select(valid), xy[valid], corner[valid]
    keep = suppress(candidates.centre, candidates.scale, candidates.strength)
    candidates, xy, corner = candidates.select(keep), xy[keep], corner[keep]
    cov = covariances(candidates, corner, ranges, scan.angles, bounds, config)
    return Features(xy=xy, scale=candidates.scale, strength=candidates.strength, cov=cov,
                    kind=np.where(corner, "corner", "circle"))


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
