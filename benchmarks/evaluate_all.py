"""Evaluate every detector on every shared log and write ``docs/results.md``.

Runs the protocol of ``lidarfeat evaluate`` (repeatability for scan pairs 1, 5
and 10 apart, epsilon 0.1-0.5 m, chance and lift, re-detection RMS, time per
scan) on each CARMEN log and on the Victoria Park slice (poses from the dead
reckoning, and the share of the tree detector's trunks each detector finds),
adds the FALKO / FLIRT keypoints of ``../shared/peers`` as external
detections where they exist, scores every built-in detector against the
exact truth of the simulated demo world, and writes the tables, a few small
figures and one JSON file per log. The revisit section (``benchmarks/revisit.py``)
is kept as it was, and the frontier section is redrawn by
``benchmarks/frontier.py`` from the last revisit run's JSON, if there is one.

Usage::

    python benchmarks/evaluate_all.py [--data DIR] [--peers DIR] [--max-scans N]
                                      [--workers N] [--out docs/results.md]

Logs longer than ``--max-scans`` (default 400) are cut to their first scans
so that the whole run stays within about 15 minutes on two cores (the
rasterising Kanade-Tomasi baseline takes most of it); the report says
where. The Intel log, the paper's and the one the headline figures are for, is
always evaluated whole. Times are measured inside each worker process, so with
two workers on two cores they are per-core figures.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import platform
import sys
import time
from pathlib import Path


REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

import lidarfeat  # noqa: E402
import lidarfeat.datasets  # noqa: E402
from lidarfeat.baselines import BUILT_IN, ExternalDetections, make_detector  # noqa: E402
from lidarfeat.evaluate import report  # noqa: E402
from lidarfeat.evaluate.run import evaluate_log  # noqa: E402
from lidarfeat.evaluate.truth import demo_scenes, evaluate_truth  # noqa: E402
import frontier  # noqa: E402  (beside this script)
import ros_stability  # noqa: E402  (beside this script)

#: Victoria Park: the slice in the shared data, or the full laser file if present.
VP_FILES = ("aa3_lsr2.mat", "vp_first106_scans.csv")
#: The scan mapped in each log's figure, as a fraction of the scans used.
MAP_AT = 0.5
#: Logs whose figure goes into the report.
FIGURE_LOGS = ("intel-corrected.log.gz", "victoria-park")
#: Logs evaluated whole whatever --max-scans says.
FULL_LOGS = ("intel-corrected.log.gz",)
#: Outdoor logs, where the tree detector's trunks are a reference landmark set.
OUTDOOR_LOGS = ("victoria-park", "freiburg-campus-corrected.log.gz")
#: On the outdoor logs the structure-tensor detector also runs with
#: ``Config(sparse_objects=True)``, under this name.
SPARSE_NAME = "structure-tensor-sparse"
#: The log the headline figures are stated for.
HEADLINE_LOG = "intel-corrected.log.gz"
PEER_ORDER = ("falko_default", "falko_a0.3_br4", "flirt_curvature", "flirt_edge")


def find_logs(data: Path) -> list:
    """(name, path) of every log: the CARMEN logs, then Victoria Park."""
    logs = [(p.name, p) for p in sorted(data.glob("*.log.gz"))]
    for name in VP_FILES:
        if (data / "victoria-park" / name).is_file():
            logs.append(("victoria-park", data / "victoria-park" / name))
            break
    return logs


def peer_files(peers: Path, log: str) -> list:
    """The peers' keypoint files for a log (``intel-corrected.log.gz`` -> ``intel_*``)."""
    if not peers.is_dir() or not log.endswith("-corrected.log.gz"):
        return []
    stem = log[:-len("-corrected.log.gz")]
    found = {p.name[len(stem) + 1:].split(".txt")[0]: p
             for p in peers.glob(f"{stem}_*.txt.gz")}
    return [found[k] for k in PEER_ORDER if k in found] + sorted(
        p for k, p in found.items() if k not in PEER_ORDER)


def detectors_for(name: str, peers: list) -> list:
    """Every built-in detector, the sparse-object variant outdoors, and the peers' keypoints."""
    detectors = [make_detector(n) for n in BUILT_IN]
    if name in OUTDOOR_LOGS:
        sparse = make_detector("structure-tensor", lidarfeat.Config(sparse_objects=True))
        sparse.name = SPARSE_NAME
        detectors.insert(1, sparse)
    for p in peers:
        det = ExternalDetections(p)
        det.name = det.name.split("_", 1)[1]      # "intel_falko_default" -> "falko_default"
        detectors.append(det)
    return detectors


def evaluate_one(job):
    """Worker: evaluate one log; returns (name, result, seconds)."""
    name, path, peers, max_scans, json_dir, fig_dir = job
    start = time.perf_counter()
    scans = list(lidarfeat.datasets.open(path))
    total = len(scans)
    if name not in FULL_LOGS:
        scans = scans[:max_scans]
    result, features = evaluate_log(scans, detectors_for(name, peers), log=name,
                                    log_scans=total)
    report.write_json(json_dir / f"{name}.json", result)
    if name in FIGURE_LOGS:
        i = int(MAP_AT * len(scans))
        report.plot_report(result, scans[i], {n: f[i] for n, f in features.items()},
                           fig_dir / f"{_stem(name)}.png", title=f"scan {i}", dpi=70)
    return name, result, time.perf_counter() - start


def _length(path) -> int:
    try:
        return len(lidarfeat.datasets.open(path))
    except TypeError:        # a format that cannot count its scans cheaply
        return 0


def _stem(name: str) -> str:
    return name.replace(".log.gz", "")


def truth_table(n_scans: int) -> dict:
    """Every built-in detector on simulated scans of the demo world, per region."""
    scenes = demo_scenes(n_scans=n_scans, seed=0)
    return {region: {n: evaluate_truth(make_detector(n), scans, truths) for n in BUILT_IN}
            for region, (scans, truths) in scenes.items()}


def _f(value, fmt=".3f"):
    return "-" if value is None else format(value, fmt)


def headline(results: dict) -> list:
    """Per log: structure-tensor against the best built-in baseline at k = 5, 0.3 m."""
    rows = ["| log | scans | structure-tensor rep5 (feat/scan, lift; thinned) | best baseline "
            "rep5 (feat/scan, lift; thinned) | best peer rep5 (feat/scan, lift; thinned) |",
            "|---|---:|---|---|---|"]
    for name, r in results.items():
        dets = r["detectors"]

        def cell(n):
            d = dets[n]
            return (f"{n}: {_f(d['repeatability']['5']['0.3'])} "
                    f"({d['features_per_scan']:.1f}, {_f(d['lift']['5']['0.3'], '.2f')}; "
                    f"thinned {_f(d['thinned']['repeatability']['5']['0.3'])} at "
                    f"{d['thinned']['features_per_scan']:.1f})")

        def rep5(n):
            return dets[n]["repeatability"]["5"]["0.3"] or 0.0

        base = [n for n in BUILT_IN[1:] if n in dets]
        peers = [n for n in dets if n not in BUILT_IN and n != SPARSE_NAME]
        best_base = max(base, key=rep5) if base else None
        best_peer = max(peers, key=rep5) if peers else None
        ours = cell("structure-tensor")
        if SPARSE_NAME in dets:
            ours += f"; {cell(SPARSE_NAME)}"
        rows.append(f"| {name} | {r['scans']} | {ours} | "
                    f"{cell(best_base) if best_base else '-'} | "
                    f"{cell(best_peer) if best_peer else '-'} |")
    return rows


def intel_summary(results: dict) -> list:
    """The headline figures on the Intel log, against the baselines."""
    r = results.get(HEADLINE_LOG)
    if r is None:
        return []
    dets = r["detectors"]
    st = dets["structure-tensor"]
    rep, lift = st["repeatability"]["5"]["0.3"], st["lift"]["5"]["0.3"]
    rivals = {n: d["repeatability"]["5"]["0.3"] for n, d in dets.items()
              if n in BUILT_IN[1:]}
    best = max(rivals, key=lambda n: rivals[n] or 0.0)
    beats = all(rep > (v or 0.0) for v in rivals.values())
    return [f"Headline on {HEADLINE_LOG} (structure-tensor, default configuration): "
            f"repeatability {_f(rep)} at k = 5, 0.3 m with "
            f"{st['features_per_scan']:.1f} features per scan "
            f"{'beats' if beats else 'does not beat'} every baseline (best: {best}, "
            f"{_f(rivals[best])} at {dets[best]['features_per_scan']:.1f} per scan); "
            f"lift over chance {_f(lift, '.2f')} "
            f"(tests/test_intel.py holds it to at least 2).", ""]


def write_report(out: Path, results: dict, truth: dict, args, seconds: float) -> None:
    lines = [
        "# Results: the structure-tensor detector against the classical ones",
        "",
        "Written by `python benchmarks/evaluate_all.py` "
        f"(`--max-scans {args.max_scans}`, {args.workers} workers) in {seconds / 60:.1f} "
        f"minutes on {platform.machine()} / Python {platform.python_version()}, "
        f"lidarfeat {lidarfeat.__version__}. Protocol and definitions: "
        "[evaluation.md](evaluation.md). Every figure below is in the JSON files the "
        "script writes (`--json-dir`).",
        "",
        "Columns: `feat/scan`; `clustered`, the share of features with another feature "
        "of their own scan within 0.3 m; `us/scan`, mean detection time per scan in "
        "microseconds, measured in this run (`-` for external keypoints, whose own times "
        "are not comparable); then for scan gaps k = 1, 5, 10 at epsilon = 0.3 m: `rep k` "
        "repeatability (features predicted visible and not occluded in the scan k later "
        "that have a feature of it within epsilon), `thin k` the same after thinning "
        "each scan's features to one per 0.3 m (in the detector's own order: a cluster "
        "of detections on one structure no longer counts several times, nor gives its "
        "partners several chances), `chance k` (the same as `rep k` for as many "
        "random scan points), `lift k` = rep / chance, `rms k` re-detection RMS in metres. "
        "Peers: FALKO and FLIRT keypoints from `../shared/peers` "
        "(`falko_a0.3_br4` was tuned on Intel).",
        "",
        "## Headline: k = 5, epsilon = 0.3 m",
        "",
        *headline(results),
        "",
        *intel_summary(results),
    ]
    for name, r in results.items():
        lines += [f"## {name}", ""]
        where = f" (the first of {r['log_scans']})" if r["scans"] < r["log_scans"] else ""
        poses = "corrected (reference)" if r["poses"] == "pose" else "dead reckoning"
        lines.append(f"{r['scans']} scans{where}; poses: {poses}.")
        lines += ["", report.format_table(r, markdown=True), ""]
        if "tree_agreement" in r and name in OUTDOOR_LOGS:
            lines += ["Share of the tree detector's trunks that each detector finds within "
                      "0.5 m in the same scan:", "",
                      "| detector | trunks found |", "|---|---:|"]
            for n, a in r["tree_agreement"].items():
                lines.append(f"| {n} | {a['found']} / {a['reference']} "
                             f"({_f(a['fraction'], '.2f')}) |")
            lines.append("")
        fig = Path(args.figures) / f"{_stem(name)}.png"
        if fig.is_file():
            # relpath, not relative_to: the figures may lie outside the page's folder.
            rel = Path(os.path.relpath(fig.resolve(), out.resolve().parent))
            lines += [f"![{name}]({rel.as_posix()})", ""]
    lines += ["## Simulated truth (the `lidarfeat demo` world)", "",
              f"{args.truth_scans} random poses in each region of the demo world (1 degree "
              "beams, 1 cm range noise, 30 m range). Precision: features within 0.3 m of "
              "a true corner or trunk centre (one to one); recall: visible corners / trunks "
              "found; RMSE of the matched positions; mean NEES of the matched features with "
              "covariances (2 is consistent).", ""]
    for region, scores in truth.items():
        lines += [f"### {region}", "",
                  "| detector | feat/scan | precision | corner recall | tree recall | "
                  "RMSE (m) | NEES | us/scan |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for n, s in scores.items():
            lines.append(f"| {n} | {s['features'] / s['scans']:.1f} | {_f(s['precision'])} | "
                         f"{_f(s['corner']['recall'])} | {_f(s['tree']['recall'])} | "
                         f"{_f(s['rmse_m'])} | {_f(s['nees_mean'], '.2f')} | "
                         f"{s['time_per_scan_us']:.0f} |")
        lines.append("")
    lines += ros_stability.section(Path(args.data))
    # The revisit and frontier sections have their own scripts
    # (benchmarks/revisit.py, benchmarks/frontier.py): kept as they were.
    import revisit  # noqa: E402  (beside this script; it imports this one)

    page = out.read_text() if out.is_file() else ""
    for begin, end in ((revisit.BEGIN, revisit.END), (frontier.BEGIN, frontier.END)):
        kept = ros_stability.section_in(page, begin, end)
        lines += ["", kept] if kept else []
    report.write_text(out, "\n".join(lines))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default=str(REPO.parent / "shared" / "datasets"))
    p.add_argument("--peers", default=str(REPO.parent / "shared" / "peers"))
    p.add_argument("--max-scans", type=int, default=400)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--truth-scans", type=int, default=60)
    p.add_argument("--out", default=str(REPO / "docs" / "results.md"))
    p.add_argument("--figures", default=str(REPO / "docs" / "figures"))
    p.add_argument("--json-dir", default=str(REPO / "out" / "results"))
    p.add_argument("--only", help="comma-separated log names (default: all)")
    args = p.parse_args(argv)

    data = Path(args.data)
    if not data.is_dir():
        print(f"evaluate_all: no datasets at {data}", file=sys.stderr)
        return 2
    json_dir, fig_dir = Path(args.json_dir), Path(args.figures)
    json_dir.mkdir(parents=True, exist_ok=True)
    fig_dir.mkdir(parents=True, exist_ok=True)
    logs = find_logs(data)
    if args.only:
        keep = set(args.only.split(","))
        logs = [(n, p) for n, p in logs if n in keep]
    jobs = [(n, p, peer_files(Path(args.peers), n), args.max_scans, json_dir, fig_dir)
            for n, p in logs]
    # Longest first, so that the workers finish together.
    jobs.sort(key=lambda j: -(_length(j[1]) if j[0] in FULL_LOGS
                              else min(_length(j[1]), args.max_scans)))
    start = time.perf_counter()
    results = {}
    with multiprocessing.Pool(args.workers) as pool:
        truth = pool.apply_async(truth_table, (args.truth_scans,))
        for name, result, secs in pool.imap_unordered(evaluate_one, jobs):
            results[name] = result
            print(f"{name}: {result['scans']} scans in {secs:.0f} s", file=sys.stderr)
            print(report.format_table(result), file=sys.stderr)
        truth = truth.get()
    order = [n for n, _ in logs]
    results = {n: results[n] for n in order}
    write_report(Path(args.out), results, truth, args, time.perf_counter() - start)
    print(f"wrote {args.out} in {(time.perf_counter() - start) / 60:.1f} min", file=sys.stderr)
    # The frontier's curves follow the detector; its points are those of the
    # last revisit run (benchmarks/revisit.py writes their JSON).
    revisits = REPO / "out" / "revisit"
    if any(revisits.glob("*.json")):
        return frontier.main(["--data", args.data, "--json-dir", str(revisits),
                              "--figures", args.figures, "--update", args.out])
    print("no revisit run in out/revisit: the frontier section is left as it was (run "
          "benchmarks/revisit.py, then benchmarks/frontier.py)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
