"""Fuzzing: hostile scans through the detector and damaged logs through the readers, failures by kind.

Runs :func:`fuzz_scans.fuzz_scans` (scans a real sensor or a careless
caller can produce: NaN, infinite, negative, huge and tiny ranges,
near-duplicate bearings, dense scans, odd dtypes and layouts) and
:func:`fuzz_logs.fuzz_logs` (logs built from real lines, then damaged),
and prints what failed, by kind. A failure is anything but a documented
error naming its argument, file or line: an exception of another type, a
NaN in the output, a covariance that is not positive definite, a reading
that a damaged log turned into silently wrong data. Exit status 1 when
anything failed.

Run::

    python benchmarks/fuzz.py [--scans 100000] [--logs 10000] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import time

from fuzz_logs import fuzz_logs  # noqa: E402  (beside this script)
from fuzz_scans import fuzz_scans  # noqa: E402


def _report(what: str, n: int, failures, seconds: float) -> int:
    total = sum(failures.values())
    print(f"{what}: {n} in {seconds:.0f} s, {total} failures")
    for kind, count in failures.most_common():
        print(f"  {count:6d}  {kind}")
    return total


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scans", type=int, default=100_000, help="hostile scans (default 100000)")
    p.add_argument("--logs", type=int, default=10_000, help="damaged logs (default 10000)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    failed = 0
    for what, n, run in (("scans", args.scans, fuzz_scans), ("logs", args.logs, fuzz_logs)):
        if n > 0:
            start = time.perf_counter()
            failures = run(n, args.seed)
            failed += _report(what, n, failures, time.perf_counter() - start)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
