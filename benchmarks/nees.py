"""Consistency of the feature covariances: NEES on simulated scans with exact truth.

For every feature within 10 cm of a true corner or trunk centre, the
normalised estimation error squared ``e^T C^-1 e`` is taken against the
simulator's truth; a consistent 2-D covariance gives a mean of 2 (median
1.39). Scenes: 60 poses in a 4 m square room (1 cm range noise), 20 in each
of three offices (1 cm) and three parks (3 cm), full 360-degree sweeps, at
0.25, 0.5 and 1 degree. Prints one Markdown row per scene and resolution
(the table of docs/covariance.md).

Then the same on procedurally generated worlds
(:func:`lidarfeat.evaluate.truth.procedural_nees`: random rooms with corners
of every angle, walls, boxes and trunks; 0.25-1 degree, 1-3 cm noise): the
count, mean, median and share beyond the chi-square 95 % bound (5.99) for
corners and trunks, per resolution and per noise, and a histogram of the
whole distribution against the chi-square density with two degrees of
freedom.

Run::

    python benchmarks/nees.py [--worlds 200] [--figure docs/figures/nees_procedural.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import lidarfeat
from lidarfeat import simulate
from lidarfeat.evaluate.truth import CHI2_2_95, procedural_nees

REPO = Path(__file__).resolve().parents[1]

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


def fixed_scenes() -> None:
    """The table of the fixed scenes."""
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


def procedural(worlds: int, figure: Path | None) -> None:
    """The table (and histogram) of the procedurally generated worlds."""
    sample = procedural_nees(worlds=worlds, poses=8, seed=2024)
    print(f"\nProcedural worlds: {worlds} worlds, 8 poses each\n")
    print("| truth | scans | features | mean NEES | median | beyond 5.99 |")
    print("|---|---|---:|---:|---:|---:|")
    bands = [("all", np.ones(len(sample.nees), dtype=bool))]
    bands += [(f"{deg:g} deg", np.isclose(sample.resolution, np.radians(deg)))
              for deg in (0.25, 0.5, 1.0)]
    bands += [(f"noise {lo * 100:.0f}-{hi * 100:.0f} cm", (sample.noise >= lo) & (sample.noise < hi))
              for lo, hi in ((0.01, 0.02), (0.02, 0.03))]
    for kind in ("corner", "tree"):
        for name, band in bands:
            s = sample.summary((sample.kind == kind) & band)
            if s["count"]:
                print(f"| {kind} | {name} | {s['count']} | {s['mean']:.2f} | {s['median']:.2f} | "
                      f"{100 * s['beyond_95']:.1f} % |")
    if figure is None:
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    edges = np.linspace(0.0, 12.0, 49)
    x = np.linspace(0.0, 12.0, 200)
    for ax, kind in zip(axes, ("corner", "tree")):
        v = sample.nees[sample.kind == kind]
        s = sample.summary(sample.kind == kind)
        beyond = np.mean(v > edges[-1])
        ax.hist(np.minimum(v, edges[-1] - 1e-9), bins=edges, density=True, color="tab:blue",
                alpha=0.6, label=f"{kind}s: {len(v)} features ({100 * beyond:.1f} % beyond 12, "
                                 "in the last bin)")
        ax.plot(x, 0.5 * np.exp(-0.5 * x), color="k", label="chi-square, 2 degrees of freedom")
        ax.axvline(CHI2_2_95, color="tab:red", ls="--",
                   label=f"95 % bound 5.99: {100 * s['beyond_95']:.1f} % beyond")
        ax.set_title(f"{kind}s: mean {s['mean']:.2f}, median {s['median']:.2f} "
                     "(consistent: 2, 1.39)")
        ax.set_xlabel("NEES  e^T C^-1 e")
        ax.set_ylabel("density")
        ax.legend(fontsize=8)
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=100)
    print(f"\nfigure: {figure}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--worlds", type=int, default=200, help="procedural worlds (default 200)")
    p.add_argument("--figure", type=Path, default=REPO / "docs" / "figures" / "nees_procedural.png",
                   help="histogram of the procedural NEES")
    args = p.parse_args(argv)
    fixed_scenes()
    procedural(args.worlds, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
