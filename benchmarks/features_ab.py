"""Features of this checkout against another commit's, scan by scan: which scans differ.

Extracts the ``lidarfeat`` package of a git revision under another name
(:func:`speed_ab.base_package`) and runs both detectors on every scan of a
log and on the simulated scenes of ``scenes.py`` (offices and parks, 0.5
and 1 degree, three worlds of 30 poses each), with the default
configuration and with ``sparse_objects=True``. Prints, for each source, on
how many scans the features are bitwise identical (positions, covariances,
scales, kinds), and for those that differ the change in feature count and
the largest position shift of the features the two share within 1 cm.

Run::

    python benchmarks/features_ab.py --base main [--log intel-corrected.log.gz]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from scenes import POSES, RESOLUTIONS_DEG, SCENES
from speed_ab import REPO, base_package

import lidarfeat
import lidarfeat.datasets
from lidarfeat import simulate
from lidarfeat.spacing import merge_close_returns


def identical(a, b) -> bool:
    return (np.array_equal(a.xy, b.xy) and np.array_equal(a.cov, b.cov)
            and np.array_equal(a.scale, b.scale) and np.array_equal(a.kind, b.kind))


def compare(pairs, base, config_new, config_base):
    """(scans, identical scans, list of (index, count change, largest shift in metres,
    largest relative change of a covariance entry), differing scans whose returns this
    checkout merges)."""
    n = same = merged = 0
    differ = []
    for index, (scan_new, scan_base) in enumerate(pairs):
        a = base.extract(scan_base, config_base)
        b = lidarfeat.extract(scan_new, config_new)
        n += 1
        if identical(a, b):
            same += 1
            continue
        merged += len(merge_close_returns(scan_new, config_new)[0]) < len(scan_new)
        shift = cov_change = 0.0
        if len(a) and len(b):
            d = np.linalg.norm(a.xy[:, None] - b.xy[None], axis=2)
            nearest = d.argmin(axis=1)
            shared = d[np.arange(len(a)), nearest] < 0.01
            if np.any(shared):
                shift = float(d[np.arange(len(a)), nearest][shared].max())
                ca, cb = a.cov[shared], b.cov[nearest[shared]]
                scale = np.abs(ca).max(axis=(1, 2))[:, None, None]
                cov_change = float((np.abs(cb - ca) / scale).max())
        differ.append((index, len(b) - len(a), shift, cov_change))
    return n, same, differ, merged


def as_base(base, scan):
    """The same scan as the base package's Scan."""
    return base.Scan(ranges=scan.ranges.copy(), angles=scan.angles.copy(),
                     beam=scan.beam.copy(), n_beams=scan.n_beams, angle_min=scan.angle_min,
                     angle_max=scan.angle_max, range_max=scan.range_max)


def scene_scans():
    for _, make_world, noise in SCENES:
        for deg in RESOLUTIONS_DEG:
            for seed in range(3):
                world = make_world(seed)
                poses = simulate.free_poses(world, POSES, seed=seed + 100, clearance=0.8)
                for k, pose in enumerate(poses):
                    yield simulate.scan(world, pose, resolution=np.radians(deg), noise=noise,
                                        rng=seed * 1000 + k)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--base", default="main", help="git revision to compare with")
    p.add_argument("--log", default="intel-corrected.log.gz")
    p.add_argument("--data", default=os.environ.get(
        "LIDARFEAT_DATA", str(REPO.parent / "shared" / "datasets")))
    args = p.parse_args(argv)
    path = Path(args.data) / args.log
    with tempfile.TemporaryDirectory() as tmp:
        try:
            base = base_package(args.base, Path(tmp))
        except subprocess.CalledProcessError as exc:
            print(f"features_ab: git archive {args.base} failed: {exc.stderr.decode().strip()}",
                  file=sys.stderr)
            return 2
        sources = []
        if path.is_file():
            sources.append((args.log, list(lidarfeat.datasets.open(path))))
        else:
            print(f"features_ab: no log at {path}, simulated scenes only", file=sys.stderr)
        sources.append(("simulated scenes", list(scene_scans())))
        for sparse in (False, True):
            for name, scans in sources:
                pairs = ((scan, as_base(base, scan)) for scan in scans)
                n, same, differ, merged = compare(pairs, base, lidarfeat.Config(sparse_objects=sparse),
                                          base.Config(sparse_objects=sparse))
                print(f"{name}, sparse_objects={sparse}: identical on {same} of {n} scans")
                if differ:
                    counts = np.array([d[1] for d in differ])
                    print(f"  the other {len(differ)} ({merged} with returns merged by "
                          f"lidarfeat.spacing): {np.sum(counts > 0)} gain and "
                          f"{np.sum(counts < 0)} lose features (net {counts.sum():+d}); "
                          f"shared features moved up to "
                          f"{max(d[2] for d in differ):.1e} m, their covariances by up "
                          f"to {max(d[3] for d in differ):.1e} (relative); scans "
                          f"{', '.join(str(d[0]) for d in differ[:12])}"
                          f"{' ...' if len(differ) > 12 else ''}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
