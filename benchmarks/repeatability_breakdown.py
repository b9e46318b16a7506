"""Where repeatability is lost: the structure-tensor detector's features by range, scale,
strength and kind, and a figure of failure cases.

For every pair of scans k apart (reference poses), each feature of the first
scan predicted visible in the second (field of view, range, occlusion) is
repeated when the second has a feature within epsilon. The script prints the
repeatability of each group, then draws twelve features that were lost by
more than 0.5 m (or, with ``--moved``, found only 1-2 epsilon away), both
scans' returns around each.

Run::

    python benchmarks/repeatability_breakdown.py                       # Intel
    python benchmarks/repeatability_breakdown.py LOG --figure lost.png --gap 5
    python benchmarks/repeatability_breakdown.py --moved --figure moved.png
    python benchmarks/repeatability_breakdown.py csail-corrected.log.gz --gap 5 --stages

With ``--stages`` it also replays the later scan stage by stage
(``benchmarks/stages.py``) and says where each lost feature is lost: no
returns there, no window there that is a local maximum at any isotropy,
only windows below ``min_isotropy``, rejected by localization, suppressed
by a better neighbour placed elsewhere, dropped by the precision filter, or
kept but placed more than epsilon away. With ``--peer FILE`` (a peer's
keypoints of the same log, as in ``shared/peers``) it takes the peer's
keypoints that the peer finds again k scans later and asks the same of our
features in the first scan: which we have within epsilon, and where the
others are lost.

    python benchmarks/repeatability_breakdown.py csail-corrected.log.gz --gap 5 \\
        --peer ../shared/peers/csail_falko_a0.3_br4.txt.gz
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

import lidarfeat  # noqa: E402
import lidarfeat.datasets  # noqa: E402
from lidarfeat.baselines.external import read_detections  # noqa: E402
from lidarfeat.evaluate import predicted_visible, relative_pose  # noqa: E402
from lidarfeat.features import Features  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from stages import replay  # noqa: E402  (beside this script)

DATA = Path(os.environ.get("LIDARFEAT_DATA", Path(__file__).resolve().parents[2] / "shared" /
                           "datasets"))
GROUPS = {
    "range (m)": ("range", [0, 1, 2, 4, 6, 8, 12, 80]),
    "scale (m)": ("scale", [0.1, 0.3, 0.5, 1.0, 2.0]),
    "strength": ("strength", [0, 0.08, 0.12, 0.2, 0.3, 0.4, 1.0]),
}


def outcomes(scans, feats, gap, epsilon):
    """One row per feature predicted visible k scans later: its attributes and the miss."""
    rows = []
    for i in range(len(scans) - gap):
        j = i + gap
        fi, fj = feats[i], feats[j]
        if not len(fi):
            continue
        mapped = fi.transformed(relative_pose(scans[i].pose, scans[j].pose))
        visible = predicted_visible(mapped.xy, scans[j])
        dist = cKDTree(fj.xy).query(mapped.xy)[0] if len(fj) else np.full(len(fi), np.inf)
        for q in np.flatnonzero(visible):
            rows.append((i, q, np.hypot(*fi.xy[q]), fi.scale[q], fi.strength[q],
                         fi.kind[q] == "corner", dist[q]))
    return np.array(rows, dtype=float).reshape(-1, 7)


def print_tables(rows, epsilon):
    hit = rows[:, 6] < epsilon
    print(f"repeatability {hit.mean():.3f} over {len(rows)} features predicted visible")
    for title, (name, edges) in GROUPS.items():
        col = {"range": 2, "scale": 3, "strength": 4}[name]
        print(f"  by {title}:")
        for lo, hi in itertools.pairwise(edges):
            m = (rows[:, col] >= lo) & (rows[:, col] < hi)
            if m.any():
                print(f"    {lo:5.2f}-{hi:<5.2f} n={m.sum():5d}  {hit[m].mean():.3f}")
    print("  by kind:")
    for value, name in ((1.0, "corner"), (0.0, "circle")):
        m = rows[:, 5] == value
        if m.any():
            print(f"    {name:11s} n={m.sum():5d}  {hit[m].mean():.3f}")
    near = (~hit) & (rows[:, 6] < 2 * epsilon)
    print(f"  lost: {np.mean(~hit):.3f} of all; {near.sum() / max((~hit).sum(), 1):.2f} of the "
          f"lost have a feature within {2 * epsilon:.1f} m (moved), the rest none")


#: Where a lost feature is lost, in the order :func:`loss_stage` asks.
LOSSES = ("no returns within epsilon", "no local maximum of any isotropy",
          "below min_isotropy", "rejected by localization", "suppressed by a better neighbour",
          "dropped by the precision filter", "kept, placed more than epsilon away")


def loss_stage(at, run, run_any, epsilon) -> str:
    """The first stage of the later scan's replay (:mod:`stages`) with nothing within `epsilon`
    of `at`: `run` at the configuration, `run_any` at ``min_isotropy`` 0."""
    def near(xy):
        return np.hypot(*(xy - at).T) <= epsilon if len(xy) else np.zeros(0, dtype=bool)

    if not near(run.returns).any():
        return LOSSES[0]
    if not (near(run_any.centre) | near(run_any.position)).any():
        return LOSSES[1]
    candidate = near(run.centre) | near(run.position)
    if not candidate.any():
        return LOSSES[2]
    if not (candidate & run.valid).any():
        return LOSSES[3]
    survived = candidate[run.survivors]
    if not survived.any():
        return LOSSES[4]
    if not run.precise[:len(run.survivors)][survived].any():
        return LOSSES[5]
    return LOSSES[6]


def _runs(scan, config):
    """The replays :func:`loss_stage` compares: at `config`, and at ``min_isotropy`` 0."""
    return replay(scan, config), replay(scan, dataclasses.replace(config, min_isotropy=0.0))


def _print_range_table(rows) -> None:
    """`rows`: (name, [share over all, share in each range band of ``GROUPS``]) to print."""
    edges = GROUPS["range (m)"][1]
    print(f"    {'':36s} {'all':>5s}" + "".join(f" {f'{lo}-{hi}':>6s}"
                                              for lo, hi in itertools.pairwise(edges)))
    for name, cells in rows:
        print(f"    {name:36s}" + "".join(f" {c:5.2f}" if np.isfinite(c) else "      -"
                                          for c in cells[:1])
              + "".join(f" {c:6.2f}" if np.isfinite(c) else "      -" for c in cells[1:]))


def print_loss_stages(scans, feats, rows, gap, epsilon, config=None):
    """Share of the lost features lost at each stage of the later scan, overall and by range."""
    config = lidarfeat.Config() if config is None else config
    runs = {}
    stage = []
    lost = rows[rows[:, 6] >= epsilon]
    for i, q, *_rest in lost:
        i, q = int(i), int(q)
        j = i + gap
        if j not in runs:
            runs[j] = _runs(scans[j], config)
        at = feats[i][np.array([q])].transformed(relative_pose(scans[i].pose,
                                                               scans[j].pose)).xy[0]
        stage.append(loss_stage(at, *runs[j], epsilon))
    stage = np.array(stage)
    print(f"  where the {len(lost)} lost features are lost, in scan i+{gap} "
          "(share of the lost; by range of the feature, m):")
    table = []
    for name in LOSSES:
        cells = [np.mean(stage == name) if len(stage) else 0.0]
        for lo, hi in itertools.pairwise(GROUPS["range (m)"][1]):
            m = (lost[:, 2] >= lo) & (lost[:, 2] < hi)
            cells.append(np.mean(stage[m] == name) if m.any() else np.nan)
        table.append((name, cells))
    _print_range_table(table)


def print_peer_misses(scans, feats, peer, gap, epsilon, config=None):
    """Of a peer's keypoints that the peer finds again `gap` scans later, the share with a
    feature of ours within `epsilon` in the same scan, and where the others are lost."""
    config = lidarfeat.Config() if config is None else config
    found, stage, ranges, misses = [], [], [], []
    for i in range(min(len(scans), len(peer)) - gap):
        j = i + gap
        if not len(peer[i]) or not len(peer[j]):
            continue
        mapped = Features.from_xy(peer[i]).transformed(relative_pose(scans[i].pose,
                                                                     scans[j].pose)).xy
        again = predicted_visible(mapped, scans[j]) & (cKDTree(peer[j]).query(mapped)[0]
                                                       <= epsilon)
        if not again.any():
            continue
        points = peer[i][again]
        ours = (cKDTree(feats[i].xy).query(points)[0] <= epsilon if len(feats[i])
                else np.zeros(len(points), dtype=bool))
        runs = None
        for at, hit in zip(points, ours):
            found.append(hit)
            ranges.append(np.hypot(*at))
            if not hit:
                runs = runs or _runs(scans[i], config)
                stage.append(loss_stage(at, *runs, epsilon))
                misses.append((i, at, stage[-1]))
    if not found:
        print(f"  none of the peer's keypoints is found again in scan i+{gap}")
        return misses
    found, ranges, stage = np.array(found), np.array(ranges), np.array(stage)
    missed = ranges[~found]
    print(f"  the peer's {len(found)} keypoints found again in scan i+{gap}: a feature of "
          f"ours within {epsilon:g} m of {np.mean(found):.3f}; where the others are lost "
          "(share of all; by range, m):")
    table = []
    for name in ("found",) + LOSSES:
        cells = []
        for lo, hi in [(0, np.inf)] + list(itertools.pairwise(GROUPS["range (m)"][1])):
            m = (ranges >= lo) & (ranges < hi)
            if name == "found":
                cells.append(np.mean(found[m]) if m.any() else np.nan)
            else:
                mm = (missed >= lo) & (missed < hi)
                cells.append(np.sum(stage[mm] == name) / m.sum() if m.any() else np.nan)
        table.append((name, cells))
    _print_range_table(table)
    return misses


def draw_peer_misses(scans, feats, misses, path, ranges=(2.0, 8.0), seed=0):
    """Twelve of a peer's repeated keypoints, `ranges` metres away, that we miss."""
    far = [m for m in misses if ranges[0] <= np.hypot(*m[1]) < ranges[1]]
    if not far:
        print(f"no missed keypoint {ranges[0]:g}-{ranges[1]:g} m away: no figure {path}")
        return
    pick = np.random.default_rng(seed).choice(len(far), min(12, len(far)), replace=False)
    fig, axes = plt.subplots(3, 4, figsize=(13, 10.5))
    for ax, k in zip(axes.flat, pick):
        i, at, stage = far[k]
        ax.plot(scans[i].xy[:, 0], scans[i].xy[:, 1], ".", ms=3, color="k", label=f"scan {i}")
        if len(feats[i]):
            ax.plot(feats[i].xy[:, 0], feats[i].xy[:, 1], "b+", ms=10, label="our features")
        ax.plot(*at, "x", ms=12, mew=2, color="tab:red", label="peer keypoint")
        ax.set_xlim(at[0] - 0.8, at[0] + 0.8)
        ax.set_ylim(at[1] - 0.8, at[1] + 0.8)
        ax.set_aspect("equal")
        ax.set_title(f"scan {i}, {np.hypot(*at):.1f} m away:\n{stage}", fontsize=8)
    for ax in axes.flat[len(pick):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"The peer's keypoints found again k scans later that we miss, "
                 f"{ranges[0]:g}-{ranges[1]:g} m away (why, in each title)")
    fig.tight_layout()
    _save(fig, path)


def _save(fig, path):
    tmp = tempfile.NamedTemporaryFile(dir=Path(path).parent, suffix=Path(path).suffix,
                                      delete=False)
    tmp.close()
    fig.savefig(tmp.name, dpi=60)
    plt.close(fig)
    os.replace(tmp.name, path)
    print(f"figure: {path}")


def draw_lost(scans, feats, rows, gap, path, band=(0.5, np.inf), seed=0):
    """Twelve features whose nearest feature k scans later lies `band` (metres) away."""
    lost = rows[(rows[:, 6] >= band[0]) & (rows[:, 6] < band[1])]
    if not len(lost):
        return
    pick = lost[np.random.default_rng(seed).choice(len(lost), min(12, len(lost)), replace=False)]
    fig, axes = plt.subplots(3, 4, figsize=(13, 10))
    for ax, (i, q, *_rest) in zip(axes.flat, pick):
        i, q = int(i), int(q)
        j = i + gap
        pose = relative_pose(scans[i].pose, scans[j].pose)
        f = feats[i][np.array([q])].transformed(pose)
        before = Features.from_xy(scans[i].xy).transformed(pose).xy
        ax.plot(before[:, 0], before[:, 1], "o", ms=4, mfc="none", color="tab:red",
                label=f"scan {i}")
        ax.plot(scans[j].xy[:, 0], scans[j].xy[:, 1], ".", ms=3, color="k", label=f"scan {j}")
        if len(feats[j]):
            ax.plot(feats[j].xy[:, 0], feats[j].xy[:, 1], "b+", ms=10, label=f"features {j}")
        ax.add_patch(plt.Circle(f.xy[0], f.scale[0], fill=False, color="tab:red"))
        half = max(0.8, 2 * f.scale[0])
        ax.set_xlim(f.xy[0, 0] - half, f.xy[0, 0] + half)
        ax.set_ylim(f.xy[0, 1] - half, f.xy[0, 1] + half)
        ax.set_aspect("equal")
        ax.set_title(f"scan {i}: {f.kind[0]}, strength {f.strength[0]:.2f}, "
                     f"{np.hypot(*feats[i].xy[q]):.1f} m", fontsize=9)
    axes.flat[0].legend(fontsize=7, loc="lower left")
    what = (f"lost in scan i+{gap}" if np.isinf(band[1]) else
            f"found {band[0]:g}-{band[1]:g} m away in scan i+{gap}")
    fig.suptitle(f"Features of scan i (red circle: window) {what}")
    fig.tight_layout()
    _save(fig, path)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("log", nargs="?", default=str(DATA / "intel-corrected.log.gz"),
                        help="a log, or the name of one in LIDARFEAT_DATA "
                             "(default: Intel)")
    parser.add_argument("--gap", type=int, default=1, help="scan gap k (default 1)")
    parser.add_argument("--epsilon", type=float, default=0.3, help="metres (default 0.3)")
    parser.add_argument("--figure", default=None, help="PNG of failure cases")
    parser.add_argument("--stages", action="store_true",
                        help="also say at which stage of the later scan each lost feature "
                             "is lost")
    parser.add_argument("--peer", type=Path, metavar="FILE",
                        help="a peer's keypoints of the same log (shared/peers format): "
                             "which of those it finds again we miss, and at which stage")
    parser.add_argument("--peer-figure", metavar="PNG",
                        help="with --peer: twelve of its repeated keypoints 2-8 m away that "
                             "we miss, with the scan's returns and our features")
    parser.add_argument("--moved", action="store_true",
                        help="draw features found between epsilon and twice epsilon away "
                             "instead of those lost by more than 0.5 m")
    args = parser.parse_args(argv)
    log = Path(args.log)
    if not log.exists() and (DATA / log).exists():
        log = DATA / log
    try:
        scans = list(lidarfeat.datasets.open(log))
    except (OSError, ValueError) as error:
        parser.error(str(error))
    feats = [lidarfeat.extract(s) for s in scans]
    print(f"{log.name}: {len(scans)} scans, "
          f"{np.mean([len(f) for f in feats]):.2f} features per scan, k = {args.gap}, "
          f"epsilon = {args.epsilon} m")
    rows = outcomes(scans, feats, args.gap, args.epsilon)
    print_tables(rows, args.epsilon)
    if args.stages:
        print_loss_stages(scans, feats, rows, args.gap, args.epsilon)
    if args.peer_figure and not args.peer:
        parser.error("--peer-figure needs --peer")
    if args.peer:
        try:
            peer = read_detections(args.peer)
        except (OSError, ValueError) as error:
            parser.error(str(error))
        if len(peer) != len(scans):
            parser.error(f"{args.peer}: keypoints of {len(peer)} scans, but {log.name} has "
                         f"{len(scans)}: another log's")
        misses = print_peer_misses(scans, feats, peer, args.gap, args.epsilon)
        if args.peer_figure:
            draw_peer_misses(scans, feats, misses, args.peer_figure)
    if args.figure:
        band = (args.epsilon, 2 * args.epsilon) if args.moved else (0.5, np.inf)
        draw_lost(scans, feats, rows, args.gap, args.figure, band)


if __name__ == "__main__":
    main()
