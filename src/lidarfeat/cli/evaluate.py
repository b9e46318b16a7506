"""``lidarfeat evaluate``: repeatability of every detector on a log, as a table, JSON and plots."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from .. import __version__, datasets
from .._extras import MissingExtra
from ..baselines import BUILT_IN, make_detector
from ..evaluate import report
from ..evaluate.repeatability import OCCLUSION_TOLERANCE
from ..evaluate.revisit import MIN_GAP, REVISIT_RADII
from ..evaluate.run import EPSILONS, GAPS, POSE_SOURCES, evaluate_log, reference_poses
from ..evaluate.stability import stability
from ..writers import check_output_file
from . import fleet
from .arguments import add_bag_options, bag_options, positive_floats, positive_int
from .extract import add_config_options, check_not_input, config_from, progress_bar

__all__ = ["add_parser", "run"]

EXAMPLES = """\
examples:
  lidarfeat evaluate intel.log.gz --max-scans 200
      every built-in detector on the first 200 scans: the table at epsilon 0.3 m
  lidarfeat evaluate intel.log.gz --json intel.json --plot intel.png
      every figure to JSON; repeatability against epsilon and a map of the middle scan
  lidarfeat evaluate park.csv --detectors structure-tensor,tree --sparse-objects
      two detectors, the structure tensor with far trunks
  lidarfeat evaluate intel.log.gz --detectors structure-tensor,falko.txt --gaps 1,5
      against keypoints from another program (a detections file, one entry per scan)
  lidarfeat evaluate intel.log.gz --revisit-radii 1,2,4
      places seen again on a later pass: scans within 1, 2 and 4 m of each other
"""


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``evaluate`` sub-command to `sub` (from ``add_subparsers``)."""
    p = sub.add_parser(
        "evaluate", help="compare detectors on a log: repeatability, chance, lift, time",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES,
        description="Run detectors over a log and measure, for scan pairs k apart, the "
        "repeatability of their features within epsilon (features predicted visible in the "
        "other scan, from the log's reference poses), the same figure for as many random "
        "scan points (chance), lift = repeatability / chance, the re-detection RMS and the "
        "time per scan. With reference poses, the same figures over revisits: pairs of scans "
        f"at least {MIN_GAP} apart in the log whose poses lie within a radius (default "
        f"{', '.join(f'{r:g}' for r in REVISIT_RADII)} m). Prints tables (epsilon 0.3 m) "
        "that fit 100 columns; --json writes every figure. The log needs poses (reference poses or odometry). Exit status 2 on "
        "bad input, checked before the detectors run.")
    p.add_argument("log", nargs="+", help="log file (CARMEN, Victoria Park, ROS bag, .npz, "
                   ".csv); with several, --json and --plot name folders, each log's files "
                   "named after it")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="evaluate the logs as tasks on a Dask cluster: a scheduler address "
                   "(tcp://host:8786) or local[:N] (needs lidarfeat[dask])")
    p.add_argument("--detectors", default=None, metavar="LIST",
                   help="comma-separated: any of " + ", ".join(BUILT_IN) + ", or files of "
                   "external detections (default: all built in whose extras are installed)")
    p.add_argument("--json", metavar="FILE", help="write every figure to this JSON file")
    p.add_argument("--plot", metavar="FILE", help="write repeatability against epsilon and "
                   "a map of one scan with every detector's features (PNG, SVG, PDF)")
    p.add_argument("--map-scan", type=int, default=None, metavar="I",
                   help="scan to map in --plot (default: the one with the most features)")
    p.add_argument("--format", choices=sorted(datasets.FORMATS),
                   help="input format, if guessing from the file is wrong")
    p.add_argument("--poses", choices=POSE_SOURCES, default="auto",
                   help="reference poses: the log's corrected poses, its odometry (a bag's "
                   "/odom and /tf), (auto) the poses where every scan has one, else "
                   "odometry; static: a sensor that stands still (also reports how often "
                   "each feature recurs)")
    add_bag_options(p)
    p.add_argument("--max-scans", type=positive_int, metavar="N",
                   help="use only the first N scans")
    p.add_argument("--gaps", type=_int_list, default=GAPS, metavar="K,K",
                   help=f"scan gaps k (default {','.join(map(str, GAPS))})")
    p.add_argument("--epsilons", type=positive_floats, default=EPSILONS, metavar="E,E",
                   help=f"match radii in metres (default {','.join(map(str, EPSILONS))})")
    p.add_argument("--revisit-radii", type=_radii, default=REVISIT_RADII, metavar="R,R",
                   help="pose radii in metres of the revisit pairs (scans at least "
                   f"{MIN_GAP} apart; default {','.join(f'{r:g}' for r in REVISIT_RADII)}; "
                   "'none' leaves them out); only with reference poses")
    p.add_argument("--no-occlusion", action="store_true",
                   help="count features in the other scan's field of view even when "
                   f"hidden more than {OCCLUSION_TOLERANCE} m behind what it measured")
    p.add_argument("--trajectory", metavar="FILE", help="instead: score this TUM trajectory "
                   "against the log's reference poses (ATE, RPE), matched by time stamp")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bars, messages or notes")
    add_config_options(p)
    p.set_defaults(run=run)
    return p


#: Radius (m) within which a static sensor's feature counts as found again.
STABILITY_RADIUS = 0.05


def _stability_lines(result: dict, features: dict) -> str:
    """Per detector, how often its features recur under a static sensor (into `result` too)."""
    lines = [f"stability (static sensor; a feature found again within "
             f"{100 * STABILITY_RADIUS:.0f} cm):"]
    for name, feats in features.items():
        sites = stability(feats, STABILITY_RADIUS)
        top = [{"x": float(x), "y": float(y), "kind": str(k), "stability": float(st),
                "spread_m": float(sp)}
               for (x, y), k, st, sp in zip(sites.xy[:10], sites.kind, sites.stability,
                                            sites.spread)]
        result["detectors"][name]["stability"] = {
            "radius_m": STABILITY_RADIUS, "sites": len(sites),
            "sites_90": int(sum(sites.stability >= 0.9)),
            "sites_50": int(sum(sites.stability >= 0.5)), "most_stable": top}
        best = ", ".join(f"{100 * t['stability']:.0f} % ({100 * t['spread_m']:.1f} cm)"
                         for t in top[:3]) or "none"
        lines.append(f"  {name}: {len(sites)} sites, {sum(sites.stability >= 0.9)} found in "
                     f"90 % of the scans or more, {sum(sites.stability >= 0.5)} in half; "
                     f"best: {best}")
    return "\n".join(lines)


def _int_list(text: str) -> tuple:
    values = tuple(positive_int(t) for t in text.split(",") if t.strip())
    if not values:
        raise argparse.ArgumentTypeError(f"need at least one gap, got {text!r}")
    return values


def _radii(text: str) -> tuple:
    return () if text.strip().lower() == "none" else positive_floats(text)


def run(args) -> int:
    """Run ``lidarfeat evaluate``; returns the exit status (2 on bad input)."""
    try:
        config = config_from(args)
        chosen = args.detectors is not None
        names = ([n.strip() for n in args.detectors.split(",") if n.strip()] if chosen
                 else list(BUILT_IN))
        if not names:
            raise ValueError("--detectors is empty")
        if args.trajectory is not None:
            if len(args.log) != 1:
                raise ValueError("--trajectory scores one trajectory against one log")
            trajectory = Path(args.trajectory)
            if not trajectory.exists():  # before the log is read
                raise FileNotFoundError(f"{trajectory}: no such file or folder")
            if trajectory.is_dir():
                raise ValueError(f"{trajectory}: is a folder, not a TUM trajectory")
            from .trajectory import score

            return score(args.trajectory, list(_open(args, args.log[0])[1]))
        for name in list(names):  # a bad name or a missing extra, before any log is read
            try:
                make_detector(name, config)
            except MissingExtra as missing:
                if chosen:
                    raise
                # The default compares what the installed extras allow.
                names.remove(name)
                print(f"lidarfeat evaluate: {name} left out: {missing}", file=sys.stderr)
        dask = fleet.parse_dask(args.dask)
        jobs = _jobs(args, names)
    except (ValueError, ImportError, OSError) as exc:
        return _fail(exc)
    if len(jobs) == 1 and dask is None:
        try:
            print(_evaluate_log(args, config, names, *jobs[0], quiet=args.quiet))
        except (ValueError, ImportError, OSError) as exc:  # FormatError is a ValueError
            return _fail(exc)
        return 0
    # Many logs (or Dask): one task per log, each writing its own report files.
    tasks = [(args, config, names, *job) for job in jobs]
    with progress_bar(len(tasks), desc="logs", quiet=args.quiet, unit="log") as bar:
        try:
            with fleet.cluster(dask) as client:
                results, failures = fleet.run_tasks(_evaluate_task, tasks, client=client,
                                                    bar=bar)
        except (ValueError, ImportError, OSError) as exc:
            return _fail(exc)
    for task, text in results:
        print(f"{task[3]}:\n{text}\n")
    for task, message in failures:
        print(f"lidarfeat evaluate: error: {fleet.about(task[3], message)}", file=sys.stderr)
    return 1 if failures else 0


def _fail(exc) -> int:
    if isinstance(exc, BrokenPipeError):
        raise exc  # the command line's own handler (the reader went away)
    print(f"lidarfeat evaluate: error: {exc}", file=sys.stderr)
    return 2


def _jobs(args, names) -> list:
    """(log, json, plot) per log; the output paths checked before anything runs."""
    logs = list(args.log)
    if len(logs) == 1:
        jobs = [(logs[0], args.json, args.plot)]
    else:
        for option, path in (("--json", args.json), ("--plot", args.plot)):
            if path is not None and not Path(path).is_dir():
                raise ValueError(f"{option} {path}: with several logs, a folder that exists "
                                 "(each log's file is named after it)")
        jobs = [(log, None if args.json is None else
                 str(Path(args.json) / f"{fleet.output_name(log)}.json"),
                 None if args.plot is None else
                 str(Path(args.plot) / f"{fleet.output_name(log)}.png")) for log in logs]
    for log, json_path, plot in jobs:
        if json_path is not None:
            check_output_file(json_path)
            check_not_input(json_path, log, *names)
        if plot is not None:
            check_not_input(plot, log, *names)
            report.figure_format(plot)
        if json_path is not None and plot is not None:
            check_not_input(json_path, plot)
    return jobs


def _open(args, path):
    """The log's format and the log, with the ROS bag options given."""
    options = bag_options(args)
    fmt = args.format or datasets.guess_format(path)
    if options and fmt != "rosbag":
        raise ValueError("--topic, --ros-distro and --merge-fragments apply to ROS bags only")
    return fmt, datasets.open(path, format=fmt, **options)


def _evaluate_task(task) -> str:
    """One log of many, as a task (maybe on a Dask worker): its table, as text."""
    args, config, names, log, json_path, plot = task
    return _evaluate_log(args, config, names, log, json_path, plot, quiet=True)


def _evaluate_log(args, config, names, path, json_path, plot, *, quiet: bool) -> str:
    """Evaluate the detectors on one log, write its JSON and figure; the table to print."""
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr))
    detectors = [make_detector(n, config) for n in names]
    fmt, log = _open(args, path)
    say(f"reading {path}")
    scans = list(log)
    log_scans = len(scans)
    scans = scans[:args.max_scans]
    if len(scans) < 2:
        raise ValueError(f"{path}: needs at least 2 scans, has {len(scans)}")
    if plot and args.map_scan is not None and not 0 <= args.map_scan < len(scans):
        raise ValueError(f"--map-scan {args.map_scan}: the log has scans "
                         f"0..{len(scans) - 1}")
    for detector in detectors:  # a detections file of another log, before any detector runs
        if hasattr(detector, "check_scans"):
            detector.check_scans(log_scans, path)
    try:  # before the detectors run, naming the log
        reference_poses(scans, args.poses)
    except ValueError as exc:
        hint = ("; for a sensor that stood still, use --poses static"
                if fmt == "rosbag" and args.poses == "auto" else "")
        raise ValueError(f"{path}: {exc}{hint}") from None
    with _DetectorBars(len(detectors), quiet, say) as bars:
        result, features = evaluate_log(
            scans, detectors, log=_log_name(path), log_scans=log_scans,
            pose_source=args.poses,
            gaps=args.gaps, epsilons=args.epsilons, occlusion=not args.no_occlusion,
            revisit_radii=args.revisit_radii, progress=bars)
    text = report.format_table(result, compact=True)
    revisits = report.format_revisit_table(result)
    if revisits:
        text += "\n" + revisits
    if args.poses == "static":
        text += "\n" + _stability_lines(result, features)
    if json_path:
        provenance = {"lidarfeat": __version__, "input": str(Path(path).resolve()),
                      "config": dataclasses.asdict(config)}
        report.write_json(json_path, {**provenance, **result})
        say(f"wrote {json_path}")
    if plot:
        shown = report.busiest_scan(features) if args.map_scan is None else args.map_scan
        report.plot_report(result, scans[shown], {n: f[shown] for n, f in features.items()},
                           plot, title=f"scan {shown} (sensor frame)")
        say(f"wrote {plot}")
    return text


class _DetectorBars:
    """Progress of :func:`~lidarfeat.evaluate.run.evaluate_log`: a bar of scans per detector."""

    def __init__(self, n_detectors: int, quiet: bool, say):
        self.n, self.quiet, self.say = n_detectors, quiet, say
        self.started = 0
        self.bar = None

    def __call__(self, name, done, total):
        if done == 0:
            self._close()
            self.started += 1
            self.bar = progress_bar(total, desc=f"{name} ({self.started}/{self.n})",
                                    quiet=self.quiet, unit="scan")
            if self.bar.disable:  # no bars on this stream: one line per detector
                self.say(f"running {name} on {total} scans")
        else:
            self.bar.update(done - self.bar.n)

    def _close(self):
        if self.bar is not None:
            self.bar.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._close()


def _log_name(path) -> str:
    return Path(path).name
