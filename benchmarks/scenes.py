"""Simulated offices and parks against their exact truth: the table of docs/tuning.md.

Three offices (rooms, T-junctions, boxes, pillars; 1 cm range noise) and
three parks (trunks of 0.1-0.4 m radius around a building; 3 cm noise), 30
random poses each, a 180-degree field of view at 0.5 and 1 degree. Prints,
per scene and resolution: recall of the visible corners within 5 cm and of
the visible pillars or trunks within 10 cm, precision (features within 10 cm
of any true corner or trunk centre), the RMSE of the corner features
matched to a true corner within 5 cm and within 10 cm (the latter is what
`tests/test_detector_scenes.py` holds the park's building corners to), and
features per scan.

Run::

    python benchmarks/scenes.py [--sparse-objects]
"""

from __future__ import annotations

import argparse

import numpy as np

import lidarfeat
from lidarfeat import simulate
from lidarfeat.evaluate.truth import scan_truth, truth_scores

SCENES = (("office", simulate.office_world, 0.01), ("park", simulate.park_world, 0.03))
RESOLUTIONS_DEG = (0.5, 1.0)
POSES = 30


def scores(make_world, noise, resolution, config):
    """Truth scores over three worlds of a kind, `POSES` scans each."""
    features, truths, corner_features, corner_truths = [], [], [], []
    for seed in range(3):
        world = make_world(seed)
        poses = simulate.free_poses(world, POSES, seed=seed + 100, clearance=0.8)
        for k, pose in enumerate(poses):
            scan = simulate.scan(world, pose, resolution=np.radians(resolution), noise=noise,
                                 rng=seed * 1000 + k)
            feats = lidarfeat.extract(scan, config)
            features.append(feats)
            truths.append(scan_truth(world, scan, pose))
            corner_features.append(feats[feats.kind == "corner"])
            corner_truths.append({"corner": truths[-1]["corner"],
                                  "all": simulate.to_sensor(world.corners(), pose)})
    return {"corner": truth_scores(features, truths, radius=0.05)["corner"],
            "tree": truth_scores(features, truths, radius=0.10)["tree"],
            "all": truth_scores(features, truths, radius=0.10),
            "corners 5 cm": truth_scores(corner_features, corner_truths, radius=0.05),
            "corners 10 cm": truth_scores(corner_features, corner_truths, radius=0.10),
            "scans": len(features)}


def _cm(value):
    return "-" if value is None else f"{100 * value:.1f} cm"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sparse-objects", action="store_true",
                   help="run with Config(sparse_objects=True)")
    args = p.parse_args(argv)
    config = lidarfeat.Config(sparse_objects=args.sparse_objects)
    print("| scene | resolution | corner recall (5 cm) | pillar / trunk recall (10 cm) | "
          "precision (10 cm) | corner RMSE (5 cm) | corner RMSE (10 cm) | features per scan |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for name, make_world, noise in SCENES:
        for deg in RESOLUTIONS_DEG:
            s = scores(make_world, noise, deg, config)
            c, t, a = s["corner"], s["tree"], s["all"]
            near, far = s["corners 5 cm"], s["corners 10 cm"]
            print(f"| {name} | {deg:g} deg | {c['recall']:.3f} ({c['truth']}) | "
                  f"{t['recall']:.3f} ({t['truth']}) | {a['precision']:.3f} | "
                  f"{_cm(near['rmse_m'])} ({near['matched']}) | "
                  f"{_cm(far['rmse_m'])} ({far['matched']}) | "
                  f"{a['features'] / s['scans']:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
