"""Consistency of the feature covariances: NEES on simulated scans with exact truth.

For every feature within 10 cm of a true corner or trunk centre, the
normalised estimation error squared ``e^T C^-1 e`` is taken against the
simulator's truth; a consistent 2-D covariance gives a mean of 2 (median
1.39). Scenes: 60 poses in a 4 m square room (1 cm range noise), 20 in each
of three offices (1 cm) and three parks (3 cm), full 360-degree sweeps, at
0.25, 0.5 and 1 degree. Prints one Markdown row per scene and resolution
(the table of docs/covariance.md).

Run::

    python benchmarks/nees.py
"""

from __future__ import annotations

import numpy as np

import lidarfeat
from lidarfeat import simulate

RESOLUTIONS_DEG = (0.25, 0.5, 1.0)
MATCH_M = 0.10


def scenes():
    """(name, range noise in metres, [(world, poses), ...])."""
    h = 2.0
    room = simulate.World(simulate.polygon([(-h, -h), (h, -h), (h, h), (-h, h)]),
                          np.empty((0, 3)))
    rng = np.random.default_rng(0)
    room_poses = np.c_[rng.uniform(-1, 1, (60, 2)), rng.uniform(-np.pi, np.pi, 60)]
    yield "room", 0.01, [(room, room_poses)]
    for name, make, noise in (("office", simulate.office_world, 0.01),
                              ("park", simulate.park_world, 0.03)):
        worlds = [make(seed) for seed in range(3)]
        yield name, noise, [(w, simulate.free_poses(w, 20, seed=seed + 7, clearance=0.8))
                            for seed, w in enumerate(worlds)]


def nees_of(world, poses, noise, resolution, seed):
    """NEES and kind of every feature matched to the truth, over `poses`."""
    values, kinds = [], []
    truth_world = np.concatenate((world.corners(), world.circles[:, :2]))
    for k, pose in enumerate(poses):
        scan = simulate.scan(world, pose, resolution=resolution, noise=noise,
                             rng=seed * 100 + k, fov=2 * np.pi - resolution)
        feats = lidarfeat.extract(scan)
        if not len(feats):
            continue
        truth = simulate.to_sensor(truth_world, pose)
        d = np.linalg.norm(feats.xy[:, None] - truth[None], axis=2)
        for i in np.flatnonzero(d.min(axis=1) < MATCH_M):
            e = feats.xy[i] - truth[np.argmin(d[i])]
            values.append(e @ np.linalg.solve(feats.cov[i], e))
            kinds.append(feats.kind[i])
    return values, kinds


def main() -> int:
    print("| scene | resolution | features | mean NEES | median | corners | circles |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, noise, runs in scenes():
        for deg in RESOLUTIONS_DEG:
            values, kinds = [], []
            for seed, (world, poses) in enumerate(runs):
                v, k = nees_of(world, poses, noise, np.radians(deg), seed)
                values += v
                kinds += k
            v, k = np.array(values), np.array(kinds)

            def mean(mask):
                return f"{v[mask].mean():.2f}" if mask.any() else "-"

            print(f"| {name} | {deg:g} deg | {len(v)} | {v.mean():.2f} | {np.median(v):.2f} | "
                  f"{mean(k == 'corner')} | {mean(k == 'circle')} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
