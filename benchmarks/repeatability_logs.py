"""Repeatability of the structure-tensor detector on every shared CARMEN log, quickly.

For tuning: k = 1 and k = 5 repeatability at epsilon 0.3 m and the features
per scan of this checkout's detector (default configuration, or the
``Config`` fields given as ``--set name=value``), on the whole Intel log and
the first ``--max-scans`` scans of every other log with reference poses. A
few minutes on one core, where ``benchmarks/evaluate_all.py`` (every
detector, every measure) takes a quarter of an hour. With ``--compare
FILE`` it prints the change against an earlier ``--json`` run, the mean
k = 5 change and the worst log; beside each log's k = 5 change, its noise:
the standard deviation of the change under a paired bootstrap over 20 blocks
of consecutive scan pairs (csail's 400 scans leave a change of 0.01 within
it).

Run::

    python benchmarks/repeatability_logs.py --json before.json
    python benchmarks/repeatability_logs.py --compare before.json [--set min_isotropy=0.1]
"""

from __future__ import annotations

import argparse
import ast
import json
import logging
from pathlib import Path

import numpy as np

import lidarfeat
import lidarfeat.datasets
from lidarfeat.evaluate.repeatability import repeatability
from lidarfeat.evaluate.run import reference_poses

REPO = Path(__file__).resolve().parents[1]
LOGS = ("intel-corrected.log.gz", "aces-corrected.log.gz", "csail-corrected.log.gz",
        "freiburg-079-corrected.log.gz", "freiburg-campus-corrected.log.gz",
        "infinite-corridor-corrected.log.gz", "intel-lab-flirt.log.gz",
        "seattle-corrected.log.gz")
WHOLE = ("intel-corrected.log.gz",)


#: Contiguous blocks of the k = 5 pairs of a log, for the noise of a change (see compare()).
BLOCKS = 20


def measure(data: Path, config: lidarfeat.Config, max_scans: int) -> dict:
    """Features per scan and k = 1 / k = 5 repeatability at 0.3 m of each log, and the k = 5
    counts (predicted visible, repeated) of each of `BLOCKS` runs of consecutive pairs."""
    out = {}
    for log in LOGS:
        path = data / log
        if not path.exists():
            continue
        scans = list(lidarfeat.datasets.open(path))
        if log not in WHOLE:
            scans = scans[:max_scans]
        features = lidarfeat.extract_many(scans, config).features
        poses = reference_poses(scans)
        rate = repeatability(features, poses, scans, gaps=(1, 5), epsilons=(0.3,)).rate
        first = np.arange(max(len(scans) - 5, 0))
        blocks = {b: np.column_stack((i, i + 5))
                  for b, i in enumerate(np.array_split(first, BLOCKS)) if len(i)}
        by_block = repeatability(features, poses, scans, epsilons=(0.3,), pairs=blocks)
        out[log] = {"scans": len(scans),
                    "features_per_scan": float(np.mean([len(f) for f in features])),
                    "k1": float(rate[0, 0]), "k5": float(rate[1, 0]),
                    "k5_blocks": np.column_stack((by_block.visible,
                                                  by_block.matched[:, 0])).tolist()}
        row = out[log]
        print(f"{log:38s} {row['features_per_scan']:6.2f} per scan  k=1 {row['k1']:.4f}  "
              f"k=5 {row['k5']:.4f}", flush=True)
    return out


def change_noise(old: dict, new: dict, rounds: int = 2000, seed: int = 0) -> float:
    """Standard deviation of the k = 5 change between two runs of one log's scans, by a
    paired bootstrap over the blocks of consecutive pairs (NaN without both runs' blocks).

    Both detectors see the same scans, so most of the pairs' luck is shared: resampling the
    blocks together measures how much of the change the choice of scans could make.
    """
    a, b = np.asarray(old.get("k5_blocks", [])), np.asarray(new.get("k5_blocks", []))
    if a.shape != b.shape or len(a) < 2 or old.get("scans") != new.get("scans"):
        return float("nan")  # not the same scans (another --max-scans)
    pick = np.random.default_rng(seed).integers(0, len(a), (rounds, len(a)))
    va, ma, vb, mb = a[pick, 0].sum(1), a[pick, 1].sum(1), b[pick, 0].sum(1), b[pick, 1].sum(1)
    return float(np.std(mb / vb - ma / va))


def compare(before: dict, after: dict) -> None:
    """The change of each log with its noise, the mean k = 5 change and the worst log."""
    changes = []
    print()
    for log, new in after.items():
        old = before.get(log)
        if old is None:
            continue
        d5 = new["k5"] - old["k5"]
        changes.append((d5, log))
        noise = change_noise(old, new)
        spread = f" +- {noise:.4f}" if np.isfinite(noise) else ""
        print(f"{log:38s} {old['features_per_scan']:6.2f} -> {new['features_per_scan']:6.2f}"
              f"  k=1 {new['k1'] - old['k1']:+.4f}  k=5 {d5:+.4f}{spread}")
    if changes:
        worst = min(changes)
        print(f"mean k=5 change {np.mean([c for c, _ in changes]):+.4f}, "
              f"worst {worst[0]:+.4f} ({worst[1]})")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=REPO.parent / "shared" / "datasets")
    p.add_argument("--max-scans", type=int, default=400)
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a Config field, e.g. min_isotropy=0.1 or scales=(0.2,0.4)")
    p.add_argument("--json", type=Path, help="write the figures here")
    p.add_argument("--compare", type=Path, help="an earlier --json file to compare with")
    args = p.parse_args(argv)
    fields = {}
    for item in args.set:
        name, _, value = item.partition("=")
        fields[name] = ast.literal_eval(value)
    # The loaders' notes on each log's range limits are not what this measures.
    logging.getLogger("lidarfeat").setLevel(logging.ERROR)
    after = measure(args.data, lidarfeat.Config(**fields), args.max_scans)
    if args.json:
        args.json.write_text(json.dumps(after, indent=1))
    if args.compare:
        compare(json.loads(args.compare.read_text()), after)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
