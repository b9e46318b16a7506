"""The map figure of a SLAM run: trajectories, landmarks with 3-sigma ellipses, the scans
(and, where there are any, reference positions such as GPS fixes)."""

from __future__ import annotations

import numpy as np

from ..evaluate.report import map_axes
from ..features import ellipse_ring

__all__ = ["plot_map"]

_CLOUD, _EST, _REF, _ODO, _FIX = "#b8c2cf", "#1f4e9c", "#2ca02c", "#d98c1a", "#7b2d8e"
_KINDS = {"corner": "#d62728", "circle": "#2ca02c"}


def plot_map(result, scans, path, *, title: str = "", max_points: int = 200_000,
             fixes=None, fixes_label: str = "GPS fixes (aligned)") -> None:
    """Draw `result` over the scans placed at the estimated poses, and save it to `path`.

    Parameters
    ----------
    result : SlamResult
    scans : sequence of Scan
        The log the result came from (indexed by ``result.keyframes``).
    path : str or path-like
        Figure file; PNG, SVG or PDF by its extension, written atomically.
    title : str, optional
    max_points : int, default 200000
        Scan points drawn at most (evenly thinned).
    fixes : array_like, shape (N, 2), optional
        Reference positions in the map's frame (GPS fixes already aligned
        onto the estimate), drawn as points.
    fixes_label : str, default "GPS fixes (aligned)"
        Their legend entry.

    Examples
    --------
    >>> import os, tempfile
    >>> from lidarfeat import slam
    >>> scans, _ = slam.simulated_drive("park", n_scans=20)
    >>> r = slam.run(scans)
    >>> p = os.path.join(tempfile.mkdtemp(), "map.png")
    >>> plot_map(r, scans, p)
    >>> os.path.getsize(p) > 10000
    True
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from ..evaluate.report import save_figure
    from ..evaluate.trajectory import align, apply_transform

    clouds = []
    for k, pose in zip(result.keyframes, result.poses):
        xy = scans[int(k)].xy
        c, s = np.cos(pose[2]), np.sin(pose[2])
        clouds.append(xy @ np.array([[c, s], [-s, c]]) + pose[:2])
    cloud = np.concatenate(clouds) if clouds else np.empty((0, 2))
    if len(cloud) > max_points:
        cloud = cloud[:: int(np.ceil(len(cloud) / max_points))]

    est = result.poses
    ref = None
    if result.reference is not None:
        # The reference laid onto the estimate, so that the two can be compared by eye.
        ref = apply_transform(align(result.reference, est), result.reference)
    # Frame the trajectories (odometry and reference included) and what was seen, not the
    # odd far return; the margin grows with the map, so that no line runs along the frame.
    fixes = None if fixes is None else np.asarray(fixes, dtype=np.float64).reshape(-1, 2)
    paths = np.concatenate([est[:, :2], result.odometry[:, :2].reshape(-1, 2)]
                           + ([] if ref is None else [ref[:, :2]])
                           + ([] if fixes is None else [fixes]))
    margin = max(1.0, 0.02 * float(np.max(np.ptp(paths, axis=0))))
    lo, hi = paths.min(axis=0) - margin, paths.max(axis=0) + margin
    if len(cloud):
        lo = np.minimum(lo, np.percentile(cloud, 0.5, axis=0) - 1.0)
        hi = np.maximum(hi, np.percentile(cloud, 99.5, axis=0) + 1.0)
    # Every landmark's ellipse whole, none cut at the frame.
    rings = [ellipse_ring(xy, c) for xy, c in zip(result.landmarks, result.landmark_cov)]
    if rings:
        every = np.concatenate(rings)
        lo, hi = np.minimum(lo, every.min(axis=0) - 0.5), np.maximum(hi, every.max(axis=0) + 0.5)
    width, height = np.maximum(hi - lo, 1.0)
    fig = Figure(figsize=(9.0, min(14.0, 9.0 * height / width) + 1.2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.scatter(cloud[:, 0], cloud[:, 1], s=0.6, c=_CLOUD, linewidths=0, rasterized=True,
               zorder=1)
    handles = [Line2D([], [], marker="o", ls="none", color=_CLOUD, ms=4,
                      label="scans at the estimated poses")]
    if len(result.odometry):
        ax.plot(result.odometry[:, 0], result.odometry[:, 1], color=_ODO, lw=0.8, ls="--",
                zorder=2)
        handles.append(Line2D([], [], color=_ODO, lw=1.0, ls="--", label="odometry alone"))
    if ref is not None:
        ax.plot(ref[:, 0], ref[:, 1], color=_REF, lw=1.0, zorder=3)
        handles.append(Line2D([], [], color=_REF, lw=1.2, label="reference (aligned)"))
    if fixes is not None and len(fixes):
        ax.scatter(fixes[:, 0], fixes[:, 1], s=9, marker="x", c=_FIX, linewidths=0.7, zorder=3)
        handles.append(Line2D([], [], marker="x", ls="none", color=_FIX, ms=5,
                              label=fixes_label))
    ax.plot(est[:, 0], est[:, 1], color=_EST, lw=1.0, zorder=4)
    handles.append(Line2D([], [], color=_EST, lw=1.2, label="estimate"))
    for kind in np.unique(result.landmark_kind):
        m = result.landmark_kind == kind
        colour = _KINDS.get(str(kind), "black")
        ax.add_collection(LineCollection([r for r, k in zip(rings, m) if k], colors=colour,
                                         linewidths=0.6, zorder=5))
        ax.scatter(result.landmarks[m, 0], result.landmarks[m, 1], s=4, c=colour,
                   linewidths=0, zorder=6)
        handles.append(Line2D([], [], marker="o", ls="none", color=colour, ms=4,
                              label=f"{kind} landmarks (3-sigma ellipses)"))
    map_axes(ax, lo, hi)
    if title:
        ax.set_title(title, fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=8, frameon=False)
    save_figure(fig, path, dpi=130)
