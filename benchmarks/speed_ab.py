"""Side-by-side speed of this checkout's detector against another commit's, in one process.

The machine is shared and its speed drifts by tens of percent within an
hour, so two timings taken apart compare badly. This script extracts the
``lidarfeat`` package of a git revision into a temporary folder under
another name, loads the log with each version's own loader, and times the
two pipelines scan by scan, alternating, on one core. It prints each
version's median time per scan, the ratio of the medians and the median of
the per-scan ratios (new / base), and whether the features are identical.

Run::

    python benchmarks/speed_ab.py --base HEAD~1 [--log intel-corrected.log.gz]
"""

from __future__ import annotations

# First: speed.py sets the thread pools to one thread before numpy and
# numba are imported, and times scans the same way here.
from speed import ROOT, pin_to_one_core, time_scans  # isort: skip

import argparse  # noqa: E402
import importlib  # noqa: E402
import io  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tarfile  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import lidarfeat  # noqa: E402
import lidarfeat.datasets  # noqa: E402

REPO = ROOT
REPEATS = 5


def base_package(rev: str, folder: Path):
    """The ``lidarfeat`` package of git revision `rev`, imported as ``lidarfeat_base``."""
    # Revisions before the move to the src/ layout keep the package at the top.
    listed = subprocess.run(["git", "-C", str(REPO), "ls-tree", "--name-only", rev, "src/"],
                            check=True, capture_output=True, text=True).stdout.split()
    package = "src/lidarfeat" if "src/lidarfeat" in listed else "lidarfeat"
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, package],
                             check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    (folder / package).rename(folder / "lidarfeat_base")
    sys.path.insert(0, str(folder))
    module = importlib.import_module("lidarfeat_base")
    importlib.import_module("lidarfeat_base.datasets")
    return module


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--base", default="HEAD~1", help="git revision to compare with")
    p.add_argument("--log", default="intel-corrected.log.gz")
    p.add_argument("--data", default=os.environ.get(
        "LIDARFEAT_DATA", str(REPO.parent / "shared" / "datasets")))
    p.add_argument("--every", type=int, default=1, help="time every n-th scan")
    args = p.parse_args(argv)
    path = Path(args.data) / args.log
    if not path.is_file():
        print(f"speed_ab: no log at {path}", file=sys.stderr)
        return 2
    pinned = pin_to_one_core()
    with tempfile.TemporaryDirectory() as tmp:
        try:
            base = base_package(args.base, Path(tmp))
        except subprocess.CalledProcessError as exc:
            print(f"speed_ab: git archive {args.base} failed: {exc.stderr.decode().strip()}",
                  file=sys.stderr)
            return 2
        new_scans = list(lidarfeat.datasets.open(path))[::args.every]
        base_scans = list(base.datasets.open(path))[::args.every]
        for scan_new, scan_base in zip(new_scans[:20], base_scans[:20]):  # compile, warm up
            lidarfeat.extract(scan_new)
            base.extract(scan_base)
        t_new, t_base, same = [], [], 0
        for scan_new, scan_base in zip(new_scans, base_scans):
            t_base.append(time_scans([scan_base], None, REPEATS, base.extract)[0])
            t_new.append(time_scans([scan_new], None, REPEATS, lidarfeat.extract)[0])
            a, b = base.extract(scan_base), lidarfeat.extract(scan_new)
            same += bool(np.array_equal(a.xy, b.xy) and np.array_equal(a.cov, b.cov))
    t_new, t_base = np.array(t_new) * 1e6, np.array(t_base) * 1e6
    print(f"{args.log}: {len(t_new)} scans, median of {REPEATS} runs per scan, {pinned}")
    print(f"  base {args.base:>12}  median {np.median(t_base):7.1f} us")
    print(f"  this checkout       median {np.median(t_new):7.1f} us")
    print(f"  ratio of medians {np.median(t_new) / np.median(t_base):.3f}, "
          f"median per-scan ratio {np.median(t_new / t_base):.3f} (new / base)")
    print(f"  identical features on {same} of {len(t_new)} scans")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
