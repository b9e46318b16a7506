"""Noise: the range noise of a scan, estimated from the scan itself.

Where ``Config.sigma_r`` is None (the default), the detector measures the
range noise of every scan, so that one configuration serves a 1 cm indoor
sensor and a 3 cm outdoor one alike: the contour threshold, the smoothing
and the covariances all follow the noise actually present.

The estimate is the median absolute second difference of the ranges of
beam-adjacent returns, scaled to a standard deviation. Triples that span a
range jump larger than a surface at the grazing angle ``join_angle`` could
make (plus 5 cm) are left out. On a smooth surface the true second
difference is far below the noise at the angular resolutions of 2D LIDARs;
corners and small, coarsely sampled trunks are a minority that the median
mostly ignores (in a simulated park of trunks the estimate errs high by
up to a centimetre at 1 degree resolution).
"""

from __future__ import annotations

import numpy as np

from ._kernel import kernel
from .scan import Scan

__all__ = ["estimate_range_noise", "NOISE_FLOOR", "NOISE_FALLBACK"]

#: Smallest noise ever assumed (metres): quantisation of most sensors, and
#: what keeps noise-free simulated scans well-posed.
NOISE_FLOOR = 0.002
#: Noise assumed (metres) when a scan has too few returns to measure it.
NOISE_FALLBACK = 0.01
_MIN_TRIPLES = 20


def estimate_range_noise(scan: Scan, join_angle: float = np.radians(10.0)) -> float:
    """Standard deviation of the range noise of `scan`, metres.

    Parameters
    ----------
    scan : Scan
    join_angle : float, default 10 degrees
        Grazing angle (radians) below which a range step counts as a jump.

    Returns
    -------
    float
        At least ``NOISE_FLOOR``; ``NOISE_FALLBACK`` when fewer than 20
        triples of beam-adjacent returns exist.

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import simulate
    >>> scan = simulate.square_room_scan(side=8.0, resolution=np.radians(0.5),
    ...                                  noise=0.03, rng=0)
    >>> round(estimate_range_noise(scan), 2)
    0.03
    """
    return noise_kernel(scan.ranges, scan.angles, scan.beam, float(join_angle))


@kernel
def noise_kernel(r, angles, beam, join_angle):
    n = r.shape[0]
    if n < 3:
        return NOISE_FALLBACK
    # Whether returns a and a + 1 lie on one surface: each pair once, as
    # every triple shares a pair with the next.
    joined = np.empty(n - 1, dtype=np.bool_)
    trig = increment_memory(2)
    for a in range(n - 1):
        b = a + 1
        dphi = angles[b] - angles[a]
        if not recall_increment(trig, dphi):
            trig[0, 1], trig[0, 2] = np.sin(dphi), np.sin(max(join_angle - dphi, 1e-6))
        limit = min(r[a], r[b]) * trig[0, 1] / trig[0, 2]
        joined[a] = beam[b] - beam[a] == 1 and abs(r[b] - r[a]) < limit + 0.05
    second = np.empty(n - 2)
    m = 0
    for i in range(1, n - 1):
        if joined[i - 1] and joined[i]:
            second[m] = r[i - 1] - 2.0 * r[i] + r[i + 1]
            m += 1
    if m < _MIN_TRIPLES:
        return NOISE_FALLBACK
    # For independent noise the second difference has variance 6 sigma^2;
    # 1.4826 turns a median absolute value into a Gaussian deviation.
    sigma = 1.4826 * _median(np.abs(second[:m])) / np.sqrt(6.0)
    return max(sigma, NOISE_FLOOR)


@kernel(inline="always")
def increment_memory(values):
    """Room for the trigonometry of two bearing increments (see :func:`recall_increment`):
    per row the increment (NaN while unused), then `values` numbers."""
    trig = np.zeros((2, values + 1))
    trig[:, 0] = np.nan
    return trig


# Inlined at both of its callers, the noise and the contours.
@kernel(inline="always")
def recall_increment(trig, dphi):
    """Whether row 0 of `trig` holds the values of increment `dphi`; if not, row 0 is
    made free for them, with `dphi` as its increment, and the caller fills it.

    Most beams share one bearing increment, or two that differ in the last bit
    (bearings taken as start + i * step alternate between them): the values
    of the last two increments met are kept, so that their trigonometry is
    taken on few beams (with one kept, on half of Intel's).
    """
    if trig[0, 0] == dphi:
        return True
    for q in range(trig.shape[1]):
        trig[0, q], trig[1, q] = trig[1, q], trig[0, q]
    if trig[0, 0] == dphi:
        return True
    trig[0, 0] = dphi
    return False


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _median(values):
    """Median of `values` (not empty), which it reorders: the value of ``np.median``.

    numba's ``np.median`` compiles six library functions, about 3 % of the
    detector's first-run compile time; this is one quickselect.
    """
    n = values.shape[0]
    half = n // 2
    upper = _select(values, half)
    if n % 2:
        return upper
    # values[:half] now hold the `half` smallest: the lower middle is their largest.
    lower = values[0]
    for i in range(1, half):
        lower = max(lower, values[i])
    return (lower + upper) / 2


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _select(values, k):
    """The k-th smallest of `values` (from 0), reordering them so that none before index k
    is larger (Hoare's partition: runs of equal values, common here, split evenly)."""
    lo, hi = 0, values.shape[0] - 1
    while lo < hi:
        pivot = values[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while values[i] < pivot:
                i += 1
            while values[j] > pivot:
                j -= 1
            if i <= j:
                values[i], values[j] = values[j], values[i]
                i += 1
                j -= 1
        # [lo, j] is at most the pivot, [i, hi] at least, and between them the pivot.
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return values[k]
