"""``lidarfeat extract``: features of every scan of a log, to CSV, JSON Lines, Parquet or NPZ."""

from __future__ import annotations

import argparse
import collections
import itertools
import multiprocessing
import os
import signal
import sys
import time
import tomllib
from pathlib import Path

from .. import datasets, writers
from ..config import Config
from .arguments import positive_int

__all__ = ["add_parser", "run"]

#: Scans sent to a worker at a time: enough to amortise the pickling, few
#: enough that the progress bar moves.
CHUNK = 16


class ExtractError(Exception):
    """The detector failed on one scan (a bug, not bad input)."""


def add_parser(sub) -> argparse.ArgumentParser:
    """Add the ``extract`` sub-command to `sub` (from ``add_subparsers``)."""
    p = sub.add_parser(
        "extract", help="extract the features of every scan of a log",
        description="Extract structure-tensor features from every scan of a 2D LIDAR log. "
        "The input format (CARMEN, Victoria Park, ROS bag, .npz, .csv) is guessed from "
        "the file; the output format comes from the extension of -o (.csv, .jsonl, "
        ".parquet, .npz), CSV on standard output without -o. Output appears only when "
        "complete. Exit status 2 on bad input.")
    p.add_argument("input", help="log file, or rosbag2 folder")
    p.add_argument("-o", "--output", help="output file (.csv, .jsonl, .parquet, .npz); "
                   "default: CSV on standard output")
    p.add_argument("--format", choices=sorted(datasets.FORMATS),
                   help="input format, if guessing from the file is wrong")
    p.add_argument("--topic", help="LaserScan topic of a ROS bag (default: the only one)")
    p.add_argument("--every", type=positive_int, default=1, metavar="N",
                   help="use every N-th scan (default 1: all)")
    p.add_argument("--config", metavar="FILE", help="TOML file setting detector parameters "
                   "(any field of lidarfeat.Config)")
    p.add_argument("--skip-bad", action="store_true",
                   help="skip malformed records, report them at the end, keep going")
    p.add_argument("--workers", type=positive_int, default=1, metavar="N",
                   help="processes extracting in parallel (default 1); output is identical")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, notes or summary")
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
    try:
        with open(path, "rb") as f:
            values = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read config: {exc.strerror}") from None
    return Config.from_mapping(values, source=str(path))


def run(args) -> int:
    """Run ``lidarfeat extract``; returns the exit status (2 on bad input)."""
    try:
        config = load_config(args.config)
        if args.output is not None and args.output != "-":
            writers.writer_for(args.output)
            folder = Path(args.output).resolve().parent
            if not folder.is_dir():
                raise ValueError(f"{args.output}: output folder {folder} does not exist")
        options = {"skip_bad": args.skip_bad}
        if args.topic is not None:
            options["topic"] = args.topic
        fmt = args.format or datasets.guess_format(args.input)
        if args.topic is not None and fmt != "rosbag":
            raise ValueError("--topic applies to ROS bags only")
        log = datasets.open(args.input, format=fmt, **options)
        total = _length(log, args.every)
    except (ValueError, ImportError, OSError) as exc:
        return _fail(exc)
    progress = _Progress(total, enabled=not args.quiet and sys.stderr.isatty())
    start = time.perf_counter()
    try:
        with writers.feature_output(args.output) as out:
            scans = itertools.islice(enumerate(log), 0, None, args.every)
            for index, stamp, feats in _extract_all(scans, config, args.workers):
                out.write(index, stamp, feats)
                progress.update()
    except BrokenPipeError:
        # The reader of standard output went away (e.g. ``| head``): stop quietly,
        # and keep Python from failing again when it flushes stdout at exit.
        progress.close()
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except (ValueError, ImportError, OSError) as exc:  # FormatError is a ValueError
        progress.close()
        return _fail(exc)
    except ExtractError as exc:
        progress.close()
        print(f"lidarfeat: error: {exc}", file=sys.stderr)
        return 1
    progress.close()
    _report_skipped(log)
    if not args.quiet:
        where = args.output if args.output not in (None, "-") else "standard output"
        print(f"lidarfeat: {out.n_scans} scans, {out.n_features} features -> {where} "
              f"({time.perf_counter() - start:.1f} s)", file=sys.stderr)
    return 0


def _fail(exc) -> int:
    print(f"lidarfeat: error: {exc}", file=sys.stderr)
    return 2


def _length(log, every: int) -> int | None:
    try:
        n = len(log)
    except TypeError:
        return None
    return (n + every - 1) // every


def _report_skipped(log) -> None:
    if not log.n_bad:
        return
    print(f"lidarfeat: skipped {log.n_bad} bad record(s):", file=sys.stderr)
    for err in log.bad:
        print(f"  {err}", file=sys.stderr)
    if log.n_bad > len(log.bad):
        print(f"  ... and {log.n_bad - len(log.bad)} more", file=sys.stderr)


# -- extraction, in this process or in a pool ------------------------------------------

_worker_config = None


def _init_worker(config) -> None:
    global _worker_config
    _worker_config = config
    # The parent alone handles Ctrl-C and SIGTERM (lidarfeat.cli.interrupts):
    # it kills the workers, which must not run the handler inherited through fork.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _extract_batch(batch, config=None):
    """Features of each (index, scan); an error message instead for a failing scan."""
    import lidarfeat

    config = _worker_config if config is None else config
    out = []
    for index, scan in batch:
        try:
            out.append((index, scan.stamp, lidarfeat.extract(scan, config), None))
        except Exception as exc:  # reported with the scan index, the pool must not die
            out.append((index, scan.stamp, None, f"{type(exc).__name__}: {exc}"))
    return out


def _unpack(results):
    for index, stamp, feats, error in results:
        if error is not None:
            raise ExtractError(f"scan {index}: extract failed: {error}")
        yield index, stamp, feats


def _batches(items, size):
    it = iter(items)
    while batch := list(itertools.islice(it, size)):
        yield batch


def _extract_all(scans, config, workers: int):
    """(index, stamp, features) for each (index, scan), in order."""
    batches = _batches(scans, CHUNK)
    # The first batch runs here in any case: it compiles the detector's numba
    # kernels, which forked workers then inherit instead of compiling each.
    yield from _unpack(_extract_batch(next(batches, []), config))
    if workers == 1:
        for batch in batches:
            yield from _unpack(_extract_batch(batch, config))
        return
    # apply_async with a bounded queue rather than Pool.imap: imap reads its
    # whole input ahead, which would pull a long log into memory.
    with multiprocessing.get_context().Pool(workers, _init_worker, (config,)) as pool:
        pending = collections.deque()
        for batch in batches:
            pending.append(pool.apply_async(_extract_batch, (batch,)))
            if len(pending) >= 2 * workers:
                yield from _unpack(pending.popleft().get())
        while pending:
            yield from _unpack(pending.popleft().get())


class _Progress:
    """Scans done and scans/s on standard error, redrawn at most 10 times a second."""

    def __init__(self, total: int | None, enabled: bool):
        self.total, self.enabled = total, enabled
        self.done = 0
        self.start = self.last = time.perf_counter()

    def update(self) -> None:
        self.done += 1
        now = time.perf_counter()
        if self.enabled and (now - self.last >= 0.1 or self.done == self.total):
            self.last = now
            rate = self.done / max(now - self.start, 1e-9)
            of = f"/{self.total}" if self.total is not None else ""
            sys.stderr.write(f"\rextract: {self.done}{of} scans, {rate:.1f} scans/s")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled and self.done:
            sys.stderr.write("\n")
            sys.stderr.flush()
