"""Contours: runs of consecutive returns that lie on one surface.

Consecutive returns join when the distance between them is below what a
surface seen at a grazing angle would give at that range (the adaptive
breakpoint rule of Borges & Aldon, 2004), plus five range noise
deviations. A fixed threshold would break distant walls, whose returns
spread apart with range, or merge separate objects close by. Steps that a
surface seen at 30 degrees or more explains always join; longer ones, up
to a grazing angle of ``join_angle``, join only where the step before or
after runs the same way: a wall seen edge-on continues, while the jump
from a board to the wall behind it is a single long step between two
surfaces that face the sensor, and must not become a corner. A no-return
between two returns always breaks the contour.

One more kind of break is joined again: a corner split by one odd return
next to its vertex (a mixed pixel, or a return off the corner's edge a few
centimetres in front), which makes the step across the vertex too long and
unlike its neighbours. Two beam-adjacent contours join when the last
``CORNER_GAP_ARM`` returns of one and the first of the next lie on straight
lines that turn by at least ``CORNER_GAP_TURN`` and meet inside the gap
between them (``CORNER_GAP_TOLERANCE``), at most ``CORNER_GAP_MAX`` long. A
board before a wall (parallel lines) or seen obliquely (lines that meet far
from the gap) stays apart. Noise-free corners never split this way; on the
real logs the rule joins about one break in six scans.
"""

from __future__ import annotations

import numpy as np

from ._kernel import kernel
from .config import Config
from .noise import increment_memory, recall_increment
from .normals import line_residual
from .params import NOISE_SLACK, params_of, scan_noise
from .scan import Scan

__all__ = ["find_contours", "contour_kernel", "NOISE_SLACK"]

#: Grazing angle (radians) down to which consecutive returns always join.
#: Between it and ``Config.join_angle`` they join only where a neighbouring
#: step runs the same way (within ``STEP_ALIGNMENT`` radians).
STEEP = np.radians(30.0)
STEP_ALIGNMENT = np.radians(30.0)
#: A corner across a gap: returns per arm, the smallest turn between the
#: arms (radians), the longest gap (metres), how far (metres) the vertex may
#: lie outside the gap, and how straight each arm must be (RMS distance to
#: its line, in range noise deviations). Joining these raised Intel
#: repeatability from 0.774 / 0.711 to 0.780 / 0.721 at 4.75 -> 4.81 features
#: per scan, and k = 5 repeatability on six of the seven other CARMEN logs,
#: simulations unchanged (docs/tuning.md).
CORNER_GAP_ARM = 3
CORNER_GAP_TURN = np.radians(20.0)
CORNER_GAP_MAX = 0.5
CORNER_GAP_TOLERANCE = 0.1
CORNER_GAP_STRAIGHT = 5.0


def find_contours(scan: Scan, config: Config) -> np.ndarray:
    """Split the valid returns of `scan` into contours.

    Parameters
    ----------
    scan : Scan
    config : Config
        Uses `join_angle`, `join_min`, `sigma_r` and `min_contour_points`;
        where `sigma_r` is None the noise is estimated from the scan, as
        :func:`lidarfeat.extract` does.

    Returns
    -------
    ndarray of int, shape (C, 2)
        ``[start, stop)`` indices into the scan's valid returns, one row per
        contour of at least `min_contour_points` returns, in beam order.

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import Config, Scan
    >>> r = np.r_[np.full(10, 2.0), np.full(10, 4.0), np.nan, np.full(10, 4.0)]
    >>> scan = Scan.from_ranges(r, angle_min=-0.3, angle_increment=0.01)
    >>> find_contours(scan, Config(sigma_r=0.01)).tolist()
    [[0, 10], [10, 20], [20, 30]]
    """
    params = params_of(config)
    return contour_kernel(scan.ranges, scan.angles, np.cos(scan.angles), np.sin(scan.angles),
                          scan.beam, params,
                          scan_noise(params, scan.ranges, scan.angles, scan.beam),
                          params.min_contour_points)


@kernel
def free_ends(r, beam, n_beams, bounds, clearance=0.0):
    """Which contour ends are free, shape (C, 2): seen past, not occluded.

    An end is free when the sensor sees past it: the next beam returns from
    more than `clearance` metres further away, or returns nothing. It is
    occluded when the next return is nearer (something in front hides the
    rest of the surface), and so is an end at the edge of the field of view.
    """
    free = np.zeros((bounds.shape[0], 2), dtype=np.bool_)
    for c in range(bounds.shape[0]):
        for side in range(2):
            i = bounds[c, 0] if side == 0 else bounds[c, 1] - 1
            step = -1 if side == 0 else 1
            b = beam[i] + step
            if b < 0 or b >= n_beams:
                continue
            j = i + step
            if j < 0 or j >= r.shape[0] or beam[j] != b:
                free[c, side] = True  # the next beam is a no-return
            else:
                free[c, side] = r[j] - r[i] > clearance
    return free


@kernel
def _gap_limit(near, sin_dphi, sin_rest, slack, join_min):
    """Largest distance (metres) between two returns, the nearer at `near` metres, of a
    surface seen at a grazing angle g: `sin_dphi` and `sin_rest` are the sines of the
    bearing increment dphi and of g - dphi."""
    return max(near * sin_dphi / sin_rest + slack, join_min)


@kernel(inline="always")
def _step(r, ux, uy, i):
    """Vector from return i-1 to return i (`ux`, `uy`: the cosines and sines of the
    bearings)."""
    return r[i] * ux[i] - r[i - 1] * ux[i - 1], r[i] * uy[i] - r[i - 1] * uy[i - 1]


@kernel(inline="always")
def _continues(r, ux, uy, beam, i, j):
    """Whether step j (beam-adjacent returns) runs within STEP_ALIGNMENT of step i."""
    if j < 1 or j >= r.shape[0] or beam[j] - beam[j - 1] != 1:
        return False
    ax, ay = _step(r, ux, uy, i)
    bx, by = _step(r, ux, uy, j)
    norm = np.hypot(ax, ay) * np.hypot(bx, by)
    return norm > 0 and (ax * bx + ay * by) > np.cos(STEP_ALIGNMENT) * norm


@kernel
def contour_kernel(r, angles, ux, uy, beam, p, noise, min_points):
    """Contours of the returns at ranges `r` and bearings `angles` (cosines `ux`, sines
    `uy`: the pipeline takes them once for every stage), as in :func:`find_contours`."""
    join_angle, join_min, slack = p.join_angle, p.join_min, noise.slack
    n = r.shape[0]
    out = np.empty((n, 2), dtype=np.int64)
    k = 0
    start = 0
    # The trigonometry of the bearing increment, taken on few beams (it was
    # half the stage's time): see noise.recall_increment.
    trig = increment_memory(4)
    for i in range(1, n + 1):
        joined = False
        if i < n and beam[i] - beam[i - 1] == 1:
            dphi = angles[i] - angles[i - 1]
            if not recall_increment(trig, dphi):
                trig[0, 1], trig[0, 2] = np.cos(dphi), np.sin(dphi)
                trig[0, 3] = np.sin(max(STEEP - dphi, 1e-6))
                trig[0, 4] = np.sin(max(join_angle - dphi, 1e-6))
            cos_dphi, sin_dphi, sin_steep, sin_join = trig[0, 1], trig[0, 2], trig[0, 3], trig[0, 4]
            near = min(r[i], r[i - 1])
            gap = np.sqrt(r[i] ** 2 + r[i - 1] ** 2 - 2.0 * r[i] * r[i - 1] * cos_dphi)
            if gap <= _gap_limit(near, sin_dphi, sin_steep, slack, join_min):
                joined = True
            elif gap <= _gap_limit(near, sin_dphi, sin_join, slack, join_min):
                # A long step joins only where the surface goes on the same way
                # (a wall seen at a grazing angle); an isolated one is the
                # jump from a near surface to one behind it.
                joined = (_continues(r, ux, uy, beam, i, i - 1)
                          or _continues(r, ux, uy, beam, i, i + 1))
        if not joined:
            if i - start >= min_points:
                out[k, 0] = start
                out[k, 1] = i
                k += 1
            start = i
    return _join_corner_gaps(r, ux, uy, beam, out[:k].copy(), noise.sigma)


@kernel
def _arm(r, ux, uy, first, count):
    """Centroid, unit direction and RMS line distance of `count` returns from `first`."""
    # Loops rather than array expressions, which allocate a temporary for each
    # step: the sums in the same order.
    cx = cy = 0.0
    for i in range(first, first + count):
        cx += r[i] * ux[i]
        cy += r[i] * uy[i]
    cx /= count
    cy /= count
    sxx = sxy = syy = 0.0
    for i in range(first, first + count):
        dx, dy = r[i] * ux[i] - cx, r[i] * uy[i] - cy
        sxx += dx ** 2
        sxy += dx * dy
        syy += dy ** 2
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)  # the major axis
    return cx, cy, np.cos(theta), np.sin(theta), np.sqrt(line_residual(sxx, sxy, syy) / count)


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _corner_gap(r, ux, uy, end, start, sigma):
    """Whether the break between returns `end` and `start` is a corner's unseen vertex."""
    ex, ey = r[end] * ux[end], r[end] * uy[end]
    sx, sy = r[start] * ux[start], r[start] * uy[start]
    gap = np.hypot(sx - ex, sy - ey)
    if gap > CORNER_GAP_MAX:
        return False
    lx, ly, ldx, ldy, lrms = _arm(r, ux, uy, end - CORNER_GAP_ARM + 1, CORNER_GAP_ARM)
    rx, ry, rdx, rdy, rrms = _arm(r, ux, uy, start, CORNER_GAP_ARM)
    if max(lrms, rrms) > CORNER_GAP_STRAIGHT * sigma:
        return False
    # Each arm's direction pointing into the gap.
    if ldx * (ex - lx) + ldy * (ey - ly) < 0:
        ldx, ldy = -ldx, -ldy
    if rdx * (sx - rx) + rdy * (sy - ry) < 0:
        rdx, rdy = -rdx, -rdy
    cross = ldx * rdy - ldy * rdx
    if abs(cross) < np.sin(CORNER_GAP_TURN):
        return False
    # Vertex: l + t ld = r + u rd.
    t = ((rx - lx) * rdy - (ry - ly) * rdx) / cross
    vx, vy = lx + t * ldx, ly + t * ldy
    ahead_left = ldx * (vx - ex) + ldy * (vy - ey)
    ahead_right = rdx * (vx - sx) + rdy * (vy - sy)
    tol = CORNER_GAP_TOLERANCE
    return -tol <= ahead_left <= gap + tol and -tol <= ahead_right <= gap + tol


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _join_corner_gaps(r, ux, uy, beam, bounds, sigma):
    """`bounds` with beam-adjacent contours merged across corner gaps."""
    if bounds.shape[0] < 2:
        return bounds
    out = bounds.copy()
    k = 0
    for c in range(1, bounds.shape[0]):
        start = bounds[c, 0]
        if (out[k, 1] == start and beam[start] - beam[start - 1] == 1
                and out[k, 1] - out[k, 0] >= CORNER_GAP_ARM
                and bounds[c, 1] - start >= CORNER_GAP_ARM
                and _corner_gap(r, ux, uy, start - 1, start, sigma)):
            out[k, 1] = bounds[c, 1]
        else:
            k += 1
            out[k, 0], out[k, 1] = bounds[c, 0], bounds[c, 1]
    return out[:k + 1].copy()
