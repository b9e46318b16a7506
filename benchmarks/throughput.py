"""Scans per second of ``lidarfeat.extract_many`` with 1 and 2 worker threads, and of many logs on Dask.

Loads every scan of a log (Intel by default), compiles the kernels with a
first call, then times ``extract_many`` over the whole log with each
worker count in alternating rounds (the machine is shared: both counts see
the same load), and prints the median and best scans per second of each
and the ratio of the two. The 2-worker figure needs two free cores; on a
loaded machine it measures the cores the others leave. In the same rounds
it times the compiled core alone (``pipeline._detect_many``) on the two
halves of the scans, on two threads and one after the other: the scaling
the machine allows, which ``extract_many`` can approach but not pass.

``--dask-logs N`` (default 8) then times ``lidarfeat extract`` over N
copies of the log, one output each, run one after the other in one
process and as tasks on a 2-worker Dask ``LocalCluster`` (``--dask
local:2``; the cluster's start-up is included), and checks that the
outputs are byte-identical.

``--long-log LOG`` (default freiburg-079-corrected.log.gz; ``none`` skips
it) then times what one long log costs: the loader's first pass over it
(its survey), the parsing of its scans, their detection and their CSV,
per scan; and ``lidarfeat extract`` of that log alone on a 2-worker Dask
cluster, as one task (``--chunk-scans`` the length of the log) and in chunks
of the default size, in alternating rounds, checking that the outputs are
byte-identical.

Run::

    python benchmarks/throughput.py [--rounds 7] [--log intel-corrected.log.gz] [--dask-logs 8]
                                    [--long-log freiburg-079-corrected.log.gz]
"""

from __future__ import annotations

import argparse
import io
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import lidarfeat
import lidarfeat.datasets
from lidarfeat import pipeline
from lidarfeat.params import params_of

ROOT = Path(__file__).resolve().parents[1]
WORKERS = (1, 2)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--log", default="intel-corrected.log.gz")
    p.add_argument("--data", default=os.environ.get(
        "LIDARFEAT_DATA", str(ROOT.parent / "shared" / "datasets")))
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--repeat", type=int, default=3,
                   help="passes over the log per timed round (default 3)")
    p.add_argument("--dask-logs", type=int, default=8,
                   help="copies of the log for the Dask comparison (0: skip it)")
    p.add_argument("--long-log", default="freiburg-079-corrected.log.gz",
                   help="log for the chunked-log comparison ('none': skip it)")
    args = p.parse_args(argv)
    path = Path(args.data) / args.log
    if not path.is_file():
        print(f"throughput: no log at {path}", file=sys.stderr)
        return 2
    scans = list(lidarfeat.datasets.open(path)) * args.repeat
    lidarfeat.extract_many(scans[:20], workers=2)  # compile
    core = _core_halves(scans)
    rates = {w: [] for w in WORKERS}
    core_rates = {w: [] for w in WORKERS}
    for _ in range(args.rounds):
        for w in WORKERS:
            start = time.perf_counter()
            lidarfeat.extract_many(scans, workers=w)
            rates[w].append(len(scans) / (time.perf_counter() - start))
            start = time.perf_counter()
            core(w)
            core_rates[w].append(len(scans) / (time.perf_counter() - start))
    print(f"extract_many on {args.log} x {args.repeat} ({len(scans)} scans), "
          f"{platform.machine()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f}, {args.rounds} alternating rounds")
    for w in WORKERS:
        print(f"  {w} worker(s): median {statistics.median(rates[w]):8.0f} scans/s, "
              f"best {max(rates[w]):8.0f}")
    print(f"  2 / 1 workers: ratio of medians "
          f"{statistics.median(rates[2]) / statistics.median(rates[1]):.2f}, "
          f"of bests {max(rates[2]) / max(rates[1]):.2f}")
    print(f"  compiled core alone, two halves on 2 threads / one after the other: ratio of "
          f"medians {statistics.median(core_rates[2]) / statistics.median(core_rates[1]):.2f}, "
          f"of bests {max(core_rates[2]) / max(core_rates[1]):.2f}")
    status = 0
    if args.dask_logs:
        status = many_logs(path, args.dask_logs, len(scans) // args.repeat)
    if args.long_log != "none":
        status = long_log(Path(args.data) / args.long_log, args.rounds) or status
    return status


def _core_halves(scans):
    """A function of the thread count that runs ``pipeline._detect_many`` on the two
    halves of `scans` (inputs gathered beforehand), on that many threads."""
    source = pipeline._Concatenated(scans)
    half = len(scans) // 2
    halves = [source.returns(0, half), source.returns(half, len(scans))]
    fields = tuple(params_of(lidarfeat.Config()))
    pool = ThreadPoolExecutor(2)

    def run(threads: int) -> None:
        if threads == 1:
            for h in halves:
                pipeline._detect_many(*h, fields, None)
        else:
            list(pool.map(lambda h: pipeline._detect_many(*h, fields, None), halves))

    return run


def many_logs(path: Path, n: int, scans_per_log: int) -> int:
    """Time ``lidarfeat extract`` over `n` copies of a log, in one process and on Dask."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        logs = []
        for i in range(n):
            logs.append(tmp / f"log{i}{''.join(path.suffixes)}")
            shutil.copyfile(path, logs[-1])
        seconds = {}
        for name, extra in (("one process", []), ("dask local:2", ["--dask", "local:2"])):
            out = tmp / name.replace(" ", "_").replace(":", "")
            out.mkdir()
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "lidarfeat", "extract", *map(str, logs),
                            "-o", str(out), "-q", *extra], check=True)
            seconds[name] = time.perf_counter() - start
        a, b = (sorted((tmp / d).iterdir()) for d in ("one_process", "dask_local2"))
        same = [x.name for x in a] == [y.name for y in b] and all(
            x.read_bytes() == y.read_bytes() for x, y in zip(a, b))
    total = n * scans_per_log
    print(f"lidarfeat extract over {n} copies of {path.name} ({total} scans)")
    for name, secs in seconds.items():
        print(f"  {name:>13}: {secs:6.1f} s, {total / secs:6.0f} scans/s")
    print(f"  dask / one process: {seconds['one process'] / seconds['dask local:2']:.2f}x "
          f"the throughput; outputs {'byte-identical' if same else 'DIFFER'}")
    return 0 if same else 1


def long_log(path: Path, rounds: int) -> int:
    """Per-scan costs of one long log, and ``lidarfeat extract`` of it on Dask in one task
    and in chunks."""
    from lidarfeat.writers import CsvWriter

    log = lidarfeat.datasets.open(path)
    start = time.perf_counter()
    n = len(log)
    survey = time.perf_counter() - start
    scans = list(log)
    parse = time.perf_counter() - start - survey
    lidarfeat.extract_many(scans[:20])  # compile
    start = time.perf_counter()
    batch = lidarfeat.extract_many(scans)
    detect = time.perf_counter() - start
    writer = CsvWriter(io.BytesIO())
    start = time.perf_counter()
    for i, (scan, feats) in enumerate(zip(scans, batch.features)):
        writer.write(i, scan.stamp, feats)
    writer.close()
    csv = time.perf_counter() - start
    print(f"one long log, {path.name} ({n} scans), ms per scan: survey {survey / n * 1e3:.2f}, "
          f"parse {parse / n * 1e3:.2f}, detect {detect / n * 1e3:.2f}, "
          f"CSV {csv / n * 1e3:.2f}")
    seconds = {"one task": [], "chunks": []}
    chunk = {"one task": ["--chunk-scans", str(n)], "chunks": []}  # the default
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(max(1, rounds // 2)):
            for name in seconds:
                start = time.perf_counter()
                subprocess.run([sys.executable, "-m", "lidarfeat", "extract", str(path), "-o",
                                f"{tmp}/{name.replace(' ', '_')}.csv", "-q", "--dask", "local:2",
                                *chunk[name]],
                               check=True)
                seconds[name].append(time.perf_counter() - start)
        same = all(Path(tmp, f"chunks{end}").read_bytes() == Path(tmp, f"one_task{end}").read_bytes()
                   for end in (".csv", ".csv.meta.json"))
    print(f"lidarfeat extract {path.name} --dask local:2 (cluster start-up included), "
          f"load average {os.getloadavg()[0]:.1f}")
    for name, secs in seconds.items():
        print(f"  {name:>9}: median {statistics.median(secs):6.1f} s, best {min(secs):6.1f} s")
    print(f"  outputs {'byte-identical' if same else 'DIFFER'}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
