"""The compiled helpers that stand in for NumPy's sort, median and linear algebra give
NumPy's results."""

import numba
import numpy as np
import pytest

from lidarfeat.localization import _solve3
from lidarfeat.noise import _median
from lidarfeat.smoothing import factor, substitute
from lidarfeat.suppression import rank_kernel


def _candidates(rng, k, ties):
    """Scores, scales and centres of `k` candidates; with `ties`, from a few values with NaN."""
    if not ties:
        return rng.random(k), rng.choice([0.2, 0.4, 0.8], k), rng.standard_normal((k, 2))
    return (rng.choice([0.3, 0.5, 0.0, -0.0, np.nan], k), rng.choice([0.2, 0.4, np.nan], k),
            rng.choice([0.0, 1.0, -1.0, np.nan], (k, 2)))


@pytest.mark.parametrize("ties", [False, True])
def test_ranking_is_the_stable_order_by_score_then_scale_then_range(ties):
    rng = np.random.default_rng(5)
    for k in [0, 1, 2, 3, 7, 16, 33, 200]:
        score, scale, centre = _candidates(rng, k, ties)
        range2 = centre[:, 0] ** 2 + centre[:, 1] ** 2
        # np.lexsort is stable and sorts by its last key first.
        expected = np.lexsort((range2, scale, -score))
        assert rank_kernel(score, scale, centre).tolist() == expected.tolist()


@pytest.mark.parametrize("n", [1, 2, 3, 20, 21, 400, 401])
def test_the_noise_median_is_numpys_to_the_bit(n):
    rng = np.random.default_rng(n)
    for values in (rng.random(n), np.abs(rng.integers(-3, 4, n) * 1e-3), np.sort(rng.random(n)),
                   np.where(rng.random(n) < 0.9, 0.0, rng.random(n))):
        assert _median(values.copy()) == np.median(values)


@pytest.mark.parametrize("width", [3, 4])
@pytest.mark.parametrize("n", [4, 5, 6, 9, 60])
def test_the_banded_factor_and_solve_are_numpys_cholesky_and_solve(width, n):
    """The smoothing's written-out banded L D L^T factorisation and its two solves: H =
    diag(m) + G^T diag(w) G, G's row q holding `width` coefficients from column q, over
    contours as short as one row, placed in the scan's arrays at an offset and leaving the
    rest of them as they were."""
    rng = np.random.default_rng(n * width)
    o, spare = 3, 2  # the contour's offset in the scan, and returns after it
    n_rows = n - width + 1
    rows = np.vstack((rng.standard_normal((n_rows, width)), np.full((spare, width), np.nan)))
    weight = np.r_[rng.uniform(0.1, 2.0, n_rows), np.full(spare, np.nan)]
    count = np.r_[np.full(o, np.nan), rng.integers(1, 4, n).astype(float), np.full(spare, np.nan)]
    g = np.zeros((n_rows, n))
    for q in range(n_rows):
        g[q, q:q + width] = rows[q]
    h = np.diag(count[o:o + n]) + g.T @ np.diag(weight[:n_rows]) @ g
    band, inv = np.full((o + n + spare, 4), np.nan), np.full(o + n + spare, np.nan)
    rhs = np.r_[rng.standard_normal(n), np.full(spare, np.nan)]
    out = np.full(n + spare, np.nan)
    factor(rows, n_rows, weight, count, o, band, inv, rhs, out)
    assert np.isnan(band[:o]).all() and np.isnan(band[o + n:]).all()
    assert np.isnan(inv[:o]).all() and np.isnan(inv[o + n:]).all()
    band, inv = band[o:o + n], inv[o:o + n]
    # H = L D L^T from NumPy's Cholesky factor C = L D^(1/2).
    chol = np.linalg.cholesky(h)
    lower, diag = chol / np.diag(chol), np.diag(chol) ** 2
    # Column 0 keeps H's diagonal; column d the d-th subdiagonal of L, zero above row d.
    np.testing.assert_allclose(band[:, 0], np.diag(h), rtol=1e-15)
    for d in range(1, 4):
        np.testing.assert_allclose(band[:, d], np.r_[np.zeros(d), np.diag(lower, -d)],
                                   rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(inv, 1.0 / diag, rtol=1e-12)
    assert np.isnan(out[n:]).all()
    np.testing.assert_allclose(out[:n], np.linalg.solve(lower, rhs[:n]), rtol=1e-10, atol=1e-12)
    substitute(np.vstack((np.full((o, 4), np.nan), band)), np.r_[np.full(o, np.nan), inv], o, n,
               out)
    assert np.isnan(out[n:]).all()
    np.testing.assert_allclose(out[:n], np.linalg.solve(h, rhs[:n]), rtol=1e-10, atol=1e-12)


@numba.njit
def _solve3_of(m, v):
    return _solve3(m, v)  # inlined helper: called from compiled code only


def test_the_circle_fits_3x3_solve_is_numpys_and_refuses_a_singular_system():
    rng = np.random.default_rng(3)
    for _ in range(200):
        a = rng.standard_normal((rng.integers(3, 30), 3))
        m, v = a.T @ a, a.T @ rng.standard_normal(a.shape[0])
        x, posed = _solve3_of(np.triu(m), v.copy())
        assert posed
        np.testing.assert_allclose(x, np.linalg.solve(m, v), rtol=1e-9, atol=1e-12)
    # Collinear points: the circle's normal matrix is singular.
    a = np.c_[np.arange(5.0), 2.0 * np.arange(5.0), np.ones(5)]
    _, posed = _solve3_of(np.triu(a.T @ a), np.ones(3))
    assert not posed
