"""Revisit repeatability of every detector on every shared log with reference poses.

Pairs of scans from different passes (at least 100 scans apart) whose
reference poses lie within 1.5 m and within 3 m
(``lidarfeat.evaluate.revisit``), each scan with at most its 50 nearest
partners, features mapped both ways; the short-gap protocol otherwise
(epsilon 0.3 m, occlusion test, chance from as many random returns, lift).
The detectors are those of ``benchmarks/evaluate_all.py``: this detector,
every baseline, the sparse-object variant on the outdoor log, and the FALKO
and FLIRT keypoints of ``../shared/peers`` where they exist. Prints a
markdown section; ``--update docs/results.md`` replaces that section in the
file (``benchmarks/evaluate_all.py`` keeps it when it rewrites the page).

Logs longer than ``--max-scans`` (default 1000) are cut to their first scans,
as the rasterising Kanade-Tomasi baseline takes about 0.15 s a scan; the
section says where. One JSON file per log goes to ``--json-dir``.

``--check`` instead runs variants of the definition (pairs one way or both,
with or without the occlusion test, how many partners per scan) on the
peers' keypoints, which are fixed files, and prints them against figures
measured by an independent script with the same definitions
(docs/evaluation.md, "Revisits").

Run::

    python benchmarks/revisit.py [--update docs/results.md] [--workers 2]
    python benchmarks/revisit.py --check
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

import numpy as np  # noqa: E402

import lidarfeat  # noqa: E402
import lidarfeat.datasets  # noqa: E402
from lidarfeat.baselines import ExternalDetections  # noqa: E402
from lidarfeat.evaluate import report  # noqa: E402
from lidarfeat.evaluate.repeatability import chance, repeatability  # noqa: E402
from lidarfeat.evaluate.revisit import (MAX_PARTNERS, MIN_GAP, REVISIT_RADII,  # noqa: E402
                                        revisit_pairs)
from lidarfeat.evaluate.run import evaluate_log  # noqa: E402
import evaluate_all  # noqa: E402  (beside this script)
import ros_stability  # noqa: E402

BEGIN, END = "<!-- revisit -->", "<!-- /revisit -->"
#: The short-gap figure shown beside the revisit ones.
COMPARE_GAP = 5
#: Pairs whose headings differ by more than this (radians) count as seen from
#: the other side: with a 180 degree scanner they share only the edges of
#: their fields of view.
FACING_APART = np.pi / 2


#: Revisit figures at epsilon 0.3 m from an independent script with the same
#: definitions: (log, detector) -> {radius: (repeatability, lift or None)}.
INDEPENDENT = {
    ("intel", "falko_a0.3_br4"): {1.5: (0.725, 2.54), 3.0: (0.600, None)},
    ("intel", "flirt_edge"): {1.5: (0.753, 1.66), 3.0: (0.667, None)},
    ("intel", "structure-tensor"): {1.5: (0.736, 2.71), 3.0: (0.654, None)},
    ("csail", "falko_a0.3_br4"): {1.5: (0.612, None)},
    ("csail", "structure-tensor"): {1.5: (0.476, None)},
}
#: (label, pair directions, occlusion test, partners per scan) of each variant.
VARIANTS = (("both ways, occlusion, all partners", "both", True, None),
            (f"both ways, occlusion, {MAX_PARTNERS} partners (the default)", "both", True,
             MAX_PARTNERS),
            ("both ways, occlusion, 20 partners", "both", True, 20),
            ("earlier into later only, occlusion, all", "forward", True, None),
            ("later into earlier only, occlusion, all", "backward", True, None),
            ("both ways, field of view only, all", "both", False, None))


def _variant_pairs(poses, radius, directions, partners):
    pairs = revisit_pairs(poses, radius, max_partners=partners)
    if directions == "forward":
        return pairs[pairs[:, 0] < pairs[:, 1]]
    if directions == "backward":
        return pairs[pairs[:, 0] > pairs[:, 1]]
    return pairs


def check(data: Path, peers: Path) -> list:
    """Markdown lines: the variants' figures on the peers' keypoints beside the independent ones."""
    lines = ["| log | detector | variant | " + " | ".join(
        f"rev {r:g} (independent) | lift {r:g} (independent)" for r in REVISIT_RADII) + " |",
        "|---|---|---|" + "---:|---:|" * len(REVISIT_RADII)]
    for (log, name), theirs in INDEPENDENT.items():
        files = list(peers.glob(f"{log}_{name}.txt.gz"))
        if not files:
            continue        # this detector's own figure changes with the code: see results.md
        scans = list(lidarfeat.datasets.open(data / f"{log}-corrected.log.gz"))
        poses = np.array([s.pose for s in scans])
        keypoints = ExternalDetections(files[0]).scans
        counts = [len(k) for k in keypoints]
        for label, directions, occlusion, partners in VARIANTS:
            sets = {r: _variant_pairs(poses, r, directions, partners) for r in REVISIT_RADII}
            rep = repeatability(keypoints, poses, scans, epsilons=(0.3,), occlusion=occlusion,
                                pairs=sets)
            luck = chance(counts, poses, scans, epsilons=(0.3,), occlusion=occlusion,
                          pairs=sets)
            cells = []
            for g, r in enumerate(REVISIT_RADII):
                ref_rep, ref_lift = theirs.get(r, (None, None))
                cells += [f"{rep.rate[g, 0]:.3f} ({_opt(ref_rep, '.3f')})",
                          f"{rep.rate[g, 0] / luck.rate[g, 0]:.2f} ({_opt(ref_lift, '.2f')})"]
            lines.append(f"| {log} | {name} | {label} | " + " | ".join(cells) + " |")
    return lines


def _load(json_path: Path, log_path: Path, max_scans: int) -> dict:
    """An earlier run's result for one log, with its pairs' headings if it lacks them."""
    import json

    result = json.loads(json_path.read_text())
    if "revisit_facing_apart" not in result:
        scans = list(lidarfeat.datasets.open(log_path))[:max_scans]
        result["revisit_facing_apart"] = facing_apart(np.array([s.pose for s in scans]))
    return result


def _opt(value, fmt):
    return "-" if value is None else format(value, fmt)


def facing_apart(poses) -> dict:
    """Per radius, the share of the revisit pairs whose headings differ by more than 90 degrees."""
    out = {}
    for r in REVISIT_RADII:
        pairs = revisit_pairs(poses, r)
        turn = np.angle(np.exp(1j * (poses[pairs[:, 0], 2] - poses[pairs[:, 1], 2])))
        out[f"{r:g}"] = float(np.mean(np.abs(turn) > FACING_APART)) if len(pairs) else None
    return out


def evaluate_one(job):
    """Worker: every detector on one log; returns (name, result, seconds)."""
    name, path, peers, max_scans, json_dir = job
    start = time.perf_counter()
    scans = list(lidarfeat.datasets.open(path))
    total = len(scans)
    scans = scans[:max_scans]
    result, _ = evaluate_log(scans, evaluate_all.detectors_for(name, peers), log=name,
                             log_scans=total, pose_source="pose", revisit_radii=REVISIT_RADII)
    result["revisit_facing_apart"] = facing_apart(np.array([s.pose for s in scans]))
    report.write_json(Path(json_dir) / f"{name}.json", result)
    return name, result, time.perf_counter() - start


def headline(results: dict) -> list:
    """Per log, this detector against the best baseline and the best peer at 1.5 m."""
    r15 = f"{REVISIT_RADII[0]:g}"
    rows = [f"| log | pairs within {r15} m | facing apart | structure-tensor rev {r15} (lift) | "
            f"best baseline rev {r15} (lift) | best peer rev {r15} (lift) |",
            "|---|---:|---:|---|---|---|"]
    for name, r in results.items():
        dets = {n: d["revisit"] for n, d in r["detectors"].items()}

        def rev(n):
            return dets[n]["repeatability"][r15]["0.3"]

        def cell(n):
            if n is None or rev(n) is None:
                return "-"
            return f"{n}: {rev(n):.3f} ({dets[n]['lift'][r15]['0.3']:.2f})"

        base = [n for n in evaluate_all.BUILT_IN[1:] if n in dets and rev(n) is not None]
        peers = [n for n in dets if n not in evaluate_all.BUILT_IN
                 and n != evaluate_all.SPARSE_NAME and rev(n) is not None]
        pairs = next(iter(dets.values()))["pairs"][r15]
        apart = r["revisit_facing_apart"][r15]
        apart = "-" if apart is None else f"{100 * apart:.0f} %"
        rows.append(f"| {name} | {pairs} | {apart} | {cell('structure-tensor')} | "
                    f"{cell(max(base, key=rev) if base else None)} | "
                    f"{cell(max(peers, key=rev) if peers else None)} |")
    return rows


def against_independent(results: dict) -> list:
    """Markdown lines: this run's figures beside the independent script's, where it has them."""
    rows = []
    for (log, name), theirs in INDEPENDENT.items():
        r = results.get(f"{log}-corrected.log.gz")
        if r is None or name not in r["detectors"]:
            continue
        d = r["detectors"][name]["revisit"]
        for radius, (rep, lift) in theirs.items():
            k = f"{radius:g}"
            ours_rep, ours_lift = d["repeatability"][k]["0.3"], d["lift"][k]["0.3"]
            rows.append(f"| {log} | {name} | {radius:g} | {_opt(ours_rep, '.3f')} "
                        f"({rep:.3f}) | {_opt(ours_lift, '.2f')} ({_opt(lift, '.2f')}) |")
    if not rows:
        return []
    return ["The same figures measured by an independent script with the same definitions "
            "(in brackets; `-` where it gave none). The peers' keypoints are fixed files; "
            "this detector gained its return-spacing stage after the independent figures "
            "were measured.", "",
            "| log | detector | radius (m) | rev (independent) | lift (independent) |",
            "|---|---|---:|---:|---:|", *rows, ""]


def section(results: dict, args, seconds: float) -> list:
    """The markdown lines of the revisit section."""
    radii = " and ".join(f"{r:g} m" for r in REVISIT_RADII)
    lines = [BEGIN, "## Revisits: places seen again on a later pass", "",
             f"Written by `python benchmarks/revisit.py` (`--max-scans {args.max_scans}`, "
             + ("from the JSON files of the run that measured the detectors, `--from-json`"
                if args.from_json else
                f"{args.workers} workers, in {seconds / 60:.1f} minutes")
             + f"), lidarfeat {lidarfeat.__version__}. Pairs of scans at least {MIN_GAP} "
             "apart in the log whose "
             f"reference poses lie within {radii} (each scan with at most its {MAX_PARTNERS} "
             "nearest partners, features mapped both ways), otherwise the protocol of the "
             "tables above at epsilon = 0.3 m: `rev R` repeatability over the pairs within "
             "R m, `chance R` the same for as many random returns, `lift R` = rev / chance; "
             f"`rep {COMPARE_GAP}` is the short-gap figure of the same run, for comparison. "
             "Definitions and the check against independent figures: "
             "[evaluation.md](evaluation.md#revisits). A log that never comes back within a "
             "radius has no figure there (`-`). `facing apart`: the share of the pairs whose "
             "headings differ by more than 90 degrees (a corridor driven back the other way): "
             "a 180 degree scanner then shares only the edges of its field of view with the "
             "other scan, mostly side walls, where random returns repeat easily and corners "
             "are seen from their other side, so lift can fall to 1 or below.", "",
             *headline(results), "", *against_independent(results)]
    for name, r in results.items():
        where = f" (the first of {r['log_scans']})" if r["scans"] < r["log_scans"] else ""
        lines += [f"### {name}", "", f"{r['scans']} scans{where}.", "",
                  report.format_revisit_table(r, markdown=True, gap=COMPARE_GAP), ""]
    return lines + [END]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default=os.environ.get(
        "LIDARFEAT_DATA", str(REPO.parent / "shared" / "datasets")))
    p.add_argument("--peers", default=str(REPO.parent / "shared" / "peers"))
    p.add_argument("--max-scans", type=int, default=1000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json-dir", default=str(REPO / "out" / "revisit"))
    p.add_argument("--only", help="comma-separated log names (default: all)")
    p.add_argument("--update", metavar="FILE",
                   help="replace the section in this markdown file (e.g. docs/results.md)")
    p.add_argument("--from-json", action="store_true",
                   help="write the section from the JSON files of an earlier run (--json-dir) "
                   "instead of running the detectors again")
    p.add_argument("--check", action="store_true",
                   help="instead: variants of the definition on the peers' keypoints, against "
                   "the independent figures")
    args = p.parse_args(argv)
    data = Path(args.data)
    if not data.is_dir():
        print(f"revisit: no datasets at {data}", file=sys.stderr)
        return 2
    if args.check:
        print("\n".join(check(data, Path(args.peers))))
        return 0
    # The CARMEN logs carry reference poses; Victoria Park has dead reckoning only.
    logs = [(n, path) for n, path in evaluate_all.find_logs(data) if n.endswith(".log.gz")]
    if args.only:
        keep = set(args.only.split(","))
        logs = [(n, path) for n, path in logs if n in keep]
    Path(args.json_dir).mkdir(parents=True, exist_ok=True)
    jobs = [(n, path, evaluate_all.peer_files(Path(args.peers), n), args.max_scans,
             args.json_dir) for n, path in logs]
    # Longest first, so that the workers finish together.
    jobs.sort(key=lambda j: -min(evaluate_all._length(j[1]), args.max_scans))
    start = time.perf_counter()
    results = {}
    if args.from_json:
        results = {n: _load(Path(args.json_dir) / f"{n}.json", path, args.max_scans)
                   for n, path in logs}
        jobs = []
    with multiprocessing.Pool(args.workers) as pool:
        for name, result, secs in pool.imap_unordered(evaluate_one, jobs):
            results[name] = result
            print(f"{name}: {result['scans']} scans in {secs:.0f} s", file=sys.stderr)
            print(report.format_revisit_table(result, gap=COMPARE_GAP), file=sys.stderr)
    results = {n: results[n] for n, _ in logs}
    ros_stability.publish("\n".join(section(results, args, time.perf_counter() - start)),
                          args.update, BEGIN, END)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
