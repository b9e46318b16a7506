"""Rasterised multi-scale Kanade-Tomasi: the authors' earlier (2010) detector.

The scan is drawn into an occupancy image (anti-aliased line segments
between consecutive returns of one surface, so that the image shows
surfaces rather than sample dots, and no staircase of pixels looks like a
corner), and the Shi-Tomasi response, the smaller eigenvalue of
the image structure tensor (:func:`skimage.feature.corner_shi_tomasi`), is
computed at several scales. The response of a blurred corner peaks about
one window inside the vertex, so each peak is refined with Förstner's
operator (:func:`skimage.feature.corner_subpix`) on the same image, then
mapped back to metres; peaks are suppressed across scales.

Scales are an image pyramid: level ``l`` is drawn at ``pixel * 2**l`` metres
per pixel and filtered with the same sigmas in pixels, so a line or corner
gives the same response at every level and responses compare across scales
without normalisation. The cost grows with the image resolution times the
length of the drawn surfaces, not with the number of returns: at 2 cm per
pixel it is far above the structure-tensor detector's.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from .._extras import require
from ..features import Features
from ..scan import Scan
from .segmentation import breakpoint_segments

__all__ = ["KanadeTomasiDetector", "raster_samples", "splat"]

#: Side of the square tiles the image is processed in, pixels: at least the
#: margin, so that a tile's neighbours hold everything it needs, and about
#: twice it, which minimises the work per length of drawn line.
TILE = 64


def raster_samples(xy: np.ndarray, segments, pixel: float):
    """Points along the polylines of `segments`, in pixels, with their line length.

    Lines are sampled every half pixel or closer; each sample carries the
    length of line it stands for (pixels), so that splatting the samples
    bilinearly (:func:`splat`) draws every line with the same density
    whatever its direction or sub-pixel position. Point ``(u, v)`` in
    pixels is at ``(u * pixel, v * pixel)`` metres.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Points, metres.
    segments : array_like of (start, stop)
        Runs of consecutive points joined by lines; single points are dots
        of weight 1.
    pixel : float
        Pixel size, metres.

    Returns
    -------
    uv : ndarray, shape (K, 2)
        Sample positions in pixels, x then y.
    weight : ndarray, shape (K,)

    Examples
    --------
    >>> import numpy as np
    >>> uv, w = raster_samples(np.array([[0.0, 0.0], [0.2, 0.0]]), [(0, 2)], 0.1)
    >>> uv[:, 0].tolist(), w.tolist()
    ([0.0, 0.5, 1.0, 1.5, 2.0], [0.25, 0.5, 0.5, 0.5, 0.25])
    """
    uv, weight = [np.empty((0, 2))], [np.empty(0)]
    for a, b in segments:
        p = xy[a:b] / pixel
        if len(p) == 1:
            uv.append(p)
            weight.append(np.ones(1))
            continue
        d = np.diff(p, axis=0)
        length = np.hypot(d[:, 0], d[:, 1])
        steps = np.maximum(np.ceil(length / 0.5), 1).astype(int)
        t = np.concatenate([np.arange(s) / s for s in steps])
        k = np.repeat(np.arange(len(d)), steps)
        w = np.r_[(length / steps)[k], 0.0]
        # Each vertex sits between two steps; give it half of each.
        w[1:] = 0.5 * (w[1:] + w[:-1])
        w[0] *= 0.5
        uv.append(np.r_[p[k] + t[:, None] * d[k], p[-1:]])
        weight.append(w)
    return np.concatenate(uv), np.concatenate(weight)


def splat(uv: np.ndarray, weight: np.ndarray, shape) -> np.ndarray:
    """Image of `shape` with each sample's weight spread bilinearly over its 4 pixels.

    Pixel ``[r, c]`` is centred on ``(u, v) = (c, r)``; samples off the image
    are dropped.

    Examples
    --------
    >>> splat(np.array([[0.5, 0.0]]), np.array([1.0]), (1, 2)).tolist()
    [[0.5, 0.5]]
    """
    img = np.zeros(shape)
    base = np.floor(uv).astype(np.int64)
    frac = uv - base
    for dc, dr in ((0, 0), (1, 0), (0, 1), (1, 1)):
        c, r = base[:, 0] + dc, base[:, 1] + dr
        w = weight * (frac[:, 0] if dc else 1 - frac[:, 0]) * (frac[:, 1] if dr else 1 - frac[:, 1])
        ok = (c >= 0) & (c < shape[1]) & (r >= 0) & (r < shape[0])
        np.add.at(img, (r[ok], c[ok]), w[ok])
    return img


def _skimage_feature():
    return require("skimage.feature", "eval", "the Kanade-Tomasi baseline")


def _ideal_response(blur: float, sigma: float) -> float:
    """Peak response of a drawn right-angle corner, the unit of `min_response`."""
    arm = int(np.ceil(8 * (blur + sigma))) + 2
    size = 2 * arm + 1
    img = np.zeros((size, size))
    img[arm, arm:] = 1.0
    img[arm:, arm] = 1.0
    response = _skimage_feature().corner_shi_tomasi(ndimage.gaussian_filter(img, blur), sigma)
    return float(response.max())


def _radius(sigma: float) -> int:
    """Support radius of scipy's Gaussian filter (truncate = 4), pixels."""
    return int(4.0 * sigma + 0.5)


class KanadeTomasiDetector:
    """Shi-Tomasi corners of the rasterised scan at several scales.

    Parameters
    ----------
    pixel : float, default 0.02
        Pixel size of the finest level, metres.
    levels : int, default 3
        Pyramid levels (scales), each with twice the pixel of the previous.
    blur : float, default 1.0
        Gaussian blur of the drawn image, pixels (the derivative scale).
    sigma : float, default 3.0
        Gaussian window of the structure tensor, pixels (the integration
        scale): ``sigma * pixel * 2**l`` metres at level ``l``. Förstner's
        refinement may move a peak by at most twice this.
    min_response : float, default 0.3
        Peaks weaker than this fraction of the response of an ideal drawn
        right angle are dropped.
    max_range : float, default 30.0
        Only returns closer than this (metres) are drawn.
    grazing : float, default 10 degrees
        Breakpoint segmentation: which consecutive returns are joined by a
        drawn line (see :func:`~.segmentation.breakpoint_segments`).

    Notes
    -----
    The image is processed in tiles of :data:`TILE` pixels, each with a
    margin as wide as the filters reach, and only tiles that hold a drawn
    pixel: the response is exactly that of the whole image (it is zero
    far from any surface) at a cost that grows with the drawn length times
    the image resolution, not with the whole area in view. ``scale`` of each
    feature is the integration window of its level in metres, ``strength``
    its response in units of the ideal right angle, ``kind`` is
    ``"corner"``. The defaults came from a small sweep on simulated offices
    and parks (``docs/evaluation.md``).

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import simulate
    >>> f = KanadeTomasiDetector().detect(simulate.square_room_scan(side=6.0))
    >>> len(f), bool(np.all(np.abs(np.abs(f.xy) - 3.0) < 0.1))
    (4, True)
    """

    name = "kanade-tomasi"

    def __init__(self, pixel: float = 0.02, levels: int = 3, blur: float = 1.0,
                 sigma: float = 3.0, min_response: float = 0.3, max_range: float = 30.0,
                 grazing: float = np.radians(10.0)):
        if pixel <= 0 or levels < 1 or blur <= 0 or sigma <= 0:
            raise ValueError("pixel, blur and sigma must be > 0 and levels >= 1")
        self.pixel = pixel
        self.levels = levels
        self.blur = blur
        self.sigma = sigma
        self.min_response = min_response
        self.max_range = max_range
        self.grazing = grazing
        self._unit = _ideal_response(blur, sigma)
        self._peak_radius = int(np.ceil(self.sigma))
        self._window = 2 * int(np.ceil(2 * (blur + sigma))) + 1
        # Everything the inner part of a tile needs, from the drawn pixels
        # through blur, gradient, window, peak test and Förstner's window.
        self._margin = (_radius(blur) + 1 + _radius(sigma)
                        + max(self._peak_radius, self._window // 2) + 1)

    def detect(self, scan: Scan) -> Features:
        """Corners of `scan` in its sensor frame."""
        near = scan.ranges < self.max_range
        sub = Scan(scan.ranges[near], scan.angles[near], scan.beam[near], scan.n_beams,
                   scan.angle_min, scan.angle_max, scan.range_max)
        xy = sub.xy
        segments = breakpoint_segments(sub, grazing=self.grazing)
        tiles = []   # (pixel, origin, blurred image, rows, cols) of tiles with peaks
        for level in range(self.levels):
            pixel = self.pixel * 2 ** level
            tiles += [(pixel, *t) for t in self._peaks(*raster_samples(xy, segments, pixel))]
        if not tiles:
            return Features.from_xy(np.empty((0, 2)), kind="corner")
        pos = np.concatenate([p * (np.column_stack((c, r)) + o) for p, o, _, r, c, _ in tiles])
        strength = np.concatenate([t[5] for t in tiles])
        scale = np.concatenate([np.full(len(t[3]), self.sigma * t[0]) for t in tiles])
        owner = np.repeat(np.arange(len(tiles)), [len(t[3]) for t in tiles])
        first = np.r_[0, np.cumsum([len(t[3]) for t in tiles])]
        keep = _suppress(pos, scale, strength)
        # Förstner's refinement is the costly step per point: survivors only.
        for t in np.unique(owner[keep]):
            pixel, origin, img, rows, cols, _ = tiles[t]
            mine = keep[owner[keep] == t]
            k = mine - first[t]
            at = np.column_stack((rows[k], cols[k])).astype(np.float64)
            refined = _skimage_feature().corner_subpix(img, np.column_stack((rows[k], cols[k])),
                                    window_size=self._window)
            # NaN where Förstner cannot classify the point: keep the peak there.
            good = np.all(np.isfinite(refined), axis=1)
            good &= np.hypot(*(refined - at).T) <= 2 * self.sigma
            at[good] = refined[good]
            pos[mine] = pixel * (at[:, ::-1] + origin)
        return Features.from_xy(pos[keep], scale=scale[keep], strength=strength[keep],
                                kind="corner")

    def _peaks(self, uv: np.ndarray, weight: np.ndarray):
        """Yield (origin, blurred image, rows, cols, responses) of each tile with peaks.

        `origin` is the pixel ``(u, v)`` of the image's ``[0, 0]``; peaks lie
        in the tile proper, not in its margin.
        """
        m, size = self._margin, TILE + 2 * self._margin
        cell = np.floor(uv / TILE).astype(np.int64)
        for tile in np.unique(cell, axis=0):
            origin = tile * TILE - m
            near = np.all(np.abs(cell - tile) <= 1, axis=1)
            img = ndimage.gaussian_filter(splat(uv[near] - origin, weight[near], (size, size)),
                                          self.blur)
            response = _skimage_feature().corner_shi_tomasi(img, self.sigma) / self._unit
            peak = ((response == ndimage.maximum_filter(response, 2 * self._peak_radius + 1))
                    & (response >= self.min_response))
            peak[:m] = peak[-m:] = False
            peak[:, :m] = peak[:, -m:] = False
            rows, cols = np.nonzero(peak)
            if len(rows):
                yield origin, img, rows, cols, response[rows, cols]


def _suppress(pos: np.ndarray, scale: np.ndarray, strength: np.ndarray) -> np.ndarray:
    """Indices of the peaks with no stronger peak (any level) within twice their scale."""
    order = np.argsort(-strength, kind="stable")
    if len(order) == 0:
        return order
    tree = cKDTree(pos)
    alive = np.ones(len(pos), dtype=bool)
    kept = []
    for i in order:
        if not alive[i]:
            continue
        kept.append(i)
        for j in tree.query_ball_point(pos[i], 2 * scale[i]):
            if j != i and strength[j] <= strength[i]:
                alive[j] = False
    return np.array(kept, dtype=np.int64)
