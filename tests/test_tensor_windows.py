"""The windows stage against a direct reading of its rules, window by window.

:func:`lidarfeat.tensor.window_candidates` takes every window sum from
prefix sums and the reach of each window from pointers that only move
forward; here each window is walked out of its disk from the centre, its
terms summed segment by segment about the centre, and the rejection rules
and the local-maximum test applied as the module's docstring states them.
The scans are noisy rooms and trunks with several contours, so a window's
reach, a contour's first row of the prefix sums and the order of the
candidates are all exercised.
"""

import numpy as np
import pytest

import lidarfeat
from lidarfeat import simulate
from lidarfeat.contours import find_contours, free_ends
from lidarfeat.normals import segment_normals
from lidarfeat.simulate import World, polygon
from lidarfeat.tensor import N_SUMS, OCCLUDED_END_CLEARANCE, window_candidates


def direct_windows(points, segments, bounds, free, config):
    """Candidates as rows (centre index, scale index, strength, score, points, lo, hi, contour)
    and their sums, from every window walked out and summed directly."""
    normal, length, midpoint = segments.normal, segments.length, segments.midpoint
    n_scales = len(config.scales)
    score = np.full((len(points), n_scales), -1.0)
    window = {}
    for ci, (start, stop) in enumerate(bounds):
        first, last = start, stop - 2
        for si, rho in enumerate(config.scales):
            for c in range(start, stop):
                inside = np.hypot(*(midpoint - points[c]).T) < rho
                lo = c
                while lo - 1 >= first and inside[lo - 1]:
                    lo -= 1
                hi = c - 1
                while hi + 1 <= last and inside[hi + 1]:
                    hi += 1
                if hi < lo:
                    continue
                left, right = lo == first, hi == last
                near = [np.hypot(*(points[end] - points[c])) < OCCLUDED_END_CLEARANCE * rho
                        for end in (start, stop - 1)]
                if left != right and ((left and not free[ci, 0] and near[0])
                                      or (right and not free[ci, 1] and near[1])):
                    continue
                if hi - lo + 2 < config.min_window_points and not (left and right):
                    continue
                ks = np.arange(lo, hi + 1)
                l, n, m = length[ks], normal[ks], midpoint[ks] - points[c]
                if l.sum() < config.min_arc * rho:
                    continue
                tensor = np.einsum("k,ki,kj->ij", l, n, n)
                lam = np.linalg.eigvalsh(tensor)[0]
                nm = np.sum(n * m, axis=1)
                sums = np.r_[l.sum(), tensor[0, 0], tensor[0, 1], tensor[1, 1], l @ m,
                             (l * nm) @ n, l @ nm ** 2, l @ np.sum(m * m, axis=1)]
                score[c, si] = lam / (0.5 * np.trace(tensor))
                window[c, si] = (lam / (2 * rho), hi - lo + 2, lo, hi, ci, sums)
    rows, sums = [], []
    for ci, (start, stop) in enumerate(bounds):
        for c in range(start, stop):
            for si in range(n_scales):
                s = score[c, si]
                # The run of equal scores through c, and the windows either side of it.
                lo_run, hi_run = c, c
                while lo_run - 1 >= start and score[lo_run - 1, si] == s:
                    lo_run -= 1
                while hi_run + 1 < stop and score[hi_run + 1, si] == s:
                    hi_run += 1
                peak = ((lo_run == start or score[lo_run - 1, si] < s)
                        and (hi_run + 1 == stop or score[hi_run + 1, si] < s))
                if s >= config.min_isotropy and peak and c in (lo_run, hi_run):
                    strength, count, lo, hi, owner, window_sums = window[c, si]
                    rows.append((c, si, strength, s, count, lo, hi, owner))
                    sums.append(window_sums)
    return np.array(rows).reshape(-1, 8), np.array(sums).reshape(-1, N_SUMS)


def room_with_trunks():
    """A room with a pillar, a box and two trunks: corners, circles, occluded ends."""
    room = polygon([(-4, -3), (5, -3), (5, 4), (-4, 4)], closed=True)
    box = polygon([(2.0, 1.0), (2.6, 1.0), (2.6, 1.5), (2.0, 1.5)], closed=True)
    trunks = np.array([[1.5, -1.2, 0.15], [3.0, -0.5, 0.3]])
    return World(np.concatenate([room, box]), trunks)


@pytest.mark.parametrize("seed, resolution, config", [
    (0, 0.5, lidarfeat.Config()),
    (1, 1.0, lidarfeat.Config(scales=(0.15, 0.5, 1.2), min_isotropy=0.0, min_window_points=3)),
    (2, 0.25, lidarfeat.Config(scales=(0.3,), min_arc=0.5, free_ends=False)),
])
def test_windows_match_a_direct_reading_of_the_rules(seed, resolution, config):
    scan = simulate.scan(room_with_trunks(), (0.3, 0.2, 0.4), resolution=np.radians(resolution),
                         fov=2 * np.pi - 0.1, noise=0.01, rng=seed)
    bounds = find_contours(scan, config)
    free = free_ends(scan.ranges, scan.beam, scan.n_beams, bounds) & config.free_ends
    segments = segment_normals(scan.xy)
    assert len(bounds) >= 3
    got = window_candidates(scan.xy, segments, bounds, config, free)
    rows, sums = direct_windows(scan.xy, segments, bounds, free, config)
    assert len(got) >= 4
    centre = rows[:, 0].astype(int)
    # Which windows are candidates, and in what order: exact.
    np.testing.assert_array_equal(got.centre, scan.xy[centre])
    np.testing.assert_array_equal(got.scale, np.asarray(config.scales)[rows[:, 1].astype(int)])
    np.testing.assert_array_equal(got.points, rows[:, 4])
    np.testing.assert_array_equal(got.segments, rows[:, 5:7])
    np.testing.assert_array_equal(got.contour, rows[:, 7])
    # Their values: the same up to the rounding of prefix sums against direct ones.
    np.testing.assert_allclose(got.strength, rows[:, 2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.score, rows[:, 3], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.sums, sums, rtol=0, atol=1e-9)


@pytest.mark.parametrize("stretch", [1e-3, 0.3])
def test_a_window_scoring_exactly_min_isotropy_stays_a_candidate(stretch):
    """Windows far below ``min_isotropy`` are told apart without their score; one whose score
    is the threshold itself, to the bit, must still be kept, however close to 1 it lies."""
    # Right angles whose second arm's spacing is stretched by 1e-9 to 4e-8 put the best
    # window's isotropy within rounding-sized steps of 1.
    for bend in [stretch] + [1e-9 * k for k in range(1, 41)]:
        arm = np.arange(100, 0, -1) * 0.01
        points = np.r_[np.c_[arm, np.zeros(100)],
                       np.c_[np.zeros(101), np.arange(101) * 0.01 * (1 + bend)]]
        segments = segment_normals(points)
        bounds = np.array([[0, len(points)]])
        probe = window_candidates(points, segments, bounds,
                                  lidarfeat.Config(scales=(0.5,), min_isotropy=0.0))
        best = float(probe.score.max())
        at = window_candidates(points, segments, bounds,
                               lidarfeat.Config(scales=(0.5,), min_isotropy=best))
        assert len(at) >= 1 and float(at.score.max()) == best, bend
        above = window_candidates(points, segments, bounds, lidarfeat.Config(
            scales=(0.5,), min_isotropy=float(np.nextafter(best, 2.0))))
        assert len(above) == 0, bend
