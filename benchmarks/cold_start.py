"""Cold and warm start of the command line: ``lidarfeat demo --scans 2``, timed as a user sees it.

A fresh install has no compiled kernels: the first run compiles them
(numba, ``cache=True``) and later runs load them from the cache. On two or
more cores a second process compiles the later stages meanwhile
(``lidarfeat._compile_helper``). This script runs the demo in a new process
with an empty cache folder (``NUMBA_CACHE_DIR``), as on a fresh clone, once
as a user gets it and once with the helper off
(``LIDARFEAT_COMPILE_HELPER=0``), then again with a cache filled, and
prints the wall-clock times and the ratio, interleaving the rounds so that
all see the same load on a shared machine.

Run::

    python benchmarks/cold_start.py [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run_demo(cache: Path, folder: Path, helper: bool = True) -> float:
    """Seconds that ``lidarfeat demo --scans 2`` takes with numba's cache in `cache`."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache),
           "LIDARFEAT_COMPILE_HELPER": "1" if helper else "0"}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "lidarfeat", "demo", "--scans", "2", "-o",
                    str(folder / "demo.png")], cwd=folder, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=3,
                   help="cold and warm runs, interleaved (default 3)")
    args = p.parse_args(argv)
    cold, alone, warm = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.rounds):
            cold.append(run_demo(Path(tmp) / f"cache{i}", Path(tmp)))
            alone.append(run_demo(Path(tmp) / f"alone{i}", Path(tmp), helper=False))
            warm.append(run_demo(Path(tmp) / f"cache{i}", Path(tmp)))
            print(f"round {i + 1}: cold {cold[-1]:5.1f} s, cold without the helper "
                  f"{alone[-1]:5.1f} s, warm {warm[-1]:4.1f} s", flush=True)
    print(f"lidarfeat demo --scans 2 on {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}: {args.rounds} rounds")
    print(f"  cold start (empty kernel cache): median {statistics.median(cold):5.1f} s "
          f"(min {min(cold):.1f}, max {max(cold):.1f})")
    print(f"  cold start, helper off:          median {statistics.median(alone):5.1f} s "
          f"(min {min(alone):.1f}, max {max(alone):.1f}); ratio of medians "
          f"{statistics.median(cold) / statistics.median(alone):.2f}")
    print(f"  warm start (kernels cached):     median {statistics.median(warm):5.1f} s "
          f"(min {min(warm):.1f}, max {max(warm):.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
