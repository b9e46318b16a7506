"""``lidarfeat slam``: landmark SLAM over a log; trajectory, landmarks and a map figure.

Without a log it runs on the built-in simulated office drive
(:func:`lidarfeat.slam.simulated_drive`), so it needs no download.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from .. import datasets
from .arguments import read_toml
from .extract import check_not_input

__all__ = ["add_parser", "run", "load_slam_config"]

#: Detectors the command line offers by name (or the path of a detections file).
DETECTORS = ("structure-tensor", "tree", "line-corner")


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``slam`` sub-command to `sub` (from ``add_subparsers``)."""
    p = sub.add_parser(
        "slam", help="landmark SLAM over a log (GTSAM): trajectory, landmarks, map",
        description="Detect features in every keyframe of a log, associate them with "
        "landmarks, and solve the pose graph with GTSAM's iSAM2. Writes the trajectory "
        "(TUM format), the landmarks (CSV) and a map figure, and prints a one-line summary "
        "(keyframes, landmarks, loop closures, ATE against the log's reference poses where "
        "it has them, time). Without LOG: a simulated office drive. Needs the slam extra "
        "(pip install 'lidarfeat[slam]'). Exit status 2 on bad input.")
    p.add_argument("log", nargs="?", help="log file (CARMEN, Victoria Park, ROS bag, .npz, "
                   ".csv); default: the simulated office drive")
    p.add_argument("-o", "--output", metavar="FILE", help="trajectory, TUM format")
    p.add_argument("--landmarks", metavar="FILE", help="landmarks with covariances, CSV")
    p.add_argument("--map", metavar="FILE", help="map figure (PNG, SVG, PDF)")
    p.add_argument("--odometry", default="auto", metavar="SOURCE",
                   help="log, features or noisy-reference[:SEED] (default auto: "
                   "noisy-reference:1 where the log has reference poses, else log, else "
                   "features)")
    p.add_argument("--detector", default="structure-tensor", metavar="NAME",
                   help=f"{', '.join(DETECTORS)}, or a detections file (default "
                   "structure-tensor)")
    p.add_argument("--format", choices=sorted(datasets.FORMATS),
                   help="input format, if guessing from the file is wrong")
    p.add_argument("--config", metavar="FILE", help="TOML file: SLAM parameters at the top "
                   "level, tables [association], [registration], [odometry_model] and "
                   "[detector] (structure-tensor parameters)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    return p


def _build(cls, values: dict, source: str, where: str):
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {', '.join(map(repr, unknown))} in "
                         f"{where}; known: {', '.join(sorted(known))}")
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {where}: {exc}") from None


def load_slam_config(path):
    """The SLAM and detector configurations in a TOML file (None: the defaults).

    Returns
    -------
    (SlamConfig, Config)

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "s.toml")
    >>> with open(p, "w") as f:
    ...     _ = f.write("keyframe_distance = 0.5\\n[registration]\\ninlier_radius = 0.2\\n")
    >>> slam, det = load_slam_config(p)
    >>> slam.keyframe_distance, slam.association.registration.inlier_radius
    (0.5, 0.2)
    """
    from ..config import Config
    from ..registration import RegistrationConfig
    from ..slam.association import AssociationConfig
    from ..slam.odometry import OdometryModel
    from ..slam.run import SlamConfig

    if path is None:
        return SlamConfig(), Config()
    values = read_toml(path)
    source = str(path)
    detector = Config.from_mapping(values.pop("detector", {}), source=source)
    registration = _build(RegistrationConfig, values.pop("registration", {}), source,
                          "[registration]")
    association = _build(AssociationConfig, {**values.pop("association", {}),
                                             "registration": registration},
                         source, "[association]")
    model = values.pop("odometry_model", {})
    model = _build(OdometryModel, {k: tuple(v) if isinstance(v, list) else v
                                   for k, v in model.items()}, source, "[odometry_model]")
    return _build(SlamConfig, {**values, "association": association, "odometry_model": model},
                  source, "the top level"), detector


def _detector(spec: str, config, n_scans: int, log: str):
    from ..baselines import BUILT_IN, make_detector

    if spec in BUILT_IN and spec not in DETECTORS:
        raise ValueError(f"{spec}: not a front-end of lidarfeat slam; use one of "
                         f"{', '.join(DETECTORS)}, or a detections file")
    detector = make_detector(spec, config, offered=DETECTORS)
    if hasattr(detector, "check_scans"):
        detector.check_scans(n_scans, log)
    return detector


def _check_outputs(args) -> None:
    """Every output writable, and none of them the same file, before the run."""
    from ..evaluate.report import figure_format
    from ..writers import check_output_file, is_stream

    given = [path for path in (args.output, args.landmarks) if path is not None]
    for path in given:
        check_output_file(path)
    if args.map is not None:
        figure_format(args.map)
        given.append(args.map)
    for i, path in enumerate(given):
        if args.log is not None:
            check_not_input(path, args.log)
        if not is_stream(path) and any(Path(path).resolve() == Path(other).resolve()
                                       for other in given[:i]):  # /dev/null takes both
            raise ValueError(f"{path}: given for two outputs")


def run(args) -> int:
    """Run ``lidarfeat slam``; returns the exit status (2 on bad input)."""
    from .._extras import require

    require("gtsam", "slam", "lidarfeat slam")
    from .. import slam
    from ..evaluate.trajectory import ate
    from ..slam.odometry import parse_source

    try:
        slam_config, detector_config = load_slam_config(args.config)
        _check_outputs(args)
        if args.log is None:
            scans, _ = slam.simulated_drive("office", n_scans=100)
            name = "simulated office drive"
        else:
            log = datasets.open(args.log, format=args.format)
            scans = list(log)
            name = Path(args.log).name
        if len(scans) < 2:
            raise ValueError(f"{name}: needs at least 2 scans, has {len(scans)}")
        detector = _detector(args.detector, detector_config, len(scans), name)
        source = parse_source(args.odometry, scans)
        start = time.perf_counter()
        result = slam.run(scans, odometry=str(source), detector=detector, config=slam_config,
                          progress=not args.quiet)
        seconds = time.perf_counter() - start
    except BrokenPipeError:
        raise  # the command line's own handler (the reader went away)
    except (ValueError, OSError) as exc:  # FormatError is a ValueError
        print(f"lidarfeat slam: error: {exc}", file=sys.stderr)
        return 2
    summary = (f"{name}: {len(result.poses)} keyframes, {len(result.landmarks)} landmarks, "
               f"{result.loop_closures} loop closures, odometry {result.odometry_source}")
    if result.odometry_source == "features":
        summary += (f" (registration failed on {result.odometry_failures} keyframes, "
                    "placed on the previous step)")
    if result.reference is not None:
        summary += (f", ATE {ate(result.poses, result.reference):.3f} m "
                    f"(odometry alone {ate(result.odometry, result.reference):.3f} m)")
    print(f"{summary}, {seconds:.1f} s")
    try:
        if args.output:
            result.to_tum(args.output)
        if args.landmarks:
            result.landmarks_to_csv(args.landmarks)
        if args.map:
            from ..slam.figure import plot_map

            plot_map(result, scans, args.map, title=f"{name}: {result.odometry_source} "
                     f"odometry, {args.detector}")
    except BrokenPipeError:
        raise  # the command line's own handler (the reader went away)
    except (ValueError, OSError) as exc:
        print(f"lidarfeat slam: error: {exc}", file=sys.stderr)
        return 1
    return 0
