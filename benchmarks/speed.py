"""Time per scan of the whole pipeline (``lidarfeat.extract``) on one core.

Measures, in one run and under the same conditions:

1. every scan of the Intel Research Lab log (the paper's indoor dataset):
   median and 90th percentile microseconds per scan;
2. how the time grows with the beams per scan: simulated scans of the demo
   world, 180 degree field of view, at 180 to 100,000 beams;
3. how it grows with the number of scales: 1 to 6 window radii an octave
   apart from 0.2 m, on every fifth Intel scan;
4. where the time goes: each stage's median on the Intel scans, its kernels
   called one at a time from Python (``benchmarks/stages.py``). Each call
   from Python costs one to a few microseconds that the compiled pipeline
   does not pay, so the stages add up to more than the whole, and the
   small stages read high;
5. the fixed cost of a call: ``extract`` on a scan without returns against
   the compiled core (``pipeline._detect``) on the same scan, in
   alternating blocks of calls, the fastest block of each kept (the
   machine's load only ever adds time).

Beside them it prints the FALKO and FLIRT times from
``shared/peers/intel_table.tsv``, measured elsewhere (detection only, their
own builds), for reference.

All scans are loaded or simulated before any timing, the numba kernels are
compiled by a warm-up call, the process is pinned to one core and every
thread pool to one thread. Each scan is timed ``--repeats`` times with
:func:`time.perf_counter` and its median kept, as the peers' times were.

Run::

    python benchmarks/speed.py
    python benchmarks/speed.py --repeats 9 --json speed.json
"""

from __future__ import annotations

import os

# Thread pools size themselves when numpy and numba are first imported, so
# this must come before those imports.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import csv  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from stages import STAGES, compiled_stage_times, stage_times  # noqa: E402  (beside this script)

import lidarfeat  # noqa: E402
import lidarfeat.datasets  # noqa: E402
from lidarfeat import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
BEAMS = (180, 360, 720, 1440, 2880, 10000, 100000)
N_SCALES = (1, 2, 3, 4, 5, 6)
SIMULATED_SCANS = 40


def pin_to_one_core() -> str:
    """Pin this process to the first core it may use; describe the result."""
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity on this platform)"
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return f"pinned to core {core}"


def time_scans(scans, config, repeats: int, extract=None) -> np.ndarray:
    """Median over `repeats` of the seconds `extract` (``lidarfeat.extract``) takes on each scan."""
    extract = lidarfeat.extract if extract is None else extract
    out = np.empty((len(scans), repeats))
    # A collection pause inside one timed call would be charged to that scan.
    gc.disable()
    try:
        for i, scan in enumerate(scans):
            for r in range(repeats):
                start = time.perf_counter()
                extract(scan, config)
                out[i, r] = time.perf_counter() - start
    finally:
        gc.enable()
    return np.median(out, axis=1)


def fixed_cost(rounds: int = 30, calls: int = 2000) -> dict:
    """Microseconds per call of ``extract`` and of its compiled core on an empty scan."""
    from lidarfeat.params import params_of
    from lidarfeat.pipeline import _detect

    scan = lidarfeat.Scan.from_ranges(np.full(180, np.nan), angle_min=-np.pi / 2,
                                      angle_increment=np.pi / 180)
    fields = tuple(params_of(lidarfeat.Config()))

    def core():
        _detect(scan.ranges, scan.angles, scan.beam, scan.n_beams, fields, None)

    def whole():
        lidarfeat.extract(scan)

    best = {"core_us": np.inf, "extract_us": np.inf}
    gc.disable()
    try:
        for _ in range(rounds):
            for name, call in (("core_us", core), ("extract_us", whole)):
                start = time.perf_counter()
                for _ in range(calls):
                    call()
                best[name] = min(best[name], (time.perf_counter() - start) / calls * 1e6)
    finally:
        gc.enable()
    best["fixed_us"] = best["extract_us"] - best["core_us"]
    return best


def stats(seconds: np.ndarray) -> dict:
    """Median, 90th percentile and mean of per-scan times, in microseconds."""
    us = seconds * 1e6
    return {"median_us": float(np.median(us)), "p90_us": float(np.percentile(us, 90)),
            "mean_us": float(np.mean(us))}


def simulated_scans(n_beams: int, poses) -> list:
    """Scans of the demo world from `poses`, `n_beams` beams over 180 degrees, 1 cm noise."""
    world = simulate.demo_world()
    rng = np.random.default_rng(n_beams)
    return [simulate.scan(world, pose, resolution=np.pi / (n_beams - 1), fov=np.pi,
                          noise=0.01, rng=rng) for pose in poses]


def peer_times(path: Path) -> list:
    """(detector, keypoints per scan, median us, p90 us) of each row of a peers table."""
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return [(row["detector"], float(row["kp/scan"]), float(row["med_us"]),
                 float(row["p90_us"])) for row in csv.DictReader(f, delimiter="\t")]


def main(argv=None) -> int:
    """Run the benchmark; prints the tables and optionally writes them as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--log", type=Path,
                        default=Path(os.environ.get("LIDARFEAT_DATA", SHARED / "datasets"))
                        / "intel-corrected.log.gz",
                        help="the Intel log (default: $LIDARFEAT_DATA or ../shared/datasets)")
    parser.add_argument("--peers", type=Path, default=SHARED / "peers" / "intel_table.tsv",
                        help="table of the peers' times on the same log")
    parser.add_argument("--repeats", type=int, default=5, help="timings per scan (default 5)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the figures here")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    if not args.log.is_file():
        parser.error(f"{args.log}: not found (set LIDARFEAT_DATA or --log)")

    pinning = pin_to_one_core()
    scans = list(lidarfeat.datasets.open(args.log))
    poses = simulate.free_poses(simulate.demo_world(), SIMULATED_SCANS, seed=0)
    by_beams = {n: simulated_scans(n, poses) for n in BEAMS}
    scale_configs = {k: lidarfeat.Config(scales=tuple(0.2 * 2.0**i for i in range(k)))
                     for k in N_SCALES}
    # The first calls compile the numba kernels (or load them from the cache).
    for scan in scans[:20]:
        lidarfeat.extract(scan)

    default = lidarfeat.Config()
    intel = stats(time_scans(scans, default, args.repeats))
    intel["features_per_scan"] = float(np.mean([len(lidarfeat.extract(s)) for s in scans]))
    beams = {n: stats(time_scans(by_beams[n], default, args.repeats)) for n in BEAMS}
    subset = scans[::5]
    scales = {k: stats(time_scans(subset, scale_configs[k], args.repeats)) for k in N_SCALES}
    by_stage = stage_times(scans, default, args.repeats)
    compiled = compiled_stage_times(scans[::5], default)
    peers = peer_times(args.peers)
    fixed = fixed_cost()

    print(f"lidarfeat {lidarfeat.__version__} speed, {platform.python_implementation()} "
          f"{platform.python_version()}, {pinning}, numba/BLAS threads 1, "
          f"median of {args.repeats} repeats per scan\n")
    print(f"Whole pipeline, {args.log.name}: {len(scans)} scans, {scans[0].n_beams} beams")
    print(f"  {'detector':<28}{'median us':>10}{'p90 us':>10}{'feat/scan':>11}")
    print(f"  {'lidarfeat (this run)':<28}{intel['median_us']:>10.1f}{intel['p90_us']:>10.1f}"
          f"{intel['features_per_scan']:>11.2f}")
    if peers:
        print(f"  measured elsewhere, detection only ({args.peers.name}):")
        for name, kp, med, p90 in peers:
            print(f"  {'  ' + name:<28}{med:>10.1f}{p90:>10.1f}{kp:>11.2f}")
    print(f"\nBeams per scan: {SIMULATED_SCANS} simulated scans of the demo world, 180 deg")
    print(f"  {'beams':>6}{'median us':>11}{'p90 us':>10}{'us/beam':>9}{'vs 180':>8}")
    for n in BEAMS:
        b = beams[n]
        print(f"  {n:>6}{b['median_us']:>11.1f}{b['p90_us']:>10.1f}"
              f"{b['median_us'] / n:>9.2f}{b['median_us'] / beams[BEAMS[0]]['median_us']:>7.1f}x")
    print(f"\nScales: every 5th scan of {args.log.name} ({len(subset)} scans), "
          "radii 0.2 m doubling")
    print(f"  {'scales':>6}{'largest m':>11}{'median us':>11}{'p90 us':>10}{'vs 1':>7}")
    for k in N_SCALES:
        s = scales[k]
        print(f"  {k:>6}{scale_configs[k].scales[-1]:>11.1f}{s['median_us']:>11.1f}"
              f"{s['p90_us']:>10.1f}{s['median_us'] / scales[1]['median_us']:>6.1f}x")

    print(f"\nStages, {args.log.name}: median us per scan; each stage's kernels called one at "
          f"a time from Python, and\nin compiled code alone (every 5th scan, each call "
          f"repeated in a compiled loop: numba's dispatch left out)")
    print(f"  {'stage':<16}{'from Python':>12}{'compiled':>10}")
    for name in STAGES:
        print(f"  {name:<16}{by_stage[name]:>12.1f}{compiled[name]:>10.1f}")
    print(f"  {'sum':<16}{sum(by_stage.values()):>12.1f}{sum(compiled.values()):>10.1f}"
          f"  (whole pipeline {intel['median_us']:.1f})")

    print("\nFixed cost per call, a scan of 180 beams without returns "
          "(fastest of 30 blocks of 2,000 calls)")
    print(f"  compiled core {fixed['core_us']:.2f} us, extract {fixed['extract_us']:.2f} us: "
          f"fixed cost {fixed['fixed_us']:.2f} us")

    if args.json:
        figures = {
            "fixed_cost": fixed,
            "pinning": pinning, "repeats": args.repeats,
            "intel": {"log": args.log.name, "scans": len(scans), **intel},
            "beams": {str(n): beams[n] for n in BEAMS},
            "stages_us": by_stage, "stages_compiled_us": compiled,
            "scales": {str(k): {"radii_m": list(scale_configs[k].scales), **scales[k]}
                       for k in N_SCALES},
            "peers_measured_elsewhere": [
                {"detector": name, "features_per_scan": kp, "median_us": med, "p90_us": p90}
                for name, kp, med, p90 in peers],
        }
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
