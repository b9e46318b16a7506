"""Cold and warm start of the command line: ``lidarfeat demo --scans 2``, timed as a user sees it.

A fresh install has no compiled kernels: the first run compiles them
(numba, ``cache=True``) and later runs load them from the cache. This
script runs the demo in a new process with an empty cache folder
(``NUMBA_CACHE_DIR``), as on a fresh clone, then again with the cache it
filled, and prints the wall-clock times, interleaving the cold and warm
rounds so that both see the same load on a shared machine.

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


def run_demo(cache: Path, folder: Path) -> float:
    """Seconds that ``lidarfeat demo --scans 2`` takes with numba's cache in `cache`."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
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
    cold, warm = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.rounds):
            cache = Path(tmp) / f"cache{i}"
            cold.append(run_demo(cache, Path(tmp)))
            warm.append(run_demo(cache, Path(tmp)))
            print(f"round {i + 1}: cold {cold[-1]:5.1f} s, warm {warm[-1]:4.1f} s", flush=True)
    print(f"lidarfeat demo --scans 2 on {platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}: {args.rounds} rounds")
    print(f"  cold start (empty kernel cache): median {statistics.median(cold):5.1f} s "
          f"(min {min(cold):.1f}, max {max(cold):.1f})")
    print(f"  warm start (kernels cached):     median {statistics.median(warm):5.1f} s "
          f"(min {min(warm):.1f}, max {max(warm):.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
