"""Localization: position and kind of each candidate (Förstner's two estimates).

From the window sums of a candidate, two least-squares points are solved in
closed form:

- the junction (``"corner"``) minimises sum l_k (n_k . (x - m_k))^2: the
  point closest to every tangent line, i.e. ``A x = sum l n n^T m``. It
  recovers a corner's vertex although no beam hit it;
- the circle centre (``"circle"``) minimises sum l_k (t_k . (x - m_k))^2:
  the point closest to every normal line, ``B x = sum l t t^T m`` with
  ``B = (sum l) I - A``: the centre of a trunk or pillar.

The feature is a circle when the circle's residual is less than
``1 / CIRCLE_EVIDENCE`` of the junction's and the circle centre lies behind
the window's returns as seen from the sensor (a trunk or pillar is convex
toward the sensor), a corner otherwise. Candidates whose
point lies further than ``MAX_OFFSET`` radii from the window centre, or
whose system is singular, are not features: their position is not
determined by the data in the window.

The chord that cuts a vertex no beam hit is left out of the junction
(:func:`vertex_chords`): its tangent line misses the vertex by a share of
its length, and pulls the junction toward it with the weight of the
longest segment of the window, while the arms' lines meet at the vertex.
The chord is the segment nearest to the junction at whose both ends the
contour turns the same way by at least ``VERTEX_TURN``; a junction that
would move by more than the chord's length without it keeps it. On a
square room seen at 4 degrees the chord had moved the corners 1.9 cm
inward at the largest scale and 4.5 cm at 0.8 m; without it they lie on
the vertex. (Replacing the chord by the two segments from its ends to the
junction has the same fixed point, so no iteration is needed.)

A junction must lie on the surface it was found on (:func:`on_surface`):
within ``SURFACE_NOISE`` range-noise deviations plus one chord length of
its window's returns. A large window over a door recess or a niche holds
the wall, the recess's sides and its back; its normals are isotropic and
the junction of their tangent lines lies tens of centimetres off every
surface, a feature at no place a later scan could see again. Such a
candidate is dropped before suppression, so that it cannot suppress the
real corners of the recess.

A junction that survives suppression is placed again (:func:`refine_junctions`),
its segments weighted by how near their tangent lines pass: by Cauchy
weights of scale ``JUNCTION_SCALE`` on their distance from the junction,
``REFINE_PASSES`` times. In a window of 1.6 m the tangent line of a small
object on a wall a metre from the vertex misses it by tens of centimetres
and pulls the least-squares junction along the wall; the arms and the
rounded vertex itself miss it by a few centimetres and keep nearly their
whole weight. The room corner of a still SICK scanner, placed by its 1.6 m
window, scattered by 1.0 cm from scan to scan and lay 2.5 cm inside the
meeting of its walls; placed again, it scatters by 0.4-0.6 cm, 1 cm from
it. The covariance is that of the weighted junction
(:mod:`lidarfeat.covariance`).

An isolated object (:func:`isolated_circles`: the window holds its whole
contour and the sensor sees past both ends) is decided on its raw returns
instead: a trunk hit by five or six returns under a few centimetres of
noise has smoothed normals that meet in no common centre, so the residuals
above favour the junction on its front face. There, the object is a circle
when a circle (3 parameters) explains its returns as well as two lines
split at a return (4 parameters) do, by Akaike's criterion, and when its
returns span the circle's diameter, as a cylinder's silhouette does.
"""

from __future__ import annotations

import numpy as np

from ._kernel import kernel
from .normals import line_residual
from .tensor import Candidates, N_SUMS, add_segment, segment_terms

__all__ = ["localize", "isolated_circles", "on_surface", "solve_window", "vertex_chords",
           "refine_junctions", "refine_kernel", "JUNCTION_SCALE", "REFINE_PASSES",
           "MAX_OFFSET", "CIRCLE_EVIDENCE", "SURFACE_NOISE"]

#: How many times better the circle must fit than the junction for a feature
#: to be a circle. Smoothing rounds a corner into a short arc that fits a
#: circle nearly as well; without this margin such features flip kind (and
#: position, by the arc's radius) from scan to scan. 2 raised Intel k=1
#: repeatability from 0.762 to 0.773 and office corner recall to 1.0, at a
#: cost of 0.003 in park trunk recall (docs/tuning.md).
CIRCLE_EVIDENCE = 2.0

#: Akaike's penalty per fitted parameter, in units of the range variance: an
#: isolated object is a circle unless two lines fit its returns better than
#: a circle by more than this (one more parameter). On isolated objects
#: only, it raised simulated park trunk recall at 1 degree from 0.888 to
#: 0.921 and precision from 0.897 to 0.917, office unchanged, Intel k=1
#: 0.777 -> 0.774 (docs/tuning.md).
PARAMETER_PENALTY = 2.0

#: A feature's point may lie at most this many window radii from the window
#: centre: a trunk's centre lies a radius behind its surface, and a point
#: further out is not determined by the data in the window.
MAX_OFFSET = 1.5


#: Least turn (radians) at each end of the segment nearest to a junction, both
#: the same way, for the segment to be the chord across a vertex that the
#: junction leaves out. A right-angled corner turns by 45 degrees at each end
#: of its chord on average; noise on a wall zigzags.
VERTEX_TURN = np.radians(10.0)


#: How many range-noise deviations, beyond the length of the chord nearest to
#: it, a junction may lie from its window's returns. A vertex that no beam
#: hit lies within a chord's length of the chord that cuts it (for turns up
#: to about 125 degrees), and the noise moves the returns by a few
#: deviations.
SURFACE_NOISE = 3.0


#: Scale (metres) of the Cauchy weights with which a surviving junction is
#: placed again: a segment whose tangent line passes this far from the
#: junction counts half.
JUNCTION_SCALE = 0.1

#: Reweighted solves of :func:`refine_junctions`.
REFINE_PASSES = 3


def localize(candidates: Candidates, sigma_r: float = 0.0):
    """Positions and kinds of `candidates`.

    Parameters
    ----------
    candidates : Candidates
    sigma_r : float, default 0.0
        Range noise of the returns, metres: a junction leaves out the chord
        across its vertex where that moves it by more than this noise would
        (see :func:`vertex_chords`; 0 leaves it out wherever there is one).

    Returns
    -------
    xy : ndarray, shape (K, 2)
        Positions, metres (NaN where not valid).
    corner : ndarray of bool, shape (K,)
        True for a junction (``"corner"``), False for a circle centre.
    valid : ndarray of bool, shape (K,)
        Whether the candidate's position is determined by its window.

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import Config
    >>> from lidarfeat.normals import segment_normals
    >>> from lidarfeat.tensor import window_candidates
    >>> a = np.radians(np.arange(-60.0, 60.5, 1.0))
    >>> ring = np.c_[3.0 - 0.3 * np.cos(a), 0.3 * np.sin(a)]  # front of a trunk
    >>> bounds = np.array([[0, len(ring)]])
    >>> c = window_candidates(ring, segment_normals(ring), bounds, Config(scales=(0.3,)))
    >>> xy, corner, valid = localize(c)
    >>> np.round(xy[valid], 3).tolist(), corner[valid].tolist()
    ([[3.0, 0.0]], [False])
    """
    xy, corner, valid, _ = localize_kernel(candidates.centre, candidates.scale,
                                           candidates.sums, candidates.segments,
                                           candidates.contour_points, float(sigma_r),
                                           MAX_OFFSET)
    return xy, corner, valid


def vertex_chords(candidates: Candidates, corner, sigma_r: float = 0.0) -> np.ndarray:
    """The segment each junction leaves out: the one that cuts its vertex.

    Parameters
    ----------
    candidates : Candidates
    corner : ndarray of bool, shape (K,)
        Which candidates are junctions.
    sigma_r : float, default 0.0
        Range noise of the returns, metres: the chord is left out only where
        that moves the junction by more than this noise would move the
        junction of the other segments.

    Returns
    -------
    ndarray of int, shape (K,)
        Index of the chord (the segment joining points k and k+1) each
        junction leaves out, or -1 where it leaves out none (circles, and
        junctions with no chord across a vertex, see :func:`localize`).

    Examples
    --------
    A right-angled corner at (2, 0) sampled 0.3 m apart on each arm, the
    vertex between two returns: the chord between them is left out, and
    the junction lands on the vertex.

    >>> import numpy as np
    >>> from lidarfeat import Config
    >>> from lidarfeat.normals import segment_normals
    >>> from lidarfeat.tensor import window_candidates
    >>> t = np.arange(0.15, 1.6, 0.3)
    >>> pts = np.r_[np.c_[2.0 - t[::-1], -t[::-1]], np.c_[2.0 - t, t]]
    >>> c = window_candidates(pts, segment_normals(pts), np.array([[0, len(pts)]]),
    ...                       Config(scales=(1.6,), min_isotropy=0.0))
    >>> xy, corner, valid = localize(c)
    >>> i = int(np.argmin(np.linalg.norm(c.centre - (1.85, 0.0), axis=1)))
    >>> int(vertex_chords(c, corner)[i]), (np.round(xy[i], 6) + 0.0).tolist()
    (4, [2.0, 0.0])
    """
    corner = np.asarray(corner, dtype=np.bool_)
    cut = np.full(corner.shape[0], -1, dtype=np.int64)
    scratch = np.empty(N_SUMS)
    for i in np.flatnonzero(corner):
        x, y, _, ok = solve_window(candidates.sums[i], True)
        if ok:
            cut[i] = _vertex_chord(candidates.sums[i], x, y, candidates.segments[i, 0],
                                   candidates.segments[i, 1], candidates.contour_points,
                                   candidates.centre[i, 0], candidates.centre[i, 1],
                                   float(sigma_r), scratch)[0]
    return cut


def refine_junctions(candidates: Candidates, xy, corner, cut, which) -> np.ndarray:
    """The junctions among candidates `which` placed again, with robust weights.

    Each segment of the window but the chord it leaves out (`cut`, from
    :func:`vertex_chords`) is weighted by its length times the Cauchy weight
    ``1 / (1 + (d / JUNCTION_SCALE)**2)`` of the distance ``d`` from the
    junction to its tangent line, and the junction solved again, starting
    from `xy`, ``REFINE_PASSES`` times. The detector does this for the
    junctions that survive suppression (see the module notes).

    Parameters
    ----------
    candidates : Candidates
    xy, corner
        Positions and kinds from :func:`localize`.
    cut : ndarray of int
        Chords from :func:`vertex_chords`.
    which : ndarray of int
        Candidates to place again; circles among them keep their position.

    Returns
    -------
    ndarray, shape (K, 2)
        `xy` with the junctions of `which` placed again.

    Examples
    --------
    A corner at (2, 1) with a box 6 cm deep on one of its walls, a metre
    away: the tangent lines of the box's sides pull the least-squares
    junction of a 1.6 m window 7 cm along the wall; placed again, it lies
    5 mm from the vertex (the box's face, 6 cm in front of the wall, still
    counts three quarters).

    >>> import numpy as np
    >>> from lidarfeat import Config
    >>> from lidarfeat.normals import segment_normals
    >>> from lidarfeat.tensor import window_candidates
    >>> t = np.arange(0.0, 1.6, 0.03)
    >>> wall = np.c_[2.0 - t[::-1], np.full(t.size, 1.0)]
    >>> wall[np.abs(wall[:, 0] - 1.0) < 0.1, 1] -= 0.06
    >>> pts = np.r_[wall, np.c_[np.full(t.size - 1, 2.0), 1.0 - t[1:]]]
    >>> c = window_candidates(pts, segment_normals(pts), np.array([[0, len(pts)]]),
    ...                       Config(scales=(1.6,), min_isotropy=0.0))
    >>> xy, corner, valid = localize(c)
    >>> i = int(np.argmin(np.linalg.norm(c.centre - (2.0, 1.0), axis=1)))
    >>> np.round(xy[i], 2).tolist()
    [1.93, 0.99]
    >>> placed = refine_junctions(c, xy, corner, vertex_chords(c, corner), np.array([i]))
    >>> np.round(placed[i], 3).tolist()
    [1.999, 0.995]
    """
    out = np.array(xy, dtype=np.float64)
    refine_kernel(out, np.asarray(corner, dtype=np.bool_), np.asarray(which, dtype=np.int64),
                  candidates.segments, np.asarray(cut, dtype=np.int64),
                  candidates.contour_points, candidates.centre, candidates.scale, MAX_OFFSET)
    return out


@kernel
def junction_weight(nx, ny, mx, my, x, y):
    """Cauchy weight of a segment (normal n, midpoint m) whose tangent line passes at
    distance d from the junction (x, y), same origin: ``1 / (1 + (d / JUNCTION_SCALE)**2)``.
    :func:`refine_kernel` places junctions with it and the covariance freezes it."""
    d = nx * (x - mx) + ny * (y - my)
    return 1.0 / (1.0 + d * d / (JUNCTION_SCALE * JUNCTION_SCALE))


@kernel
def refine_kernel(xy, corner, which, span, cut, points, centre, scale, max_offset):
    """:func:`refine_junctions` on arrays, in place; a junction that the weights would move
    further than `max_offset` radii from its window's `centre` keeps its place, as
    :func:`localize` would not have placed it there."""
    acc = np.empty(N_SUMS)
    for i in which:
        if not corner[i]:
            continue
        # Relative to the first junction, which conditions the sums.
        ox, oy = xy[i, 0], xy[i, 1]
        px = py = 0.0
        for _ in range(REFINE_PASSES):
            acc[:] = 0.0
            for k in range(span[i, 0], span[i, 1] + 1):
                if k == cut[i]:
                    continue
                _, _, l, nx, ny, mx, my = segment_terms(points[k, 0], points[k, 1],
                                                        points[k + 1, 0], points[k + 1, 1],
                                                        ox, oy)
                if l > 0:
                    add_segment(acc, l * junction_weight(nx, ny, mx, my, px, py), nx, ny, mx,
                                my)
            x, y, _, ok = solve_window(acc, True)
            if not ok:
                break
            px, py = x, y
        x, y = ox + px, oy + py
        if np.hypot(x - centre[i, 0], y - centre[i, 1]) <= max_offset * scale[i]:
            xy[i, 0] = x
            xy[i, 1] = y


@kernel
def solve_window(sums, corner):
    """The junction (`corner`) or circle point of window `sums`, relative to their origin.

    Returns ``(x, y, residual, ok)``; see :data:`lidarfeat.tensor.N_SUMS`
    for the layout of `sums`.
    """
    arc, a, b, d = sums[0], sums[1], sums[2], sums[3]
    if corner:
        ma, mb, md = a, b, d
        ux, uy, c0 = sums[6], sums[7], sums[8]
    else:
        ma, mb, md = arc - a, -b, arc - d
        ux, uy, c0 = sums[4] - sums[6], sums[5] - sums[7], sums[9] - sums[8]
    det = ma * md - mb * mb
    if not det > 1e-12 * max(ma * md, 1e-300):
        return np.nan, np.nan, np.inf, False
    x = (md * ux - mb * uy) / det
    y = (ma * uy - mb * ux) / det
    # At the optimum x^T M x = x^T u, so the residual is c0 - x^T u.
    return x, y, max(c0 - (x * ux + y * uy), 0.0), True


@kernel(inline="always")
def _turns_both_ends(points, k):
    """Whether the contour turns the same way, by at least ``VERTEX_TURN``, at both ends of
    segment k (joining points k and k+1): a chord across a vertex, not noise on a wall."""
    ax, ay = points[k, 0] - points[k - 1, 0], points[k, 1] - points[k - 1, 1]
    bx, by = points[k + 1, 0] - points[k, 0], points[k + 1, 1] - points[k, 1]
    cx, cy = points[k + 2, 0] - points[k + 1, 0], points[k + 2, 1] - points[k + 1, 1]
    first, second = ax * by - ay * bx, bx * cy - by * cx
    if not first * second > 0:
        return False
    # |sin| of each turn at least sin(VERTEX_TURN), in squares; a turn beyond a
    # right angle (a negative dot product) always is.
    least = np.sin(VERTEX_TURN) ** 2
    lb = bx * bx + by * by
    return ((ax * bx + ay * by < 0 or first * first >= least * (ax * ax + ay * ay) * lb)
            and (bx * cx + by * cy < 0 or second * second >= least * lb * (cx * cx + cy * cy)))


@kernel(inline="always")
def _vertex_chord(sums, x, y, first, last, points, ox, oy, sigma, scratch):
    """The window's junction without the chord across its vertex: ``(segment, x, y)``.

    first..last are the window's segments, `sums` their sums relative to (ox, oy) and
    (x, y) the junction of all of them, relative to the same origin.

    The chord is the segment nearest to the junction of all segments among those at whose
    both ends the contour turns (:func:`_turns_both_ends`) and across which the junction
    lies (its foot on the segment between the returns, not at one). Segment -1 and that junction
    where there is none, where the others do not place a point within the chord's
    length, or where leaving it out moves the junction by less than the noise of range
    deviation `sigma` moves it. The window sums without the chord are left in `scratch`.
    """
    best, cut = np.inf, -1
    # A chord has a segment of the window on either side, and the junction
    # lies across it: one nearest to a return is a vertex a beam hit (and
    # the two segments at that return would tie, one or the other chosen by
    # the direction of the scan).
    for k in range(first + 1, last):
        ax, ay = points[k, 0] - ox - x, points[k, 1] - oy - y
        ex, ey = points[k + 1, 0] - points[k, 0], points[k + 1, 1] - points[k, 1]
        chord2 = ex * ex + ey * ey
        if chord2 == 0.0:
            continue
        t = -(ax * ex + ay * ey) / chord2
        d2 = (ax + t * ex) ** 2 + (ay + t * ey) ** 2
        if 0.0 < t < 1.0 and d2 < best and _turns_both_ends(points, k):
            best, cut = d2, k
    if cut < 0:
        return -1, x, y
    for j in range(scratch.shape[0]):  # no slice assignment: see smooth_scan
        scratch[j] = sums[j]
    _, _, l, nx, ny, mx, my = segment_terms(points[cut, 0], points[cut, 1], points[cut + 1, 0],
                                            points[cut + 1, 1], ox, oy)
    add_segment(scratch, -l, nx, ny, mx, my)
    cx, cy, _, cok = solve_window(scratch, True)
    if not cok:
        return -1, x, y
    shift2 = (cx - x) ** 2 + (cy - y) ** 2
    # A vertex lies within a chord's length of the chord that cuts it: a
    # junction that moves further is not a vertex between two returns, but a
    # window whose other segments do not place a point (noise on a wall).
    # And the chord is left out only where its pull is larger than the
    # noise of the arms: a line of n returns over a length L is placed to
    # sigma_r^2 / n = sigma_r^2 s / L (s the spacing), and lambda_min of the
    # window's tensor is about the shorter arm's L. Far corners of few
    # returns, where the arms' junction alone moves from scan to scan, keep
    # the chord (with it, repeatability fell on every shared log, by up to
    # 0.02; the end of a line is known only to 4 sigma_r^2 / n, but the
    # noise estimate of coarse scans is high, and with that bound the room
    # at 4 degrees kept 9 % of its corners beyond 3 cm).
    half_tr = 0.5 * (scratch[1] + scratch[3])
    lam = half_tr - np.sqrt(0.25 * (scratch[1] - scratch[3]) ** 2 + scratch[2] ** 2)
    spacing = scratch[0] / max(last - first, 1)
    if not (shift2 <= l * l and lam > 0 and shift2 > sigma * sigma * spacing / lam):
        return -1, x, y
    return cut, cx, cy


@kernel
def localize_kernel(centre, scale, sums, span, points, sigma, max_offset):
    """:func:`localize` on arrays, with the segment each junction leaves out (-1 for none)."""
    k = scale.shape[0]
    xy = np.full((k, 2), np.nan)
    corner = np.zeros(k, dtype=np.bool_)
    valid = np.zeros(k, dtype=np.bool_)
    cut = np.full(k, -1, dtype=np.int64)
    scratch = np.empty(N_SUMS)
    for i in range(k):
        cx, cy, cres, cok = solve_window(sums[i], True)
        ox, oy, ores, ook = solve_window(sums[i], False)
        # A circle's centre lies behind its returns, seen from the sensor; a
        # centre in front of them is the arc that smoothing makes of a
        # concave corner.
        in_front = ox * centre[i, 0] + oy * centre[i, 1] < 0.0
        is_corner = cok and (not ook or cres <= CIRCLE_EVIDENCE * ores or in_front)
        x, y = ox, oy
        if is_corner:
            cut[i], x, y = _vertex_chord(sums[i], cx, cy, span[i, 0], span[i, 1], points,
                                         centre[i, 0], centre[i, 1], sigma, scratch)
        corner[i] = is_corner
        if (cok or ook) and x * x + y * y < (max_offset * scale[i]) ** 2:
            valid[i] = True
            xy[i, 0] = centre[i, 0] + x
            xy[i, 1] = centre[i, 1] + y
    return xy, corner, valid, cut


def isolated_circles(candidates: Candidates, xy, corner, valid, bounds, free, ranges,
                     angles, sigma_r: float, min_window_points: int = 5):
    """Turn the junctions of isolated objects that are round into circles, in place.

    A candidate is an isolated object when its window holds the whole
    contour and both contour ends are free (see
    :func:`lidarfeat.contours.free_ends`). It is round when a circle fits
    the raw returns at least as well as two lines do, allowing
    ``PARAMETER_PENALTY * sigma_r**2`` for the extra parameter (with fewer
    than five returns two lines of three cannot be fitted, and the circle
    suffices), and when the returns span the fitted diameter to within the
    end segments. A round isolated object becomes a circle if the window's
    circle point is valid (see :func:`localize`). A window of fewer than
    `min_window_points` returns stays valid only as such a circle.

    Parameters
    ----------
    candidates : Candidates
    xy, corner, valid : ndarray
        The output of :func:`localize`; changed in place.
    bounds : ndarray of int, shape (C, 2)
        Contours as ``[start, stop)``.
    free : ndarray of bool, shape (C, 2)
        Which contour ends are free.
    ranges, angles : ndarray, shape (n,)
        Raw ranges (metres) and bearings (radians) of the contours' returns.
    sigma_r : float
        Range noise, metres.
    min_window_points : int, default 5
        ``Config.min_window_points``.

    Examples
    --------
    Six returns, 2 cm noisy, around a trunk of radius 0.25 m centred at
    (6, 0): their normals favour a junction on the front face, the returns
    themselves a circle. Every window holds the whole contour, so the run of
    equal windows gives two candidates, its ends (suppression keeps one).

    >>> import numpy as np
    >>> from lidarfeat import Config
    >>> from lidarfeat.normals import segment_normals
    >>> from lidarfeat.tensor import window_candidates
    >>> a = np.radians(np.arange(-100.0, 101.0, 40.0))
    >>> r = 0.25 + 0.02 * np.random.default_rng(3).standard_normal(a.size)
    >>> pts = np.c_[6.0 - r * np.cos(a), r * np.sin(a)]
    >>> ranges, angles = np.hypot(*pts.T), np.arctan2(pts[:, 1], pts[:, 0])
    >>> bounds, free = np.array([[0, len(pts)]]), np.array([[True, True]])
    >>> c = window_candidates(pts, segment_normals(pts), bounds, Config(scales=(0.4,)), free)
    >>> xy, corner, valid = localize(c)
    >>> corner.tolist(), np.round(xy, 1).tolist()
    ([True, True], [[5.6, 0.0], [5.6, 0.0]])
    >>> isolated_circles(c, xy, corner, valid, bounds, free, ranges, angles, 0.02)
    >>> corner.tolist(), np.round(xy, 1).tolist()
    ([False, False], [[6.0, -0.0], [6.0, -0.0]])
    """
    isolated_kernel(xy, corner, valid, candidates.centre, candidates.scale, candidates.sums,
                    candidates.segments, candidates.contour,
                    np.asarray(bounds, dtype=np.int64).reshape(-1, 2),
                    np.asarray(free, dtype=np.bool_), np.asarray(ranges, dtype=np.float64),
                    np.asarray(angles, dtype=np.float64), float(sigma_r), MAX_OFFSET,
                    candidates.points, int(min_window_points))


@kernel
def _add_row(m, v, a, b, c, target):
    """Add the row ``(a, b, c) . p = target`` to the normal equations ``m p = v``."""
    m[0, 0] += a * a
    m[0, 1] += a * b
    m[0, 2] += a * c
    m[1, 1] += b * b
    m[1, 2] += b * c
    m[2, 2] += c * c
    v[0] += a * target
    v[1] += b * target
    v[2] += c * target


# Inlined into the caller by numba: a compiled function of its own compiles the
# machine code of all it calls once more for itself.
@kernel(inline="always")
def _solve3(m, v):
    """Solution of the symmetric normal equations (upper triangle of `m`), and whether posed."""
    # LDL^T, written out for 3 x 3: numba's np.linalg takes seconds to compile.
    d0 = m[0, 0]
    if not d0 > 0.0:
        return v, False
    l10, l20 = m[0, 1] / d0, m[0, 2] / d0
    d1 = m[1, 1] - l10 * m[0, 1]
    if not d1 > 0.0:
        return v, False
    l21 = (m[1, 2] - l20 * m[0, 1]) / d1
    d2 = m[2, 2] - l20 * m[0, 2] - l21 * l21 * d1
    if abs(d0 * d1 * d2) < 1e-18 * max(m[0, 0] * m[1, 1] * m[2, 2], 1e-300):
        return v, False
    z1 = v[1] - l10 * v[0]
    z2 = v[2] - l20 * v[0] - l21 * z1
    out = np.empty(3)
    out[2] = z2 / d2
    out[1] = z1 / d1 - l21 * out[2]
    out[0] = v[0] / d0 - l10 * out[1] - l20 * out[2]
    return out, True


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _circle_rss(x, y):
    """Geometric circle fit to points (x, y): ``(residual sum of squares, radius, ok)``."""
    n = x.shape[0]
    m = np.zeros((3, 3))
    v = np.zeros(3)
    # Algebraic (Kasa) fit for a start: x^2 + y^2 = 2 a x + 2 b y + c.
    for i in range(n):
        _add_row(m, v, 2.0 * x[i], 2.0 * y[i], 1.0, x[i] * x[i] + y[i] * y[i])
    p, ok = _solve3(m, v)
    if not ok:
        return np.inf, 0.0, False
    a, b = p[0], p[1]
    radius = np.sqrt(max(p[2] + a * a + b * b, 1e-24))
    # Gauss-Newton on the distances to the circle.
    for _ in range(5):
        m[:] = 0.0
        v[:] = 0.0
        for i in range(n):
            d = max(np.hypot(x[i] - a, y[i] - b), 1e-12)
            _add_row(m, v, (a - x[i]) / d, (b - y[i]) / d, -1.0, radius - d)
        step, ok = _solve3(m, v)
        if not ok:
            return np.inf, 0.0, False
        a += step[0]
        b += step[1]
        radius += step[2]
    rss = 0.0
    for i in range(n):
        rss += (np.hypot(x[i] - a, y[i] - b) - radius) ** 2
    return rss, abs(radius), True


@kernel(inline="always")
def _line_rss(pre, a, b):
    """Residual sum of squares of the total-least-squares line of points a..b-1, from
    the prefix sums `pre` of x, y, x^2, xy, y^2."""
    m = b - a
    sx, sy = pre[b, 0] - pre[a, 0], pre[b, 1] - pre[a, 1]
    return line_residual(pre[b, 2] - pre[a, 2] - sx * sx / m,
                         pre[b, 3] - pre[a, 3] - sx * sy / m,
                         pre[b, 4] - pre[a, 4] - sy * sy / m)


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def _two_lines_rss(x, y):
    """Smallest residual of two lines fitted to points (x, y), split at (and sharing) one point.

    ``inf`` for fewer than five points.
    """
    n = x.shape[0]
    pre = np.zeros((n + 1, 5))
    for i in range(n):
        pre[i + 1, 0] = pre[i, 0] + x[i]
        pre[i + 1, 1] = pre[i, 1] + y[i]
        pre[i + 1, 2] = pre[i, 2] + x[i] * x[i]
        pre[i + 1, 3] = pre[i, 3] + x[i] * y[i]
        pre[i + 1, 4] = pre[i, 4] + y[i] * y[i]
    best = np.inf
    # Arms of three returns or more: through two, any line fits exactly.
    for k in range(2, n - 2):  # arms: points 0..k and k..n-1
        best = min(best, _line_rss(pre, 0, k + 1) + _line_rss(pre, k, n))
    return best


# Inlined, as _solve3: it calls both fits.
@kernel(inline="always")
def _round(ranges, angles, start, stop, penalty):
    """Whether the raw returns start..stop-1 are a circle spanning its diameter."""
    # Relative to the first return, for the conditioning of the sums; loops
    # rather than array expressions, which compile a kernel each.
    n = stop - start
    x, y = np.empty(n), np.empty(n)
    for i in range(n):
        x[i] = ranges[start + i] * np.cos(angles[start + i])
        y[i] = ranges[start + i] * np.sin(angles[start + i])
    x0, y0 = x[0], y[0]
    for i in range(n):
        x[i] -= x0
        y[i] -= y0
    circle, radius, ok = _circle_rss(x, y)
    if not ok or circle - _two_lines_rss(x, y) > penalty:
        return False
    ends = (np.hypot(x[1] - x[0], y[1] - y[0])
            + np.hypot(x[n - 1] - x[n - 2], y[n - 1] - y[n - 2]))
    return abs(np.hypot(x[n - 1] - x[0], y[n - 1] - y[0]) - 2.0 * radius) <= ends


@kernel
def isolated_kernel(xy, corner, valid, centre, scale, sums, span, contour, bounds, free,
                    ranges, angles, sigma, max_offset, count, min_points):
    penalty = PARAMETER_PENALTY * sigma * sigma
    # Per contour: -1 not yet tested, 0 not round, 1 round (its windows share the test).
    state = np.full(bounds.shape[0], -1, dtype=np.int64)
    for i in range(scale.shape[0]):
        ci = contour[i]
        start, stop = bounds[ci, 0], bounds[ci, 1]
        few = count[i] < min_points
        if few:
            valid[i] = False  # unless it turns out a round isolated object
        if not ((corner[i] or few) and free[ci, 0] and free[ci, 1]
                and span[i, 0] == start and span[i, 1] == stop - 2):
            continue
        if state[ci] < 0:
            state[ci] = 1 if _round(ranges, angles, start, stop, penalty) else 0
        if state[ci] == 0:
            continue
        ox, oy, _, ook = solve_window(sums[i], False)
        if ook and ox * ox + oy * oy < (max_offset * scale[i]) ** 2:
            corner[i] = False
            valid[i] = True
            xy[i, 0] = centre[i, 0] + ox
            xy[i, 1] = centre[i, 1] + oy


def on_surface(candidates: Candidates, xy, corner, valid, ranges, angles, sigma_r: float):
    """Drop the junctions that lie off their window's surface, in place.

    A junction (``corner``) stays valid when some chord between consecutive
    returns of its window (raw returns, not smoothed) lies within
    ``SURFACE_NOISE * sigma_r`` plus that chord's length of it.

    Parameters
    ----------
    candidates : Candidates
    xy, corner, valid : ndarray
        The output of :func:`localize`; `valid` is changed in place.
    ranges, angles : ndarray, shape (n,)
        Raw ranges (metres) and bearings (radians) of the contours' returns.
    sigma_r : float
        Range noise, metres.

    Examples
    --------
    A wall with a recess 0.3 m deep and 0.8 m wide, seen from 2 m: a
    window of radius 0.8 m over the recess holds both of its sides, and the
    junction of its tangent lines lies inside the recess, off every wall.

    >>> import numpy as np
    >>> from lidarfeat import Config
    >>> from lidarfeat.normals import segment_normals
    >>> from lidarfeat.tensor import window_candidates
    >>> def line(a, b, n):
    ...     return np.linspace(a, b, n, endpoint=False)
    >>> pts = np.r_[line((2.0, -1.2), (2.0, -0.4), 40), line((2.0, -0.4), (2.3, -0.4), 15),
    ...             line((2.3, -0.4), (2.3, 0.4), 40), line((2.3, 0.4), (2.0, 0.4), 15),
    ...             line((2.0, 0.4), (2.0, 1.2), 40)]
    >>> ranges, angles = np.hypot(*pts.T), np.arctan2(pts[:, 1], pts[:, 0])
    >>> c = window_candidates(pts, segment_normals(pts), np.array([[0, len(pts)]]),
    ...                       Config(scales=(0.8,)))
    >>> xy, corner, valid = localize(c)
    >>> before = valid & corner
    >>> on_surface(c, xy, corner, valid, ranges, angles, 0.01)
    >>> int(before.sum()) > int((valid & corner).sum())
    True
    """
    a = np.asarray(angles, dtype=np.float64)
    surface_kernel(xy, corner, valid, candidates.segments, np.asarray(ranges, dtype=np.float64),
                   np.cos(a), np.sin(a), float(sigma_r))


@kernel
def surface_kernel(xy, corner, valid, span, ranges, ux, uy, sigma):
    """:func:`on_surface` on arrays: `span` holds each window's first and last segment,
    `ux` and `uy` the cosines and sines of the bearings."""
    slack = SURFACE_NOISE * sigma
    for i in range(xy.shape[0]):
        if not (valid[i] and corner[i]):
            continue
        px, py = xy[i, 0], xy[i, 1]
        near = False
        for k in range(span[i, 0], span[i, 1] + 1):
            ax, ay = ranges[k] * ux[k] - px, ranges[k] * uy[k] - py
            ex, ey = ranges[k + 1] * ux[k + 1] - px - ax, ranges[k + 1] * uy[k + 1] - py - ay
            chord2 = ex * ex + ey * ey
            t = 0.0 if chord2 == 0 else min(max(-(ax * ex + ay * ey) / chord2, 0.0), 1.0)
            # Squared rather than np.hypot, several times slower here.
            dx, dy = ax + t * ex, ay + t * ey
            if dx * dx + dy * dy <= (slack + 0.5 * np.sqrt(chord2)) ** 2:
                near = True
                break
        valid[i] = near
