"""Scans per second of ``lidarfeat.extract_many`` with 1 and 2 worker threads.

Loads every scan of a log (Intel by default), compiles the kernels with a
first call, then times ``extract_many`` over the whole log with each
worker count in alternating rounds (the machine is shared: both counts see
the same load), and prints the median and best scans per second of each
and the ratio of the two. The 2-worker figure needs two free cores; on a
loaded machine it measures the cores the others leave.

Run::

    python benchmarks/throughput.py [--rounds 7] [--log intel-corrected.log.gz]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import lidarfeat
import lidarfeat.datasets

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
    args = p.parse_args(argv)
    path = Path(args.data) / args.log
    if not path.is_file():
        print(f"throughput: no log at {path}", file=sys.stderr)
        return 2
    scans = list(lidarfeat.datasets.open(path)) * args.repeat
    lidarfeat.extract_many(scans[:20], workers=2)  # compile
    rates = {w: [] for w in WORKERS}
    for _ in range(args.rounds):
        for w in WORKERS:
            start = time.perf_counter()
            lidarfeat.extract_many(scans, workers=w)
            rates[w].append(len(scans) / (time.perf_counter() - start))
    print(f"extract_many on {args.log} x {args.repeat} ({len(scans)} scans), "
          f"{platform.machine()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f}, {args.rounds} alternating rounds")
    for w in WORKERS:
        print(f"  {w} worker(s): median {statistics.median(rates[w]):8.0f} scans/s, "
              f"best {max(rates[w]):8.0f}")
    print(f"  2 / 1 workers: ratio of medians "
          f"{statistics.median(rates[2]) / statistics.median(rates[1]):.2f}, "
          f"of bests {max(rates[2]) / max(rates[1]):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
