"""Structure tensor: feature strength of circular windows slid along the contours.

For a window of radius rho centred at contour point c, the structure tensor
of the normals is

    A(c, rho) = sum_k l_k n_k n_k^T

over the segments k of the same contour inside the disk, reached from c
without leaving it. Weighting by the segment length l_k makes A approximate
the integral of n n^T along the surface, whatever the sampling density.
The strength is lambda_min(A) / (2 rho): 0 on a straight wall, 0.5 at a
right-angle corner whose arms cross the disk. Candidates are chosen and
ranked by the isotropy 2 lambda_min / trace(A) instead, which is the
strength divided by the share of the window's diameter that the contour
fills: the same for a full window, but not penalising a small trunk in a
large window or a corner whose arm ends at a real edge. On the Intel log
it raised k=1 repeatability from 0.755 to 0.776 (docs/tuning.md).

A window is rejected when it holds fewer than ``min_window_points``
returns (unless it holds its whole contour: such a small object is kept
only if :func:`lidarfeat.localization.isolated_circles` finds it round),
when the contour inside is shorter than ``min_arc * rho``, or when
the contour ends inside the inner part of the disk (within
``OCCLUDED_END_CLEARANCE * rho`` of the centre) on one side only, at an
occluded end: an occlusion boundary or the edge of the field of view, where
the tensor sees partial data (missing-data challenge). Ends the sensor sees
past (:func:`lidarfeat.contours.free_ends`) are real ends of the surface and
are kept, and so is a contour that lies inside the disk as a whole (a trunk,
a pillar, a box): all of it is seen.

Candidates are the windows that reach ``min_isotropy`` and are local maxima
of it along their contour at their scale. Consecutive windows that hold the
same segments score exactly alike: such a run is a maximum when the windows
either side of it score lower, and both its ends are candidates (suppression
keeps one), so that a scan read backwards gives the same features. Every window sum is a difference of
prefix sums, and the reach of each window along the arc length by two
pointers that only move forward with the window's centre, so the detection
is O(n * scales) but for curved stretches, where the reach is walked out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._kernel import kernel
from .config import Config
from .normals import Segments
from .params import params_of

__all__ = ["Candidates", "window_candidates", "add_segment", "segment_terms", "N_SUMS"]

#: Window sums kept per candidate, in the candidate's own frame (origin at
#: the window centre): sum l, sum l n n^T (xx, xy, yy), sum l m (x, y),
#: sum l n (n.m) (x, y), sum l (n.m)^2, sum l |m|^2.
N_SUMS = 10

#: An occluded contour end rejects a window only within this many radii of
#: its centre. Further out it merely shortens one arm of what the window
#: sees; rejecting those windows too lost features whenever something
#: passed in front of one arm. 0.5 (from 1) gave Intel 0.764 / 0.706 ->
#: 0.768 / 0.709 at 4.35 -> 4.51 features per scan, office corner recall at
#: 0.5 degrees 0.993 -> 1.000 (docs/tuning.md).
OCCLUDED_END_CLEARANCE = 0.5


@dataclass(frozen=True)
class Candidates:
    """Feature candidates: windows that are strong local maxima along a contour.

    Attributes
    ----------
    centre : ndarray, shape (K, 2)
        Window centre (a smoothed contour point), metres.
    scale : ndarray, shape (K,)
        Window radius rho, metres.
    strength : ndarray, shape (K,)
        lambda_min / (2 rho).
    score : ndarray, shape (K,)
        Isotropy 2 lambda_min / trace, in [0, 1]: what candidates are
        ranked by.
    points : ndarray of int, shape (K,)
        Number of returns inside the window.
    sums : ndarray, shape (K, N_SUMS)
        Window sums relative to the centre (see ``N_SUMS``).
    segments : ndarray of int, shape (K, 2)
        First and last segment inside the window (segment k joins points
        k and k+1).
    contour : ndarray of int, shape (K,)
        Row of the window's contour in the contour bounds.
    contour_points : ndarray, shape (n, 2)
        The smoothed contour points the windows lie on, which `segments`
        index (localization reads the segment at a vertex from them).
    """

    centre: np.ndarray
    scale: np.ndarray
    strength: np.ndarray
    score: np.ndarray
    points: np.ndarray
    sums: np.ndarray
    segments: np.ndarray
    contour: np.ndarray
    contour_points: np.ndarray

    def __len__(self) -> int:
        return int(self.scale.shape[0])


def window_candidates(points: np.ndarray, segments: Segments, bounds: np.ndarray,
                      config: Config, free: np.ndarray | None = None) -> Candidates:
    """Strong windows of every scale in `config.scales` along the contours.

    Parameters
    ----------
    points : ndarray, shape (n, 2)
        Smoothed contour points, metres.
    segments : Segments
        Their normals (see :func:`lidarfeat.normals.segment_normals`).
    bounds : ndarray of int, shape (C, 2)
        Contours as ``[start, stop)``.
    config : Config
        Uses `scales`, `min_isotropy`, `min_window_points`, `min_arc`.
    free : ndarray of bool, shape (C, 2), optional
        Which contour ends are free (see
        :func:`lidarfeat.contours.free_ends`); none if omitted.

    Returns
    -------
    Candidates

    Examples
    --------
    Two 1 m arms meeting at a right angle: the strongest window sits near
    the vertex (1, 1) with strength 0.5.

    >>> import numpy as np
    >>> from lidarfeat import Config
    >>> from lidarfeat.normals import segment_normals
    >>> t = np.linspace(0.0, 1.0, 51)
    >>> pts = np.r_[np.c_[1.0 + 0 * t, t][:-1], np.c_[1.0 - t, 1.0 + 0 * t]]
    >>> bounds = np.array([[0, len(pts)]])
    >>> c = window_candidates(pts, segment_normals(pts), bounds, Config(scales=(0.4,)))
    >>> best = np.argmax(c.strength)
    >>> bool(np.hypot(*(c.centre[best] - 1.0)) < 0.1), round(float(c.strength[best]), 3)
    (True, 0.5)
    """
    params = params_of(config)
    scales = params.scales
    bounds = np.asarray(bounds, dtype=np.int64).reshape(-1, 2)
    free = np.zeros(bounds.shape, dtype=np.bool_) if free is None else np.asarray(free, dtype=np.bool_)
    centre, scale_index, strength, score, count, sums, span, contour = window_kernel(
        points, segments.normal, segments.length, segments.midpoint, bounds, free, params)
    return Candidates(centre=points[centre].reshape(-1, 2), scale=scales[scale_index],
                      strength=strength, score=score, points=count, sums=sums, segments=span,
                      contour=contour, contour_points=points)


@kernel
def segment_terms(ax, ay, bx, by, ox, oy):
    """Chord, length, normal and midpoint (relative to (ox, oy)) of the segment from point a
    to point b; normal and midpoint are zero for a segment of length 0, which the window
    sums leave out."""
    dx, dy = bx - ax, by - ay
    l = np.sqrt(dx * dx + dy * dy)  # as in lidarfeat.normals.segment_kernel
    if not l > 0:
        return dx, dy, l, 0.0, 0.0, 0.0, 0.0
    per = 1.0 / l
    return dx, dy, l, -dy * per, dx * per, ax + 0.5 * dx - ox, ay + 0.5 * dy - oy


@kernel
def add_segment(acc, l, nx, ny, mx, my):
    """Add one segment (length l, normal n, midpoint m) to the window sums `acc`."""
    nm = nx * mx + ny * my
    acc[0] += l
    acc[1] += l * nx * nx
    acc[2] += l * nx * ny
    acc[3] += l * ny * ny
    acc[4] += l * mx
    acc[5] += l * my
    acc[6] += l * nx * nm
    acc[7] += l * ny * nm
    acc[8] += l * nm * nm
    acc[9] += l * (mx * mx + my * my)


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _prefix(normal, length, midpoint, start, stop, out, arc_mid):
    """Prefix sums of the window terms of segments start..stop-1, origin at midpoint[start],
    in rows start..stop of `out`, and the arc length to each segment's midpoint in `arc_mid`."""
    ox, oy = midpoint[start, 0], midpoint[start, 1]
    # Element by element: a whole-row assignment costs more than the sums.
    for q in range(N_SUMS):
        out[start, q] = 0.0
    for s in range(start, stop):
        for q in range(N_SUMS):
            out[s + 1, q] = out[s, q]
        add_segment(out[s + 1], length[s], normal[s, 0], normal[s, 1],
                    midpoint[s, 0] - ox, midpoint[s, 1] - oy)
        arc_mid[s] = out[s, 0] + 0.5 * length[s]


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _shift(raw, dx, dy, out):
    """Window sums moved from the prefix origin to an origin at (dx, dy) from it."""
    l, axx, axy, ayy = raw[0], raw[1], raw[2], raw[3]
    mx, my, bx, by = raw[4], raw[5], raw[6], raw[7]
    # With m' = m - d: n.m' = n.m - n.d, so each sum expands in powers of d.
    bdx = axx * dx + axy * dy
    bdy = axy * dx + ayy * dy
    out[0] = l
    out[1], out[2], out[3] = axx, axy, ayy
    out[4] = mx - l * dx
    out[5] = my - l * dy
    out[6] = bx - bdx
    out[7] = by - bdy
    out[8] = raw[8] - 2.0 * (bx * dx + by * dy) + (bdx * dx + bdy * dy)
    out[9] = raw[9] - 2.0 * (mx * dx + my * dy) + l * (dx * dx + dy * dy)


@kernel(inline="always")
def _near(point, x, y, d2):
    return (point[0] - x) ** 2 + (point[1] - y) ** 2 < d2


@kernel(inline="always")
def _spread(pre, lo, hi):
    """Half the trace of the tensor of segments lo..hi, and the square of half the
    difference of its eigenvalues, from the prefix sums."""
    a = pre[hi + 1, 1] - pre[lo, 1]
    b = pre[hi + 1, 2] - pre[lo, 2]
    d = pre[hi + 1, 3] - pre[lo, 3]
    return 0.5 * (a + d), 0.25 * (a - d) ** 2 + b * b


@kernel(inline="always")
def _lambda_min(half_tr, spread2):
    """The smaller eigenvalue of a tensor, from :func:`_spread`."""
    return half_tr - np.sqrt(spread2)


@kernel
def window_kernel(points, normal, length, midpoint, bounds, free, p):
    scales, min_isotropy, min_points, min_arc = (p.scales, p.min_isotropy,
                                                 p.min_window_points, p.min_arc)
    n_scales = scales.shape[0]
    n = points.shape[0]
    # A window scores below min_isotropy when the half-difference of its
    # tensor's eigenvalues exceeds 1 - min_isotropy times their mean. The
    # score is rounded to about 1e-16 of the mean, whatever min_isotropy, so
    # the margin has a part of its own beside the relative one.
    cut = ((1.0 - min_isotropy) * (1.0 + 1e-9) + 1e-12) ** 2 if min_isotropy <= 1.0 else 0.0
    # Every window's score decides which are local maxima, but only those few
    # need their strength, point count and shifted sums: they are computed
    # once the maxima are known, from the window's reach and the prefix sums
    # (kept for the whole scan, a contour's rows from its first point).
    score = np.full((n_scales, n), -1.0)
    reach = np.empty((n_scales, n, 2), dtype=np.int64)
    keep = np.zeros((n, n_scales), dtype=np.bool_)
    owner = np.empty(n, dtype=np.int64)
    pre = np.empty((n, N_SUMS))
    arc_mid = np.empty(n)
    k = 0
    for ci in range(bounds.shape[0]):
        start, stop = bounds[ci, 0], bounds[ci, 1]
        first, last = start, stop - 2  # segments of this contour
        if last < first:
            continue
        owner[start:stop] = ci
        # Arc length along the contour to each segment's midpoint. A segment
        # less than rho away along the contour is inside the disk (a chord is
        # never longer than its arc), so the walk out of the disk can start
        # there: exact, and O(1) amortised on all but curved stretches.
        _prefix(normal, length, midpoint, first, last + 1, pre, arc_mid)
        for si in range(n_scales):
            rho = scales[si]
            # A window holds at most its whole contour (the prefix sums of the
            # lengths only grow): on a contour shorter than min_arc * rho every
            # window of this scale is too short.
            if pre[stop - 1, 0] < min_arc * rho:
                continue
            r2 = rho * rho
            clear2 = (OCCLUDED_END_CLEARANCE * rho) ** 2
            # The first midpoint beyond at - rho along the contour and the first
            # at or beyond at + rho: both only move forward as c does.
            below, above = first, first
            for c in range(start, stop):
                px, py = points[c, 0], points[c, 1]
                at = pre[c, 0]
                while below <= last and arc_mid[below] <= at - rho:
                    below += 1
                while above <= last and arc_mid[above] < at + rho:
                    above += 1
                lo = min(below, c)
                while lo - 1 >= first and (midpoint[lo - 1, 0] - px) ** 2 + (midpoint[lo - 1, 1] - py) ** 2 < r2:
                    lo -= 1
                hi = max(above - 1, c - 1)
                while hi + 1 <= last and (midpoint[hi + 1, 0] - px) ** 2 + (midpoint[hi + 1, 1] - py) ** 2 < r2:
                    hi += 1
                if hi < lo:
                    continue
                left_end = lo == first
                right_end = hi == last
                if left_end != right_end and (
                        (left_end and not free[ci, 0]
                         and _near(points[start], px, py, clear2))
                        or (right_end and not free[ci, 1]
                            and _near(points[stop - 1], px, py, clear2))):
                    continue
                # A whole contour of fewer returns (a far trunk) stays a
                # candidate; localization.isolated_circles decides it.
                if hi - lo + 2 < min_points and not (left_end and right_end):
                    continue
                l = pre[hi + 1, 0] - pre[lo, 0]
                if l < min_arc * rho:
                    continue
                # Most windows lie on walls, far below min_isotropy: they are
                # told by their squared eigenvalue spread, without the square
                # root and division of their score, and keep the score -1.
                # The margin is far above the score's rounding, so every
                # window that could pass gets its exact score; so do windows
                # too small for their squares (never met: returns closer than
                # the noise are merged).
                half_tr, spread2 = _spread(pre, lo, hi)
                mean2 = half_tr ** 2
                if cut > 0.0 and mean2 > 1e-280 and spread2 > cut * mean2:
                    continue
                lam = _lambda_min(half_tr, spread2)
                score[si, c] = lam / max(half_tr, 1e-300)
                reach[si, c, 0] = lo
                reach[si, c, 1] = hi
            # Candidates: strong windows that are local maxima along their contour.
            row = score[si]
            c = start
            while c < stop:
                s = row[c]
                e = c  # the run of windows of equal score from c, which hold the same segments
                while e + 1 < stop and row[e + 1] == s:
                    e += 1
                if (s >= min_isotropy and (c == start or row[c - 1] < s)
                        and (e + 1 == stop or row[e + 1] < s)):
                    # Both ends of the run: the same windows whichever way the
                    # scan turns (suppression keeps one).
                    keep[c, si] = True
                    keep[e, si] = True
                    k += 1 if e == c else 2
                c = e + 1
    centre = np.empty(k, dtype=np.int64)
    scale_index = np.empty(k, dtype=np.int64)
    out_strength = np.empty(k)
    out_score = np.empty(k)
    out_count = np.empty(k, dtype=np.int64)
    out_sums = np.empty((k, N_SUMS))
    out_span = np.empty((k, 2), dtype=np.int64)
    out_contour = np.empty(k, dtype=np.int64)
    raw = np.empty(N_SUMS)
    j = 0
    for c in range(n):
        for si in range(n_scales):
            if not keep[c, si]:
                continue
            ci = owner[c]
            first = bounds[ci, 0]
            lo, hi = reach[si, c, 0], reach[si, c, 1]
            for q in range(N_SUMS):
                raw[q] = pre[hi + 1, q] - pre[lo, q]
            half_tr, spread2 = _spread(pre, lo, hi)
            lam = _lambda_min(half_tr, spread2)
            centre[j] = c
            scale_index[j] = si
            out_strength[j] = lam / (2.0 * scales[si])
            out_score[j] = score[si, c]
            out_count[j] = hi - lo + 2
            out_span[j, 0] = lo
            out_span[j, 1] = hi
            out_contour[j] = ci
            _shift(raw, points[c, 0] - midpoint[first, 0], points[c, 1] - midpoint[first, 1],
                   out_sums[j])
            j += 1
    return (centre, scale_index, out_strength, out_score, out_count, out_sums, out_span,
            out_contour)

