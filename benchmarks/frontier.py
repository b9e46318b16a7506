"""The repeatability frontier: repeatability against features per scan, on every shared log.

Density is not a free variable: a detector that fires more often repeats
more often by chance. So the structure-tensor detector is run with one of
its density thresholds swept, each a curve of repeatability against
features per scan: ``Config.min_isotropy`` over ``ISOTROPY`` (the other
fields at their defaults), ``Config.min_information`` over
``INFORMATION`` at ``min_isotropy`` 0.005, which reaches denser settings,
and the default's first N features of each scan (``FIRST``; the most
isotropic first), which reaches sparser ones. All at k = 5 scans apart and over the revisit pairs within 1.5 m
(:mod:`lidarfeat.evaluate.revisit`), at epsilon 0.3 m. Every other
detector of ``benchmarks/revisit.py``'s run (the baselines and the FALKO /
FLIRT keypoints of ``../shared/peers``) is a point on the same axes, read
from that run's JSON (``out/revisit/``), which covers the same scans. A
point below the curves is beaten at its own density.

Writes one figure per log (``docs/figures/frontier_<log>.png``), prints
a table of which detectors lie above the curve at their density, and with
``--update docs/results.md`` rewrites its section of that page.
``benchmarks/evaluate_all.py`` runs it after the revisit figures.

Run::

    python benchmarks/revisit.py --update docs/results.md   # the points
    python benchmarks/frontier.py --update docs/results.md  # the curves
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

import lidarfeat  # noqa: E402
import lidarfeat.datasets  # noqa: E402
from lidarfeat.evaluate.repeatability import repeatability  # noqa: E402
from lidarfeat.evaluate.revisit import revisit  # noqa: E402
from lidarfeat.evaluate.run import reference_poses  # noqa: E402
from ros_stability import publish  # noqa: E402  (beside this script)

#: The values of ``Config.min_isotropy`` swept, the other fields at their defaults.
ISOTROPY = (0.005, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 0.3, 0.45)
#: The values of ``Config.min_information`` swept at ``min_isotropy`` ``LOW_ISOTROPY``.
INFORMATION = (0.0, 5.0, 10.0, 20.0, 40.0, 80.0, 160.0, 320.0, 640.0, 1280.0, 2560.0)
LOW_ISOTROPY = 0.005
#: The numbers of features kept per scan, the default's first (most isotropic) ones, for
#: the densities below the other curves' (the line-corner baseline fires 1-2 times a scan).
FIRST = (1, 2, 3, 4)
#: The curves: name -> (the Config field swept, its values, the other fields set); the
#: field ``FIRST_N`` keeps the first N features of each scan of the default instead.
FIRST_N = "first N"
CURVES = {"min_isotropy swept": ("min_isotropy", ISOTROPY, {}),
          f"min_information swept, min_isotropy {LOW_ISOTROPY}":
              ("min_information", INFORMATION, {"min_isotropy": LOW_ISOTROPY}),
          "the first N features of each scan": (FIRST_N, FIRST, {})}
EPSILON = "0.3"
GAP = "5"
RADIUS = "1.5"
OURS = "structure-tensor"
BEGIN = "<!-- frontier -->"
END = "<!-- /frontier -->"


def sweep(scans, poses, field: str, values, fixed: dict) -> list[dict]:
    """Features per scan, k = 5 and revisit repeatability at each value of Config `field`,
    the fields `fixed` set and the others at their defaults (or, for ``FIRST_N``, of the
    first N features of each scan)."""
    out = []
    default = None
    for value in values:
        if field == FIRST_N:
            config = lidarfeat.Config(**fixed)
            default = default or lidarfeat.extract_many(scans, config).features
            features = [f[:value] for f in default]
            config = None  # not a configuration of its own
        else:
            config = lidarfeat.Config(**fixed, **{field: value})
            features = lidarfeat.extract_many(scans, config).features
        short = repeatability(features, poses, scans, gaps=(int(GAP),), epsilons=(0.3,))
        again = revisit(features, poses, scans, radii=(float(RADIUS),), epsilons=(0.3,))
        is_default = config is not None and config == lidarfeat.Config()
        out.append({"value": value, "default": is_default,
                    "features_per_scan": float(np.mean([len(f) for f in features])),
                    "k5": float(short.rate[0, 0]), "revisit": float(again.rate[0, 0])})
    return out


def points(result: dict) -> dict:
    """(features per scan, k = 5, revisit) of every detector of a revisit run but ours."""
    out = {}
    for name, d in result["detectors"].items():
        if name.startswith(OURS):
            continue
        rev = d.get("revisit", {}).get("repeatability", {}).get(RADIUS, {}).get(EPSILON)
        out[name] = (d["features_per_scan"], d["repeatability"][GAP][EPSILON], rev)
    return out


def on_curve(curve: list[dict], key: str, density: float) -> float | None:
    """Our repeatability at `density` features per scan, read off the curve (None outside it)."""
    x = np.array([c["features_per_scan"] for c in curve])
    y = np.array([c[key] for c in curve])
    order = np.argsort(x)
    x, y = x[order], y[order]
    if not np.all(np.isfinite(y)) or density < x[0] or density > x[-1]:
        return None
    return float(np.interp(density, x, y))


def on_curves(curves: dict, key: str, density: float) -> float | None:
    """The best of the curves at `density` (None where it lies outside all of them)."""
    found = [v for v in (on_curve(c, key, density) for c in curves.values()) if v is not None]
    return max(found) if found else None


def figure(log: str, curves: dict, peers: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2), constrained_layout=True)
    # The curves keep the first colour of the cycle; the points take the others.
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"][1:]
    for ax, key, index, title in ((axes[0], "k5", 1, f"scans k = {GAP} apart"),
                                  (axes[1], "revisit", 2, f"revisits within {RADIUS} m")):
        for k, (name, curve) in enumerate(curves.items()):
            style = ("-o", "--.", ":x")[k % 3]
            ax.plot([c["features_per_scan"] for c in curve], [c[key] for c in curve], style,
                    color="tab:blue", label=f"structure-tensor, {name}")
        for c in [c for curve in curves.values() for c in curve if c["default"]][:1]:
            ax.plot(c["features_per_scan"], c[key], "*", ms=14, color="tab:blue",
                    label="structure-tensor, default")
        for (name, p), marker, colour in zip(sorted(peers.items()), "sDv^<>ph", colours):
            if p[index] is not None and np.isfinite(p[index]):
                ax.plot(p[0], p[index], marker, ms=8, color=colour, label=name)
        ax.set_xlabel("features per scan")
        ax.set_ylabel(f"repeatability at epsilon {EPSILON} m")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle(log)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default=os.environ.get(
        "LIDARFEAT_DATA", str(REPO.parent / "shared" / "datasets")))
    p.add_argument("--json-dir", default=str(REPO / "out" / "revisit"),
                   help="the JSON of benchmarks/revisit.py (default out/revisit)")
    p.add_argument("--figures", default=str(REPO / "docs" / "figures"))
    p.add_argument("--update", metavar="FILE", help="rewrite the section of this page")
    args = p.parse_args(argv)
    logging.getLogger("lidarfeat").setLevel(logging.ERROR)
    runs = sorted(Path(args.json_dir).glob("*.json"))
    if not runs:
        print(f"frontier: no JSON in {args.json_dir}; run benchmarks/revisit.py first",
              file=sys.stderr)
        return 2
    lines = [BEGIN, "## The repeatability frontier", "",
             f"Written by `python benchmarks/frontier.py`. The structure-tensor detector "
             f"traces repeatability at epsilon {EPSILON} m against features per scan, at "
             f"k = {GAP} and over the revisit pairs within {RADIUS} m, on the scans of the "
             f"revisit run above, along three curves: `min_isotropy` swept over "
             f"{', '.join(map(str, ISOTROPY))} (default {lidarfeat.Config().min_isotropy}), "
             f"`min_information` swept over {', '.join(f'{v:g}' for v in INFORMATION)} "
             f"(default {lidarfeat.Config().min_information:g}) at `min_isotropy` "
             f"{LOW_ISOTROPY}, which reaches denser settings, and the first "
             f"{', '.join(map(str, FIRST))} features of each scan of the default (the most "
             "isotropic first, as `extract` orders them), which reaches sparser ones. Every "
             "other detector is a point. `ours there`: the highest of the curves at that "
             "detector's density, for each measure (`-` where the density lies outside all "
             "of them); a detector above it is better at its own density.", "",
             f"| log | detector | feat/scan | rep {GAP} | ours there | rev {RADIUS} | "
             "ours there |", "|---|---|---:|---:|---:|---:|---:|"]

    def cell(v):
        return "-" if v is None or not np.isfinite(v) else f"{v:.3f}"

    for run in runs:
        result = json.loads(run.read_text())
        log = result["log"]
        path = Path(args.data) / log
        if not path.is_file():
            continue
        scans = list(lidarfeat.datasets.open(path))[:result["scans"]]
        poses = reference_poses(scans)
        curves = {name: sweep(scans, poses, *how) for name, how in CURVES.items()}
        peers = points(result)
        name = log.split(".")[0]
        figure(log, curves, peers, Path(args.figures) / f"frontier_{name}.png")
        for det, (fps, k5, rev) in sorted(peers.items()):
            lines.append(f"| {log} | {det} | {fps:.1f} | {cell(k5)} | "
                         f"{cell(on_curves(curves, 'k5', fps))} | {cell(rev)} | "
                         f"{cell(on_curves(curves, 'revisit', fps))} |")
        for what, curve in curves.items():
            print(f"{log}, {what}: " + ", ".join(
                f"{c['value']:g}: {c['features_per_scan']:.1f} / {c['k5']:.3f} / "
                f"{c['revisit']:.3f}" for c in curve), flush=True)
    lines.append("")
    lines += [f"![frontier {r.name.split('.')[0]}](figures/frontier_{r.name.split('.')[0]}.png)"
              for r in runs]
    lines += ["", END]
    publish("\n".join(lines), args.update, BEGIN, END)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
