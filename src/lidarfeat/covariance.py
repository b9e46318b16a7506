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

Two model-error terms are added for what the noise model does not
explain: for junctions, the chord that cuts a vertex between two returns
(:func:`_chamfer`); for both kinds, the least-squares covariance of the
fit's residual (a surface that is not quite a line or a circle).
``docs/covariance.md`` shows the consistency check (NEES) on simulated
scans.
"""

from __future__ import annotations

import numba
import numpy as np

from .config import Config
from .localization import solve_window
from .smoothing import smooth_scan, smoothing_arguments, substitute
from .tensor import Candidates, N_SUMS, add_segment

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


def covariances(candidates: Candidates, corner: np.ndarray, ranges: np.ndarray,
                angles: np.ndarray, bounds: np.ndarray, config: Config) -> np.ndarray:
    """Position covariances (m^2) of `candidates`, shape (K, 2, 2).

    Parameters
    ----------
    candidates : Candidates
        Windows whose features need a covariance.
    corner : ndarray of bool, shape (K,)
        Which estimate each feature uses (junction or circle centre).
    ranges, angles : ndarray, shape (n,)
        Raw ranges (metres) and bearings (radians) of the scan's returns:
        they are smoothed again here to get the smoothing's normal matrix.
    bounds : ndarray of int, shape (C, 2)
        Contour bounds, as given to the smoothing.
    config : Config
        The configuration of the smoothing (`sigma_r` set).
    """
    arguments = smoothing_arguments(ranges, angles, bounds, config)
    r_hat, band, inv = smooth_scan(*arguments)
    _, angles, _, _, count, bounds, _, noise = arguments
    return covariance_kernel(candidates.centre, candidates.sums, candidates.segments,
                             candidates.contour, np.asarray(corner, dtype=np.bool_), r_hat,
                             angles, count, bounds, band, inv, noise.sigma)


@numba.njit(cache=True)
def _chord(r, ux, uy, k):
    """Vector from return k to return k+1 of ranges r along the bearings (ux, uy)."""
    return r[k + 1] * ux[k + 1] - r[k] * ux[k], r[k + 1] * uy[k + 1] - r[k] * uy[k]


@numba.njit(cache=True)
def _add_segment_of(acc, r, ux, uy, k, ox, oy, sign):
    """Add (sign=1) or remove (sign=-1) segment k of ranges r to the window sums `acc`."""
    dx, dy = _chord(r, ux, uy, k)
    l = np.hypot(dx, dy)
    if l > 0:
        add_segment(acc, sign * l, -dy / l, dx / l, r[k] * ux[k] + 0.5 * dx - ox,
                    r[k] * uy[k] + 0.5 * dy - oy)


@numba.njit(cache=True)
def _moved(base, r, ux, uy, t, value, first, last, ox, oy, corner, acc):
    """The feature point when range t (a window point) takes `value`.

    Only the two segments that touch point t change, so the window sums are
    updated rather than recomputed: O(1) per perturbation.
    """
    acc[:] = base
    keep = r[t]
    for k in (t - 1, t):
        if first <= k < last:
            _add_segment_of(acc, r, ux, uy, k, ox, oy, -1.0)
    r[t] = value
    for k in (t - 1, t):
        if first <= k < last:
            _add_segment_of(acc, r, ux, uy, k, ox, oy, 1.0)
    r[t] = keep
    x, y, _, _ = solve_window(acc, corner)
    return x, y


@numba.njit(cache=True)
def _chamfer(r, ux, uy, first, last, sums):
    """Covariance of a junction from not knowing the surface between returns.

    Where the contour turns by theta at an end of a segment of length l, a
    vertex no beam hit may lie anywhere along that chord, which then misses
    it by a share of l sin(theta) (see :data:`CHAMFER_VARIANCE`). That offset
    of the segment's tangent line enters the junction ``A x = sum l n (n.m)``
    through its right-hand side, adding ``A^-1 (sum l^2 v n n^T) A^-1``. On
    coarsely sampled corners this is what the fit's residual cannot see:
    one chord across the vertex fits a junction exactly.
    """
    sxx = sxy = syy = 0.0
    for k in range(first, last):
        dx, dy = _chord(r, ux, uy, k)
        l = np.hypot(dx, dy)
        if l == 0:
            continue
        bend = 0.0
        for j in (k - 1, k + 1):
            if first <= j < last:
                ex, ey = _chord(r, ux, uy, j)
                m = np.hypot(ex, ey)
                if m > 0:
                    # sin of the turn, or 1 for turns beyond a right angle.
                    c = (dx * ex + dy * ey) / (l * m)
                    bend = max(bend, abs(dx * ey - dy * ex) / (l * m) if c > 0 else 1.0)
        v = CHAMFER_VARIANCE * (l * bend) ** 2
        nx, ny = -dy / l, dx / l
        sxx += l * l * v * nx * nx
        sxy += l * l * v * nx * ny
        syy += l * l * v * ny * ny
    a, b, d = sums[1], sums[2], sums[3]
    det = a * d - b * b
    if not det > 0:
        return 0.0, 0.0, 0.0
    ia, ib, id_ = d / det, -b / det, a / det
    m00, m01 = ia * sxx + ib * sxy, ia * sxy + ib * syy
    m10, m11 = ib * sxx + id_ * sxy, ib * sxy + id_ * syy
    return m00 * ia + m01 * ib, m00 * ib + m01 * id_, m10 * ib + m11 * id_


@numba.njit(cache=True)
def covariance_kernel(centre, sums, segments, contour, corner, ranges, angles, count, bounds,
                      band, inv, sigma):
    """Covariances of the candidates; `band`, `inv` hold each contour's factor of H, `count`
    the raw returns behind each range."""
    k = centre.shape[0]
    cov = np.full((k, 2, 2), np.nan)
    acc = np.zeros(N_SUMS)
    base = np.zeros(N_SUMS)
    # Once per scan, not per feature: _moved perturbs one range at a time
    # and puts it back, so the features can share one copy.
    r_all = ranges.copy()
    ux_all = np.cos(angles)
    uy_all = np.sin(angles)
    for i in range(k):
        start, stop = bounds[contour[i], 0], bounds[contour[i], 1]
        n = stop - start
        r = r_all[start:stop]
        ux = ux_all[start:stop]
        uy = uy_all[start:stop]
        # Window points: segment lo joins points lo and lo+1, hi joins hi and hi+1.
        first = segments[i, 0] - start
        last = segments[i, 1] + 1 - start
        ox, oy = centre[i, 0], centre[i, 1]
        base[:] = 0.0
        for q in range(first, last):
            _add_segment_of(base, r, ux, uy, q, ox, oy, 1.0)
        gx = np.zeros(n)
        gy = np.zeros(n)
        x0, y0, _, _ = solve_window(base, corner[i])
        for t in range(first, last + 1):
            px, py = _moved(base, r, ux, uy, t, r[t] + _STEP, first, last, ox, oy, corner[i], acc)
            gx[t] = (px - x0) / _STEP
            gy[t] = (py - y0) / _STEP
        # J H^-1 M H^-1 J^T = (H^-1 J^T)^T M (H^-1 J^T), H symmetric.
        hx = np.empty(n)
        hy = np.empty(n)
        substitute(band[start:stop], inv[start:stop], gx, hx)
        substitute(band[start:stop], inv[start:stop], gy, hy)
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
            cx, cy, cz = _chamfer(r, ux, uy, first, last, sums[i])
            sxx += cx
            sxy += cy
            syy += cz
        # Model error: what the fit leaves unexplained (a surface that is
        # not quite a line or a circle) adds the residual-based
        # least-squares covariance.
        w = sums[i]
        _, _, res, _ = solve_window(w, corner[i])
        arc = w[0]
        ma, mb, md = (w[1], w[2], w[3]) if corner[i] else (arc - w[1], -w[2], arc - w[3])
        det = ma * md - mb * mb
        if det > 0 and arc > 0:
            f = res / max(last - first, 1) / det
            sxx += f * md
            sxy -= f * mb
            syy += f * ma
        cov[i, 0, 0] = sxx
        cov[i, 0, 1] = sxy
        cov[i, 1, 0] = sxy
        cov[i, 1, 1] = syy
    return cov
