"""The compiled helpers that stand in for NumPy's sort and median give NumPy's results."""

import numpy as np
import pytest

from lidarfeat.noise import _median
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
