"""Smoothing: maximum-likelihood ranges under the sensor noise and a smoothness prior.

Bearings of a scanning LIDAR are precise, so the unknowns are the corrected
ranges ``r_hat`` along each beam. Per contour the cost is

    J = sum_i (r_hat_i - r_i)^2 / sigma_r^2 + beta * sum_j w_j * s_j^2

where ``s_j`` is the prior's measure of roughness at point j:

- ``prior="curvature-change"`` (default): the change of curvature per unit
  length between consecutive points (four returns). Lines *and* circles
  cost nothing, so trunks and pillars keep their shape while noise is
  smoothed; ``beta`` is in m^4 and the prior acts over about
  ``(beta * sigma_r**2) ** (1/6)`` metres.
- ``prior="turning-angle"``: the paper's prior, the curvature (turning
  angle per unit length, three returns). It flattens whatever is curved:
  in the simulated park it cut trunk recall from 0.93 to 0.10
  (``docs/smoothing.md``); ``beta`` is in m^2, the length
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
corners sharp.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solveh_banded

from .config import Config

__all__ = ["smooth_ranges", "smoothing_length"]


def smoothing_length(config: Config, sigma_r: float) -> float:
    """Length (metres) over which the prior of `config` acts at range noise `sigma_r`.

    Examples
    --------
    >>> round(smoothing_length(Config(beta=0.03), 0.01), 3)
    0.121
    """
    power = 1 / 6 if config.prior == "curvature-change" else 1 / 4
    return (config.beta * sigma_r**2) ** power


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
    r_hat = np.array(ranges, dtype=np.float64)
    if config.sigma_r is None:
        raise ValueError("smooth_ranges needs config.sigma_r; estimate it first "
                         "(lidarfeat.noise.estimate_range_noise)")
    if config.beta == 0 or len(bounds) == 0:
        return r_hat
    change = config.prior == "curvature-change"
    lengths = bounds[:, 1] - bounds[:, 0]
    first = np.repeat(bounds[:, 0], lengths)
    last = np.repeat(bounds[:, 1] - 1, lengths)
    idx = np.concatenate([np.arange(a, b) for a, b in bounds])
    # Rows of the prior: interior points (curvature), or pairs of consecutive
    # interior points (its change); j indexes the contour points `idx`.
    j = np.flatnonzero((idx > first) & (idx < last))
    pair = np.flatnonzero(np.diff(j) == 1) if change else None
    if j.size == 0 or (change and pair.size == 0):
        return r_hat
    u = np.column_stack((np.cos(angles[idx]), np.sin(angles[idx])))
    r = r_hat[idx]
    lam = config.beta * config.sigma_r**2
    # Normals and spacings for the linearisation come from the estimate
    # averaged over about one smoothing length: where the noise exceeds the
    # spacing of the returns (dense scans of near walls), those of single
    # points point anywhere and the iteration would fold the contour.
    spacing = r * np.gradient(angles)[idx]
    half = np.minimum(np.minimum(idx - first, last - idx),
                      np.ceil(smoothing_length(config, config.sigma_r)
                              / np.maximum(spacing, 1e-6))).astype(np.int64)
    threshold = config.huber_threshold * config.sigma_r
    weight = None
    for _ in range(config.smoothing_iterations):
        geometry = _box_mean(r[:, None] * u, half)
        rows, start = _curvature_rows(geometry, u, j), j - 1
        if change:
            step = np.linalg.norm(geometry[j[pair] + 1] - geometry[j[pair]], axis=1)
            rows = ((np.pad(rows[pair + 1], ((0, 0), (1, 0)))
                     - np.pad(rows[pair], ((0, 0), (0, 1))))
                    / np.maximum(step, 1e-6)[:, None])
            start = start[pair]
        if weight is None or config.robust == "quadratic":
            weight = np.ones(rows.shape[0])
        else:
            value = np.einsum("ij,ij->i", rows, r[start[:, None] + np.arange(rows.shape[1])])
            weight = np.minimum(1.0, threshold / np.maximum(np.abs(value), 1e-300))
        r = _solve(r_hat[idx], start, rows, lam * weight)
    r_hat[idx] = r
    return r_hat


def _box_mean(p, half):
    """Mean of p[k - half[k] .. k + half[k]] for every k (half keeps inside the contour)."""
    c = np.vstack((np.zeros((1, 2)), np.cumsum(p, axis=0)))
    k = np.arange(p.shape[0])
    return (c[k + half + 1] - c[k - half]) / (2 * half + 1)[:, None]


def _curvature_rows(geometry, u, j):
    """Coefficients of the curvature at j on r_hat[j-1], r_hat[j], r_hat[j+1], shape (len(j), 3).

    The curvature is the normal component of the three-point second
    derivative for uneven spacing; normal and spacings come from `geometry`.
    """
    prev, here, nxt = geometry[j - 1], geometry[j], geometry[j + 1]
    a = np.maximum(np.linalg.norm(here - prev, axis=1), 1e-6)
    b = np.maximum(np.linalg.norm(nxt - here, axis=1), 1e-6)
    chord = nxt - prev
    normal = np.column_stack((-chord[:, 1], chord[:, 0]))
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    coef = np.column_stack((2.0 / (a * (a + b)), -2.0 / (a * b), 2.0 / (b * (a + b))))
    proj = np.column_stack([np.einsum("ij,ij->i", normal, u[j + k]) for k in (-1, 0, 1)])
    return coef * proj


def _solve(ranges, start, g, weight):
    """Solve (I + G^T diag(weight) G) r_hat = r in upper banded form.

    Row i of G has the coefficients ``g[i]`` on ``r_hat[start[i]:start[i] + width]``.
    """
    n = ranges.size
    width = g.shape[1]
    ab = np.zeros((width, n))
    ab[-1] = 1.0
    for a in range(width):
        for b in range(a, width):
            # Entry (start+a, start+b) lies on super-diagonal b-a, column
            # start+b; the columns are distinct for distinct rows, so += is safe.
            ab[width - 1 - (b - a), start + b] += weight * g[:, a] * g[:, b]
    return solveh_banded(ab, ranges, check_finite=False)
