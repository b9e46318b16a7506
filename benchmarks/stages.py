"""The detector stage by stage, for the benchmarks that look inside it.

:func:`replay` calls the compiled kernels of ``lidarfeat.pipeline._detect``
one at a time from Python, in the same order and with the same arguments,
and keeps what each stage leaves: the returns, the window candidates, which
of them localization keeps, which survive suppression and which pass the
precision filter. ``benchmarks/speed.py`` times each stage with it, and
``benchmarks/repeatability_breakdown.py --stages`` asks at which stage a
lost feature is lost. ``tests/test_benchmark_stages.py`` holds the replay
to ``lidarfeat.extract``, feature for feature, so that a change of the
pipeline that the replay does not follow fails there.
"""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass

import numba
import numpy as np

import lidarfeat
from lidarfeat.contours import contour_kernel, free_ends
from lidarfeat.covariance import covariance_kernel
from lidarfeat.features import Features
from lidarfeat.localization import (
    MAX_OFFSET,
    isolated_kernel,
    localize_kernel,
    refine_kernel,
    surface_kernel,
)
from lidarfeat.normals import segment_kernel
from lidarfeat.params import params_of, scan_noise
from lidarfeat.pipeline import _KIND_NAMES, _precise
from lidarfeat.smoothing import smooth_scan
from lidarfeat.spacing import merge_kernel
from lidarfeat.sparse import sparse_kernel
from lidarfeat.suppression import rank_kernel, suppress_kernel
from lidarfeat.tensor import window_kernel

#: The stages in the order they run, as :func:`replay` times them.
STAGES = ("noise", "spacing", "contours", "smoothing", "normals", "windows", "localization",
          "suppression", "refinement", "covariance", "sparse objects", "precision")


@dataclass(frozen=True)
class Replay:
    """What the stages of one scan left (sensor frame, metres).

    ``returns`` are the returns after merging (:mod:`lidarfeat.spacing`);
    ``centre``, ``position``, ``scale``, ``score`` and ``valid`` describe every
    window candidate (local maxima of isotropy at least ``min_isotropy``), ``valid``
    after localization and the surface test (``position`` holds the survivors'
    junctions as placed again); ``survivors`` are the candidates suppression
    keeps, best first; ``precise`` says which of the
    survivors (then the sparse objects) pass the precision filter;
    ``features`` are what ``lidarfeat.extract`` returns.
    """

    returns: np.ndarray
    centre: np.ndarray
    position: np.ndarray
    scale: np.ndarray
    score: np.ndarray
    valid: np.ndarray
    survivors: np.ndarray
    precise: np.ndarray
    features: Features


def replay(scan: lidarfeat.Scan, config: lidarfeat.Config | None = None,
           times: dict | None = None, calls: list | None = None) -> Replay:
    """Run the detector on `scan` one stage at a time; add each stage's seconds to `times`,
    and append each compiled call to `calls` as ``(stage, kernel, arguments)``, the
    arguments copied as the kernel got them (for :func:`compiled_stage_times`)."""
    config = lidarfeat.Config() if config is None else config
    p = params_of(config)
    marks = [time.perf_counter()]

    def done():
        marks.append(time.perf_counter())

    def run(kernel, *args):
        if calls is not None:
            calls.append((STAGES[len(marks) - 1], kernel,
                          tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)))
        return kernel(*args)

    noise = run(scan_noise, p, scan.ranges, scan.angles, scan.beam)
    done()
    ranges, angles, beam, n_beams, raw = run(merge_kernel, scan.ranges, scan.angles, scan.beam,
                                             scan.n_beams, noise.spacing, noise.slack)
    done()
    sigma = noise.sigma
    ux, uy = np.cos(angles), np.sin(angles)
    bounds = run(contour_kernel, ranges, angles, ux, uy, beam, p, noise, p.min_contour_points)
    free = run(free_ends, ranges, beam, n_beams, bounds)
    done()
    r_hat, band, inv = run(smooth_scan, ranges, angles, ux, uy, raw, bounds, p, noise)
    done()
    points = np.column_stack((r_hat * ux, r_hat * uy))
    normal, seg_length, midpoint = run(segment_kernel, points)
    done()
    centre, scale_index, strength, score, count, sums, span, contour = run(
        window_kernel, points, normal, seg_length, midpoint, bounds, free & p.allow_free, p)
    done()
    centre_xy = points[centre]
    scale = p.scales[scale_index]
    xy, corner, valid, cut = run(localize_kernel, centre_xy, scale, sums, span, points, sigma,
                                 MAX_OFFSET)
    run(isolated_kernel, xy, corner, valid, centre_xy, scale, sums, span, contour, bounds, free,
        ranges, angles, sigma, MAX_OFFSET, count, p.min_window_points)
    run(surface_kernel, xy, corner, valid, span, ranges, ux, uy, sigma)
    done()
    order = run(rank_kernel, score, scale, centre_xy)
    order = order[valid[order]]
    order = order[run(suppress_kernel, centre_xy[order], xy[order], scale[order])]
    done()
    run(refine_kernel, xy, corner, order, span, cut, points, centre_xy, scale, MAX_OFFSET)
    done()
    cov, judged = run(covariance_kernel, centre_xy[order], xy[order], span[order],
                      contour[order], corner[order], cut[order], r_hat, ux, uy, raw, bounds,
                      band, inv, sigma)
    done()
    out_xy, out_scale, out_strength, out_corner = (xy[order], scale[order], strength[order],
                                                   corner[order])
    if config.sparse_objects:
        s_xy, s_scale, s_cov = run(sparse_kernel, ranges, angles, beam, n_beams, p, noise)
        out_xy = np.concatenate((out_xy, s_xy))
        out_scale = np.concatenate((out_scale, s_scale))
        out_strength = np.concatenate((out_strength, np.zeros_like(s_scale)))
        cov = np.concatenate((cov, s_cov))
        judged = np.concatenate((judged, np.zeros_like(s_scale)))
        out_corner = np.concatenate((out_corner, np.zeros(s_scale.shape[0], dtype=np.bool_)))
    done()
    # The filter's own function, given each feature's index in place of its scale (which
    # it passes through untested): the indices it returns are the features it keeps.
    index = np.arange(out_xy.shape[0], dtype=np.float64)
    kept = run(_precise, out_xy, index, out_strength, cov, judged, out_corner,
               p.max_position_std, p.min_information)[1].astype(np.int64)
    done()
    if times is not None:
        for name, start, stop in zip(STAGES, marks, marks[1:]):
            times[name] = times.get(name, 0.0) + stop - start
    precise = np.zeros(out_xy.shape[0], dtype=bool)
    precise[kept] = True
    features = Features(out_xy[kept], out_scale[kept], out_strength[kept], cov[kept],
                        _KIND_NAMES.take(out_corner[kept].view(np.uint8)))
    return Replay(np.column_stack((ranges * ux, ranges * uy)), centre_xy, xy, scale, score,
                  valid, order, precise, features)


def stage_times(scans, config=None, repeats: int = 3) -> dict:
    """Median over scans of each stage's microseconds (the fastest of `repeats` per scan)."""
    per_scan = {name: np.full(len(scans), np.inf) for name in STAGES}
    gc.disable()
    try:
        for _ in range(repeats):
            for i, scan in enumerate(scans):
                times: dict = {}
                replay(scan, config, times)
                for name, seconds in times.items():
                    per_scan[name][i] = min(per_scan[name][i], seconds)
    finally:
        gc.enable()
    return {name: float(np.median(t)) * 1e6 for name, t in per_scan.items()}


@numba.njit(cache=True)
def _repeat(kernel, times, args):
    for _ in range(times):
        kernel(*args)


def compiled_stage_times(scans, config=None, times: int = 20, repeats: int = 3) -> dict:
    """Median over scans of each stage's microseconds in compiled code alone.

    Each compiled call of :func:`replay` is made again `times` times in a row
    from a compiled loop (the fastest of `repeats` such loops per call), so
    that neither numba's dispatch from Python (a few microseconds a call,
    most of it typing the parameter tuples) nor the NumPy between the stages
    counts: what the stages cost inside ``lidarfeat.pipeline._detect``. A
    kernel that changes its arguments in place (localization, refinement)
    gets its own copies, and each time after the first starts from what the
    one before left.
    """
    per_scan = {name: np.zeros(len(scans)) for name in STAGES}
    for i, scan in enumerate(scans):
        calls: list = []
        replay(scan, config, calls=calls)
        for stage, kernel, args in calls:
            _repeat(kernel, 1, args)  # compiled for these types before it is timed
            best = np.inf
            for _ in range(repeats):
                start = time.perf_counter()
                _repeat(kernel, times, args)
                best = min(best, (time.perf_counter() - start) / times)
            per_scan[stage][i] += best
    return {name: float(np.median(t)) * 1e6 for name, t in per_scan.items()}
