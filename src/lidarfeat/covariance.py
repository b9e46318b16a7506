"""Covariance: the uncertainty of each feature's position, propagated from the range noise.

A feature's position x is a function of the smoothed ranges in its window,
and the smoothed ranges are a linear function of the raw ones,
``r_hat = H^-1 M r`` with ``H = M + beta sigma_r^2 G^T W G`` the normal
matrix of the smoothing (weights frozen at the solution) and ``M`` the
diagonal of the number of raw returns behind each range (1, unless
:mod:`lidarfeat.spacing` merged some; such a mean has variance
``sigma_r^2 / m``). To first order

    cov(x) = sigma_r^2 J H^-1 M H^-1 J^T,     J = d x / d r_hat,

so the covariance accounts for what the smoothing does: it averages the
noise over the smoothing length, and correlates neighbouring normals,
which the window sums alone cannot see. J is taken by forward differences
of the closed-form junction / circle solution, moving one range at a time
(only the two segments at that return change, so each step is O(1)), for
the features that survive suppression; ``H^-1 J^T`` is two banded solves
per feature.

A junction is placed again after suppression with robust weights on its
segments (:func:`lidarfeat.localization.refine_junctions`); its covariance
is that of the weighted junction, the weights frozen at its position, so
that the segments it discounts (the tangent lines of objects on a wall far
from the vertex, or of a third wall in a large window) count for as little
here as there.

Two model-error terms are added for what the noise model does not
explain: for junctions, the chord that cuts a vertex between two returns
(:func:`_chamfer`); for both kinds, the least-squares covariance of the
fit's residual (a surface that is not quite a line or a circle), for
junctions at the share ``RESIDUAL_SHARE``.
``docs/covariance.md`` shows the consistency check (NEES) on simulated
scans.
"""

from __future__ import annotations

import numpy as np

from ._kernel import kernel
from .config import Config
from .localization import junction_weight, localize, refine_junctions, solve_window, vertex_chords
from .smoothing import smooth_scan, smoothing_arguments
from .tensor import Candidates, N_SUMS, add_segment, segment_terms

__all__ = ["covariances"]

#: Forward-difference step on a range, metres. Against central differences
#: (step 1e-5) the covariances' eigenvalues differ by at most 0.3 % on Intel
#: (99 % within 0.07 %), for 8 % less time per scan.
_STEP = 1e-6

#: Variance of a chord's offset from the vertex it cuts, in units of
#: (l sin(theta))^2. A vertex at a uniform place along the chord gives 1/30;
#: the turn is seen at both ends of the chord and on the segments either
#: side, so it is spread over about twice as many segments as it belongs
#: to. 1/60 gives mean NEES 1.4-2.3 on the simulated offices and parks and
#: under 1.5 % of errors beyond the 99 % bound on oblique corners at 1
#: degree (5 % without the term; docs/covariance.md).
CHAMFER_VARIANCE = 1.0 / 60.0

#: Share of the fit's residual that a junction's covariance counts as model
#: error. The residual also holds the smoothed noise, which the propagation
#: has counted already: with all of it, square rooms at 1 degree gave mean
#: NEES 0.95 and the procedural worlds' corners a median of 1.01 (the ideal
#: 1.39); with none, 15 % of those corners fell beyond the 95 % bound.
RESIDUAL_SHARE = 0.75


def covariances(candidates: Candidates, corner: np.ndarray, ranges: np.ndarray,
                angles: np.ndarray, bounds: np.ndarray, config: Config) -> np.ndarray:
    """Position covariances (m^2) of `candidates`, shape (K, 2, 2).

    Parameters
    ----------
    candidates : Candidates
        Windows whose features need a covariance.
    corner : ndarray of bool, shape (K,)
        Which estimate each feature uses (junction or circle centre); a
        junction leaves out the chord that cuts its vertex
        (:func:`lidarfeat.localization.vertex_chords`).
    ranges, angles : ndarray, shape (n,)
        Raw ranges (metres) and bearings (radians) of the scan's returns:
        they are smoothed again here to get the smoothing's normal matrix.
    bounds : ndarray of int, shape (C, 2)
        Contour bounds, as given to the smoothing.
    config : Config
        The configuration of the smoothing (`sigma_r` set).
    """
    corner = np.asarray(corner, dtype=np.bool_)
    arguments = smoothing_arguments(ranges, angles, bounds, config)
    r_hat, band, inv = smooth_scan(*arguments)
    _, _, ux, uy, count, bounds, _, noise = arguments
    cut = vertex_chords(candidates, corner, noise.sigma)
    # The junctions placed as the detector places them, whose weights the covariance
    # freezes: from localize()'s junction where it found one, else from the window's
    # junction with every segment.
    xy, kind, valid = localize(candidates, noise.sigma)
    for i in np.flatnonzero(corner & ~(kind & valid)):
        x, y, _, ok = solve_window(candidates.sums[i], True)
        xy[i] = candidates.centre[i] + ((x, y) if ok else (0.0, 0.0))
    xy = refine_junctions(candidates, xy, corner, cut, np.flatnonzero(corner))
    return covariance_kernel(candidates.centre, xy, candidates.segments, candidates.contour,
                             corner, cut, r_hat, ux, uy, count, bounds, band, inv,
                             noise.sigma)[0]


#: Columns of the per-window table of segments that the forward differences
#: and the chord term share: chord (dx, dy), length, normal (x, y),
#: midpoint relative to the window centre (x, y), the sine of the turn
#: from this segment to the next (filled by :func:`_chamfer`), and the
#: segment's robust weight (1 for circles).
_DX, _DY, _LENGTH, _NX, _NY, _MX, _MY, _TURN, _WEIGHT = range(9)


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _window_segments(px, py, first, last, cut, ox, oy, junction, x, y, table, base, whole):
    """Sums `base` of segments first..last-1 of the points (px, py) but segment `cut`,
    origin (ox, oy), each weighted by its length and, for a `junction` at (x, y) (same
    origin), by the Cauchy weight of its tangent line's distance from it; `whole` gets
    the sums by length alone.

    Each segment's terms go into its row of `table` (columns ``_DX``..``_MY`` and
    ``_WEIGHT``), so that the forward differences remove it and the chord term reads
    it without another square root and division.
    """
    base[:] = 0.0
    whole[:] = 0.0
    for k in range(first, last):
        dx, dy, l, nx, ny, mx, my = segment_terms(px[k], py[k], px[k + 1], py[k + 1], ox, oy)
        table[k, _DX], table[k, _DY], table[k, _LENGTH] = dx, dy, l
        table[k, _NX], table[k, _NY], table[k, _MX], table[k, _MY] = nx, ny, mx, my
        w = junction_weight(nx, ny, mx, my, x, y) if junction else 1.0
        table[k, _WEIGHT] = w
        if l > 0 and k != cut:
            add_segment(base, l * w, nx, ny, mx, my)
            add_segment(whole, l, nx, ny, mx, my)


@kernel(inline="always")
def _add_chord(acc, ax, ay, bx, by, ox, oy, weight):
    """Add the segment from point a to point b, times `weight`, to the window sums `acc`,
    origin (ox, oy)."""
    _, _, l, nx, ny, mx, my = segment_terms(ax, ay, bx, by, ox, oy)
    if l > 0:
        add_segment(acc, l * weight, nx, ny, mx, my)


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _chamfer(table, first, last, cut, sums):
    """Covariance of a junction from not knowing the surface between returns.

    Where the contour turns by theta at an end of a segment of length l, a
    vertex no beam hit may lie anywhere along that chord, which then misses
    it by a share of l sin(theta) (see :data:`CHAMFER_VARIANCE`). That offset
    of the segment's tangent line enters the junction ``A x = sum l n (n.m)``
    through its right-hand side, adding ``A^-1 (sum l^2 v n n^T) A^-1``. On
    coarsely sampled corners this is what the fit's residual cannot see:
    one chord across the vertex fits a junction exactly. `table` holds the
    window's segments first..last-1 (see :func:`_window_segments`), `sums`
    their weighted sums but segment `cut`, which the junction leaves out.
    """
    # Both segments at a joint see the same turn (the same products, the
    # cross product's sign aside), so it is taken once per joint.
    for k in range(first, last - 1):
        l, m = table[k, _LENGTH], table[k + 1, _LENGTH]
        if l > 0 and m > 0:
            dx, dy, ex, ey = table[k, _DX], table[k, _DY], table[k + 1, _DX], table[k + 1, _DY]
            # sin of the turn, or 1 for turns beyond a right angle.
            c = (dx * ex + dy * ey) / (l * m)
            table[k, _TURN] = abs(dx * ey - dy * ex) / (l * m) if c > 0 else 1.0
    sxx = sxy = syy = 0.0
    for k in range(first, last):
        l = table[k, _LENGTH]
        if l == 0 or k == cut:
            continue
        bend = 0.0
        if k > first and table[k - 1, _LENGTH] > 0:
            bend = max(bend, table[k - 1, _TURN])
        if k + 1 < last and table[k + 1, _LENGTH] > 0:
            bend = max(bend, table[k, _TURN])
        v = CHAMFER_VARIANCE * (l * bend) ** 2
        nx, ny = table[k, _NX], table[k, _NY]
        lw = l * table[k, _WEIGHT]
        sxx += lw * lw * v * nx * nx
        sxy += lw * lw * v * nx * ny
        syy += lw * lw * v * ny * ny
    a, b, d = sums[1], sums[2], sums[3]
    det = a * d - b * b
    if not det > 0:
        return 0.0, 0.0, 0.0
    ia, ib, id_ = d / det, -b / det, a / det
    m00, m01 = ia * sxx + ib * sxy, ia * sxy + ib * syy
    m10, m11 = ib * sxx + id_ * sxy, ib * sxy + id_ * syy
    return m00 * ia + m01 * ib, m00 * ib + m01 * id_, m10 * ib + m11 * id_


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _substitute_pair(band, inv, gx, gy, hx, hy, lead):
    """H x = g for two right-hand sides, H factored by :func:`lidarfeat.smoothing.factor`:
    its forward solve, then :func:`lidarfeat.smoothing.substitute`, in one pass each.

    Each solution gets the operations of those solves, in their order, so
    the values are the same to the bit; the pair shares the loop and the
    loads of the factor. `gx` and `gy` must be zero before index `lead`:
    there the forward pass is zero too (the factor's diagonal is positive)
    and is not computed.
    """
    n = gx.shape[0]
    hx[:lead] = 0.0
    hy[:lead] = 0.0
    # Written out as the smoothing's solves are: the neighbours ride in
    # locals, zero before `lead` and beyond the contour's ends.
    x1 = x2 = x3 = y1 = y2 = y3 = 0.0
    for i in range(lead, n):
        b1, b2, b3 = band[i, 1], band[i, 2], band[i, 3]
        x = gx[i] - b3 * x3 - b2 * x2 - b1 * x1
        y = gy[i] - b3 * y3 - b2 * y2 - b1 * y1
        hx[i], hy[i] = x, y
        x3, x2, x1 = x2, x1, x
        y3, y2, y1 = y2, y1, y
    x1 = x2 = x3 = y1 = y2 = y3 = 0.0
    last = n - 1
    for i in range(last, -1, -1):
        b1, b2, b3 = band[min(i + 1, last), 1], band[min(i + 2, last), 2], band[min(i + 3, last), 3]
        x = hx[i] * inv[i] - b1 * x1 - b2 * x2 - b3 * x3
        y = hy[i] * inv[i] - b1 * y1 - b2 * y2 - b3 * y3
        hx[i], hy[i] = x, y
        x3, x2, x1 = x2, x1, x
        y3, y2, y1 = y2, y1, y


@kernel
def covariance_kernel(centre, xy, segments, contour, corner, cut, ranges, ux_all, uy_all,
                      count, bounds, band, inv, sigma):
    """Covariances of the candidates at positions `xy`, and the mean variance of each with
    the residual of its whole window's fit (segments unweighted) for the precision filter:
    a window that holds clutter keeps that doubt there, where the weighted junction has
    discounted it. `cut` is the segment each junction leaves out (-1 for none), `ux_all`,
    `uy_all` are the cosines and sines of the bearings, `band`, `inv` hold each contour's
    factor of H, `count` the raw returns behind each range."""
    k = centre.shape[0]
    cov = np.full((k, 2, 2), np.nan)
    judged = np.full(k, np.nan)
    acc = np.zeros(N_SUMS)
    base = np.zeros(N_SUMS)
    whole = np.zeros(N_SUMS)
    px_all = ranges * ux_all
    py_all = ranges * uy_all
    # Scratch for every feature, sized by the longest contour: no
    # allocation per feature.
    longest = 0
    for i in range(k):
        longest = max(longest, bounds[contour[i], 1] - bounds[contour[i], 0])
    table = np.empty((longest, 9))
    gx_all = np.empty(longest)
    gy_all = np.empty(longest)
    hx_all = np.empty(longest)
    hy_all = np.empty(longest)
    for i in range(k):
        start, stop = bounds[contour[i], 0], bounds[contour[i], 1]
        n = stop - start
        r = ranges[start:stop]
        ux = ux_all[start:stop]
        uy = uy_all[start:stop]
        px = px_all[start:stop]
        py = py_all[start:stop]
        # Window points: segment lo joins points lo and lo+1, hi joins hi and hi+1.
        first = segments[i, 0] - start
        last = segments[i, 1] + 1 - start
        ox, oy = centre[i, 0], centre[i, 1]
        c = cut[i] - start if corner[i] and cut[i] >= 0 else -1
        _window_segments(px, py, first, last, c, ox, oy, corner[i], xy[i, 0] - ox,
                         xy[i, 1] - oy, table, base, whole)
        gx = gx_all[:n]
        gy = gy_all[:n]
        gx[:] = 0.0
        gy[:] = 0.0
        x0, y0, _, _ = solve_window(base, corner[i])
        # Range t moved by _STEP: only the two segments that touch point t
        # change, so the window sums are updated rather than recomputed.
        for t in range(first, last + 1):
            for j in range(acc.shape[0]):  # no slice assignment: see smooth_scan
                acc[j] = base[j]
            before = t > first and t - 1 != c
            after = t < last and t != c
            if before and table[t - 1, _LENGTH] > 0:
                add_segment(acc, -table[t - 1, _LENGTH] * table[t - 1, _WEIGHT],
                            table[t - 1, _NX], table[t - 1, _NY], table[t - 1, _MX],
                            table[t - 1, _MY])
            if after and table[t, _LENGTH] > 0:
                add_segment(acc, -table[t, _LENGTH] * table[t, _WEIGHT], table[t, _NX],
                            table[t, _NY], table[t, _MX], table[t, _MY])
            value = r[t] + _STEP
            qx, qy = value * ux[t], value * uy[t]
            # The weights stay frozen: the estimate is their fixed point.
            if before:
                _add_chord(acc, px[t - 1], py[t - 1], qx, qy, ox, oy, table[t - 1, _WEIGHT])
            if after:
                _add_chord(acc, qx, qy, px[t + 1], py[t + 1], ox, oy, table[t, _WEIGHT])
            x, y, _, _ = solve_window(acc, corner[i])
            gx[t] = (x - x0) / _STEP
            gy[t] = (y - y0) / _STEP
        # J H^-1 M H^-1 J^T = (H^-1 J^T)^T M (H^-1 J^T), H symmetric.
        hx = hx_all[:n]
        hy = hy_all[:n]
        _substitute_pair(band[start:stop], inv[start:stop], gx, gy, hx, hy, first)
        sxx = sxy = syy = 0.0
        for t in range(n):
            m = count[start + t]
            sxx += m * hx[t] * hx[t]
            sxy += m * hx[t] * hy[t]
            syy += m * hy[t] * hy[t]
        sxx *= sigma * sigma
        sxy *= sigma * sigma
        syy *= sigma * sigma
        if corner[i]:
            cx, cy, cz = _chamfer(table, first, last, c, base)
            sxx += cx
            sxy += cy
            syy += cz
        # Model error: what the fit leaves unexplained (a surface that is
        # not quite a line or a circle) adds the residual-based
        # least-squares covariance: of the weighted fit, at the share
        # RESIDUAL_SHARE for junctions, in the covariance; of the whole
        # window's fit in the variance the precision filter judges by.
        count_all = float(max(last - first - (c >= 0), 1))
        used = count_all  # segments as the weights count them
        if corner[i]:
            used = 0.0
            for t in range(first, last):
                if t != c and table[t, _LENGTH] > 0:
                    used += table[t, _WEIGHT]
        share = RESIDUAL_SHARE if corner[i] else 1.0
        ex, ey, ez = _residual_term(base, corner[i], used)
        qx, _, qz = _residual_term(whole, corner[i], count_all)
        cov[i, 0, 0] = sxx + share * ex
        cov[i, 0, 1] = cov[i, 1, 0] = sxy + share * ey
        cov[i, 1, 1] = syy + share * ez
        judged[i] = 0.5 * (sxx + syy + qx + qz)
    return cov, judged


@kernel(inline="always")
def _residual_term(sums, corner, segments):
    """The least-squares covariance of the fit of window `sums` from its residual, over
    `segments` segments: ``(xx, xy, yy)``."""
    _, _, res, _ = solve_window(sums, corner)
    arc = sums[0]
    ma, mb, md = (sums[1], sums[2], sums[3]) if corner else (arc - sums[1], -sums[2],
                                                              arc - sums[3])
    det = ma * md - mb * mb
    if not (det > 0 and arc > 0):
        return 0.0, 0.0, 0.0
    f = res / max(segments, 1.0) / det
    return f * md, -f * mb, f * ma
