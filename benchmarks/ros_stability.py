"""Feature stability on the shared ROS bags of static scanners: how often each feature recurs.

The sensors stand still, so every difference between scans is the
scanner's own noise. Features of all scans are grouped into sites within
5 cm (``lidarfeat.evaluate.stability``); a site's stability is the share
of scans in which it is found, its spread the RMS scatter of its
positions. Prints a markdown section; ``--update docs/results.md``
replaces that section in the file (``benchmarks/evaluate_all.py`` writes
it there too).

Run::

    python benchmarks/ros_stability.py [--update docs/results.md]
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

import lidarfeat  # noqa: E402
from lidarfeat.evaluate import report  # noqa: E402
from lidarfeat.evaluate.stability import stability  # noqa: E402

#: (bag, topic) of the shared static scanners, as in ../shared/datasets/README.md.
BAGS = (("sick-lms1xx-static.bag", "/sick_lms_1xx/scan"),
        ("hokuyo-urg04lx-two-scanners-static.bag", "/front_scan"),
        ("hokuyo-urg04lx-two-scanners-static.bag", "/rear_scan"))
RADIUS = 0.05
BEGIN, END = "<!-- ros-stability -->", "<!-- /ros-stability -->"
TOP = 5


def section(data: Path) -> list[str]:
    """The markdown lines of the stability section (empty where the bags are absent)."""
    rows, tops = [], []
    for name, topic in BAGS:
        path = data / "ros" / name
        if not path.is_file():
            continue
        scans = list(lidarfeat.datasets.open(path, topic=topic))
        feats = [lidarfeat.extract(s) for s in scans]
        sites = stability(feats, RADIUS)
        per_scan = np.mean([len(f) for f in feats])
        rows.append(f"| {name} | {topic} | {len(scans)} | {per_scan:.2f} | "
                    f"{np.sum(sites.stability >= 0.9)} | {np.sum(sites.stability >= 0.5)} | "
                    f"{np.sum((sites.stability > 0.1) & (sites.stability < 0.6))} | "
                    f"{sites.share_of_features_on_sites(0.5):.2f} |")
        best = ", ".join(f"{100 * sites.stability[i]:.0f} % ({100 * sites.spread[i]:.1f} cm)"
                         for i in range(min(TOP, len(sites))))
        tops.append(f"- {name} {topic}: {best}")
    if not rows:
        return []
    return [BEGIN, "## Static scanners (ROS bags): feature stability", "",
            "Written by `python benchmarks/ros_stability.py`. Default configuration. "
            f"Features of all scans grouped into sites within {100 * RADIUS:.0f} cm; a site's "
            "stability is the share of scans in which it is found, its spread the RMS "
            "scatter of its positions. `flicker`: sites found in more than 10 % and less "
            "than 60 % of the scans; `on stable sites`: share of all features that lie on "
            "sites found in at least half of the scans.", "",
            "| bag | topic | scans | feat/scan | sites >= 90 % | sites >= 50 % | flicker | "
            "on stable sites |", "|---|---|---:|---:|---:|---:|---:|---:|", *rows, "",
            f"The {TOP} most stable sites of each (stability, spread):", "", *tops, "", END]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default=os.environ.get(
        "LIDARFEAT_DATA", str(REPO.parent / "shared" / "datasets")))
    p.add_argument("--update", metavar="FILE",
                   help="replace the section in this markdown file (e.g. docs/results.md)")
    args = p.parse_args(argv)
    lines = section(Path(args.data))
    if not lines:
        print(f"ros_stability: no bags in {args.data}/ros", file=sys.stderr)
        return 2
    publish("\n".join(lines), args.update, BEGIN, END)
    return 0


def publish(text: str, path, begin: str, end: str) -> None:
    """Print a section of the results page and, if `path` is given, replace it there."""
    print(text)
    if path:
        update_section(path, begin, end, text)
        print(f"updated {path}", file=sys.stderr)


def update_section(path, begin: str, end: str, text: str) -> None:
    """Replace the part of markdown file `path` from `begin` to `end` with `text` (or append it)."""
    page = Path(path).read_text()
    page = page.rstrip("\n") + "\n\n" + text + "\n" if section_in(page, begin, end) is None \
        else _pattern(begin, end).sub(lambda _: text, page)
    report.write_text(path, page)


def section_in(page: str, begin: str, end: str) -> str | None:
    """The part of `page` from `begin` to `end`, markers included, or None."""
    found = _pattern(begin, end).search(page)
    return found.group(0) if found else None


def _pattern(begin: str, end: str):
    return re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)


if __name__ == "__main__":
    raise SystemExit(main())
