"""``lidarfeat view``: a figure of one scan (returns, contours, features) or of scans accumulated.

``--scan I`` draws scan I in its sensor frame: its returns, the contours
the detector found in them (:func:`lidarfeat.contours.find_contours`), and
its features, each with the circle of its scale and its covariance ellipse
(``--sigma`` standard deviations, magnified as the legend says so that
millimetre ellipses can be seen). ``--scans I:J`` draws scans I to J - 1 in
the world frame of the log's poses (reference poses, else odometry): the
returns of every scan, the sensor's path and every scan's features.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numpy as np

from .. import datasets, writers
from ..evaluate import report
from ..evaluate.run import reference_poses
from .arguments import positive_float
from .extract import add_config_options, check_not_input, config_from, progress_bar

__all__ = ["add_parser", "run"]

EXAMPLES = """\
examples:
  lidarfeat view intel.log.gz --scan 100
      scan 100: returns, contours, features with 3-sigma ellipses -> view.png
  lidarfeat view intel.log.gz --scans 0:200 -o intel-map.png
      scans 0 to 199 in the world frame of the log's poses
  lidarfeat view park.csv --scan 40 --sparse-objects --ellipse-scale 1 -o park.pdf
      with far trunks; ellipses at their true size; PDF
"""

_RETURNS, _PATH = "#6b7785", "#1f4e9c"
_CONTOURS = ("#1f77b4", "#9467bd", "#17becf", "#8c564b", "#e377c2", "#bcbd22")


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``view`` sub-command to `sub` (from ``add_subparsers``)."""
    p = sub.add_parser(
        "view", help="draw one scan with its contours and features, or scans accumulated",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES,
        description="Draw one scan of a log (--scan I, sensor frame; the first without\n"
        "either option) with its returns, its contours and its features (scale circles,\n"
        "covariance ellipses), or scans I to J - 1 accumulated in the world frame\n"
        "(--scans I:J; the log needs poses or odometry). Axes in metres. Exit status 2\n"
        "on bad input.")
    p.add_argument("log", help="log file (CARMEN, Victoria Park, ROS bag, .npz, .csv)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--scan", type=int, default=0, metavar="I",
                       help="the scan to draw (default 0, the first)")
    which.add_argument("--scans", type=_scan_range, metavar="I:J",
                       help="scans I to J - 1, accumulated in the world frame")
    p.add_argument("-o", "--output", default="view.png",
                   help="figure file; its extension sets the format (default: view.png)")
    p.add_argument("--format", choices=sorted(datasets.FORMATS),
                   help="input format, if guessing from the file is wrong")
    p.add_argument("--topic", help="LaserScan topic of a ROS bag (default: the only one)")
    p.add_argument("--skip-bad", action="store_true", help="skip malformed records")
    p.add_argument("--sigma", type=positive_float, default=3.0, metavar="K",
                   help="covariance ellipses of K standard deviations (default 3)")
    p.add_argument("--ellipse-scale", type=positive_float, metavar="X",
                   help="magnify the ellipses X times (default: a round factor that makes "
                   "them visible; 1 = true size)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or messages")
    add_config_options(p)
    p.set_defaults(run=run)
    return p


def _scan_range(text: str) -> tuple:
    try:
        first, stop = (int(t) for t in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not I:J (two integers)") from None
    if not 0 <= first < stop:
        raise argparse.ArgumentTypeError(f"need 0 <= I < J, got {text!r}")
    return first, stop


def run(args) -> int:
    """Run ``lidarfeat view``; returns the exit status (2 on bad input)."""
    try:
        config = config_from(args)
        check_not_input(args.output, args.log)
        image_format = report.figure_format(args.output)
        first, stop = args.scans if args.scans is not None else (args.scan, args.scan + 1)
        if first < 0:
            raise ValueError(f"--scan must be >= 0, got {first}")
        options = {"skip_bad": args.skip_bad}
        if args.topic is not None:
            options["topic"] = args.topic
        log = datasets.open(args.log, format=args.format, **options)
        picked = list(itertools.islice(enumerate(log), first, stop))
        if not picked:
            raise ValueError(f"{args.log}: has no scan {first} (it has {_count(log)})")
        scans = [s for _, s in picked]
        poses = None
        if args.scans is not None:
            try:
                poses = reference_poses(scans)
            except ValueError as exc:
                raise ValueError(f"{args.log}: {exc}; --scans needs them, --scan I does "
                                 "not") from None
    except (ValueError, ImportError, OSError) as exc:  # FormatError is a ValueError
        print(f"lidarfeat view: error: {exc}", file=sys.stderr)
        return 2

    import lidarfeat

    with progress_bar(len(scans), desc="view", quiet=args.quiet, unit="scan") as bar:
        features = []
        for scan in scans:
            features.append(lidarfeat.extract(scan, config))
            bar.update()
    title = Path(args.log).name
    if poses is None:
        fig = _scan_figure(scans[0], features[0], config, args,
                           f"{title}: scan {first} (sensor frame)")
    else:
        source = "reference poses" if all(s.pose is not None for s in scans) else "odometry"
        last = picked[-1][0]
        fig = _map_figure(scans, features, poses, args,
                          f"{title}: scans {first}-{last} in the world frame ({source})")
    with writers.atomic_file(args.output) as f:
        fig.savefig(f, format=image_format, dpi=130)
    if not args.quiet:
        print(f"lidarfeat: figure {args.output}", file=sys.stderr)
    return 0


def _count(log) -> str:
    try:
        return f"{len(log)} scans"
    except TypeError:
        return "fewer scans"


def _figure(lo, hi, title: str):
    """A figure of equal-aspect axes framing [lo, hi], legend room below."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    width, height = np.maximum(hi - lo, 1.0)
    aspect = height / width
    # The longer side of the axes about 9 inches, the shorter at least 6.5 (for the legend).
    size = (9.0, max(4.0, 9.0 * aspect)) if aspect < 1 else (max(6.5, 9.0 / aspect), 9.0)
    fig = Figure(figsize=(size[0] + 0.8, size[1] + 1.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, color="#e6e6e6", linewidth=0.6)
    ax.set_axisbelow(True)
    ax.tick_params(labelsize=10)
    ax.set_title(title, fontsize=12)
    return fig, ax


def _legend(fig, ax, handles) -> None:
    wide = fig.get_figwidth() >= 9.5
    fig.legend(handles=handles, loc="outside lower center", ncols=3 if wide else 2,
               fontsize=10, frameon=False)


def _feature_handles(sigma: float, scale: float):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    times = "" if scale == 1 else f", drawn x{scale:g}"
    return [Line2D([], [], marker="o", ls="none", mfc="none", mec=report.KIND_COLOURS["corner"],
                   mew=1.5, ms=10, label="corner (circle: its scale)"),
            Line2D([], [], marker="o", ls="none", mfc="none", mec=report.KIND_COLOURS["circle"],
                   mew=1.5, ms=10, label="circle centre (circle: its scale)"),
            Patch(facecolor="0.5", alpha=0.5, edgecolor="0.3",
                  label=f"{sigma:g}-sigma covariance ellipse{times}")]


def _scan_figure(scan, feats, config, args, title):
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    from ..contours import find_contours

    xy = scan.xy
    lo = np.minimum(xy.min(axis=0, initial=0.0), 0.0) - 0.5
    hi = np.maximum(xy.max(axis=0, initial=0.0), 0.0) + 0.5
    f_lo, f_hi = report.feature_extent(feats)
    lo, hi = np.minimum(lo, f_lo), np.maximum(hi, f_hi)
    fig, ax = _figure(lo, hi, title)
    ax.set_xlabel("x (m), forward")
    ax.set_ylabel("y (m), left")

    ax.scatter(xy[:, 0], xy[:, 1], s=6, c=_RETURNS, linewidths=0, zorder=2)
    bounds = find_contours(scan, config)
    ax.add_collection(LineCollection([xy[a:b] for a, b in bounds], linewidths=1.6,
                                     colors=[_CONTOURS[i % len(_CONTOURS)]
                                             for i in range(len(bounds))], zorder=3))
    scale = args.ellipse_scale or report.ellipse_magnification(
        feats, args.sigma, 0.012 * float(np.max(hi - lo)))
    report.draw_features(ax, feats, ellipse_sigma=args.sigma, ellipse_scale=scale,
                         linewidth=1.4, zorder=5)
    ax.plot([0.0], [0.0], marker=">", ms=11, color=_PATH, ls="none", zorder=7)
    n_corner = int(np.sum(feats.kind == "corner"))
    handles = [Line2D([], [], marker="o", ls="none", color=_RETURNS, ms=4,
                      label=f"returns ({len(scan)})"),
               Line2D([], [], color=_CONTOURS[0], lw=2, label=f"contours ({len(bounds)}, "
                      "colours alternate)"),
               Line2D([], [], marker=">", ls="none", color=_PATH, ms=9, label="sensor")]
    handles += _feature_handles(args.sigma, scale)
    handles[3].set_label(f"{handles[3].get_label()}: {n_corner}")
    handles[4].set_label(f"{handles[4].get_label()}: {len(feats) - n_corner}")
    _legend(fig, ax, handles)
    return fig


def _map_figure(scans, features, poses, args, title):
    from matplotlib.lines import Line2D

    clouds = [report.to_world(s.xy, p) for s, p in zip(scans, poses)]
    cloud = np.concatenate(clouds) if clouds else np.zeros((0, 2))
    world = report.concat_features(f.transformed(p) for f, p in zip(features, poses))
    # Frame the path, every feature, and what was seen (not the odd far return).
    lo = poses[:, :2].min(axis=0) - 1.0
    hi = poses[:, :2].max(axis=0) + 1.0
    if len(cloud):
        lo = np.minimum(lo, np.percentile(cloud, 0.2, axis=0) - 0.5)
        hi = np.maximum(hi, np.percentile(cloud, 99.8, axis=0) + 0.5)
    f_lo, f_hi = report.feature_extent(world)
    lo, hi = np.minimum(lo, f_lo), np.maximum(hi, f_hi)
    fig, ax = _figure(lo, hi, title)
    ax.set_xlabel("x (m), world")
    ax.set_ylabel("y (m), world")

    ax.scatter(cloud[:, 0], cloud[:, 1], s=1.0, c=_RETURNS, alpha=0.5, linewidths=0,
               rasterized=True, zorder=1)
    ax.plot(poses[:, 0], poses[:, 1], color=_PATH, lw=1.5, zorder=6)
    ax.plot(poses[-1, 0], poses[-1, 1], marker=(3, 0, math.degrees(poses[-1, 2]) - 90),
            ms=10, color=_PATH, ls="none", zorder=7)
    scale = args.ellipse_scale or report.ellipse_magnification(
        world, args.sigma, 0.006 * float(np.max(hi - lo)))
    # Faint, so that features seen again and again build up into solid rings.
    alpha = float(np.clip(8.0 / len(scans), 0.15, 1.0))
    report.draw_features(ax, world, ellipse_sigma=args.sigma, ellipse_scale=scale,
                         alpha=alpha, linewidth=0.8, zorder=4)
    handles = [Line2D([], [], marker="o", ls="none", color=_RETURNS, ms=4,
                      label=f"returns of {len(scans)} scans"),
               Line2D([], [], color=_PATH, lw=2, label="sensor path (last pose: triangle)")]
    handles += _feature_handles(args.sigma, scale)
    handles[2].set_label(f"{handles[2].get_label()}: {int(np.sum(world.kind == 'corner'))}")
    handles[3].set_label(f"{handles[3].get_label()}: {int(np.sum(world.kind != 'corner'))}")
    _legend(fig, ax, handles)
    return fig
