"""``lidarfeat demo``: a simulated drive from offices into a park, its features, and a figure.

Needs no data: the scans come from :func:`lidarfeat.simulate.demo_world`
(rooms, corridor, boxes, round pillars, then trees around a building) seen
from the poses of :func:`lidarfeat.simulate.demo_drive`. Every scan goes
through :func:`lidarfeat.extract` with the default :class:`~lidarfeat.Config`;
the features are scored against the simulator's exact corners and trunk
centres, and drawn like Fig. 1 of Li & Olson (2011): accumulated returns,
the last observation, features as circles of their scale, robot poses.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from .. import simulate, writers
from ..evaluate import report
from ..evaluate.truth import truth_scores
from ..pipeline import extract
from .arguments import non_negative_float, positive_float, positive_int

__all__ = ["add_parser", "run", "FOV", "RANGE_MAX", "MATCH_RADIUS"]

#: Field of view of the simulated sensor, radians: a 270 degree scanner
#: (SICK LMS1xx, Hokuyo UTM class), which sees the corridor behind its sides.
FOV = math.radians(270.0)
#: Maximum range of the simulated sensor, metres.
RANGE_MAX = 30.0
#: Distance (metres) within which a feature counts as finding a true corner
#: or trunk centre in the summary.
MATCH_RADIUS = 0.1

_CLOUD, _LAST, _ROBOT = "#a9b4c2", "#f0a500", "#1f4e9c"


EXAMPLES = """\
examples:
  lidarfeat demo
      60 scans at 0.5 degrees, 1 cm noise -> demo.png
  lidarfeat demo --scans 200 --resolution 1 --noise 0.03 -o drive.pdf
      a longer drive with a coarser, noisier sensor; PDF
"""


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``demo`` sub-command to `sub` (from ``add_subparsers``)."""
    p = sub.add_parser(
        "demo", help="run the detector on a simulated drive and draw the result",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES,
        description="Simulate a short drive through offices that open onto a park (no "
        "download needed), extract features from every scan with the default "
        "configuration, print a line per scan and a summary scored against the "
        "simulator's truth, and save a figure. Exit status 2 on bad arguments.")
    p.add_argument("-o", "--output", default="demo.png",
                   help="figure file; its extension sets the format (default: demo.png)")
    p.add_argument("--scans", type=positive_int, default=60, metavar="N",
                   help="number of scans along the drive (default 60)")
    p.add_argument("--resolution", type=positive_float, default=0.5, metavar="DEG",
                   help="angle between beams, degrees (default 0.5)")
    p.add_argument("--noise", type=non_negative_float, default=0.01, metavar="M",
                   help="standard deviation of the range noise, metres (default 0.01)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the range noise (default 0)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    """Run ``lidarfeat demo``; returns the exit status (2 on a bad output path).

    Parameters
    ----------
    args : argparse.Namespace
        ``output``, ``scans``, ``resolution`` (degrees), ``noise`` (metres)
        and ``seed``, as parsed by the parser of :func:`add_parser`.

    Returns
    -------
    int
    """
    output = Path(args.output)
    try:
        image_format = report.figure_format(output)
    except ValueError as exc:
        print(f"lidarfeat: error: {exc}", file=sys.stderr)
        return 2

    world = simulate.demo_world()
    poses = simulate.demo_drive(args.scans)
    rng = np.random.default_rng(args.seed)
    scans = [simulate.scan(world, pose, resolution=math.radians(args.resolution), fov=FOV,
                           noise=args.noise, range_max=RANGE_MAX, rng=rng) for pose in poses]
    # The first call compiles the numba kernels (or loads them from the
    # cache); timing it would report the compiler, not the detector.
    extract(scans[0])

    features, micros, truths = [], [], []
    everything = np.concatenate((world.corners(), world.circles[:, :2]))
    for i, (pose, scan) in enumerate(zip(poses, scans)):
        start = time.perf_counter()
        feats = extract(scan)
        micros.append((time.perf_counter() - start) * 1e6)
        features.append(feats.transformed(pose))
        truths.append({"corner": simulate.visible_corners(world, scan),
                       "tree": simulate.visible_trees(world, scan)[:, :2], "all": everything})
        n_corner = int(np.sum(feats.kind == "corner"))
        print(f"scan {i:3d}  pose ({pose[0]:6.2f}, {pose[1]:6.2f}, "
              f"{math.degrees(pose[2]):6.1f} deg)  {len(feats):2d} features: "
              f"{n_corner:2d} corner, {len(feats) - n_corner:2d} circle  {micros[-1]:7.0f} us")

    scores = truth_scores(features, truths, MATCH_RADIUS)
    print(_summary(features, micros, scores, args))
    try:
        _draw(output, image_format, poses, scans, features)
    except OSError as exc:
        print(f"lidarfeat: error: {output}: cannot write the figure: {exc.strerror}",
              file=sys.stderr)
        return 2
    print(f"figure: {output}")
    return 0


def _summary(features, micros, scores, args) -> str:
    n = len(features)
    n_corner = sum(int(np.sum(f.kind == "corner")) for f in features)
    n_total = sum(len(f) for f in features)

    def ratio(value):
        return "n/a" if value is None else f"{value:.2f}"

    def recall(cls):
        s = scores[cls]
        return f"{ratio(s['recall'])} ({s['found']}/{s['truth']})"

    rmse = "n/a" if scores["rmse_m"] is None else f"{100 * scores['rmse_m']:.1f} cm"
    scans = f"{n} scan{'s' if n != 1 else ''}"
    return (
        f"summary: {scans} at {args.resolution:g} deg, {args.noise * 100:g} cm noise: "
        f"{n_total / n:.1f} features per scan ({n_corner / n:.1f} corner, "
        f"{(n_total - n_corner) / n:.1f} circle), median {np.median(micros):.0f} us per scan\n"
        f"truth (within {MATCH_RADIUS:g} m): precision {ratio(scores['precision'])}, "
        f"recall corners {recall('corner')}, circles {recall('tree')}, RMSE {rmse}")


def _draw(output: Path, image_format: str, poses, scans, features) -> None:
    """Save the figure of the drive to `output`, atomically."""
    # matplotlib is slow to import and only the demo draws: import it here,
    # and use the Agg canvas directly so no GUI backend is ever chosen.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection, PatchCollection, PolyCollection
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    world_points = [report.to_world(s.xy, pose) for s, pose in zip(scans, poses)]
    cloud = np.concatenate(world_points)
    last = world_points[-1]

    # Frame the drive, what it saw nearby (not the odd far return), the last
    # observation whole and every feature's circle whole.
    lo = np.min([poses[:, :2].min(axis=0) - 3.0, np.percentile(cloud, 0.5, axis=0) - 1.0,
                 last.min(axis=0) - 0.5], axis=0)
    hi = np.max([poses[:, :2].max(axis=0) + 3.0, np.percentile(cloud, 99.5, axis=0) + 1.0,
                 last.max(axis=0) + 0.5], axis=0)
    f_lo, f_hi = report.feature_extent(report.concat_features(features))
    lo, hi = np.minimum(lo, f_lo), np.maximum(hi, f_hi)
    width, height = hi - lo
    fig = Figure(figsize=(10.0, 10.0 * height / width + 1.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()

    ax.scatter(cloud[:, 0], cloud[:, 1], s=1.2, c=_CLOUD, linewidths=0, rasterized=True,
               zorder=1)
    # The last observation as the paper draws it: a ray to every return.
    origin = poses[-1, :2]
    ax.add_collection(LineCollection([(origin, p) for p in last], colors=_LAST,
                                     linewidths=0.35, alpha=0.35, zorder=2))
    ax.scatter(last[:, 0], last[:, 1], s=3.0, c=_LAST, linewidths=0, zorder=3)

    # Every feature of every scan, faint, so that repeated detections build
    # up into solid rings; those of the last scan bold, on top.
    for feats, alpha, lw, z in ((report.concat_features(features[:-1]), 0.3, 0.7, 4),
                                (features[-1], 1.0, 1.8, 6)):
        if not len(feats):
            continue
        circles = [Circle(xy, r) for xy, r in zip(feats.xy, feats.scale)]
        colours = [report.KIND_COLOURS.get(k, "black") for k in feats.kind]
        ax.add_collection(PatchCollection(circles, facecolors="none", edgecolors=colours,
                                          linewidths=lw, alpha=alpha, zorder=z))
        ax.scatter(feats.xy[:, 0], feats.xy[:, 1], s=3.0 if alpha < 1 else 9.0, c=colours,
                   alpha=alpha, linewidths=0, zorder=z)

    ax.add_collection(PolyCollection([_triangle(p, 0.35) for p in poses], facecolors=_ROBOT,
                                     edgecolors="white", linewidths=0.3, zorder=7))

    report.map_axes(ax, lo, hi)
    n_feat = sum(len(f) for f in features)
    ax.set_title(f"lidarfeat demo: {len(scans)} simulated scans, {n_feat} features "
                 "(circle radius = feature scale)", fontsize=11)
    legend = [
        Line2D([], [], marker="o", ls="none", mfc="none", mec=report.KIND_COLOURS["corner"],
               mew=1.5, ms=9, label="corner feature"),
        Line2D([], [], marker="o", ls="none", mfc="none", mec=report.KIND_COLOURS["circle"],
               mew=1.5, ms=9, label="circle feature (trunk, pillar)"),
        Line2D([], [], marker=">", ls="none", color=_ROBOT, ms=7, label="robot poses"),
        Line2D([], [], color=_LAST, lw=1.5, label="last observation"),
        Line2D([], [], marker="o", ls="none", color=_CLOUD, ms=4, label="accumulated returns"),
    ]
    fig.legend(handles=legend, loc="outside lower center", ncols=len(legend), fontsize=9,
               frameon=False)

    with writers.atomic_file(output) as f:
        fig.savefig(f, format=image_format, dpi=130)


def _triangle(pose, size: float) -> np.ndarray:
    """A triangle at `pose` pointing along its heading, `size` metres long."""
    local = np.array([[size, 0.0], [-0.5 * size, 0.4 * size], [-0.5 * size, -0.4 * size]])
    return report.to_world(local, pose)
