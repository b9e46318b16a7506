"""Repeatability over revisits: a place seen again on a later pass, from nearby.

Short-gap repeatability (scans ``k`` = 1, 5, 10 apart) rewards features
that survive small motion, including those that depend on the viewpoint
(the end of a wall where it leaves the field of view, a corner one pose
sees and the next hides). A SLAM system closes loops on features that
repeat when the robot comes back to a place along another path, so this
measure pairs scans from different passes: at least ``min_gap`` scans
apart in the log, with reference poses within ``radius`` metres of each
other (headings free: a place met again in the other direction counts).

Everything else is the short-gap protocol of
:mod:`lidarfeat.evaluate.repeatability`: the features of one scan are
mapped into the other with the two poses, counted if predicted visible
there (field of view, maximum range, occlusion test), repeated if the other
scan has a feature within epsilon; counts are pooled over pairs, and chance
and lift are defined the same way.

Pairs go both ways: scan ``i`` is paired with each of its (at most
``max_partners``) nearest partners ``j``, and its features are mapped into
``j``; ``j`` in turn has its own partners. A pair whose two scans are each
among the other's nearest is therefore counted in both directions, so that
neither the earlier nor the later pass is favoured (they are not
symmetric: each pass has its own features and its own occlusions).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .repeatability import (OCCLUSION_TOLERANCE, Repeatability, _check_poses, chance,
                            repeatability)

__all__ = ["revisit_pairs", "revisit", "revisit_chance", "REVISIT_RADII", "MIN_GAP",
           "MAX_PARTNERS"]

#: Pose radii (metres) of the revisit pairs the evaluation reports.
REVISIT_RADII = (1.5, 3.0)
#: Scans that close in the log are the same pass, not a revisit.
MIN_GAP = 100
#: Partners per scan: where a robot stood still or went back and forth, a
#: scan has hundreds within the radius; keeping the nearest holds the pairs
#: (memory and time) linear in the length of the log and stops such places
#: from outweighing the others. On Intel a scan has up to 94 partners
#: within 3 m (median 25); 50 moves its 3 m figures by under 0.01 from all
#: pairs, 20 by up to 0.025.
MAX_PARTNERS = 50
#: Scans queried at once: bounds the memory of the ball queries.
_CHUNK = 256


def revisit_pairs(poses, radius: float, *, min_gap: int = MIN_GAP,
                  max_partners: int | None = MAX_PARTNERS) -> np.ndarray:
    """Pairs of scans from different passes whose poses lie within `radius`.

    For each scan ``i``, its partners are the scans ``j`` with
    ``|i - j| >= min_gap`` whose positions lie within `radius` of its own
    (headings are not compared); it keeps the `max_partners` nearest, the
    earlier scan first among equally near ones, so the result is
    deterministic. A KD-tree over the positions, queried a chunk of scans at
    a time, keeps the memory proportional to the pairs kept.

    Parameters
    ----------
    poses : array_like, shape (n, 3)
        Reference pose ``(x, y, theta)`` of each scan, metres and radians.
    radius : float
        Largest distance between the two positions, metres (``<=``).
    min_gap : int, default 100
        Fewest scans between the two scans of a pair.
    max_partners : int or None, default 50
        Most partners per scan; ``None`` keeps them all.

    Returns
    -------
    ndarray of int, shape (P, 2)
        Rows ``(i, j)``: the features of scan ``i`` are to be mapped into
        scan ``j``. Sorted by ``i``, then by distance. Both ``(i, j)`` and
        ``(j, i)`` appear when each is among the other's nearest.

    Raises
    ------
    ValueError
        If a pose is not finite, `radius` is not a positive distance, or
        `min_gap` or `max_partners` is below 1.

    Examples
    --------
    A square loop of 4 m sides driven twice, a pose every 0.2 m (80 per
    lap): every scan of the first lap meets its own place on the second.

    >>> import numpy as np
    >>> s = np.arange(160) * 0.2 % 16.0
    >>> side, t = np.divmod(s, 4.0)
    >>> corners = np.array([[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]])
    >>> xy = corners[side.astype(int)] + (corners[side.astype(int) + 1]
    ...                                   - corners[side.astype(int)]) * (t / 4.0)[:, None]
    >>> poses = np.column_stack((xy, np.zeros(160)))
    >>> pairs = revisit_pairs(poses, 0.1, min_gap=50)
    >>> len(pairs), pairs[:2].tolist()
    (160, [[0, 80], [1, 81]])
    """
    poses = _check_poses(poses, len(poses))
    radius = float(radius)
    if not (radius > 0 and np.isfinite(radius)):
        raise ValueError(f"radius must be a positive distance in metres, got {radius}")
    if min_gap < 1:
        raise ValueError(f"min_gap must be >= 1, got {min_gap}")
    if max_partners is not None and max_partners < 1:
        raise ValueError(f"max_partners must be >= 1 or None, got {max_partners}")
    xy = poses[:, :2]
    n = len(xy)
    if n == 0:
        return np.empty((0, 2), dtype=np.int64)
    tree = cKDTree(xy)
    out = []
    for start in range(0, n, _CHUNK):
        near = tree.query_ball_point(xy[start:start + _CHUNK], radius)
        for i, js in enumerate(near, start):
            js = np.asarray(js, dtype=np.int64)
            js = js[np.abs(js - i) >= min_gap]
            if not len(js):
                continue
            d2 = np.sum((xy[js] - xy[i]) ** 2, axis=1)
            order = np.lexsort((js, d2))[:max_partners]
            out.append(np.column_stack((np.full(len(order), i), js[order])))
    return np.concatenate(out) if out else np.empty((0, 2), dtype=np.int64)


def _pair_sets(poses, radii, min_gap, max_partners) -> dict:
    radii = tuple(float(r) for r in radii)
    if not radii:
        raise ValueError("radii: need at least one radius in metres")
    return {r: revisit_pairs(poses, r, min_gap=min_gap, max_partners=max_partners)
            for r in radii}


def revisit(features, poses, scans, radii=REVISIT_RADII, epsilons=(0.1, 0.2, 0.3, 0.5), *,
            min_gap: int = MIN_GAP, max_partners: int | None = MAX_PARTNERS,
            occlusion: bool = True, tolerance: float = OCCLUSION_TOLERANCE) -> Repeatability:
    """Repeatability of features over revisit pairs (:func:`revisit_pairs`), per radius.

    Parameters
    ----------
    features : sequence of Features or array_like (N_i, 2)
        Features of each scan in its sensor frame, metres.
    poses : array_like, shape (n, 3)
        Reference pose ``(x, y, theta)`` of each scan.
    scans : sequence of Scan
        For the field of view, maximum range and occlusion test.
    radii : sequence of float, default (1.5, 3.0)
        Pose radii in metres, one set of pairs each.
    epsilons : sequence of float, default (0.1, 0.2, 0.3, 0.5)
        Match radii in metres.
    min_gap, max_partners
        As for :func:`revisit_pairs`.
    occlusion, tolerance
        As for :func:`~lidarfeat.evaluate.repeatability.repeatability`.

    Returns
    -------
    Repeatability
        Its ``gaps`` are the radii: ``.rate[r, e]`` is the repeatability over
        the pairs within ``radii[r]`` at ``epsilons[e]``; ``.pairs`` counts
        them (NaN rates where a log never comes back within a radius).

    Examples
    --------
    A sensor in a round room driven away and back: the features of the
    first visit are all found on the return (1.0), and none when the
    features of the return are shifted 0.5 m (0.0).

    >>> import numpy as np
    >>> from lidarfeat import Scan
    >>> angles = np.radians(np.arange(-90, 91))
    >>> room = Scan.from_ranges(np.full(181, 20.0), angles, range_max=30.0)
    >>> poses = np.zeros((200, 3))
    >>> poses[50:150, 0] = 50.0                   # away, then back at scan 150
    >>> feats = [np.array([[5.0, 1.0], [8.0, -2.0]])] * 200
    >>> r = revisit(feats, poses, [room] * 200, radii=(1.5,), epsilons=(0.3,))
    >>> r.rate.tolist(), int(r.pairs[0]) > 0
    ([[1.0]], True)
    >>> moved = feats[:150] + [f + [0.5, 0.0] for f in feats[150:]]
    >>> revisit(moved, poses, [room] * 200, radii=(1.5,), epsilons=(0.3,)).rate.tolist()
    [[0.0]]
    """
    sets = _pair_sets(poses, radii, min_gap, max_partners)
    return repeatability(features, poses, scans, epsilons=epsilons, occlusion=occlusion,
                         tolerance=tolerance, pairs=sets)


def revisit_chance(counts, poses, scans, radii=REVISIT_RADII, epsilons=(0.1, 0.2, 0.3, 0.5),
                   *, min_gap: int = MIN_GAP, max_partners: int | None = MAX_PARTNERS,
                   occlusion: bool = True, tolerance: float = OCCLUSION_TOLERANCE,
                   draws: int = 5, seed: int = 0) -> Repeatability:
    """:func:`~lidarfeat.evaluate.repeatability.chance` over the revisit pairs of :func:`revisit`.

    Parameters
    ----------
    counts : sequence of int
        Random scan points to draw in each scan (a detector's feature counts).
    poses, scans, radii, epsilons, min_gap, max_partners, occlusion, tolerance
        As for :func:`revisit`.
    draws, seed
        As for :func:`~lidarfeat.evaluate.repeatability.chance`.

    Returns
    -------
    Repeatability

    Examples
    --------
    >>> import numpy as np
    >>> from lidarfeat import Scan
    >>> room = Scan.from_ranges(np.full(181, 20.0), np.radians(np.arange(-90, 91)),
    ...                         range_max=30.0)
    >>> r = revisit_chance([500] * 120, np.zeros((120, 3)), [room] * 120, radii=(1.5,),
    ...                    epsilons=(0.3,), draws=1)
    >>> r.rate.tolist()                           # every return drawn, the same room
    [[1.0]]
    """
    sets = _pair_sets(poses, radii, min_gap, max_partners)
    return chance(counts, poses, scans, epsilons=epsilons, occlusion=occlusion,
                  tolerance=tolerance, draws=draws, seed=seed, pairs=sets)
