"""Stability of features under a sensor that stands still: how often each one is found again.

With no motion there is no pose to go wrong: every difference between
scans is the sensor's noise (and whatever moves in front of it). Features
of all scans are grouped into sites, the strongest first: a feature within
`radius` of a site's first feature belongs to it (one per scan), else it
starts a site of its own. A site's stability is the share of scans in
which it was found; its spread is the RMS distance of its features from
their mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..features import Features

__all__ = ["Sites", "stability"]


@dataclass(frozen=True)
class Sites:
    """Where features were found over a static sensor's scans, the most stable first.

    Attributes
    ----------
    xy : ndarray, shape (M, 2)
        Mean position of each site's features, metres.
    kind : ndarray of str, shape (M,)
        The kind most of its features have.
    stability : ndarray, shape (M,)
        Share of the scans in which it was found.
    spread : ndarray, shape (M,)
        RMS distance of its features from `xy`, metres.
    strength : ndarray, shape (M,)
        Mean strength of its features.
    scans : int
        Number of scans.
    """

    xy: np.ndarray
    kind: np.ndarray
    stability: np.ndarray
    spread: np.ndarray
    strength: np.ndarray
    scans: int

    def __len__(self) -> int:
        return len(self.stability)

    def share_of_features_on_sites(self, at_least: float) -> float:
        """Share of all features that lie on sites found in at least `at_least` of the scans."""
        found = self.stability * self.scans
        total = found.sum()
        return float(found[self.stability >= at_least].sum() / total) if total else float("nan")


def stability(features: list[Features], radius: float = 0.05) -> Sites:
    """Group the features of a static sensor's scans into sites and measure how often each recurs.

    Parameters
    ----------
    features : list of Features
        The features of each scan, all in the sensor's frame.
    radius : float, default 0.05
        Metres: a feature within this distance of a site's founding feature
        is the same feature found again.

    Returns
    -------
    Sites

    Examples
    --------
    >>> a = Features.from_xy([[1.0, 0.0], [0.0, 2.0]], kind="corner")
    >>> b = Features.from_xy([[1.01, 0.0]], kind="corner")
    >>> sites = stability([a, b, b])
    >>> sites.stability.tolist(), np.round(sites.xy, 3).tolist()
    ([1.0, 0.3333333333333333], [[1.007, 0.0], [0.0, 2.0]])
    """
    if not radius > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    n_scans = len(features)
    xy = np.concatenate([f.xy for f in features]) if features else np.empty((0, 2))
    if not len(xy):
        empty = np.empty(0)
        return Sites(np.empty((0, 2)), np.empty(0, dtype="<U6"), empty, empty, empty, n_scans)
    scan = np.repeat(np.arange(n_scans), [len(f) for f in features])
    strength = np.concatenate([f.strength for f in features])
    kind = np.concatenate([f.kind for f in features])
    tree = cKDTree(xy)
    site = np.full(len(xy), -1)
    founders = []
    for i in np.argsort(-strength, kind="stable"):
        if site[i] >= 0:
            continue
        s = len(founders)
        founders.append(i)
        site[i] = s
        taken = {scan[i]}
        near = tree.query_ball_point(xy[i], radius)
        # The nearest feature of each other scan joins, if still free.
        for j in sorted(near, key=lambda j: np.hypot(*(xy[j] - xy[i]))):
            if site[j] < 0 and scan[j] not in taken:
                site[j] = s
                taken.add(scan[j])
    m = len(founders)
    count = np.bincount(site, minlength=m)
    mean = np.column_stack([np.bincount(site, xy[:, k], m) for k in (0, 1)]) / count[:, None]
    spread = np.sqrt(np.bincount(site, np.sum((xy - mean[site]) ** 2, axis=1), m) / count)
    corners = np.bincount(site, kind == "corner", m)
    order = np.lexsort((-np.bincount(site, strength, m), -count))
    return Sites(mean[order], np.where(corners[order] * 2 >= count[order], "corner", "circle"),
                 count[order] / n_scans, spread[order],
                 np.bincount(site, strength, m)[order] / count[order], n_scans)
