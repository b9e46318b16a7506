"""How right the associations of a SLAM run were, judged by the log's reference poses.

Every observation is placed in the world by the reference pose of its
keyframe. A landmark's reference position is the median of its
observations so placed; an observation farther than `radius` from it is a
*false association* (two places taken for one), and a landmark whose
reference position lies within `duplicate` of another's is a *duplicate*
(one place mapped twice).
"""

from __future__ import annotations

import numpy as np

__all__ = ["association_quality"]


def association_quality(result, radius: float = 0.5, duplicate: float = 0.3) -> dict:
    """False-association and duplicate rates of a :class:`~lidarfeat.slam.SlamResult`.

    Returns
    -------
    dict
        ``false_rate`` (share of observations), ``duplicate_rate`` (share of
        landmarks), ``observations``, ``landmarks``; NaN rates without
        reference poses or landmarks.

    Examples
    --------
    >>> from lidarfeat import slam
    >>> scans, _ = slam.simulated_drive("park", n_scans=30)
    >>> q = association_quality(slam.run(scans))
    >>> q["false_rate"] < 0.05, q["landmarks"] > 20
    (True, True)
    """
    n_obs, n_lm = len(result.observations), len(result.landmarks)
    out = {"observations": n_obs, "landmarks": n_lm, "false_rate": float("nan"),
           "duplicate_rate": float("nan")}
    if result.reference is None or not n_obs:
        return out
    ref = dict(zip(result.keyframes.tolist(), result.reference))
    poses = np.array([ref[int(s)] for s in result.observations[:, 0]])
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    xy = result.observation_xy
    world = np.column_stack((poses[:, 0] + c * xy[:, 0] - s * xy[:, 1],
                             poses[:, 1] + s * xy[:, 0] + c * xy[:, 1]))
    lid = result.observations[:, 2]
    centre = np.zeros((n_lm, 2))
    false = 0
    for j in range(n_lm):
        mine = world[lid == j]
        centre[j] = np.median(mine, axis=0)
        false += int(np.sum(np.linalg.norm(mine - centre[j], axis=1) > radius))
    d = np.linalg.norm(centre[:, None] - centre[None], axis=2)
    np.fill_diagonal(d, np.inf)
    out["false_rate"] = false / n_obs
    out["duplicate_rate"] = float(np.mean(d.min(axis=1) < duplicate)) if n_lm > 1 else 0.0
    return out
