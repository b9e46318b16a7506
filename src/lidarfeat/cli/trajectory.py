"""``lidarfeat evaluate LOG --trajectory FILE``: a TUM trajectory scored against the reference."""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["score", "match_stamps", "STAMP_TOLERANCE"]

#: Largest difference (seconds) between a pose's stamp and its scan's.
STAMP_TOLERANCE = 0.02


def match_stamps(stamps, reference_stamps, tolerance: float = STAMP_TOLERANCE) -> np.ndarray:
    """Index of the reference stamp nearest each stamp, -1 where none is within `tolerance`.

    Examples
    --------
    >>> match_stamps([0.0, 1.01, 5.0], [0.0, 1.0, 2.0]).tolist()
    [0, 1, -1]
    """
    ref = np.asarray(reference_stamps, dtype=np.float64)
    t = np.asarray(stamps, dtype=np.float64)
    order = np.argsort(ref)
    pos = np.clip(np.searchsorted(ref[order], t), 1, len(ref) - 1) if len(ref) > 1 else \
        np.zeros(len(t), dtype=np.int64)
    cand = np.stack((order[np.maximum(pos - 1, 0)], order[pos]))
    best = cand[np.argmin(np.abs(ref[cand] - t), axis=0), np.arange(len(t))]
    return np.where(np.abs(ref[best] - t) <= tolerance, best, -1)


def score(path, scans) -> int:
    """Print ATE (aligned, unaligned) and RPE (1 m, 10 m) of the trajectory at `path`."""
    from ..evaluate.trajectory import ate, rpe
    from ..tum import read_tum

    stamps, poses = read_tum(path)
    if not all(s.pose is not None for s in scans):
        raise ValueError("the log has no reference poses to score a trajectory against")
    if any(s.stamp is None for s in scans):
        raise ValueError("the log's scans have no time stamps to match the trajectory by")
    idx = match_stamps(stamps, [s.stamp for s in scans])
    if np.sum(idx >= 0) < 2:
        raise ValueError(f"{path}: fewer than 2 poses match a scan's stamp within "
                         f"{STAMP_TOLERANCE} s")
    ok = idx >= 0
    est = poses[ok]
    ref = np.array([scans[i].pose for i in idx[ok]])
    t1, r1 = rpe(est, ref, 1.0)
    t10, r10 = rpe(est, ref, 10.0)
    print(f"{path}: {int(ok.sum())} of {len(stamps)} poses matched; ATE {ate(est, ref):.3f} m "
          f"aligned, {ate(est, ref, aligned=False):.3f} m unaligned; RPE 1 m {t1:.3f} m / "
          f"{r1:.2f} deg, 10 m {t10:.3f} m / {r10:.2f} deg")
    if not ok.all():
        print(f"{path}: {int((~ok).sum())} poses had no scan within {STAMP_TOLERANCE} s",
              file=sys.stderr)
    return 0
