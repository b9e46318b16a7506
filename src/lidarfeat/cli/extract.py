"""``lidarfeat extract``: features of every scan of a log, to CSV, JSON Lines, Parquet or NPZ."""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import functools
import itertools
import logging
import multiprocessing
import os
import signal
import sys
import time
from pathlib import Path

from .. import datasets, writers
from .._extras import require
from .._lifetime import end_with_parent
from ..config import Config
from ..ros import BAG_FORMATS, FeatureBagWriter
from . import fleet
from .arguments import (add_bag_options, bag_options, non_negative_float, positive_float,
                        positive_floats, positive_int, read_toml)

__all__ = ["add_parser", "add_config_options", "config_from", "load_config", "progress_bar",
           "check_not_input", "run"]

#: Scans sent to a worker process at a time: enough to amortise the pickling,
#: few enough that the progress bar moves.
CHUNK = 16
#: Scans per call of :func:`lidarfeat.extract_many` in this process: the call's
#: fixed cost shared by many scans, while memory stays bounded on a long log
#: and the progress bar moves several times a second.
BATCH = 256
#: Default of ``--chunk-scans``: the scans of one task when a long log is split
#: on a Dask cluster (see :func:`_extract_on`). 1000 scans of 360 beams are
#: about 9 MB of task data, under the 10 MB from which Dask warns of a large
#: graph, and about 0.3 s of detection, far above a task's overhead.
CHUNK_SCANS = 1000

EXAMPLES = """\
examples:
  lidarfeat extract intel.log.gz -o intel.csv
      every scan, CSV (intel.csv.meta.json beside it: provenance, per-scan table)
  lidarfeat extract intel.log.gz -o intel.parquet --frame world --workers 2
      world-frame positions and scan poses too, in two processes
  lidarfeat extract park.csv -o park.npz --sparse-objects --start 100 --max-scans 500
      500 scans from scan 100, with the far trunks of a forest
  lidarfeat extract run.bag --topic /scan --skip-bad -o run.jsonl
      skip bad records and scans the detector fails on; list them at the end
  lidarfeat extract intel.log.gz --every 10 | head
      CSV on standard output, every 10th scan
  lidarfeat extract run.bag -o features.bag
      a ROS 1 bag of the scans and their features (MarkerArray, PointCloud2)
  lidarfeat extract humble_run/ -o features/ --output-format ros2
      the same as a ROS 2 bag folder (ros2-mcap: mcap storage)
  lidarfeat extract logs/*.log.gz -o features/ --dask local:4
      one output per log, the logs as tasks on four worker processes here; the
      scans of a long log in chunks of --chunk-scans, each a task of its own
"""


class ExtractError(Exception):
    """The detector failed on one scan (a bug, not bad input)."""


class ChunkError(Exception):
    """A chunk of a log's scans failed as a task on the cluster (e.g. its worker died)."""


def add_config_options(p) -> None:
    """Add ``--config FILE`` and the common :class:`~lidarfeat.Config` fields to parser `p`."""
    default = Config()
    g = p.add_argument_group("detector parameters (override --config; lidarfeat.Config)")
    g.add_argument("--config", metavar="FILE", help="TOML file of lidarfeat.Config fields, "
                   "e.g. 'sparse_objects = true' or 'scales = [0.2, 0.4]'")
    g.add_argument("--sparse-objects", action="store_true", default=None,
                   help="also report far trunks hit by two or three beams (parks, forests)")
    g.add_argument("--sigma-r", type=positive_float, metavar="M",
                   help="range noise of the sensor, metres (default: measured on each scan)")
    g.add_argument("--scales", type=positive_floats, metavar="R,R",
                   help="window radii, metres (default "
                   f"{','.join(f'{s:g}' for s in default.scales)})")
    g.add_argument("--min-isotropy", type=non_negative_float, metavar="X",
                   help="drop candidates less isotropic than this "
                   f"(default {default.min_isotropy:g})")
    g.add_argument("--max-position-std", type=positive_float, metavar="M",
                   help="drop features located less precisely than "
                   f"this, metres (default {default.max_position_std:g})")
    g.add_argument("--min-information", type=non_negative_float, metavar="Q",
                   help="drop corners whose strength over the mean variance of their position "
                   f"is below this, 1/m^2 (default {default.min_information:g}; 0 keeps all)")


#: Command-line option -> Config field, for :func:`config_from`.
_CONFIG_OPTIONS = ("sparse_objects", "sigma_r", "scales", "min_isotropy", "max_position_std",
                   "min_information")


def config_from(args) -> Config:
    """The :class:`~lidarfeat.Config` of ``--config`` with the command-line fields applied.

    Examples
    --------
    >>> import argparse
    >>> p = argparse.ArgumentParser()
    >>> add_config_options(p)
    >>> config_from(p.parse_args(["--sparse-objects", "--scales", "0.3,0.6"]))
    ... # doctest: +ELLIPSIS
    Config(...scales=(0.3, 0.6)...sparse_objects=True)
    """
    config = load_config(args.config)
    given = {k: getattr(args, k) for k in _CONFIG_OPTIONS if getattr(args, k) is not None}
    try:
        return dataclasses.replace(config, **given)
    except ValueError as exc:
        raise ValueError(f"command line: {exc}") from None


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``extract`` sub-command to `sub` (from ``add_subparsers``)."""
    p = sub.add_parser(
        "extract", help="extract the features of every scan of a log",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES,
        description="Extract structure-tensor features from every scan of a 2D LIDAR log.\n"
        "The input format (CARMEN, Victoria Park, ROS bag, .npz, .csv) is guessed from\n"
        "the file; the output format comes from the extension of -o (.csv, .jsonl,\n"
        ".parquet, .npz, or .bag for a ROS 1 bag of scans and features; a ROS 2 bag\n"
        "with --output-format), CSV on standard output without -o. Output appears only when\n"
        "complete and replaces an existing file of that name; every output carries the\n"
        "provenance (version, input, config) and a table of the scans written, so a scan\n"
        "with no features is told from one that is missing. Exit status 2 on bad input,\n"
        "1 when the detector fails on a scan (see --skip-bad), 0 when the reader of\n"
        "standard output closes it early (| head).")
    p.add_argument("input", nargs="+", help="log file, or rosbag2 folder; several logs "
                   "write one output each into the folder -o names")
    p.add_argument("-o", "--output", help="output file (.csv, .jsonl, .parquet, .npz, .bag) "
                   "or ROS 2 bag folder; default: CSV on standard output")
    p.add_argument("--output-format", choices=BAG_FORMATS, metavar="{ros1,ros2,ros2-mcap}",
                   help="write a ROS bag of the input bag's scans and their features: ros1 "
                   "(the default for -o X.bag), ros2 (a bag folder, sqlite3) or ros2-mcap")
    p.add_argument("--output-ext", choices=("csv", "jsonl", "parquet", "npz", "bag"),
                   default="csv", help="with several logs: the format of each output "
                   "(default csv; bag: a ROS 1 bag)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run the logs as tasks on a Dask cluster: the address of a running "
                   "scheduler (tcp://host:8786), or local[:N] for N worker processes here "
                   "(needs lidarfeat[dask])")
    p.add_argument("--chunk-scans", type=positive_int, default=CHUNK_SCANS, metavar="N",
                   help="with --dask, when the cluster has more worker threads than logs: a "
                   "log of more than N scans is read by its task, which sends its scans N "
                   "at a time to tasks of their own and writes their features in order "
                   f"(default {CHUNK_SCANS}); the output is the same")
    p.add_argument("--format", choices=sorted(datasets.FORMATS),
                   help="input format, if guessing from the file is wrong")
    add_bag_options(p)
    p.add_argument("--frame", choices=("sensor", "world"), default="sensor",
                   help="sensor: positions in each scan's frame (default); world: also "
                   "x_world, y_world and the pose of each scan (the log must have poses)")
    p.add_argument("--start", type=int, default=0, metavar="I",
                   help="first scan to use (default 0); scans keep their index in the log")
    p.add_argument("--max-scans", type=positive_int, metavar="N",
                   help="use at most N scans (default: all)")
    p.add_argument("--every", type=positive_int, default=1, metavar="N",
                   help="use every N-th scan (default 1: all)")
    p.add_argument("--skip-bad", action="store_true",
                   help="skip malformed records and scans the detector fails on, list them "
                   "at the end (and in the output's metadata), keep going")
    p.add_argument("--workers", type=positive_int, default=1, metavar="N",
                   help="processes extracting in parallel (default 1); output is identical")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, notes or summary")
    add_config_options(p)
    p.set_defaults(run=run)
    return p


def load_config(path) -> Config:
    """A :class:`~lidarfeat.Config` from a TOML file of its fields (None: the defaults).

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "c.toml")
    >>> with open(p, "w") as f:
    ...     _ = f.write("min_isotropy = 0.1\\nscales = [0.3, 0.6]\\n")
    >>> load_config(p).scales
    (0.3, 0.6)
    """
    if path is None:
        return Config()
    return Config.from_mapping(read_toml(path), source=str(path))


def check_not_input(output, *inputs) -> None:
    """Raise ValueError if `output` is one of the `inputs` (after resolving links).

    Examples
    --------
    >>> check_not_input("a/../log.csv", "log.csv")
    Traceback (most recent call last):
    ...
    ValueError: a/../log.csv: is the input file; writing it would destroy the input
    """
    out = Path(output)
    for path in inputs:
        path = Path(path)
        same = (out.resolve() == path.resolve()
                or (out.exists() and path.exists() and os.path.samefile(out, path)))
        if same:
            raise ValueError(f"{output}: is the input file; writing it would destroy the input")


def progress_bar(total=None, *, desc: str, quiet: bool = False, **options):
    """A tqdm bar on standard error, silent with `quiet` or when standard error is no terminal.

    Examples
    --------
    >>> with progress_bar(3, desc="scans", quiet=True) as bar:
    ...     bar.update(3)
    """
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr, dynamic_ncols=True,
                disable=quiet or not sys.stderr.isatty(), **options)


def run(args) -> int:
    """Run ``lidarfeat extract``; returns the exit status (2 on bad input)."""
    try:
        config = config_from(args)
        if args.start < 0:
            raise ValueError(f"--start must be >= 0, got {args.start}")
        dask = fleet.parse_dask(args.dask)
        jobs = _jobs(args)
    except (ValueError, ImportError, OSError) as exc:
        return _fail(exc)
    if len(jobs) == 1 and dask is None:
        return _run_one(args, config, *jobs[0])
    # Many logs (or Dask): one task per log, each writing its own output; on Dask,
    # the chunks of a long log may be tasks too (see _extract_on).
    planned = {out for _, out in jobs}
    writers.PLANNED.update(planned)
    start = time.perf_counter()
    with progress_bar(len(jobs), desc="tasks", quiet=args.quiet, unit="task") as bar:
        try:
            with fleet.cluster(dask) as client:
                chunk = None
                if client is not None:
                    client.subscribe_topic(CHUNK_TOPIC, functools.partial(_chunk_event, bar))
                    # Long logs are split only when the logs alone leave worker
                    # threads idle: a chunk's scans cost their transfer, which
                    # pays only on a thread that would have nothing else to do.
                    if len(jobs) < sum(client.nthreads().values()):
                        chunk = args.chunk_scans
                tasks = [(args, config, log, out, client is not None, chunk)
                         for log, out in jobs]
                results, failures = fleet.run_tasks(_log_task, tasks, client=client, bar=bar)
        except (ValueError, ImportError, OSError) as exc:
            return _fail(exc)
        finally:
            writers.PLANNED.difference_update(planned)
    for _, (_, _, notes, _) in results if not args.quiet else ():
        for line in notes:
            print(f"lidarfeat: {line}", file=sys.stderr)
    for (_, _, log, *_), message in failures:
        print(f"lidarfeat: error: {fleet.about(log, message)}", file=sys.stderr)
    if not args.quiet:
        n_scans = sum(r[0] for _, r in results)
        n_features = sum(r[1] for _, r in results)
        split = [r[3] for _, r in results if r[3]]
        split = f" ({len(split)} in {sum(split)} chunks)" if split else ""
        print(f"lidarfeat: {len(results)} of {len(jobs)} logs{split}, {n_scans} scans, "
              f"{n_features} features -> {args.output} ({time.perf_counter() - start:.1f} s)",
              file=sys.stderr)
    return 1 if failures else 0


def _bag_format(args, output) -> str | None:
    if args.output_format is not None:
        return args.output_format
    return "ros1" if output and Path(output).suffix.lower() == ".bag" else None


def _jobs(args) -> list:
    """(input, output) per log; every output checked before anything runs."""
    inputs = list(args.input)
    if len(inputs) == 1 and not (args.output and Path(args.output).is_dir()
                                 and _bag_format(args, args.output) not in ("ros2", "ros2-mcap")):
        outputs = [args.output]
    else:
        if args.output is None or args.output == "-":
            raise ValueError("several logs need -o FOLDER: each log's output is written "
                             "there, named after the log")
        folder = Path(args.output)
        if not folder.is_dir():
            raise ValueError(f"{args.output}: several logs need -o FOLDER, a folder that "
                             "exists: each log's output is written there, named after the log")
        suffix = "" if args.output_format in ("ros2", "ros2-mcap") else f".{args.output_ext}"
        outputs = [str(folder / (fleet.output_name(log) + suffix)) for log in inputs]
        repeated = {o for o in outputs if outputs.count(o) > 1}
        if repeated:
            raise ValueError(f"two logs would write {sorted(repeated)[0]}: give logs of "
                             "different names")
    for log, out in zip(inputs, outputs):
        _check_output(args, log, out)
    return list(zip(inputs, outputs))


def _check_output(args, log, output) -> None:
    bag_format = _bag_format(args, output)
    if output is not None and output != "-":
        check_not_input(output, log)
        cls = FeatureBagWriter if bag_format else writers.writer_for(output)
        cls.check_available()  # a missing extra is said before the log is read
        if bag_format:
            folder = Path(output).resolve().parent
            if not folder.is_dir():
                raise ValueError(f"{output}: output folder {folder} does not exist")
            if bag_format != "ros1" and Path(output).exists() and not Path(output).is_dir():
                raise ValueError(f"{output}: exists and is a file; a ROS 2 bag is a folder")
        else:
            writers.check_output_file(output)
        if cls.sidecar:
            check_not_input(writers.sidecar_path(output), log)
            writers.check_output_file(writers.sidecar_path(output))
    elif bag_format is not None:
        raise ValueError("--output-format needs -o: the bag's file or folder")


def _log_task(task) -> tuple[int, int, list, int]:
    """One log of many, as a task (maybe on a Dask worker): scans and features written, the
    library's notes (what a loader inferred), for the caller to print, and the chunks it
    was split into (0: none)."""
    args, config, log, output, remote, chunk = task
    with _notes() as notes:
        # On a Dask worker, the cluster runs the logs, and the chunks of a long
        # one, in parallel: one process each.
        out, _, _, chunks = _extract_log(args, config, log, output, quiet=True, chunk=chunk,
                                         workers=1 if remote else args.workers)
    return out.n_scans, out.n_features, notes, chunks


@contextlib.contextmanager
def _notes():
    """The library's warnings while the block runs, as a list of text lines, and only there."""
    notes = _Notes()
    package = logging.getLogger("lidarfeat")
    # The notes are the task's alone while it runs (a Dask worker logs its own way).
    saved = package.handlers, package.propagate
    package.handlers, package.propagate = [notes], False
    try:
        yield notes.lines
    finally:
        package.handlers, package.propagate = saved


class _Notes(logging.Handler):
    """Keeps the library's warnings of one task as text."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


def _run_one(args, config, log, output) -> int:
    """One log, with its progress bar and report; the exit status."""
    start = time.perf_counter()
    try:
        out, source, failed, _ = _extract_log(args, config, log, output, workers=args.workers,
                                           quiet=args.quiet)
    except BrokenPipeError:
        raise  # the command line's own handler tells standard output from a pipe given -o
    except (ValueError, ImportError, OSError) as exc:  # FormatError is a ValueError
        return _fail(exc)
    except ExtractError as exc:
        print(f"lidarfeat: error: {exc}", file=sys.stderr)
        return 1
    _report_skipped(source, failed)
    if not args.quiet:
        where = output if output not in (None, "-") else "standard output"
        print(f"lidarfeat: {out.n_scans} scans, {out.n_features} features -> {where} "
              f"({time.perf_counter() - start:.1f} s)", file=sys.stderr)
    return 0


def _extract_log(args, config, path, output, *, workers: int, quiet: bool,
                 chunk: int | None = None):
    """Extract one log into `output`; the writer, the log, the scans that failed and the
    chunks it was split into (0: none).

    With `chunk`, in a task on a Dask worker: a log of more than `chunk`
    scans to use (or of a length not known up front) is extracted in chunks
    of `chunk` scans, each a task of the cluster (:func:`_extract_on`).

    Raises ValueError (FormatError) for bad input, ExtractError for a scan
    the detector fails on without ``--skip-bad``, ChunkError for a chunk's
    failed task.
    """
    bag_format = _bag_format(args, output)
    options = {"skip_bad": args.skip_bad, **bag_options(args)}
    fmt = args.format or datasets.guess_format(path)
    if fmt != "rosbag" and (len(options) > 1 or bag_format):
        raise ValueError("--topic, --ros-distro, --merge-fragments and ROS bag output apply to "
                         "ROS bag inputs only")
    log = datasets.open(path, format=fmt, **options)
    picked = _picked(log, args, path)
    provenance = {"input": str(Path(path).resolve()), "input_format": fmt,
                  "config": dataclasses.asdict(config),
                  "options": {"start": args.start, "max_scans": args.max_scans,
                              "every": args.every, "topic": args.topic,
                              "skip_bad": args.skip_bad}}
    world = args.frame == "world"
    failed = []
    bar = progress_bar(len(picked) if picked is not None else None, desc="extract",
                       quiet=quiet, unit="scan")
    stop = None if args.max_scans is None else args.start + args.max_scans * args.every
    scans = itertools.islice(enumerate(log), args.start, stop, args.every)
    split = chunk is not None and (picked is None or len(picked) > chunk)
    results = _extract_on(scans, config, chunk) if split else _extract_all(scans, config, workers)
    # closing(): an error raised in the loop must stop the worker pool at
    # once, not whenever the suspended generator happens to be collected.
    with contextlib.closing(results), bar, writers.feature_output(
            output, world=world, provenance=provenance, source=log,
            bag_format=bag_format) as out:
        for index, stamp, pose, feats, error in results:
            bar.update()
            if error is not None:
                if not args.skip_bad:
                    raise ExtractError(f"scan {index}: extract failed: {error} (--skip-bad "
                                       "skips the scans the detector fails on)")
                failed.append(f"scan {index}: extract failed: {error}")
                out.skip(index, f"extract failed: {error}")
                continue
            if world and pose is None:
                raise ValueError(f"{path}: scan {index} has no reference pose; "
                                 "--frame world needs a log with poses")
            out.write(index, stamp, feats, pose)
        if not (out.n_scans or out.skipped or split or log.n_bad):
            # Before the output is committed: a file without scans (only odometry,
            # another format) is the wrong input far more often than an empty log.
            # (With --skip-bad, a log whose every scan is damaged says so below.)
            raise ValueError(f"{path}: no scans in the log")
        out.provenance["skipped_records"] = {"count": log.n_bad,
                                             "first": [str(e) for e in log.bad]}
    # Every scan read is a row of a chunk, written or skipped.
    return out, log, failed, -(-(out.n_scans + len(out.skipped)) // chunk) if split else 0


def _fail(exc) -> int:
    print(f"lidarfeat: error: {exc}", file=sys.stderr)
    return 2


def _picked(log, args, path) -> range | None:
    """The indices of the scans to use, where the log's length is known."""
    try:
        n = len(log)
    except TypeError:
        return None
    if args.start and args.start >= n:
        raise ValueError(f"--start {args.start}: {path} has scans 0..{n - 1}")
    picked = range(args.start, n, args.every)
    return picked if args.max_scans is None else picked[:args.max_scans]


def _report_skipped(log, failed) -> None:
    if failed:
        print(f"lidarfeat: skipped {len(failed)} scan(s) the detector failed on:",
              file=sys.stderr)
        for line in failed:
            print(f"  {line}", file=sys.stderr)
    if not log.n_bad:
        return
    print(f"lidarfeat: skipped {log.n_bad} bad record(s):", file=sys.stderr)
    for err in log.bad:
        print(f"  {err}", file=sys.stderr)
    if log.n_bad > len(log.bad):
        print(f"  ... and {log.n_bad - len(log.bad)} more", file=sys.stderr)


# -- extraction, in this process or in a pool ------------------------------------------

_worker_config = None


def _init_worker(config, parent: int) -> None:
    global _worker_config
    _worker_config = config
    # The parent alone handles Ctrl-C and SIGTERM (lidarfeat.cli.interrupts):
    # it kills the workers, which must not run the handler inherited through fork.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    # A worker the pool started after the handler's sweep would wait for work
    # for ever: the kernel ends it with the parent.
    end_with_parent(parent)


def _extract_batch(batch, config=None):
    """(index, stamp, pose, features, None) per (index, scan); an error message for a failure.

    One call of :func:`lidarfeat.extract_many` for the batch; if it fails, the
    scans one by one, so that the scan that fails is named and the others kept.
    """
    import lidarfeat

    config = _worker_config if config is None else config
    try:
        batch_features = lidarfeat.extract_many([scan for _, scan in batch], config).features
    except Exception:  # one scan of the batch: found below
        return [_extract_scan(index, scan, config) for index, scan in batch]
    return [(index, scan.stamp, scan.pose, feats, None)
            for (index, scan), feats in zip(batch, batch_features)]


def _extract_scan(index, scan, config):
    """:func:`_extract_batch`'s row of one scan, by :func:`lidarfeat.extract`."""
    import lidarfeat

    try:
        return index, scan.stamp, scan.pose, lidarfeat.extract(scan, config), None
    except Exception as exc:  # reported with the scan index, the pool must not die
        return index, scan.stamp, scan.pose, None, f"{type(exc).__name__}: {exc}"


def _batches(items, size):
    it = iter(items)
    while batch := list(itertools.islice(it, size)):
        yield batch


def _extract_all(scans, config, workers: int):
    """(index, stamp, pose, features, error) for each (index, scan), in order."""
    scans = iter(scans)
    # The first batch runs here in any case: it compiles the detector's numba
    # kernels, which forked workers then inherit instead of compiling each.
    # It is small, so that the progress bar moves as soon as they are ready.
    yield from _extract_batch(list(itertools.islice(scans, CHUNK)), config)
    if workers == 1:
        for batch in _batches(scans, BATCH):
            yield from _extract_batch(batch, config)
        return
    batches = _batches(scans, CHUNK)
    # apply_async with a bounded queue rather than Pool.imap: imap reads its
    # whole input ahead, which would pull a long log into memory.
    with multiprocessing.get_context().Pool(workers, _init_worker,
                                            (config, os.getpid())) as pool:
        pending = collections.deque()
        for batch in batches:
            pending.append(pool.apply_async(_extract_batch, (batch,)))
            if len(pending) >= 2 * workers:
                yield from pending.popleft().get()
        while pending:
            yield from pending.popleft().get()


#: The Dask event topic of the chunks' tasks: "planned" as each is submitted, "done" as its
#: rows are written, for the progress bar of the client that started the run.
CHUNK_TOPIC = "lidarfeat-extract-chunks"


def _chunk_event(bar, event) -> None:
    """Count a chunk's task on the progress bar (a Dask event of :data:`CHUNK_TOPIC`)."""
    if event[1] == "planned":
        bar.total += 1
        bar.refresh()
    else:
        bar.update()


def _extract_on(scans, config, size: int):
    """As :func:`_extract_all`, in a task on a Dask worker, with chunks of `size` scans as
    tasks of the cluster.

    This task reads the log, once, as a CARMEN log must be read (in order),
    and sends each chunk's scans to a task of its own; it writes the rows
    as they come back, in order. A task reading its chunk itself would
    parse the whole log up to it first, and the survey of the log (its
    no-return threshold) again. A few chunks per worker are under way at a
    time, so that memory stays bounded however long the log.
    """
    distributed = require("distributed", "dask", "running on a Dask cluster")
    worker = distributed.get_worker()
    # worker_client: this task leaves its worker's pool of threads (it secedes),
    # so that it holds no thread slot that chunks or other logs could use.
    with distributed.worker_client() as client:
        ahead = 2 * max(1, sum(client.nthreads().values()))
        # Not on this worker, unless it is the only one: parsing here holds
        # Python's lock, which starves this worker's own transfers and the
        # chunks' Python parts (measured: 7.3 s instead of 10.4 s for
        # freiburg-079 on two workers).
        others = [w for w in client.nthreads() if w != worker.address] or None
        pending = collections.deque()

        def rows(first, last, future):
            try:
                done = future.result()
            except Exception as exc:  # noqa: BLE001: the task's, whatever it was
                raise ChunkError(f"scans {first}-{last}: {type(exc).__name__}: "
                                 f"{exc}") from None
            worker.log_event(CHUNK_TOPIC, "done")
            return done

        for batch in _batches(scans, size):
            future = client.submit(_extract_batch, batch, config, pure=False, workers=others)
            pending.append((batch[0][0], batch[-1][0], future))
            worker.log_event(CHUNK_TOPIC, "planned")
            if len(pending) >= ahead:
                yield from rows(*pending.popleft())
        while pending:
            yield from rows(*pending.popleft())
