"""benchmarks/slam.py: Victoria Park scored against GPS, on MATLAB files of the dataset's
layout built from a simulated drive between rows of trunks, and the tables' rows."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.io

pytest.importorskip("gtsam", reason="SLAM needs the slam extra (gtsam)")

from lidarfeat import simulate  # noqa: E402
from lidarfeat.datasets import FormatError  # noqa: E402
from lidarfeat.datasets.victoria_park import DeadReckoning, read_gps  # noqa: E402
from lidarfeat.evaluate.trajectory import apply_transform  # noqa: E402

_SPEC = importlib.util.spec_from_file_location(
    "slam_benchmark", Path(__file__).resolve().parents[1] / "benchmarks" / "slam.py")
bench = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bench)

#: Where the dead reckoning's frame lies in the world, and the world in the GPS frame.
WORLD_FROM_DR = np.array([1.0, 0.0, 0.05])
GPS_FROM_WORLD = np.array([-67.7, -41.7, 0.66])


def _write_drive(folder, rng):
    """aa3_lsr2.mat, aa3_dr.mat and aa3_gpsx.mat of a 7 s drive, in the dataset's units (ms, cm)."""
    trunks = [(x, side * rng.uniform(4.0, 9.0), rng.uniform(0.15, 0.35))
              for x in np.arange(2.0, 40.0, 3.0) for side in (-1, 1)]
    world = simulate.World(np.empty((0, 2, 2)), np.array(trunks))
    t_dr = np.arange(0.0, 7.0, 0.025)
    speed = np.where(t_dr < 1.0, 0.0, 3.0)  # at rest for a second, as the car starts
    steering = 0.04 * np.sin(t_dr / 2.0)
    dr = DeadReckoning()
    t_scan = np.arange(0.1, 7.0, 0.2)
    laser, k = [], 0
    for t in t_scan:
        while k < len(t_dr) and t_dr[k] <= t:
            dr.update(t_dr[k], speed=speed[k], steering=steering[k])
            k += 1
        pose = apply_transform(WORLD_FROM_DR, dr.laser_pose(t)[None])[0]
        sc = simulate.scan(world, pose, resolution=math.radians(0.5), noise=0.01,
                           range_max=80.0, rng=rng)
        words = np.full(361, 8191, dtype=np.uint16)
        words[sc.beam] = np.round(sc.ranges * 100.0).astype(np.uint16)
        laser.append(words)
    scipy.io.savemat(folder / "aa3_lsr2.mat", {
        "LASER": np.array(laser), "TLsr": np.round(t_scan * 1000.0)[:, None].astype(np.uint32)})
    scipy.io.savemat(folder / "aa3_dr.mat", {
        "time": np.round(t_dr * 1000.0)[:, None].astype(np.int32), "speed": speed[:, None],
        "steering": steering[:, None]})
    # GPS at 5 Hz from before the first scan to after the last, 3 cm noise, one 1.5 m jump.
    t_gps = np.arange(0.0, 7.4, 0.2)
    dr = DeadReckoning()
    fixes, k = [], 0
    for t in t_gps:
        while k < len(t_dr) and t_dr[k] <= t:
            dr.update(t_dr[k], speed=speed[k], steering=steering[k])
            k += 1
        fixes.append(apply_transform(GPS_FROM_WORLD, apply_transform(
            WORLD_FROM_DR, dr.laser_pose(t)[None]))[0, :2])
    fixes = np.array(fixes) + 0.03 * rng.standard_normal((len(t_gps), 2))
    jump = t_gps >= 4.0
    fixes[jump] += [1.5, 0.0]
    scipy.io.savemat(folder / "aa3_gpsx.mat", {
        "timeGps": np.round(t_gps * 1000.0)[:, None].astype(np.int32),
        "Lo_m": fixes[:, :1], "La_m": fixes[:, 1:]})
    return t_scan, t_gps


def test_victoria_park_benchmark_on_mat_files(tmp_path):
    t_scan, t_gps = _write_drive(tmp_path, np.random.default_rng(3))
    row = bench.victoria_park(tmp_path / "aa3_lsr2.mat", tmp_path / "aa3_gpsx.mat", "sparse",
                              tmp_path / "map.png")
    assert row["scans"] == len(t_scan)
    # Only the fixes within the keyframes' span count.
    inside = (t_gps >= row["span"][0] - 1e-9) & (t_gps <= row["span"][1] + 1e-9)
    assert row["fixes"] == inside.sum() and row["fixes"] < len(t_gps)
    assert row["landmarks"] >= 5
    # The dead reckoning is exact here: what is left against GPS is its noise and the jump,
    # which the residual shows at the fix where it happened.
    assert [round(t, 1) for t, _ in row["jumps"]] == [4.0]
    assert 1.3 < row["jumps"][0][1] < 1.7
    assert 0.55 < row["odometry_ate_gps"] < 0.8
    assert abs(row["ate_gps"] - row["odometry_ate_gps"]) < 0.1
    assert row["max_from_odometry"] < 0.2
    assert (tmp_path / "map.png").stat().st_size > 10_000
    assert (tmp_path / "map_gps.png").stat().st_size > 10_000


def test_read_gps_bad_files(tmp_path):
    p = tmp_path / "gps.mat"
    scipy.io.savemat(p, {"timeGps": [[1], [2]], "Lo_m": [[0.0], [1.0]]})
    with pytest.raises(FormatError, match="missing MATLAB variable.*La_m"):
        read_gps(p)
    scipy.io.savemat(p, {"timeGps": [[1], [2]], "Lo_m": [[0.0], [1.0]], "La_m": [[0.0]]})
    with pytest.raises(FormatError, match="differ in length"):
        read_gps(p)
    scipy.io.savemat(p, {"timeGps": [[2], [1]], "Lo_m": [[0.0], [1.0]], "La_m": [[0.0], [0.0]]})
    with pytest.raises(FormatError, match="fix 1: timeGps goes back"):
        read_gps(p)
    scipy.io.savemat(p, {"timeGps": [[1], [2]], "Lo_m": [[0.0], [np.nan]], "La_m": [[0.0], [0.0]]})
    with pytest.raises(FormatError, match="fix 1: non-finite"):
        read_gps(p)
    p.write_text("not a MATLAB file")
    with pytest.raises(FormatError, match="cannot read as a MATLAB file"):
        read_gps(p)


def _row(front, seed, ate, odometry_ate):
    return {"log": "intel", "front": front, "seed": seed, "seconds": 1.0, "keyframes": 10,
            "landmarks": 5, "loop_closures": 1, "ate": ate, "ate_unaligned": ate,
            "rpe1": [0.1, 1.0], "rpe10": [0.5, 5.0], "odometry_ate": odometry_ate,
            "odometry_ate_unaligned": odometry_ate, "odometry_rpe1": [0.2, 2.0],
            "odometry_rpe10": [1.0, 10.0], "false_rate": 0.1, "duplicate_rate": 0.2,
            "odometry_failures": 0 if seed else 7, "off": None}


def test_features_odometry_rows_stand_apart_from_the_seeded_ones(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "FIGURES", tmp_path)  # no figures: none are linked
    results = {"slam": [_row("structure-tensor", 1, 0.8, 12.0), _row("features", None, 9.0, 25.0)],
               "odometry": [], "victoria-park": []}
    out = tmp_path / "slam.md"
    bench.render(results, out)
    lines = out.read_text().splitlines()
    table = {line.split(" | ")[0]: line for line in lines if line.startswith("| ")}
    # Odometry alone is the seeded runs' only; the features run has its own.
    assert table["| odometry alone"].startswith("| odometry alone | 1 | 12.00 (12.00-12.00)")
    assert table["| this detector, features odometry alone"].startswith(
        "| this detector, features odometry alone | - | 25.00 (25.00-25.00)")
    assert table["| this detector, features odometry"].startswith(
        "| this detector, features odometry | - | 9.00 (9.00-9.00)")
    assert "Aligned ATE by seed: seed 1: structure-tensor 0.80" in lines
    assert any("registration failed on 7 of 10 keyframes" in line
               and "stays within 1 m" in line for line in lines)


def test_seeds_beyond_the_headline_go_to_their_own_table(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "FIGURES", tmp_path)
    ours = [0.2, 0.3, 0.4, 5.0, 0.1]
    falko = [0.5, 0.1, 0.6, 1.0, 0.2]
    results = {"slam": [_row("structure-tensor", s, a, 12.0) for s, a in enumerate(ours, 1)]
               + [_row("falko", s, a, 12.0) for s, a in enumerate(falko, 1)],
               "odometry": [], "victoria-park": []}
    out = tmp_path / "slam.md"
    bench.render(results, out)
    lines = out.read_text().splitlines()
    # The per-log table keeps to seeds 1-3 ...
    assert any(line.startswith("| this detector, its covariances | 1,2,3 | 0.30 (0.20-0.40)")
               for line in lines)
    # ... and the table over every seed reads all five, and counts the seeds won.
    assert "| intel | this detector, its covariances | 1-5 | 1.20 | 0.30 | 0.10-5.00 | " \
        "0.100 | 0.200 | - |" in lines
    assert "| intel | FALKO tuned (isotropic 5 cm) | 1-5 | 0.48 | 0.50 | 0.10-1.00 | " \
        "0.100 | 0.200 | 3 of 5 |" in lines


def test_simulated_drives_over_more_seeds_count_the_consistent_ones(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "FIGURES", tmp_path)
    rows = []
    for seed, nees, rmse in ((1, 2.0, 0.01), (2, 14.0, 0.30), (3, 1.0, 0.02), (4, 3.0, 0.01)):
        r = _row("structure-tensor", seed, 0.02, 1.0)
        r.update(log="office", nees=nees, landmark_rmse=rmse, landmark_rmse_aligned=rmse)
        rows.append(r)
    out = tmp_path / "slam.md"
    bench.render({"slam": rows, "odometry": [], "victoria-park": []}, out)
    assert "| office | 1-4 | 0.020 | 1.00 | 5.00 | 2 of 4 | 8.5 / 30.0 |" in \
        out.read_text().splitlines()
