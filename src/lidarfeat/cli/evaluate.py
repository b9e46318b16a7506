"""``lidarfeat evaluate``: repeatability of every detector on a log, as a table, JSON and plots."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import datasets
from ..baselines import BUILT_IN, make_detector
from ..evaluate import report
from ..evaluate.repeatability import OCCLUSION_TOLERANCE
from ..evaluate.run import EPSILONS, GAPS, evaluate_log
from .arguments import positive_int
from .extract import load_config

__all__ = ["add_parser", "run"]


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``evaluate`` sub-command to `sub` (from ``add_subparsers``)."""
    p = sub.add_parser(
        "evaluate", help="compare detectors on a log: repeatability, chance, lift, time",
        description="Run detectors over a log and measure, for scan pairs k apart, the "
        "repeatability of their features within epsilon (features predicted visible in the "
        "other scan, from the log's reference poses), the same figure for as many random "
        "scan points (chance), lift = repeatability / chance, the re-detection RMS and the "
        "time per scan. Prints a table (epsilon 0.3 m); --json writes every figure. "
        "Exit status 2 on bad input.")
    p.add_argument("log", help="log file (CARMEN, Victoria Park, ROS bag, .npz, .csv)")
    p.add_argument("--detectors", default=",".join(BUILT_IN), metavar="LIST",
                   help="comma-separated: any of " + ", ".join(BUILT_IN) + ", or files of "
                   "external detections (default: all built in)")
    p.add_argument("--json", metavar="FILE", help="write every figure to this JSON file")
    p.add_argument("--plot", metavar="FILE", help="write repeatability against epsilon and "
                   "a map of one scan with every detector's features (PNG, SVG, PDF)")
    p.add_argument("--map-scan", type=int, default=None, metavar="I",
                   help="scan to map in --plot (default: the middle one)")
    p.add_argument("--format", choices=sorted(datasets.FORMATS),
                   help="input format, if guessing from the file is wrong")
    p.add_argument("--poses", choices=("auto", "pose", "odometry"), default="auto",
                   help="reference poses: the log's corrected poses, its odometry, or "
                   "(auto) the poses where every scan has one, else odometry")
    p.add_argument("--max-scans", type=positive_int, metavar="N",
                   help="use only the first N scans")
    p.add_argument("--gaps", type=_int_list, default=GAPS, metavar="K,K",
                   help=f"scan gaps k (default {','.join(map(str, GAPS))})")
    p.add_argument("--epsilons", type=_float_list, default=EPSILONS, metavar="E,E",
                   help=f"match radii in metres (default {','.join(map(str, EPSILONS))})")
    p.add_argument("--no-occlusion", action="store_true",
                   help="count features in the other scan's field of view even when "
                   f"hidden more than {OCCLUSION_TOLERANCE} m behind what it measured")
    p.add_argument("--config", metavar="FILE",
                   help="TOML file of structure-tensor parameters (as for extract)")
    p.add_argument("--trajectory", metavar="FILE", help="instead: score this TUM trajectory "
                   "against the log's reference poses (ATE, RPE), matched by time stamp")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress messages")
    p.set_defaults(run=run)
    return p


def _int_list(text: str) -> tuple:
    values = tuple(positive_int(t) for t in text.split(",") if t.strip())
    if not values:
        raise argparse.ArgumentTypeError(f"need at least one gap, got {text!r}")
    return values


def _float_list(text: str) -> tuple:
    try:
        values = tuple(float(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of numbers") from None
    if not values or any(not v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"need positive distances, got {text!r}")
    return values


def run(args) -> int:
    """Run ``lidarfeat evaluate``; returns the exit status (2 on bad input)."""
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr))
    try:
        config = load_config(args.config)
        names = [n.strip() for n in args.detectors.split(",") if n.strip()]
        if not names:
            raise ValueError("--detectors is empty")
        detectors = [make_detector(n, config) for n in names]
        # Fail on a bad output path before the long run, not after it.
        for path in (args.json, args.plot):
            if path is not None and not Path(path).resolve().parent.is_dir():
                raise ValueError(f"{path}: output folder does not exist")
        log = datasets.open(args.log, format=args.format)
        say(f"reading {args.log}")
        scans = list(log)
        if args.trajectory:
            from .trajectory import score

            return score(args.trajectory, scans)
        log_scans = len(scans)
        scans = scans[:args.max_scans]
        if len(scans) < 2:
            raise ValueError(f"{args.log}: needs at least 2 scans, has {len(scans)}")
        shown = len(scans) // 2 if args.map_scan is None else args.map_scan
        if args.plot and not 0 <= shown < len(scans):
            raise ValueError(f"--map-scan {shown}: the log has scans 0..{len(scans) - 1}")
        result, features = evaluate_log(
            scans, detectors, log=_log_name(args.log), log_scans=log_scans,
            pose_source=args.poses,
            gaps=args.gaps, epsilons=args.epsilons, occlusion=not args.no_occlusion,
            progress=lambda name: say(f"running {name} on {len(scans)} scans"))
        print(report.format_table(result))
        if args.json:
            report.write_json(args.json, result)
            say(f"wrote {args.json}")
        if args.plot:
            report.plot_report(result, scans[shown], {n: f[shown] for n, f in features.items()},
                               args.plot, title=f"scan {shown}")
            say(f"wrote {args.plot}")
    except (ValueError, ImportError, OSError) as exc:  # FormatError is a ValueError
        print(f"lidarfeat evaluate: error: {exc}", file=sys.stderr)
        return 2
    return 0


def _log_name(path) -> str:
    return Path(path).name
