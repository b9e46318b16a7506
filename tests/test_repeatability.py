"""Evaluation metrics: repeatability, chance, visibility, agreement, truth scores, and the peers."""

import csv
import math

import numpy as np
import pytest

from lidarfeat import Features, Scan, simulate
from lidarfeat.evaluate import (chance, evaluate_features, predicted_visible, relative_pose,
                                repeatability)
from lidarfeat.evaluate.agreement import agreement
from lidarfeat.evaluate.truth import match_points, truth_scores

ANGLES = np.radians(np.arange(-90.0, 90.5, 1.0))


def ring_scan(radius=20.0, pose=(0.0, 0.0, 0.0), range_max=30.0):
    """A sensor in the middle of a round room: nothing hides anything nearer than `radius`."""
    return Scan.from_ranges(np.full(len(ANGLES), radius), ANGLES, range_max=range_max,
                            pose=pose)


def wall_scan(distance, pose=(0.0, 0.0, 0.0)):
    """A wall `distance` ahead across the front half-plane."""
    r = distance / np.maximum(np.cos(ANGLES), 1e-3)
    return Scan.from_ranges(np.minimum(r, 29.0), ANGLES, range_max=30.0, pose=pose)


def test_relative_pose_round_trip():
    a, b = np.array([1.0, 2.0, 0.3]), np.array([-0.5, 0.7, -1.2])
    rel = relative_pose(a, b)
    # Point p in frame a, through the world, into frame b.
    p = np.array([0.4, -1.1])
    world = a[:2] + np.array([[math.cos(a[2]), -math.sin(a[2])],
                              [math.sin(a[2]), math.cos(a[2])]]) @ p
    c, s = math.cos(b[2]), math.sin(b[2])
    in_b = np.array([[c, s], [-s, c]]) @ (world - b[:2])
    via_rel = rel[:2] + np.array([[math.cos(rel[2]), -math.sin(rel[2])],
                                  [math.sin(rel[2]), math.cos(rel[2])]]) @ p
    np.testing.assert_allclose(via_rel, in_b, atol=1e-12)


def test_identical_features_on_identical_scans_repeat_perfectly():
    scan = ring_scan()
    feats = [scan.xy[::7]] * 12
    r = repeatability(feats, np.zeros((12, 3)), [scan] * 12)
    np.testing.assert_array_equal(r.rate, 1.0)
    np.testing.assert_array_equal(r.rms, 0.0)
    assert r.visible.tolist() == [11 * len(feats[0]), 7 * len(feats[0]), 2 * len(feats[0])]
    assert r.pairs.tolist() == [11, 7, 2]


def test_hand_made_pair_known_answer():
    # Scan 1 is 1 m ahead of scan 0: (3, 0) of scan 0 is (2, 0) of scan 1.
    scans = [ring_scan(), ring_scan()]
    poses = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0)]
    f0 = [[3.0, 0.0], [3.0, 1.0], [5.0, 5.0]]
    f1 = [[2.05, 0.0], [2.0, 1.25]]
    r = repeatability([f0, f1], poses, scans, gaps=(1,), epsilons=(0.1, 0.3))
    assert r.visible.tolist() == [3]
    assert r.matched.tolist() == [[1, 2]]
    np.testing.assert_allclose(r.rate, [[1 / 3, 2 / 3]])
    np.testing.assert_allclose(r.rms[0, 1], math.sqrt((0.05 ** 2 + 0.25 ** 2) / 2))


def test_rotation_is_applied():
    # Scan 1 turned 90 degrees left: what scan 0 sees at (3, 1) scan 1 sees at (1, -3).
    scans = [ring_scan(), ring_scan()]
    r = repeatability([[[3.0, 1.0]], [[1.0, -3.0]]], [(0, 0, 0), (0, 0, math.pi / 2)], scans,
                      gaps=(1,), epsilons=(0.01,))
    assert r.rate[0, 0] == 1.0


def test_occlusion_hides_features_behind_a_wall():
    # Scan 1 faces a wall 2 m ahead; scan 0's feature 5 m ahead is behind it.
    scans = [ring_scan(), wall_scan(2.0)]
    feats = [[[5.0, 0.0], [2.1, 0.0]], [[2.0, 0.0]]]
    seen = repeatability(feats, np.zeros((2, 3)), scans, gaps=(1,), epsilons=(0.2,))
    blind = repeatability(feats, np.zeros((2, 3)), scans, gaps=(1,), epsilons=(0.2,),
                          occlusion=False)
    assert seen.visible.tolist() == [1] and seen.rate[0, 0] == 1.0
    assert blind.visible.tolist() == [2] and blind.rate[0, 0] == 0.5


def test_field_of_view_and_range_limit():
    scan = ring_scan(range_max=10.0, radius=9.0)
    pts = [[1.0, 0.0], [-1.0, 0.0], [0.0, -1.0], [0.1, -1.0], [8.0, 0.0], [12.0, 0.0]]
    assert predicted_visible(pts, scan, occlusion=False).tolist() == [
        True, False, True, True, True, False]
    # Behind the sensor of scan 1 (turned around): not counted at all.
    r = repeatability([[[2.0, 0.0]], [[2.0, 0.0]]], [(0, 0, 0), (0, 0, math.pi)],
                      [scan, scan], gaps=(1,))
    assert r.visible.tolist() == [0] and np.isnan(r.rate).all()


def test_no_return_hides_nothing():
    r = np.full(len(ANGLES), 80.0)            # all no-returns
    r[:10] = 3.0
    scan = Scan.from_ranges(r, ANGLES, range_max=80.0)
    assert predicted_visible([[5.0, 0.0]], scan).tolist() == [True]


def office_drive(n=15):
    world = simulate.office_world(0)
    poses = np.column_stack((np.linspace(2.0, 9.0, n), np.full(n, 7.0), np.zeros(n)))
    rng = np.random.default_rng(4)
    return [simulate.scan(world, p, rng=rng) for p in poses], poses


def test_random_features_score_about_chance():
    from lidarfeat.evaluate import random_points

    scans, poses = office_drive(25)
    counts = [20] * len(scans)
    rng = np.random.default_rng(99)
    runs = [repeatability(random_points(scans, counts, rng), poses, scans, gaps=(1, 5))
            for _ in range(4)]
    rep = runs[0] + runs[1] + runs[2] + runs[3]
    luck = chance(counts, poses, scans, gaps=(1, 5), draws=4)
    np.testing.assert_allclose(rep.rate, luck.rate, atol=0.05)
    assert luck.features_per_scan == 20.0


def test_chance_is_reproducible_and_grows_with_density():
    scans, poses = office_drive()
    a = chance([5] * len(scans), poses, scans, gaps=(1,), seed=3)
    b = chance([5] * len(scans), poses, scans, gaps=(1,), seed=3)
    dense = chance([60] * len(scans), poses, scans, gaps=(1,), seed=3)
    np.testing.assert_array_equal(a.rate, b.rate)
    assert np.all(dense.rate > a.rate)


def test_evaluate_features_shape_and_lift():
    scans, poses = office_drive()
    feats = [Features.from_xy(s.xy[::15]) for s in scans]
    out = evaluate_features(feats, scans, poses, seconds=np.full(len(scans), 1e-4))
    for key in ("repeatability", "chance", "lift", "redetection_rms_by_epsilon"):
        assert set(out[key]) == {"1", "5", "10"}
        assert set(out[key]["5"]) == {"0.1", "0.2", "0.3", "0.5"}
    assert set(out["redetection_rms_m"]) == {"1", "5", "10"}
    assert out["time_per_scan_us"] == pytest.approx(100.0)
    r, c = out["repeatability"]["5"]["0.3"], out["chance"]["5"]["0.3"]
    assert out["lift"]["5"]["0.3"] == pytest.approx(r / c)


def test_clusters_are_measured_and_thinned_away():
    # Each feature twice, 5 cm apart: the cluster is seen, and thinning
    # gives back the figures of the single features.
    scans, poses = office_drive()
    single = [s.xy[::40] for s in scans]
    double = [np.concatenate((p, p + [0.05, 0.0])) for p in single]
    one = evaluate_features(single, scans, poses, gaps=(1,), epsilons=(0.3,))
    two = evaluate_features(double, scans, poses, gaps=(1,), epsilons=(0.3,))
    assert one["clustered"] == 0.0 and two["clustered"] == 1.0
    assert two["features_per_scan"] == 2 * one["features_per_scan"]
    assert two["thinned"]["features_per_scan"] == one["features_per_scan"]
    assert two["thinned"]["repeatability"] == one["repeatability"]


def test_bad_input_is_reported():
    scan = ring_scan()
    with pytest.raises(ValueError, match="features for 1 scans but 2"):
        repeatability([[[1.0, 0.0]]], np.zeros((2, 3)), [scan, scan])
    with pytest.raises(ValueError, match="pose of scan 1 is not finite"):
        repeatability([[], []], [(0, 0, 0), (np.nan, 0, 0)], [scan, scan])
    with pytest.raises(ValueError, match="reference pose"):
        repeatability([[], []], [None, None], [scan, scan])
    with pytest.raises(ValueError, match=r"scan 0 must have shape \(N, 2\)"):
        repeatability([np.zeros((2, 3)), []], np.zeros((2, 3)), [scan, scan])
    with pytest.raises(ValueError, match="gaps"):
        repeatability([[], []], np.zeros((2, 3)), [scan, scan], gaps=(0,))


def test_agreement():
    out = agreement([[[0.0, 0.0]], []], [[[0.3, 0.0], [3.0, 0.0]], [[1.0, 1.0]]], radius=0.5)
    assert out == {"reference": 3, "found": 1, "fraction": 1 / 3}


def test_match_points_is_one_to_one():
    ia, ib = match_points([[0.0, 0.0], [0.1, 0.0]], [[0.05, 0.0]], radius=0.3)
    assert len(ia) == 1 and ib.tolist() == [0]


def test_truth_scores_precision_recall_nees():
    cov = np.tile(np.diag([0.01, 0.04]), (3, 1, 1))
    f = Features.from_xy([[1.1, 0.0], [0.0, 2.2], [9.0, 9.0]], cov=cov)
    truth = {"corner": [[1.0, 0.0]], "tree": [[0.0, 2.0], [5.0, 5.0]],
             "all": [[1.0, 0.0], [0.0, 2.0], [5.0, 5.0]]}
    s = truth_scores([f], [truth])
    assert s["precision"] == pytest.approx(2 / 3)
    assert s["corner"]["recall"] == 1.0 and s["tree"]["recall"] == 0.5
    assert s["rmse_m"] == pytest.approx(math.sqrt((0.01 + 0.04) / 2))
    assert s["nees_mean"] == pytest.approx((0.01 / 0.01 + 0.04 / 0.04) / 2)


# -- the peers' table: our protocol reproduces their figures ----------------------------------

def peer_table(path):
    with open(path) as f:
        return {row["detector"]: row for row in csv.DictReader(f, delimiter="\t")}


@pytest.mark.parametrize("detector", ["falko_a0.3_br4", "flirt_edge"])
def test_protocol_matches_peer_table_on_intel(data_dir, peers_dir, detector):
    import lidarfeat.datasets
    from lidarfeat.baselines import ExternalDetections

    scans = list(lidarfeat.datasets.open(data_dir / "intel-corrected.log.gz"))
    keypoints = ExternalDetections(peers_dir / f"intel_{detector}.txt.gz").scans
    poses = [s.pose for s in scans]
    table = peer_table(peers_dir / "intel_table.tsv")[detector]
    fov = repeatability(keypoints, poses, scans, gaps=(1, 5), epsilons=(0.3,), occlusion=False)
    vis = repeatability(keypoints, poses, scans, gaps=(1, 5), epsilons=(0.3,))
    luck = chance([len(k) for k in keypoints], poses, scans, gaps=(1, 5), epsilons=(0.3,),
                  occlusion=False)
    assert fov.features_per_scan == pytest.approx(float(table["kp/scan"]), abs=0.01)
    for ours, theirs in ((fov.rate[0, 0], "rep1@0.3"), (fov.rate[1, 0], "rep5@0.3"),
                         (vis.rate[0, 0], "vis1@0.3"), (vis.rate[1, 0], "vis5@0.3"),
                         (luck.rate[0, 0], "chance1@0.3"), (luck.rate[1, 0], "chance5@0.3")):
        assert ours == pytest.approx(float(table[theirs]), abs=0.025), theirs
