"""Every front-end through the same SLAM back-end; writes ``docs/slam.md``.

Runs :func:`lidarfeat.slam.run` on the shared CARMEN logs with
``noisy-reference`` odometry (seeds 1-3) and on simulated office and park
drives with exact truth, for each front-end: the structure-tensor detector
with its covariances, the same features with one isotropic covariance (the
mean sigma of its features), FALKO keypoints (``../shared/peers``, tuned,
isotropic 5 cm) and odometry alone; on Intel also the point observation
factor (a ``CustomFactor``) in place of the default bearing-range one.
Whole runs with ``features`` odometry (lidar odometry from the features
alone, no seed) for this detector on every log and for FALKO's keypoints
where the peers have them. Victoria Park with the car's dead reckoning
(``log`` odometry), scored against its GPS. Then feature odometry: the
share of consecutive keyframe pairs that
:func:`lidarfeat.registration.register` gets within 5 cm and 1 degree of
the reference, and how often it reports failure when it is wrong by more
than 0.5 m. The runs are chaotic (a small change moves single runs by
metres), so on Intel, ACES and CSAIL this detector, its isotropic variant and
FALKO's keypoints also run over seeds 1-12 (``--many-seeds``), as does this
detector on the simulated drives, summarised in tables of their own; the
other tables show seeds 1-3. Results go to
``docs/slam.json`` as they come
(a re-run skips the runs already there, so ``--logs`` and ``--front-ends``
add rows and leave the others as they are), the tables and map figures to
``docs/slam.md`` and ``docs/figures/``.

Usage::

    python benchmarks/slam.py [--data DIR] [--peers DIR] [--logs intel,aces,victoria-park]
                              [--front-ends features,sparse] [--seeds 1,2,3]
                              [--many-seeds 12]
                              [--victoria-park aa3_lsr2.mat] [--gps aa3_gpsx.mat]
                              [--workers 2] [--render-only]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from lidarfeat import datasets, slam  # noqa: E402
from lidarfeat.baselines import ExternalDetections, make_detector  # noqa: E402
from lidarfeat.evaluate.repeatability import relative_pose  # noqa: E402
from lidarfeat.evaluate.trajectory import (  # noqa: E402
    align, apply_transform, ate, ate_positions, interpolate, path_length, pose_nees, rpe)
from lidarfeat.registration import register  # noqa: E402
from lidarfeat.slam.figure import plot_map  # noqa: E402
from lidarfeat.slam.quality import association_quality  # noqa: E402
from lidarfeat.writers import atomic_file  # noqa: E402

OUT = REPO / "docs" / "slam.json"
#: The numbered tuning log, copied into docs/slam.md as its last section.
TUNING = Path(__file__).with_name("slam_tuning.md")
FIGURES = REPO / "docs" / "figures"
#: Isotropic sigma (metres) given to external keypoints.
KEYPOINT_SIGMA = 0.05


#: The shared logs with reference poses, by name; the first three also run the other
#: front-ends (isotropic covariance, FALKO and FLIRT keypoints, the line-corner and tree
#: baselines, the point factor on Intel).
LOGS = ("intel", "aces", "csail", "freiburg-079", "freiburg-campus", "infinite-corridor",
        "intel-lab-flirt", "seattle")
COMPARED = ("intel", "aces", "csail")
#: Seeds the per-log tables show (the README quotes them).
HEADLINE_SEEDS = (1, 2, 3)
#: Front-ends that also run over seeds 1..--many-seeds on the COMPARED logs.
MANY_FRONTS = ("structure-tensor", "isotropic", "falko")
#: The simulated drives (exact truth); they also run over seeds 1..--many-seeds with this
#: detector.
SIMULATED = ("office", "park")
#: Built-in baselines run as front-ends on the compared logs.
BASELINES = ("line-corner", "tree")


def _log_file(log, data):
    name = "intel-lab-flirt.log.gz" if log == "intel-lab-flirt" else f"{log}-corrected.log.gz"
    return Path(data) / name


#: Keypoints of ../shared/peers run as front-ends: front-end name -> detector in the file name.
PEERS = {"falko": "falko_a0.3_br4", "flirt": "flirt_edge"}


def _peer(log, peers, front="falko"):
    return Path(peers) / f"{log}_{PEERS[front]}.txt.gz"


def _scans(log, data):
    if log in SIMULATED:
        return slam.simulated_drive(log, n_scans=150 if log == "park" else 100)[0]
    return list(datasets.open(_log_file(log, data)))


def _mean_sigma(scans):
    """Mean position sigma of the structure-tensor features of `scans` (metres)."""
    det = make_detector("structure-tensor")
    covs = np.concatenate([det.detect(s).cov for s in scans[::5]])
    return float(np.mean(np.sqrt((covs[:, 0, 0] + covs[:, 1, 1]) / 2)))


#: Front-ends run with ``features`` odometry (no seed: the run is deterministic), each
#: named after the front-end whose features it registers.
FEATURES_ODOMETRY = {"features": "structure-tensor", "falko-features": "falko"}


def _one(job):
    log, front, seed, data, peers = job
    scans = _scans(log, data)
    config = slam.SlamConfig()
    detector = make_detector("structure-tensor")
    odometry = f"noisy-reference:{seed}"
    if front in FEATURES_ODOMETRY:
        odometry = "features"
        if FEATURES_ODOMETRY[front] in PEERS:
            detector = ExternalDetections(_peer(log, peers, FEATURES_ODOMETRY[front]))
            config = slam.SlamConfig(default_sigma=KEYPOINT_SIGMA)
    elif front == "isotropic":
        config = slam.SlamConfig(isotropic_sigma=_mean_sigma(scans))
    elif front == "point":
        config = slam.SlamConfig(factor="point")
    elif front in PEERS:
        detector = ExternalDetections(_peer(log, peers, front))
        config = slam.SlamConfig(default_sigma=KEYPOINT_SIGMA)
    elif front in BASELINES:
        # The line-corner baseline has covariances of its own; the tree
        # detector's trunks have none and take the keypoints' sigma.
        detector = make_detector(front)
        config = slam.SlamConfig(default_sigma=KEYPOINT_SIGMA)
    start = time.perf_counter()
    r = slam.run(scans, odometry=odometry, detector=detector, config=config)
    seconds = time.perf_counter() - start
    q = association_quality(r)
    row = {"log": log, "front": front, "seed": seed, "seconds": seconds,
           "keyframes": len(r.poses), "landmarks": len(r.landmarks),
           "loop_closures": r.loop_closures, "ate": ate(r.poses, r.reference),
           "ate_unaligned": ate(r.poses, r.reference, aligned=False),
           "rpe1": rpe(r.poses, r.reference, 1.0), "rpe10": rpe(r.poses, r.reference, 10.0),
           "odometry_ate": ate(r.odometry, r.reference),
           "odometry_ate_unaligned": ate(r.odometry, r.reference, aligned=False),
           "odometry_rpe1": rpe(r.odometry, r.reference, 1.0),
           "odometry_rpe10": rpe(r.odometry, r.reference, 10.0),
           "false_rate": q["false_rate"], "duplicate_rate": q["duplicate_rate"],
           "odometry_failures": r.odometry_failures}
    if front in FEATURES_ODOMETRY:
        row["off"] = _first_off(r)
    if log in SIMULATED:
        from lidarfeat.evaluate.truth import match_points

        world = slam.simulated_drive(log, n_scans=2)[1]
        truth = np.concatenate((world.corners(), world.circles[:, :2]))
        ia, ib = match_points(r.landmarks, truth, 0.3)
        row["nees"] = float(pose_nees(r.poses, r.pose_cov, r.reference).mean())
        row["landmark_rmse"] = _rmse(r.landmarks[ia], truth[ib])
        # The map in the frame that lays the trajectory onto the reference
        # (as the aligned ATE is read): what is left is the map's own error,
        # not the drift of its whole frame from the first pose.
        moved = apply_transform(align(r.poses, r.reference),
                                np.column_stack((r.landmarks, np.zeros(len(r.landmarks)))))
        row["landmark_rmse_aligned"] = _rmse(moved[ia, :2], truth[ib])
    if (front == "structure-tensor" and seed == 1) or front == "features":
        FIGURES.mkdir(parents=True, exist_ok=True)
        what = (f"{FEATURES_ODOMETRY[front]} features, features odometry" if seed is None
                else "structure-tensor features, noisy-reference:1 odometry")
        plot_map(r, scans, FIGURES / _figure_name(log, front),
                 title=f"{log}: {what}, "
                 f"ATE {row['ate']:.2f} m (odometry alone {row['odometry_ate']:.2f} m)")
    return row


def _rmse(xy, truth):
    """Root mean square distance between matched points (metres)."""
    return float(np.sqrt(np.mean(np.sum((xy - truth) ** 2, axis=1))))


def _first_off(r, distance=1.0):
    """Where the estimate, started on the reference's first pose, is first `distance` off.

    ``{"keyframe", "scan", "path"}`` (path: metres of reference path up to there), or None.
    """

    moved = apply_transform(r.reference[0], [relative_pose(p, r.poses[0]) for p in r.poses])
    off = np.flatnonzero(np.hypot(*(moved[:, :2] - r.reference[:, :2]).T) > distance)
    if not len(off):
        return None
    k = int(off[0])
    return {"keyframe": k, "scan": int(r.keyframes[k]),
            "path": float(path_length(r.reference)[k])}


def _figure_name(log, front):
    return f"slam_{log}.png" if front == "structure-tensor" else f"slam_{log}_{front}.png"


def _feature_odometry(job):
    """Registration of consecutive keyframe pairs (keyframes by the reference motion)."""
    log, front, data, peers = job
    scans = _scans(log, data)
    poses = np.array([s.pose for s in scans])
    if front == "falko":
        ext = ExternalDetections(_peer(log, peers))
        feats = [ext.scans[i] for i in range(len(scans))]
    else:
        det = make_detector("structure-tensor")
        feats = [det.detect(s) for s in scans]
    cfg = slam.SlamConfig()
    keys = [0]
    for i in range(1, len(scans)):
        step = relative_pose(poses[i], poses[keys[-1]])
        if np.hypot(*step[:2]) >= cfg.keyframe_distance or abs(step[2]) >= cfg.keyframe_angle:
            keys.append(i)
    good = wrong = wrong_failed = 0
    times = []
    for a, b in zip(keys[:-1], keys[1:]):
        truth = relative_pose(poses[b], poses[a])
        t = time.perf_counter()
        r = register(feats[b], feats[a])
        times.append(time.perf_counter() - t)
        e = r.pose - truth
        e[2] = (e[2] + np.pi) % (2 * np.pi) - np.pi
        good += bool(r.success and np.hypot(*e[:2]) < 0.05 and abs(e[2]) < np.radians(1))
        if np.hypot(*e[:2]) > 0.5:
            wrong += 1
            wrong_failed += not r.success
    n = len(keys) - 1
    return {"log": log, "front": front, "pairs": n, "within": good / n, "wrong": wrong,
            "wrong_failed": wrong_failed, "median_ms": 1e3 * float(np.median(times))}


#: Victoria Park front-ends: name -> (label, detector spec, detector Config or None).
VP_FRONTS = {"structure-tensor": ("this detector", "structure-tensor", None),
             "sparse": ("this detector, sparse objects (trunks)", "structure-tensor",
                        {"sparse_objects": True}),
             "tree": ("tree baseline (isotropic 5 cm)", "tree", None)}


def victoria_park(laser, gps, front="sparse", figure=None):
    """SLAM on Victoria Park with its dead reckoning (``log`` odometry), scored against GPS.

    `laser` is the CSV slice or ``aa3_lsr2.mat`` (with ``aa3_dr.mat`` beside
    it), `gps` is ``aa3_gpsx.mat``. GPS gives positions only, in a frame of
    its own: the estimate and the dead reckoning are interpolated at the
    times of the fixes within the keyframes' span, each laid onto the fixes
    by its best SE(2) fit of the positions, and scored by the RMS distance.
    The map figure goes to `figure` with the fixes laid onto the estimate.
    """
    import lidarfeat
    from lidarfeat.datasets.victoria_park import read_gps

    label, spec, options = VP_FRONTS[front]
    scans = list(datasets.open(laser))
    times, fixes = read_gps(gps)
    detector = make_detector(spec, None if options is None else lidarfeat.Config(**options))
    start = time.perf_counter()
    r = slam.run(scans, odometry="log", detector=detector,
                 config=slam.SlamConfig(default_sigma=KEYPOINT_SIGMA))
    seconds = time.perf_counter() - start
    inside = (times >= r.stamps[0]) & (times <= r.stamps[-1])
    if inside.sum() < 2:
        raise ValueError(f"{gps}: {int(inside.sum())} GPS fixes within the keyframes' span "
                         f"{r.stamps[0]:g}-{r.stamps[-1]:g} s (need 2 or more)")
    t, xy = times[inside], fixes[inside]
    est, dr = interpolate(r.stamps, r.poses, t), interpolate(r.stamps, r.odometry, t)
    row = {"front": front, "laser": Path(laser).name, "scans": len(scans),
           "span": [float(r.stamps[0]), float(r.stamps[-1])], "fixes": int(inside.sum()),
           "fix_span": [float(t[0]), float(t[-1])],
           "keyframes": len(r.poses), "landmarks": len(r.landmarks),
           "loop_closures": r.loop_closures, "seconds": seconds,
           "path": float(path_length(r.poses)[-1]),
           "odometry_path": float(path_length(r.odometry)[-1]),
           "ate_gps": ate_positions(est, xy), "odometry_ate_gps": ate_positions(dr, xy),
           "max_from_odometry": float(np.max(np.hypot(*(r.poses[:, :2]
                                                        - r.odometry[:, :2]).T)))}
    # The fixes laid onto the dead reckoning: where their residual changes by more than
    # half a metre from one fix to the next, the GPS jumped (the car cannot).
    residual = _laid(xy, dr) - dr[:, :2]
    jump = np.hypot(*np.diff(residual, axis=0).T)
    row["jumps"] = [[float(t[i + 1]), float(jump[i])] for i in np.flatnonzero(jump > 0.5)]
    if figure is not None:
        laid = _laid(xy, est)
        title = (f"Victoria Park, {len(scans)} scans: {label}, the car's dead reckoning\n"
                 f"ATE against GPS {row['ate_gps']:.2f} m (dead reckoning alone "
                 f"{row['odometry_ate_gps']:.2f} m)")
        plot_map(r, scans, figure, fixes=laid, title=title)
        _gps_residual_figure(t, np.hypot(*(laid - est[:, :2]).T), np.hypot(*residual.T),
                             Path(figure).with_name(Path(figure).stem + "_gps.png"), title)
    return row


def _laid(fixes, poses):
    """The fixes moved by the SE(2) transform that best lays them onto the poses' positions."""

    pad = np.zeros((len(fixes), 1))
    as_poses = np.hstack((fixes, pad))
    return apply_transform(align(as_poses, np.hstack((poses[:, :2], pad))), as_poses)[:, :2]


def _gps_residual_figure(t, est_error, dr_error, path, title):
    """Distance of each GPS fix (after the best fit) from the estimate and the dead reckoning."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from lidarfeat.evaluate.report import save_figure

    fig = Figure(figsize=(8.0, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(t, dr_error, color="#d98c1a", ls="--", marker=".", ms=4, lw=0.8,
            label="dead reckoning alone")
    ax.plot(t, est_error, color="#1f4e9c", marker=".", ms=4, lw=0.8, label="estimate")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance from the GPS fix (m)")
    ax.set_ylim(0.0, None)
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=9)
    fig.legend(loc="outside lower center", ncols=2, fontsize=8, frameon=False)
    save_figure(fig, path, dpi=130)


#: The Victoria Park front-end whose map goes into docs/slam.md.
VP_FIGURE = "sparse"


def _victoria_park_job(job):
    laser, gps, front = job
    figure = FIGURES / f"slam_victoria-park_{front}.png" if front == VP_FIGURE else None
    return victoria_park(laser, gps, front, figure)


def _load():
    results = json.loads(OUT.read_text()) if OUT.is_file() else {"slam": [], "odometry": []}
    results.setdefault("victoria-park", [])
    return results


def _save(results):
    OUT.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(OUT) as f:
        f.write(json.dumps(results, indent=1).encode("utf-8"))


def _fmt(v, f=".2f"):
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, f)


def _table_row(label, g, sim, odometry=False):
    """One table row: the mean over the runs `g`, or over their odometry alone."""
    pre = "odometry_" if odometry else ""

    def m(key, i=None, f=".2f"):
        return _fmt(float(np.mean([r[key] if i is None else r[key][i] for r in g])), f)

    a = [r[pre + "ate"] for r in g]
    seeds = ",".join("-" if r["seed"] is None else str(r["seed"]) for r in g)
    cells = [label, seeds, f"{_fmt(np.mean(a))} ({_fmt(min(a))}-{_fmt(max(a))})",
             m(pre + "ate_unaligned"), f"{m(pre + 'rpe1', 0, '.3f')} / {m(pre + 'rpe1', 1, '.1f')}",
             f"{m(pre + 'rpe10', 0)} / {m(pre + 'rpe10', 1, '.1f')}"]
    if odometry:
        cells += ["-"] * (8 if sim else 6)
    else:
        cells += [m("keyframes", f=".0f"), m("landmarks", f=".0f"), m("loop_closures", f=".0f"),
                  m("false_rate", f=".3f"), m("duplicate_rate", f=".3f"), m("seconds", f=".1f")]
        if sim:
            rmse = f"{m('landmark_rmse', f='.3f')} / {m('landmark_rmse_aligned', f='.3f')}"
            cells += [m("nees"), rmse]
    return "| " + " | ".join(cells) + " |"


FRONTS = {"structure-tensor": "this detector, its covariances",
          "isotropic": "this detector, isotropic (mean sigma)",
          "point": "this detector, point factor (CustomFactor)",
          "falko": "FALKO tuned (isotropic 5 cm)",
          "flirt": "FLIRT edge (isotropic 5 cm)",
          "line-corner": "line-corner baseline, its covariances",
          "tree": "tree baseline (isotropic 5 cm)",
          "features": "this detector, features odometry",
          "falko-features": "FALKO tuned, features odometry"}


METHOD = """## How the back-end works

- Keyframes: a scan after the odometry moved 0.3 m or turned 15 degrees
  since the last keyframe (on Intel nearly every scan: its steps have a
  median of 0.67 m and 22 degrees).
- Odometry factors: `BetweenFactorPose2`, covariance from the noise model
  (forward 3 % + 2 mm, lateral 1 % + 2 mm, heading 0.02 rad/m +
  3 % of the turn + 0.002 rad; the 2 % scale and 0.01 rad/m heading biases
  of `noisy-reference` are not in it).
- Odometry calibration (`SlamConfig.calibrate_odometry`,
  `lidarfeat.slam.odometry.OdometryCalibration`): every ten keyframes, the
  scale error of the distance and the heading bias per metre are fitted by
  least squares to the measured steps against the iSAM2 estimate, over the
  steps between keyframes that both paired at least three features with
  landmarks (elsewhere the estimate only follows the odometry), after 10 m
  of such steps and within 10 % and 0.05 rad/m; later steps are corrected
  by them before they become factors.
- Observation factors: each feature with its own 2x2 covariance, plus 3 cm
  in quadrature (`SlamConfig.min_sigma`), Cauchy kernel at 2.5 sigma;
  `bearing-range` (`BearingRangeFactor2D`, the covariance through the
  Jacobian of bearing and range) by default, `point` (a `CustomFactor` on
  the point in the robot frame) as an option.
- Association (`lidarfeat.slam.association`): registration of the keyframe
  to the landmarks near its prediction (Mahalanobis gate under the
  uncertainty relative to the local map, two-point consensus, Gauss-Newton),
  then pairs unique both ways inside the chi-square gate, of which only the
  largest jointly compatible set is kept (joint Mahalanobis distance under
  the pose covariance they share); when the alignment failed, those pairs
  update the pose and its covariance (an iterated Kalman update), so the
  gates of the next keyframe stay as narrow as the map allows; a wider
  constellation match (three sigma of the pose marginal, 4 pairs) when the
  alignment fails; new landmarks only where no landmark of the kind is in
  the gate or within 0.5 m; tentative until seen twice. The pose
  covariances of iSAM2 and of the odometry are in the robot's axes; the
  gates read them turned into the world's. iSAM2 starts each keyframe's
  pose where the association put it, not at the odometry's prediction.
- Loop closure: the landmarks of the last 10 keyframes and the keyframe's
  own features registered against landmarks unseen for 30 keyframes,
  within three sigma of the drift,
  accepted only if the keyframe's own features then align with the old
  landmarks; duplicates closer than 0.15 m that were never seen together
  are merged.
"""

LIMITS = """## Known limits

- The runs are chaotic: a change far below any threshold moves them by
  more than the tuning steps do. A loose prior of 10 m on each landmark
  (about 1e-5 of one observation's weight; tuning log, step 12) took
  Intel's mean ATE over seeds 1-3 from 0.93 m to 2.11 m; leaving the chord
  across a vertex out of the junction (docs/tuning.md step 28: 0.4 % of
  the features move by more than 5 cm) took it from 0.82 to 2.58 m. The
  tuning steps from 14 on are therefore run over seeds 1-6. Differences
  between front-ends or settings smaller than the spread over seeds say
  little: the detector's `min_information` filter (docs/tuning.md step
  29) took ACES from 0.86 to 3.06 m over seeds 1-3, but over seeds 1-16
  the two feature sets give 2.36 and 1.78 m, single runs 0.23-6.62 m
  either way.
- Intel: 0.11 m over seeds 1-3 (0.09 / 0.12 / 0.12), false associations
  0.8 %, and 21 % of the landmarks are duplicates of another (a place
  mapped again after a loop that was not closed). Every seed ends below
  FALKO's keypoints (0.18 / 0.44 / 0.86 m); against the same features with
  one isotropic covariance (0.11 / 0.33 / 0.11 m) seeds 1 and 2 end below
  and seed 3 above, by 2 cm. Over seeds 1-12 the detector's covariances
  give 0.49 m (median 0.12 m; seed 8 ends at 3.33 m), the isotropic one
  0.33 m (median 0.20 m). Whole runs of scans in Intel's corridors hold
  0-3 features: there the heading drifts with the odometry (13 degrees
  within the first 75 keyframes on seed 1 before tuning step 14), and
  only a loop closure can take it back. With the features before
  docs/tuning.md step 30, seed 1 came back to its start near keyframe 190
  1.7 m and 11 degrees off while the pose's marginal, which bounds the
  loop closure's search, claimed 0.11-0.30 m (it holds neither the wrong
  associations nor the odometry's biases): the loop was not closed there
  and the run ended at 0.78 m. Searching wider with the distance driven
  took that seed to 0.14-0.27 m but FALKO's keypoints from 0.18 to
  5.2-7.6 m (tuning log, step 28).
- Every shared log with reference poses ends below odometry alone on every
  seed, but the outdoor Freiburg campus (33 m against 218 m) and the MIT
  infinite corridor (29 m against 143 m) are far from usable maps, with
  few keyframes closing a loop. Of the logs outside the tuning runs,
  Freiburg 079 ends at 0.49 m (0.83 / 0.53 / 0.10), Seattle at 0.17 m and
  the flirtlib Intel log at 0.43 m (0.44 / 0.17 / 0.67).
- CSAIL ends at 4.74 / 6.60 / 4.50 m with 3.0 % false associations (over
  seeds 1-12 4.23 m, against 2.89 m with the features before
  docs/tuning.md step 30; the spread over seeds is wider than most
  changes); FALKO's keypoints end at 11.65 m there on seed 1, the
  isotropic covariance at 4.96 m (odometry alone: 12.4 m).
- Pose NEES in the simulated park is below 1.5 (0.58 / 0.49 / 1.40): the
  covariances are conservative there. The detector's trunk covariances
  are (the features' own NEES in this drive is 1.0 where 2 is
  consistent), and the 3 cm floor (`SlamConfig.min_sigma`) makes them
  conservative five times over in variance (feature NEES 0.18); without
  the floor the pose NEES is 1.08 on seed 1.
- In the simulated office the pose NEES is 2.53 / 1.58 / 4.86 (mean 3.0).
  With the features before docs/tuning.md step 30 it was 14.75 on seed 2:
  a stretch without features turned the heading by 9 degrees, more than
  the odometry covariance allows (it leaves out the biases), and the loop
  found on the way back closed only in part (41 % of the landmarks mapped
  twice); with the detector of step 30, 9 % are and the loop closes. In the frame of the first pose
  the landmarks lie 7.7 / 4.1 / 13.4 cm RMS from the true corners (seeds 1
  and 3: the whole map a few degrees off, which the corridor's corners do
  not observe well); in the frame that lays the trajectory onto the
  reference, as the aligned ATE is read, 2.5 / 2.7 / 2.1 cm. Over seeds
  1-12 (above) the pose NEES averages 2.95, with 9 of the 12 seeds within
  1.5-6, and the aligned landmark RMSE 2.6 cm (at most 4.3 cm); in the
  park the NEES is below 1.5 on every seed.
- The tree and line-corner baselines give 1-2 features per scan indoors:
  through the same back-end Intel ends at 3.30 m (tree) and 2.08 m
  (line-corner) over seeds 1-3, with 2-6 % false associations; on CSAIL
  seed 1 the tree run ends at 10.75 m, near odometry alone (12.43 m).
- `features` odometry (no wheel odometry: each keyframe registered to the
  previous one) diverges on every log and on both simulated drives: aligned
  ATE 8-182 m against 0.01-33 m with `noisy-reference` odometry, 11-41 %
  false associations on the real logs. Registration fails on 41-78 % of the
  real logs' keyframes (ambiguous constellations, too few features or
  supporting pairs, too few candidates consistent with the prediction), and
  each such keyframe is placed on the previous step, as
  `SlamConfig.features_odometry_sigma` says: where the robot turns or stops,
  the repeated step draws the circles of the dashed line in the figures
  (Intel, Freiburg 079), and the association starts from a prediction
  metres off. In the simulated park registration fails only at the drive's
  three 90-degree turns made between two scans (keyframes 41, 75 and 116),
  which the constant-velocity prediction (0.4 rad wide) cannot reach: the
  feature odometry goes on straight, the estimate turns only in part, and
  65 % of the landmarks are trunks mapped a second time. In the simulated
  office (2.3 features a scan) registration fails on 79 of 100 keyframes,
  most of them with fewer than three features, the 180-degree turn in place
  among them: the feature odometry runs on down the corridor. FALKO's keypoints do no better (Intel 11.8 m, ACES
  20.7 m, CSAIL 18.3 m).
- Victoria Park: the shared slice is 22 s of a 30-minute run, 22 m of
  nearly straight road (the heading turns by 4 degrees), the car at rest
  before 24.6 s and after 35.8 s. The GPS fixes jump by about a metre at
  30.4 s and 32.4 s, one lies 2 m off at 36.0 s after which a second passes
  without a fix, and between the jumps they drift against the dead
  reckoning by up to 0.3 m, also while the car stands still. All three
  front-ends and the dead reckoning alone end at 0.77-0.80 m against GPS:
  the GPS's error, not theirs. The estimates bend away from the dead
  reckoning by up to 0.7 m over 7-10 landmarks and no loop; whether that is
  better or worse, GPS with metre jumps over 22 m cannot tell. What the slice
  shows is that the loader, the vehicle model and the scoring run end to
  end; the whole `aa3_lsr2.mat`, with its loops, is what would measure SLAM.
"""


VP_TEXT = """The car's own dead reckoning (`odometry="log"`: the wheel speed and steering
through the Ackermann model of `lidarfeat.datasets.victoria_park.DeadReckoning`,
wheelbase 2.83 m, encoder 0.76 m left of the centre line, laser at (L + 0.95,
0.5) m from the rear axle; the odometry factors' covariance from the default
`OdometryModel`), default `SlamConfig` (features beyond 20 m are not used).
GPS (`aa3_gpsx.mat`, read by `lidarfeat.datasets.victoria_park.read_gps`) is
a position in a frame of its own: the estimate and the dead reckoning are
interpolated at the times of the fixes within the keyframes' span
(`lidarfeat.evaluate.trajectory.interpolate`), each laid onto the fixes by its
best SE(2) fit of the positions, and the ATE is the RMS distance left
(`ate_positions`). Where the antenna sits on the car is not given: the
laser's position is scored. The same code runs on the whole `aa3_lsr2.mat`
(`--victoria-park PATH`, with `aa3_dr.mat` and `aa3_gpsx.mat` beside it)."""


def _by_seed(rows, log, front):
    """The seeded runs of `front` on `log`, by seed, in the order of the seeds."""
    return dict(sorted((r["seed"], r) for r in rows if r["log"] == log
                       and r["front"] == front and r["seed"] is not None))


def _many_seeds_section(rows):
    """Lines of the tables over every seed run: MANY_FRONTS on the COMPARED logs, this
    detector on the SIMULATED drives."""
    lines = []
    for log in COMPARED:
        by = {f: _by_seed(rows, log, f) for f in MANY_FRONTS}
        if len(by["structure-tensor"]) <= len(HEADLINE_SEEDS):
            continue
        if not lines:
            lines = ["## Over more seeds", "",
                     ("The same runs over every seed in docs/slam.json: single runs are "
                      "chaotic, so differences smaller than the spread below say little. "
                      "*Lower on*: seeds on which this detector's aligned ATE is below the "
                      "front-end's, of the seeds both ran."), "",
                     ("| log | front-end | seeds | ATE aligned, mean | median | min-max | "
                      "false assoc. | duplicates | this detector lower on |"),
                     "|---|---|---|---|---|---|---|---|---|"]
        mine = by["structure-tensor"]
        for f in MANY_FRONTS:
            g = list(by[f].values())
            if not g:
                continue
            a = np.array([r["ate"] for r in g])
            both = [s for s in by[f] if s in mine]
            lower = "-" if f == "structure-tensor" else (
                f"{sum(mine[s]['ate'] < by[f][s]['ate'] for s in both)} of {len(both)}")
            lines.append(f"| {log} | {FRONTS[f]} | {min(by[f])}-{max(by[f])} | "
                         f"{np.mean(a):.2f} | {np.median(a):.2f} | {a.min():.2f}-{a.max():.2f} | "
                         f"{np.mean([r['false_rate'] for r in g]):.3f} | "
                         f"{np.mean([r['duplicate_rate'] for r in g]):.3f} | {lower} |")
    sim = []
    for log in SIMULATED:
        g = list(_by_seed(rows, log, "structure-tensor").values())
        if len(g) <= len(HEADLINE_SEEDS):
            continue
        if not sim:
            sim = ["", ("Simulated drives, this detector: the pose NEES (3 when consistent) "
                        "and the landmarks' RMS distance from the truth in the frame that "
                        "lays the trajectory onto it, per seed."), "",
                   ("| drive | seeds | ATE aligned, mean | odometry alone | pose NEES, mean | "
                    "seeds with NEES in 1.5-6 | landmark RMSE aligned, mean / largest (cm) |"),
                   "|---|---|---|---|---|---|---|"]
        nees = np.array([r["nees"] for r in g])
        lm = 100 * np.array([r["landmark_rmse_aligned"] for r in g])
        sim.append(f"| {log} | {g[0]['seed']}-{g[-1]['seed']} | "
                   f"{np.mean([r['ate'] for r in g]):.3f} | "
                   f"{np.mean([r['odometry_ate'] for r in g]):.2f} | {nees.mean():.2f} | "
                   f"{int(((nees >= 1.5) & (nees <= 6)).sum())} of {len(g)} | "
                   f"{lm.mean():.1f} / {lm.max():.1f} |")
    if sim and not lines:
        lines = ["## Over more seeds"]
    lines += sim
    return lines + [""] if lines else []


def _victoria_park_section(rows):
    if not rows:
        return []
    lines = ["## victoria-park", "", VP_TEXT, "",
             "| front-end | scans | keyframes | landmarks | loop closures | GPS fixes (s) | "
             "ATE against GPS | dead reckoning alone | farthest from dead reckoning | "
             "path (m), estimate / dead reckoning | time (s) |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for front in VP_FRONTS:
        for r in (r for r in rows if r["front"] == front):
            lines.append(
                f"| {VP_FRONTS[front][0]} | {r['scans']} ({r['laser']}) | {r['keyframes']} | "
                f"{r['landmarks']} | {r['loop_closures']} | {r['fixes']} "
                f"({r['fix_span'][0]:.1f}-{r['fix_span'][1]:.1f}) | {r['ate_gps']:.2f} | "
                f"{r['odometry_ate_gps']:.2f} | {r['max_from_odometry']:.2f} | "
                f"{r['path']:.1f} / {r['odometry_path']:.1f} | {r['seconds']:.1f} |")
    jumps = rows[0]["jumps"]
    lines += ["", "GPS jumps (the fixes' residual against the dead reckoning changing by "
              "more than 0.5 m from one fix to the next): " + (", ".join(
                  f"{size:.2f} m at {t:.1f} s" for t, size in jumps) or "none") + ".", ""]
    for name, what in ((f"slam_victoria-park_{VP_FIGURE}.png", "victoria-park map"),
                       (f"slam_victoria-park_{VP_FIGURE}_gps.png",
                        "victoria-park, distance from the GPS fixes")):
        if (FIGURES / name).is_file():
            lines += [f"![{what}](figures/{name})", ""]
    return lines


def render(results, out_md):
    rows = results["slam"]
    order = [*SIMULATED, *LOGS]
    logs = sorted(dict.fromkeys(r["log"] for r in rows),
                  key=lambda log: order.index(log) if log in order else len(order))
    lines = ["# Landmark SLAM: every front-end through the same back-end", "",
             "Written by `python benchmarks/slam.py`. Odometry: `noisy-reference` (the "
             "reference increments corrupted by the wheeled-robot model of "
             "`lidarfeat.slam.odometry.OdometryModel`), seeds as listed; the rows "
             "*features odometry* use no wheel odometry: each keyframe is registered to the "
             "previous one (no seed, `-`), and their *alone* row is those registrations "
             "chained; Victoria Park has the car's own dead reckoning. The same "
             "association and iSAM2 back-end for every front-end (default `SlamConfig`). "
             "ATE in metres (aligned: best SE(2) fit; unaligned: start pose on the "
             "reference's), RPE over 1 m and 10 m of path (translation m / rotation deg), "
             "false associations and duplicate landmarks judged by the reference poses "
             "(`lidarfeat.slam.quality`), time of the whole run on one core of a shared "
             "machine. Mean over seeds, spread (min-max) of the aligned ATE in brackets.", ""]
    for log in logs:
        mine = sorted((r for r in rows if r["log"] == log
                       and (r["seed"] is None or r["seed"] in HEADLINE_SEEDS)),
                      key=lambda r: r["seed"] or 0)
        sim = log in SIMULATED
        lines += [f"## {log}", "",
                  "| front-end | seeds | ATE aligned | ATE unaligned | RPE 1 m | RPE 10 m | "
                  "keyframes | landmarks | loop closures | false assoc. | duplicates | "
                  "time (s) |" + (" pose NEES | landmark RMSE (m), unaligned / aligned |"
                                  if sim else ""),
                  "|---|---|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if sim else "")]
        noisy = list({r["seed"]: r for r in mine if r["seed"] is not None}.values())
        if noisy:
            lines.append(_table_row("odometry alone", noisy, sim, odometry=True))
        for front, label in FRONTS.items():
            g = [r for r in mine if r["front"] == front]
            if g and front in FEATURES_ODOMETRY:
                lines.append(_table_row(f"{label} alone", g, sim, odometry=True))
            if g:
                lines.append(_table_row(label, g, sim))
        per_seed = {}
        for r in (r for r in mine if r["seed"] is not None):
            per_seed.setdefault(r["seed"], {})[r["front"]] = r["ate"]
        lines += ["", "Aligned ATE by seed: " + "; ".join(
            f"seed {s}: " + ", ".join(f"{f} {v:.2f}" for f, v in sorted(d.items()))
            for s, d in sorted(per_seed.items())), ""]
        for r in (r for r in mine if r["front"] in FEATURES_ODOMETRY and "off" in r):
            off = r["off"]
            lines += [f"{FRONTS[r['front']][0].upper()}{FRONTS[r['front']][1:]}: registration "
                      f"failed on {r['odometry_failures']} of {r['keyframes']} keyframes "
                      "(each then placed on the previous step); started on the reference's "
                      "first pose, the estimate " + (
                          "stays within 1 m of it." if off is None else
                          f"is first 1 m off at keyframe {off['keyframe']} (scan {off['scan']}, "
                          f"after {off['path']:.1f} m of path)."), ""]
        for front in ("structure-tensor", *FEATURES_ODOMETRY):
            fig = FIGURES / _figure_name(log, front)
            if fig.is_file():
                what = "" if front == "structure-tensor" else f", {FRONTS[front]}"
                lines += [f"![{log} map{what}](figures/{fig.name})", ""]
    lines += _many_seeds_section(rows)
    lines += _victoria_park_section(results["victoria-park"])
    lines += [METHOD, ""]
    if results["odometry"]:
        lines += ["## Feature odometry: registration of consecutive keyframes", "",
                  "Keyframes by the reference motion (0.3 m or 15 degrees), each pair "
                  "registered without a prior. *Within*: share of pairs registered "
                  "successfully within 5 cm and 1 degree of the reference; *wrong*: pairs "
                  "whose returned pose is more than 0.5 m off, and how many of those were "
                  "reported as failures.", "",
                  "| log | front-end | pairs | within 5 cm / 1 deg | wrong > 0.5 m | "
                  "of which reported failed | median time (ms) |", "|---|---|---|---|---|---|---|"]
        # In the order of LOGS, this detector first: rows arrive as the workers finish.
        order = sorted(results["odometry"], key=lambda r: (
            LOGS.index(r["log"]) if r["log"] in LOGS else len(LOGS), r["log"],
            r["front"] != "structure-tensor"))
        for r in order:
            share = r["wrong_failed"] / r["wrong"] if r["wrong"] else float("nan")
            lines.append(f"| {r['log']} | {r['front']} | {r['pairs']} | {r['within']:.3f} | "
                         f"{r['wrong']} | {r['wrong_failed']} ({_fmt(share, '.3f')}) | "
                         f"{r['median_ms']:.2f} |")
        lines.append("")
    lines += [LIMITS, TUNING.read_text()]
    with atomic_file(out_md) as f:
        f.write("\n".join(lines).encode("utf-8"))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", default=str(REPO.parent / "shared" / "datasets"))
    p.add_argument("--peers", default=str(REPO.parent / "shared" / "peers"))
    p.add_argument("--logs", default=",".join(LOGS + ("victoria-park",)),
                   help="shared logs to run (the simulated drives always run)")
    p.add_argument("--victoria-park", default=str(REPO.parent / "shared" / "datasets" /
                                                  "victoria-park" / "vp_first106_scans.csv"),
                   help="the CSV slice, or aa3_lsr2.mat with aa3_dr.mat beside it")
    p.add_argument("--gps", default=None,
                   help="aa3_gpsx.mat (default: beside the Victoria Park file)")
    p.add_argument("--seeds", default=",".join(map(str, HEADLINE_SEEDS)))
    p.add_argument("--many-seeds", type=int, default=12,
                   help="also run MANY_FRONTS on the COMPARED logs, and this detector on "
                   "the SIMULATED drives, over seeds 1..N (0: no)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--front-ends", default="",
                   help="run only these front-ends (comma-separated names of FRONTS or "
                   "VP_FRONTS); the other rows of docs/slam.json stay as they are")
    p.add_argument("--render-only", action="store_true")
    p.add_argument("--out", default=str(REPO / "docs" / "slam.md"))
    args = p.parse_args(argv)
    results = _load()
    if not args.render_only:
        seeds = [int(s) for s in args.seeds.split(",")]
        logs = [s for s in args.logs.split(",") if s]
        vp = "victoria-park" in logs
        logs = [s for s in logs if s != "victoria-park"]
        wanted = [f for f in args.front_ends.split(",") if f] or list(
            dict.fromkeys((*FRONTS, *VP_FRONTS)))
        unknown = sorted(set(wanted) - set(FRONTS) - set(VP_FRONTS))
        if unknown:
            p.error(f"unknown front-end(s) {', '.join(unknown)}: expected "
                    f"{', '.join(dict.fromkeys((*FRONTS, *VP_FRONTS)))}")
        jobs = []
        for log in [*SIMULATED, *logs]:
            fronts = ["structure-tensor"]
            if log in SIMULATED + COMPARED:
                fronts.append("isotropic")
            fronts += [f for f in PEERS if log in COMPARED and _peer(log, args.peers, f).is_file()]
            if log == "intel":
                fronts.append("point")
            if log in COMPARED:
                fronts += BASELINES
            for seed in seeds:
                for front in fronts:
                    if log != "intel" and front != "structure-tensor" and seed != 1:
                        continue
                    jobs.append((log, front, seed, args.data, args.peers))
            # Features odometry once per log: without a seed the run is deterministic.
            jobs += [(log, front, None, args.data, args.peers)
                     for front, peer in FEATURES_ODOMETRY.items()
                     if peer not in PEERS
                     or (log in COMPARED and _peer(log, args.peers, peer).is_file())]
        jobs += [(log, front, seed, args.data, args.peers) for log in logs if log in COMPARED
                 for seed in range(1, args.many_seeds + 1) for front in MANY_FRONTS
                 if front not in PEERS or _peer(log, args.peers, front).is_file()]
        jobs += [(log, "structure-tensor", seed, args.data, args.peers) for log in SIMULATED
                 for seed in range(1, args.many_seeds + 1)]
        jobs = list(dict.fromkeys(j for j in jobs if j[1] in wanted))
        done = {(r["log"], r["front"], r["seed"]) for r in results["slam"]}
        # The longest runs first, so that no worker is left with one at the end.
        jobs = sorted((j for j in jobs if j[:3] not in done), key=lambda j: (
            0 if j[0] in SIMULATED else -_log_file(j[0], args.data).stat().st_size))
        odo_jobs = [(log, f, args.data, args.peers) for log in logs
                    for f in ("structure-tensor", "falko")
                    if (f != "falko" or _peer(log, args.peers).is_file())
                    and (log, f) not in {(r["log"], r["front"]) for r in results["odometry"]}]
        laser = Path(args.victoria_park)
        gps = Path(args.gps) if args.gps else laser.with_name("aa3_gpsx.mat")
        vp_jobs = [(str(laser), str(gps), f) for f in VP_FRONTS if vp and f in wanted
                   and (laser.name, f) not in {(r["laser"], r["front"])
                                               for r in results["victoria-park"]}]
        with multiprocessing.Pool(args.workers) as pool:
            for row in pool.imap_unordered(_victoria_park_job, vp_jobs):
                results["victoria-park"].append(row)
                _save(results)
                print({k: row[k] for k in ("front", "fixes", "ate_gps", "odometry_ate_gps",
                                           "seconds")}, flush=True)
            for row in pool.imap_unordered(_feature_odometry, odo_jobs):
                results["odometry"].append(row)
                _save(results)
                print(row, flush=True)
            for row in pool.imap_unordered(_one, jobs):
                results["slam"].append(row)
                _save(results)
                print({k: row[k] for k in ("log", "front", "seed", "ate", "odometry_ate",
                                           "false_rate", "seconds")}, flush=True)
    render(results, Path(args.out))


if __name__ == "__main__":
    main()
