"""Spacing: returns closer together than the detector resolves are merged into one.

The smoothing, the segment normals and the windows assume that neighbouring
returns are not far closer together than the range noise: the normal of a
segment much shorter than the noise points anywhere, and the smoothing's
curvature coefficients grow as the inverse cube of the spacing, until its
normal matrix can no longer be factored in floating point. Dense scanners
(0.1 degree and finer at a few metres) and returns a few millimetres from
the sensor (dust on the window, the robot's own body) give such spacings.

So, before the contours, runs of beam-adjacent returns whose bearings
span less than :func:`min_spacing` metres at their range, and whose ranges
agree with the run's mean within the contour's noise slack
(``NOISE_SLACK * sigma_r``, so a depth jump is never averaged away), become
one return: the mean range at the mean bearing, standing for ``m`` raw
returns. A group grows greedily, return by return; where growing from the
run's first return and from its last give different groups, the fewer and
more even are kept, so that a scan read backwards merges alike. The smoothing weighs it by ``m`` (the mean of ``m`` returns has
variance ``sigma_r**2 / m``) and the covariances carry that weight, so they
stay consistent. The merged returns form a sweep of their own: a merged run
is one beam of it, and every no-return stays one beam, so gaps and the
field of view's edges are seen as before.

The minimum spacing is the larger of ``MERGE_NOISE * sigma_r`` and
``SHORTEST_STEP * smoothing_length``. The first: without merging, the 6 m
square room at 1 cm noise gives a false corner in one scan of two to six
from a spacing of 0.5 sigma_r down, and in every scan below 0.3; merging
below 0.5 sigma_r still left false corners at 3,600-5,000 beams, merging
below 1 sigma_r none from 360 to 150,000 beams (docs/tuning.md, step 25).
The second keeps the smoothing's normal matrix well conditioned whatever
`beta` and `sigma_r` are (its largest entries grow as
``(length / spacing) ** 6``); the smoothing also counts distances of its
averaged geometry as at least that long, for returns at one bearing whose
ranges differ by far more than a `sigma_r` set too small. On Intel (1
degree) 23 scans of 910 have returns that close (within about 35 cm of the
sensor), and the features of 3 change; scans without such returns are
unchanged, bit for bit.
"""

from __future__ import annotations

import numpy as np

from ._kernel import kernel
from .config import Config
from .params import MERGE_NOISE, min_spacing, params_of, scan_noise
from .scan import Scan

__all__ = ["merge_close_returns", "min_spacing", "MERGE_NOISE"]


def merge_close_returns(scan: Scan, config: Config) -> tuple[Scan, np.ndarray]:
    """`scan` with runs of returns closer than :func:`min_spacing` merged, as
    :func:`lidarfeat.extract` does before the contours.

    Parameters
    ----------
    scan : Scan
    config : Config
        Uses `sigma_r` (estimated from the scan if None, as
        :func:`lidarfeat.extract` does), `beta`, `prior` and `join_angle`.

    Returns
    -------
    merged : Scan
        The merged returns, in a sweep in which each merged run is one beam.
    count : ndarray of float, shape (len(merged),)
        How many raw returns each merged return stands for.

    Examples
    --------
    A wall 3 m away seen at 0.01 degree, 0.5 mm between returns at 1 cm
    noise: runs of 20 returns (1 cm) become one.

    >>> import numpy as np
    >>> from lidarfeat import Config, Scan
    >>> scan = Scan.from_ranges(np.full(600, 3.0), angle_min=-0.05,
    ...                         angle_increment=np.radians(0.01))
    >>> merged, count = merge_close_returns(scan, Config(sigma_r=0.01))
    >>> len(merged), int(count.sum()), int(count.max())
    (30, 600, 20)
    """
    noise = scan_noise(params_of(config), scan.ranges, scan.angles, scan.beam)
    r, a, beam, n_beams, count = merge_kernel(scan.ranges, scan.angles, scan.beam,
                                              scan.n_beams, noise.spacing, noise.slack)
    merged = Scan(ranges=r, angles=a, beam=beam, n_beams=n_beams, angle_min=scan.angle_min,
                  angle_max=scan.angle_max, range_max=scan.range_max, stamp=scan.stamp,
                  pose=scan.pose, odometry=scan.odometry)
    return merged, count


@kernel(inline="always")
def _joins(r, angles, beam, i, j, offset, spacing, slack):
    """Whether return j joins the group grown from return i toward it, `offset` the sum of
    ``r - r[i]`` over the returns the group has taken so far: the next beam, within the
    slack of the group's mean range, and closer to it than the spacing."""
    return (beam[max(i, j)] - beam[min(i, j)] == abs(j - i)
            and abs(r[j] - r[i] - offset / abs(j - i)) <= slack
            and r[i] * abs(angles[j] - angles[i]) < spacing)


@kernel(inline="always")
def _any_close(r, angles, beam, spacing, slack):
    """Whether some two neighbouring returns are close enough to start a group, read
    either way (:func:`_group_starts`); most scans have none, and are left as they are."""
    for k in range(r.shape[0] - 1):
        if (_joins(r, angles, beam, k, k + 1, 0.0, spacing, slack)
                or _joins(r, angles, beam, k + 1, k, 0.0, spacing, slack)):
            return True
    return False


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _group_starts(r, angles, beam, spacing, slack, from_first, out):
    """Mark in `out` (n + 1 values, False) where the groups of merged returns start
    (``out[k]``: a group starts at return k; ``out[n]`` is True), growing each group
    greedily from the first return on, or from the last one back if not `from_first`."""
    n = r.shape[0]
    out[0] = out[n] = True
    step = 1 if from_first else -1
    i = 0 if from_first else n - 1
    while 0 <= i < n:
        j = i + step
        # Against the run's mean so far, not its first return: a noisy first
        # return would otherwise end its run early and stand alone, a spike
        # that weighs less than its merged neighbours and that the Huber prior
        # keeps as a corner.
        offset = 0.0
        while 0 <= j < n and _joins(r, angles, beam, i, j, offset, spacing, slack):
            offset += r[j] - r[i]
            j += step
        out[i if from_first else j + 1] = True
        i = j


@kernel(inline="always")
def _unevenness(starts, p, q):
    """The number of groups that `starts` makes of returns p..q-1, and the sum of their
    squared sizes: fewer and more even groups compare smaller."""
    groups = 0
    squares = 0
    size = 0
    for k in range(p, q + 1):
        if k > p and (k == q or starts[k]):
            groups += 1
            squares += size * size
            size = 0
        size += 1
    return groups, squares


@kernel
def merge_kernel(r, angles, beam, n_beams, spacing, slack):
    """Merged ``(ranges, angles, beam, n_beams, count)``; the inputs themselves, with counts
    of one, when no two returns are close."""
    n = r.shape[0]
    if not _any_close(r, angles, beam, spacing, slack):
        return r, angles, beam, n_beams, np.ones(n)
    # A run read from its other end can group differently; where the two
    # groupings differ, the one of fewer and more even groups is taken, so
    # that a scan read backwards is merged the same way.
    # Both directions in a loop, the direction a run-time flag: called with a
    # literal True and False, numba compiled _group_starts twice.
    marks = np.zeros((2, n + 1), dtype=np.bool_)
    for side in range(2):
        _group_starts(r, angles, beam, spacing, slack, side == 0, marks[side])
    forward, backward = marks[0], marks[1]
    starts = np.empty(n + 1, dtype=np.int64)
    g = 0
    p = 0
    while p < n:
        q = p + 1
        while not (forward[q] and backward[q]):
            q += 1
        chosen = forward
        if _unevenness(backward, p, q) < _unevenness(forward, p, q):
            chosen = backward
        for k in range(p, q):
            if chosen[k]:
                starts[g] = k
                g += 1
        p = q
    starts[g] = n
    if g == n:
        return r, angles, beam, n_beams, np.ones(n)
    out_r = np.empty(g)
    out_a = np.empty(g)
    out_beam = np.empty(g, dtype=np.int64)
    count = np.empty(g)
    absorbed = 0
    for k in range(g):
        lo, hi = starts[k], starts[k + 1]
        m = hi - lo
        # Means as offsets from the run's first return, clipped to the run:
        # rounding must never carry a bearing past the next run's.
        a0 = angles[lo]
        r0 = r[lo]
        sa = 0.0
        sr = 0.0
        rmin = r0
        rmax = r0
        for t in range(lo, hi):
            sa += angles[t] - a0
            sr += r[t] - r0
            rmin = min(rmin, r[t])
            rmax = max(rmax, r[t])
        out_a[k] = min(max(a0 + sa / m, a0), angles[hi - 1])
        out_r[k] = min(max(r0 + sr / m, rmin), rmax)
        out_beam[k] = beam[lo] - absorbed
        count[k] = m
        absorbed += m - 1
    return out_r, out_a, out_beam, n_beams - absorbed, count
