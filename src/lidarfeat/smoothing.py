"""Smoothing: maximum-likelihood ranges under the sensor noise and a smoothness prior.

Bearings of a scanning LIDAR are precise, so the unknowns are the corrected
ranges ``r_hat`` along each beam. Per contour the cost is

    J = sum_i m_i (r_hat_i - r_i)^2 / sigma_r^2 + beta * sum_j w_j * s_j^2

where ``m_i`` is the number of raw returns return i stands for (1 unless
:mod:`lidarfeat.spacing` merged returns closer than the detector resolves:
the mean of m returns has variance ``sigma_r**2 / m``) and ``s_j`` is the
prior's measure of roughness at point j:

- ``prior="curvature-change"`` (default): the change of curvature per unit
  length between consecutive points (four returns). Lines *and* circles
  cost nothing, so trunks and pillars keep their shape while noise is
  smoothed; ``beta`` is in m^4 and the prior acts over about
  ``(beta * sigma_r**2) ** (1/6)`` metres.
- ``prior="turning-angle"``: the paper's prior, the curvature (turning
  angle per unit length, three returns). It flattens whatever is curved:
  in the simulated park it cut trunk recall from 0.93 to 0.10
  (``docs/tuning.md``); ``beta`` is in m^2, the length
  ``(beta * sigma_r**2) ** (1/4)``.

Curvature is taken along the local normal only: returns on a flat wall are
not evenly spaced, and penalising the full second difference of the points
would bend oblique walls. With the normal and the spacing taken from the
current estimate, ``s_j`` is linear in ``r_hat``, so each step is one banded
solve over the whole scan, O(n); contours do not couple. The prior is per
point, not per metre, so its reach is the same length whatever the angular
resolution or the range (discretization challenge).

With ``robust="huber"`` the weights ``w_j`` are re-estimated each step
(iteratively reweighted least squares): roughness beyond
``huber_threshold * sigma_r`` is penalised linearly, which keeps true
corners sharp. For the curvature-change prior the threshold also follows
the sampling: where the returns are dense (a row's coefficients larger
than ``DENSE_ROW_NORM``, as for returns closer than about 7.7 cm seen
head-on) it is lowered by the square root of the ratio, to no less than
``DENSE_FLOOR`` of it. A fixed threshold rounds a corner over more returns
where they are dense; with the lower one, the corners of moving robots'
logs repeat more at the same density on every shared log
(``docs/tuning.md``, step 30).
"""

from __future__ import annotations

import numpy as np

from ._kernel import kernel
from .config import Config
from .params import SHORTEST_STEP, noise_terms, params_of, prior_length

__all__ = ["smooth_ranges", "smoothing_length", "prior_length", "smooth_scan", "SHORTEST_STEP",
           "DENSE_ROW_NORM", "DENSE_FLOOR"]

#: Norm (1/m^3) of a curvature-change row above which the Huber threshold is
#: lowered: about 4.5 / s^3 for returns s metres apart seen head-on, so
#: returns closer than about 7.7 cm.
DENSE_ROW_NORM = 10000.0

#: The lowest share of the Huber threshold a dense row keeps (30 noise
#: deviations at the default 100). Without a floor, the corners of a still
#: scanner 1-2 m from its walls (returns 1-2 cm apart) scatter more between
#: scans, and office pillars seen at 1 degree are lost.
DENSE_FLOOR = 0.3

def smoothing_length(config: Config, sigma_r: float) -> float:
    """Length (metres) over which the prior of `config` acts at range noise `sigma_r`.

    Examples
    --------
    >>> round(smoothing_length(Config(beta=0.03), 0.01), 3)
    0.12
    """
    return prior_length(config.beta, sigma_r, config.prior == "curvature-change")


def smooth_ranges(ranges: np.ndarray, angles: np.ndarray, bounds: np.ndarray,
                  config: Config) -> np.ndarray:
    """Maximum-likelihood ranges of the returns in `bounds`.

    Parameters
    ----------
    ranges, angles : ndarray, shape (n,)
        Valid ranges (metres) and bearings (radians) of one scan.
    bounds : ndarray of int, shape (C, 2)
        Contours as ``[start, stop)`` index pairs (see
        :func:`lidarfeat.contours.find_contours`).
    config : Config
        Uses `sigma_r` (which must be set), `beta`, `prior`, `robust`,
        `huber_threshold` and `smoothing_iterations`.

    Returns
    -------
    ndarray, shape (n,)
        Smoothed ranges; returns outside every contour are unchanged.

    Examples
    --------
    A noisy flat wall 2 m ahead comes out flatter:

    >>> import numpy as np
    >>> from lidarfeat import Config
    >>> a = np.radians(np.arange(-30.0, 30.5, 0.5))
    >>> true = 2.0 / np.cos(a)
    >>> r = true + 0.01 * np.random.default_rng(0).standard_normal(a.size)
    >>> r_hat = smooth_ranges(r, a, np.array([[0, a.size]]), Config(sigma_r=0.01))
    >>> bool(np.std(r_hat - true) < 0.5 * np.std(r - true))
    True
    """
    r_hat, _, _ = smooth_scan(*smoothing_arguments(ranges, angles, bounds, config))
    return r_hat


def smoothing_arguments(ranges, angles, bounds, config: Config) -> tuple:
    """The arguments of :func:`smooth_scan` for `config` (whose `sigma_r` is set), one raw
    return per range."""
    if config.sigma_r is None:
        raise ValueError("config.sigma_r is None: the smoothing needs the range noise; "
                         "estimate it first (lidarfeat.noise.estimate_range_noise)")
    r = np.asarray(ranges, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64)
    params = params_of(config)
    return (r, a, np.cos(a), np.sin(a), np.ones(r.shape[0]),
            np.asarray(bounds, dtype=np.int64).reshape(-1, 2), params,
            noise_terms(params, params.sigma_r))


@kernel
def smooth_scan(ranges, angles, ux_all, uy_all, count, bounds, p, noise):
    """Smoothed ranges of every contour, and the factor of each contour's normal matrix H.

    `ux_all` and `uy_all` are the cosines and sines of the bearings `angles`
    (the pipeline takes them once per scan for every stage); `count` is the
    number of raw returns each range stands for (``m_i``); `p` is a
    :class:`~lidarfeat.params.Params`, `noise` the scan's
    :class:`~lidarfeat.params.Noise` (the prior's weight, length and Huber
    threshold). Returns ``(r_hat, band, inv)``: the factors L D L^T of each
    contour's final H are left in ``band[start:stop]`` and ``inv[start:stop]``
    (see :func:`factor`), for the covariance; contours too short to smooth,
    and all of them with ``beta = 0``, keep their ranges and H = diag(m).
    """
    # One function, not a wrapper around a smoothing kernel: numba compiles
    # the machine code of everything a compiled function calls once more
    # for it: the wrapper's own compile was 4 % of the first run.
    r_hat = ranges.copy()
    n_all = r_hat.shape[0]
    band_out = np.zeros((n_all, 4))
    inv_out = np.empty(n_all)
    for i in range(n_all):
        band_out[i, 0] = count[i]
        inv_out[i] = 1.0 / count[i]
    if not p.beta > 0:
        return r_hat, band_out, inv_out
    lam, length, threshold = noise.weight, noise.length, noise.threshold
    change, huber, iterations = p.change, p.huber, p.iterations
    width = 4 if change else 3
    shortest = SHORTEST_STEP * length
    # Work arrays for the longest contour, used from index 0 for each: a
    # scan has tens of contours, and allocating per contour and iteration
    # cost a third of the smoothing's time. The helpers take the contour's
    # offset into the scan's arrays and its length rather than slices: each
    # slice is a reference count taken and dropped, a tenth of the time.
    half = np.empty(n_all, dtype=np.int64)
    rhs, r, lam_w = np.empty(n_all), np.empty(n_all), np.empty(n_all)
    weight = np.empty(n_all)
    rows = np.empty((n_all, width))
    work = np.empty((4, n_all + 1))
    for c in range(bounds.shape[0]):
        start, stop = bounds[c, 0], bounds[c, 1]
        n = stop - start
        if n < width:
            continue
        n_rows = n - width + 1
        # Loops rather than slice assignments, whose shape check compiles
        # numba's string formatting for its error message (seconds).
        for i in range(n):
            r[i] = r_hat[start + i]
            rhs[i] = count[start + i] * r[i]
        contour_frame(r, angles, start, n, length, half)
        for q in range(n_rows):
            weight[q] = 1.0
        for it in range(iterations):
            prior_rows(r, ux_all, uy_all, start, n, half, change, shortest, rows, work)
            if it > 0 and huber:
                huber_weights(rows, n_rows, r, threshold, DENSE_ROW_NORM if change else 0.0,
                              weight)
            for q in range(n_rows):
                lam_w[q] = lam * weight[q]
            factor(rows, n_rows, lam_w, count, start, band_out, inv_out, rhs, r)
            substitute(band_out, inv_out, start, n, r)
        for i in range(n):
            r_hat[start + i] = r[i]
    return r_hat, band_out, inv_out


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def contour_frame(r0, angles, o, n, length, half):
    """Averaging half-widths of the contour of `n` returns from index `o` of `angles` (its
    ranges `r0` from index 0), into `half`.

    Normals and spacings for the linearisation come from the estimate
    averaged over about one smoothing `length`: where the noise exceeds the
    spacing of the returns (dense scans of near walls), those of single
    points point anywhere and the iteration would fold the contour.
    """
    for k in range(n):
        a, b = max(k - 1, 0), min(k + 1, n - 1)
        spacing = r0[k] * (angles[o + b] - angles[o + a]) / (b - a)
        half[k] = min(k, n - 1 - k, np.ceil(length / max(spacing, 1e-6)))


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def prior_rows(r, ux, uy, o, n, half, change, shortest, rows, work):
    """Fill `rows`: row q holds the prior's coefficients on r[q], r[q+1], ... of the contour
    of `n` returns whose bearings' cosines and sines start at index `o` of `ux` and `uy`;
    distances between points count as at least `shortest` metres. `work` has four rows of
    at least ``n + 1``: the averaged points in rows 0 and 1, the steps between them in
    row 2."""
    _box_mean(r, ux, uy, o, n, half, work)
    # Distance from averaged point k to k + 1, at least `shortest`: each enters
    # up to four rows, and is computed once.
    for k in range(n - 1):
        dx, dy = work[0, k + 1] - work[0, k], work[1, k + 1] - work[1, k]
        work[2, k] = max(np.sqrt(dx * dx + dy * dy), shortest)
    if change:
        d0, d1, d2 = _curvature_row(work, ux, uy, o, 1)
        for q in range(n - 3):
            j = q + 1
            c0, c1, c2 = d0, d1, d2  # the curvature at j, from the previous row
            d0, d1, d2 = _curvature_row(work, ux, uy, o, j + 1)
            per_step = 1.0 / work[2, j]
            rows[q, 0] = -c0 * per_step
            rows[q, 1] = (d0 - c1) * per_step
            rows[q, 2] = (d1 - c2) * per_step
            rows[q, 3] = d2 * per_step
    else:
        for q in range(n - 2):
            rows[q, 0], rows[q, 1], rows[q, 2] = _curvature_row(work, ux, uy, o, q + 1)


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def huber_weights(rows, n_rows, r, threshold, dense, weight):
    """IRLS weights of the Huber penalty at the current estimate `r`, for the first `n_rows`
    rows; the threshold of a row whose coefficients' norm exceeds `dense` (0: none) is
    lowered by the square root of the ratio, to no less than ``DENSE_FLOOR`` of it."""
    least = DENSE_FLOOR * threshold
    for q in range(n_rows):
        v = 0.0
        for a in range(rows.shape[1]):
            v += rows[q, a] * r[q + a]
        # A row within the lowest threshold needs neither its norm nor a
        # division.
        v = abs(v)
        if v <= least:
            weight[q] = 1.0
            continue
        t = threshold
        if dense > 0.0:
            g = 0.0
            for a in range(rows.shape[1]):
                g += rows[q, a] * rows[q, a]
            g = np.sqrt(g)
            if g > dense:
                t = max(threshold * np.sqrt(dense / g), least)
        weight[q] = 1.0 if v <= t else t / v


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _box_mean(r, ux, uy, o, n, half, work):
    """Mean of the points r*u over k - half[k] .. k + half[k], for every k < n, into rows 0
    and 1 of `work`; rows 2 and 3 (at least ``n + 1``) hold the prefix sums."""
    work[2, 0] = 0.0
    work[3, 0] = 0.0
    for k in range(n):
        work[2, k + 1] = work[2, k] + r[k] * ux[o + k]
        work[3, k + 1] = work[3, k] + r[k] * uy[o + k]
    for k in range(n):
        h = half[k]
        work[0, k] = (work[2, k + h + 1] - work[2, k - h]) / (2 * h + 1)
        work[1, k] = (work[3, k + h + 1] - work[3, k - h]) / (2 * h + 1)


@kernel(inline="always")
def _curvature_row(work, ux, uy, o, j):
    """Coefficients of the curvature at j on r[j-1], r[j], r[j+1].

    The curvature is the normal component of the three-point second
    derivative for uneven spacing; normal and spacings (from each point to
    the next) come from the averaged geometry in rows 0-2 of `work` (see
    :func:`prior_rows`); the bearings from index `o` of `ux` and `uy`.
    """
    a = work[2, j - 1]
    b = work[2, j]
    nx = -(work[1, j + 1] - work[1, j - 1])
    ny = work[0, j + 1] - work[0, j - 1]
    # One division for the three weights and the normal's length: divisions
    # and square roots are most of the smoothing's arithmetic.
    per = 2.0 / (max(np.sqrt(nx * nx + ny * ny), 1e-12) * (a * b * (a + b)))
    nx *= per
    ny *= per
    return (b * (nx * ux[o + j - 1] + ny * uy[o + j - 1]),
            -(a + b) * (nx * ux[o + j] + ny * uy[o + j]),
            a * (nx * ux[o + j + 1] + ny * uy[o + j + 1]))


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def factor(rows, n_rows, weight, count, o, band, inv, rhs, out):
    """Banded factors H = L D L^T (L unit lower triangular, D diagonal) of H = diag(count)
    + G^T diag(weight) G for the contour from index `o`, G the first `n_rows` of `rows`
    (row q starts at q), and the solution y of L y = rhs into `out` (both from index 0).

    Fills rows ``o..o+n`` of `band` (four columns, also for the three-wide
    turning-angle prior, whose last stays zero) with ``band[o + i, d] =
    L[i, i - d]`` and of `inv` with ``inv[o + i] = 1 / D[i]``, for
    :func:`substitute`.
    """
    # One pass: row i of H is complete once G's row i is added (the rows
    # after it start further on), so each row is summed, factored and
    # solved for in turn. The factor is a chain of one division per row
    # (L D L^T rather than Cholesky's L L^T, which adds a square root to
    # it: 6 % of the time per scan); the sums and the solve, which do not
    # feed it, run beside it rather than in passes of their own.
    width = rows.shape[1]
    n = n_rows + width - 1
    four = width == 4
    for i in range(o, o + min(width - 1, n)):  # A[i, i - d] of the rows row 0 reaches
        band[i, 0] = count[i]
        band[i, 1] = band[i, 2] = band[i, 3] = 0.0
    l1_1 = l2_1 = l1_2 = 0.0  # L[i-1, i-2], L[i-1, i-3], L[i-2, i-3]
    inv1 = inv2 = inv3 = 0.0  # 1 / D[j] for j = i-1, i-2, i-3
    y1 = y2 = y3 = 0.0  # y[i-1], y[i-2], y[i-3]
    for q in range(n):
        i = o + q
        if q + width - 1 < n:  # the last row that G's row q reaches, first met here
            last = i + width - 1
            band[last, 0] = count[last]
            band[last, 1] = band[last, 2] = band[last, 3] = 0.0
        if q < n_rows:
            # Written out for the two widths: short loops over a row's
            # coefficients cost more than their arithmetic.
            w = weight[q]
            g0, g1, g2 = rows[q, 0], rows[q, 1], rows[q, 2]
            w0, w1, w2 = w * g0, w * g1, w * g2
            band[i, 0] += w0 * g0
            band[i + 1, 1] += w1 * g0
            band[i + 1, 0] += w1 * g1
            band[i + 2, 2] += w2 * g0
            band[i + 2, 1] += w2 * g1
            band[i + 2, 0] += w2 * g2
            if four:
                g3 = rows[q, 3]
                w3 = w * g3
                band[i + 3, 3] += w3 * g0
                band[i + 3, 2] += w3 * g1
                band[i + 3, 1] += w3 * g2
                band[i + 3, 0] += w3 * g3
        # Unrolled for the bandwidth of three the band's four columns hold
        # (the three-wide prior leaves the last zero, and subtracting its
        # zero terms changes no bit); the previous rows' factors ride in
        # locals, zero before the first row, and the terms are subtracted
        # farthest column first; e_d is L[i, i - d] D[i - d].
        e3 = band[i, 3]
        l3 = e3 * inv3
        e2 = band[i, 2] - e3 * l1_2
        l2 = e2 * inv2
        e1 = band[i, 1] - e3 * l2_1 - e2 * l1_1
        l1 = e1 * inv1
        s = band[i, 0] - e3 * l3 - e2 * l2 - e1 * l1
        band[i, 1], band[i, 2], band[i, 3] = l1, l2, l3
        inv3, inv2, inv1 = inv2, inv1, 1.0 / s
        inv[i] = inv1
        l1_2, l2_1, l1_1 = l1_1, l2, l1
        y = rhs[q] - l3 * y3 - l2 * y2 - l1 * y1
        out[q] = y
        y3, y2, y1 = y2, y1, y


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def substitute(band, inv, o, n, out):
    """Solve D L^T x = y in place in `out` (from index 0; y as :func:`factor` leaves it), L
    and D the `n` x `n` factors in `band` and `inv` from index `o`: `out` then holds
    H^-1 rhs."""
    # Unrolled as in factor(): the solution's neighbours ride in locals, zero
    # beyond the contour's end, so every row takes the same three terms.
    x1 = x2 = x3 = 0.0  # out[i+1], out[i+2], out[i+3]
    last = n - 1
    for i in range(last, -1, -1):
        x = (out[i] * inv[o + i] - band[o + min(i + 1, last), 1] * x1
             - band[o + min(i + 2, last), 2] * x2 - band[o + min(i + 3, last), 3] * x3)
        out[i] = x
        x3, x2, x1 = x2, x1, x
