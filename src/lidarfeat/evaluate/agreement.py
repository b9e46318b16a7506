"""Agreement between two detectors on the same scans: how many of one's features the other finds.

On Victoria Park there is no truth, but there is the classical trunk
detector: the share of its trunks that another detector also reports (within
a radius, in the same scan) says how much of the established landmark set
the other detector recovers.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .repeatability import _positions

__all__ = ["agreement"]


def agreement(features, reference, radius: float = 0.5) -> dict:
    """Share of the `reference` features that have a feature of `features` within `radius`.

    Parameters
    ----------
    features, reference : sequence of Features or (N, 2) arrays
        Two detectors' features of the same scans, one entry per scan, in
        the same (sensor) frame.
    radius : float, default 0.5
        Metres.

    Returns
    -------
    dict
        ``reference`` (count), ``found`` (count) and ``fraction`` (``None``
        when there is no reference feature).

    Examples
    --------
    >>> agreement([[[0.0, 0.0], [5.0, 5.0]]], [[[0.2, 0.0], [2.0, 0.0]]])
    {'reference': 2, 'found': 1, 'fraction': 0.5}
    """
    if len(features) != len(reference):
        raise ValueError(f"got {len(features)} and {len(reference)} scans of features")
    total = found = 0
    for i, (f, r) in enumerate(zip(features, reference)):
        f, r = _positions(f, i), _positions(r, i)
        total += len(r)
        if len(f) and len(r):
            d, _ = cKDTree(f).query(r, distance_upper_bound=radius)
            found += int(np.sum(d <= radius))
    return {"reference": total, "found": found, "fraction": found / total if total else None}
