"""Landmark SLAM: odometry model, association, graph, and a simulated drive end to end."""

import numpy as np
import pytest

pytest.importorskip("gtsam", reason="SLAM needs the slam extra (gtsam)")

from lidarfeat import Features, Scan, slam  # noqa: E402
from lidarfeat.evaluate.trajectory import align, apply_transform, ate, pose_nees  # noqa: E402
from lidarfeat.evaluate.truth import match_points  # noqa: E402
from lidarfeat.slam.association import AssociationConfig, associate  # noqa: E402
from lidarfeat.slam.graph import Graph  # noqa: E402
from lidarfeat.slam.odometry import (OdometryCalibration, OdometryModel,  # noqa: E402
                                     increments, integrate, log_odometry, noisy_reference,
                                     parse_source)
from lidarfeat.tum import read_tum  # noqa: E402


def test_noise_model_biases_and_spread():
    model = OdometryModel()
    rng = np.random.default_rng(0)
    step = np.array([0.5, 0.0, 0.2])
    out = np.array([model.corrupt(step, rng) for _ in range(20000)])
    np.testing.assert_allclose(out.mean(axis=0), [0.51, 0.0, 0.205], atol=2e-3)
    np.testing.assert_allclose(out.std(axis=0), model.sigmas(step), rtol=0.03)
    np.testing.assert_allclose(model.sigmas(step), [0.017, 0.007, 0.018])


def test_noisy_reference_drifts_and_is_seeded():
    ref = np.column_stack((np.linspace(0, 50, 101), np.zeros(101), np.zeros(101)))
    a, b = noisy_reference(ref, 1), noisy_reference(ref, 1)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, noisy_reference(ref, 2))
    # 2 % scale: about a metre long over 50 m; the heading bias bends it sideways.
    assert 0.5 < a[-1, 0] - 50.0 < 1.5
    assert abs(a[-1, 1]) > 1.0


def test_odometry_calibration_learns_the_noise_models_biases_and_stays_bounded():
    rng = np.random.default_rng(3)
    steps = np.column_stack((rng.uniform(0.2, 0.4, 300), np.zeros(300),
                             rng.uniform(-0.2, 0.2, 300)))
    ref = integrate([0.0, 0.0, 0.0], steps)
    truth = increments(ref)
    measured = increments(noisy_reference(ref, 4))
    c = OdometryCalibration()
    c.fit(measured[:20], truth[:20])  # 6 m of path: too little to fit
    assert (c.scale, c.heading_bias) == (1.0, 0.0)
    c.fit(measured, truth)
    model = OdometryModel()
    assert abs(c.scale - model.forward_scale) < 0.01
    assert abs(c.heading_bias - model.heading_bias) < 0.005
    corrected = np.array([c.correct(m) for m in measured])
    assert abs(np.mean(corrected[:, 0] - truth[:, 0])) < 0.1 * abs(np.mean(measured[:, 0]
                                                                            - truth[:, 0]))
    # A wrong estimate (here: steps twice as long as measured) is held to the bounds.
    c.fit(measured, truth * [2.0, 2.0, 1.0])
    assert c.scale == pytest.approx(0.9)


def test_calibration_leaves_the_dead_reckoning_as_measured():
    scans, _ = slam.simulated_drive("office", n_scans=60)
    on = slam.run(scans, odometry="noisy-reference:1")
    off = slam.run(scans, odometry="noisy-reference:1",
                   config=slam.SlamConfig(calibrate_odometry=False))
    np.testing.assert_allclose(on.odometry, off.odometry)
    np.testing.assert_array_equal(on.keyframes, off.keyframes)


def test_odometry_sources():
    s = Scan.from_ranges([1.0], angle_min=0.0, angle_increment=0.1, pose=(1, 2, 0),
                         odometry=(1, 2, 0))
    with pytest.raises(ValueError, match="equals its reference poses"):
        log_odometry([s, s])
    bare = Scan.from_ranges([1.0], angle_min=0.0, angle_increment=0.1)
    with pytest.raises(ValueError, match="scan 0 has no odometry"):
        log_odometry([bare])
    assert str(parse_source("auto", [s])) == "noisy-reference:1"
    assert parse_source("auto", [bare]).kind == "features"
    with pytest.raises(ValueError, match="seed must be an integer"):
        parse_source("noisy-reference:x")


def _corridor(n=10, spacing=2.0):
    x = np.arange(n) * spacing
    return np.concatenate((np.column_stack((x, np.ones(n))), np.column_stack((x, -np.ones(n)))))


def _local(pose, xy):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return (np.asarray(xy) - pose[:2]) @ np.array([[c, -s], [s, c]])


def test_association_pairs_each_feature_with_its_landmark():
    rng = np.random.default_rng(4)
    lm = rng.uniform([0, -5], [10, 5], (12, 2))
    pose = np.array([2.0, 0.5, 0.3])
    feats = _local(pose, lm) + rng.normal(0, 0.01, lm.shape)
    cov = np.tile(np.eye(2) * 1e-4, (12, 1, 1))
    kinds = np.array(["corner"] * 12)
    a = associate(feats, cov, kinds, lm, cov, kinds, pose + [0.15, -0.1, 0.03],
                  np.diag([0.2, 0.2, 0.05]) ** 2)
    assert a.aligned and a.pairs.tolist() == [[i, i] for i in range(12)]
    assert len(a.new) == 0


def test_corridor_aliasing_gives_no_false_pair():
    """A door-frame corridor seen with the pose one spacing off: no pair, no new landmark."""
    lm = _corridor()
    cov = np.tile(np.eye(2) * 1e-4, (len(lm), 1, 1))
    kinds = np.array(["corner"] * len(lm))
    true_pose = np.array([6.0, 0.0, 0.0])
    feats = _local(true_pose, lm[(lm[:, 0] > 3) & (lm[:, 0] < 11)])
    fcov = np.tile(np.eye(2) * 1e-4, (len(feats), 1, 1))
    # The prediction is 2 m (one spacing) off with a covariance that admits both places.
    a = associate(feats, fcov, kinds[:len(feats)], lm, cov, kinds, true_pose + [2.0, 0, 0],
                  np.diag([1.5, 0.2, 0.02]) ** 2)
    assert not a.aligned
    assert len(a.pairs) == 0 and len(a.new) == 0


def test_pairs_no_single_pose_explains_are_dropped_together():
    """Each pair passes its own gate, but one of them pulls the other way: it goes."""
    lm = np.array([[3.0, 2.0], [3.0, -2.0], [8.0, 0.0], [1.0, 6.0]])
    cov = np.tile(np.eye(2) * 1e-4, (4, 1, 1))
    kinds = np.array(["corner"] * 4)
    pose = np.array([0.0, 0.0, 0.0])
    # The first three moved 0.4 m along x by the pose error, the fourth 0.4 m against it.
    feats = lm - [[0.4, 0.0], [0.4, 0.0], [0.4, 0.0], [-0.4, 0.0]]
    loose = np.diag([0.5, 0.5, 0.01]) ** 2
    without = AssociationConfig(align=False, joint=False)
    with_jc = AssociationConfig(align=False)
    assert associate(feats, cov, kinds, lm, cov, kinds, pose, loose, without).pairs.tolist() \
        == [[0, 0], [1, 1], [2, 2], [3, 3]]
    a = associate(feats, cov, kinds, lm, cov, kinds, pose, loose, with_jc)
    assert a.pairs.tolist() == [[0, 0], [1, 1], [2, 2]]
    # The dropped feature starts no landmark either: one lies in its gate.
    assert len(a.new) == 0


@pytest.mark.parametrize("factor", ["point", "bearing-range"])
def test_both_observation_factors_solve_a_small_problem(factor):
    rng = np.random.default_rng(2)
    lm = rng.uniform([-5, -5], [15, 5], (8, 2))
    poses = np.array([[0, 0, 0], [2, 0, 0.1], [4, 0.3, 0.2]], float)
    g = Graph(factor=factor)
    for k, p in enumerate(poses):
        noisy = p + [0.2, -0.1, 0.05] if k else p
        step = None if k == 0 else slam.odometry.increments(poses[k - 1:k + 1])[0]
        g.add_pose(k, noisy, step, np.diag([0.1, 0.1, 0.05]) ** 2)
    for j, xy in enumerate(lm):
        g.add_landmark(j, xy + 0.1)
        for k, p in enumerate(poses):
            g.observe(k, j, _local(p, xy[None])[0], np.eye(2) * 1e-4)
    g.update(extra_iterations=2)
    est, pts = g.estimate(3, len(lm))
    np.testing.assert_allclose(est, poses, atol=1e-4)
    np.testing.assert_allclose(pts, lm, atol=1e-4)


def _landmark_rmse(result, world, aligned=False):
    """RMS distance of the landmarks to the true ones; `aligned`: in the frame that lays
    the trajectory onto the reference, as the aligned ATE is read."""
    truth = np.concatenate((world.corners(), world.circles[:, :2]))
    ia, ib = match_points(result.landmarks, truth, 0.3)
    assert len(ia) >= 0.9 * len(result.landmarks)
    xy = result.landmarks
    if aligned:
        xy = apply_transform(align(result.poses, result.reference),
                             np.column_stack((xy, np.zeros(len(xy)))))[:, :2]
    return float(np.sqrt(np.mean(np.sum((xy[ia] - truth[ib]) ** 2, axis=1))))


def test_simulated_office_drive(tmp_path):
    """Down a corridor and back: the return pass closes the loop on every corner."""
    scans, world = slam.simulated_drive("office", n_scans=100)
    r = slam.run(scans, odometry="noisy-reference:1")
    assert len(r.poses) == len(r.reference) == len(r.pose_cov)
    assert ate(r.poses, r.reference) <= 0.2 * ate(r.odometry, r.reference)
    assert 1.5 <= pose_nees(r.poses, r.pose_cov, r.reference).mean() <= 6.0
    assert _landmark_rmse(r, world, aligned=True) <= 0.05
    assert r.loop_closures > 0
    r.to_tum(tmp_path / "t.tum")
    stamps, poses = read_tum(tmp_path / "t.tum")
    np.testing.assert_allclose(poses[:, :2], r.poses[:, :2], atol=1e-6)
    r.landmarks_to_csv(tmp_path / "lm.csv")
    lines = (tmp_path / "lm.csv").read_text().splitlines()
    assert lines[0].startswith("landmark,x,y,kind") and len(lines) == len(r.landmarks) + 1
    # Plain numbers that read back to the same values, whatever NumPy's scalar repr.
    table = np.genfromtxt(tmp_path / "lm.csv", delimiter=",", names=True, dtype=None,
                          encoding="utf-8")
    np.testing.assert_array_equal(np.column_stack((table["x"], table["y"])), r.landmarks)
    np.testing.assert_array_equal(table["cov_xy"], r.landmark_cov[:, 0, 1])
    assert set(table["kind"]) <= {"corner", "circle"}


@pytest.mark.xfail(strict=True, reason="the map's frame drifts 8 cm sideways from the first "
                   "pose, which the corridor's corners do not observe")
def test_simulated_office_map_in_the_frame_of_the_first_pose():
    scans, world = slam.simulated_drive("office", n_scans=100)
    assert _landmark_rmse(slam.run(scans, odometry="noisy-reference:1"), world) <= 0.05


def test_office_pose_nees_over_seeds():
    """Every seed consistent: a wrong pair at the corridor's end leaves the heading far off,
    and a loop left open after a stretch without features leaves the map in two."""
    scans, _ = slam.simulated_drive("office", n_scans=100)
    nees = [pose_nees(r.poses, r.pose_cov, r.reference).mean()
            for r in (slam.run(scans, odometry=f"noisy-reference:{seed}") for seed in (1, 2, 3))]
    assert 1.5 <= np.mean(nees) <= 6.0
    assert max(nees) <= 6.0


def test_pose_covariance_propagates_as_the_poses_compose():
    """The odometry step carries an uncertain heading into the new pose's position."""
    from lidarfeat.evaluate.repeatability import relative_pose
    from lidarfeat.slam.odometry import compose
    from lidarfeat.slam.run import _propagate

    old, step = np.array([1.0, 2.0, 0.7]), np.array([0.8, 0.3, 0.4])
    new = compose(old, step)
    jac = np.zeros((3, 3))
    for i in range(3):  # a perturbation of the old pose, in its own axes
        d = np.zeros(3)
        d[i] = 1e-7
        jac[:, i] = relative_pose(compose(compose(old, d), step), new) / 1e-7
    cov = np.array([[0.04, 0.01, 0.002], [0.01, 0.09, -0.003], [0.002, -0.003, 0.01]])
    np.testing.assert_allclose(_propagate(cov, step, np.zeros((3, 3))), jac @ cov @ jac.T,
                               atol=1e-7)


def test_a_loop_closure_registers_what_the_keyframe_sees_with_the_recent_landmarks():
    from lidarfeat.slam.run import _constellation, _Landmark

    recent = [_Landmark(np.array([2.0, 1.0]), np.eye(2) * 1e4, "corner", [], 0, 0.3, id=0)]
    pose = np.array([1.0, 0.0, np.pi / 2])
    feats = Features.from_xy([[1.0, -1.1], [3.0, 2.0]],
                             cov=np.tile(np.diag([1e-4, 4e-4]), (2, 1, 1)),
                             strength=[0.2, 0.1], kind=["corner", "corner"])
    xy, cov, kind, strength = _constellation(recent, pose, feats, AssociationConfig())
    # The first feature lies 0.1 m from the landmark: it is that landmark already.
    np.testing.assert_allclose(xy, [[2.0, 1.0], [-1.0, 3.0]], atol=1e-12)
    np.testing.assert_allclose(cov[1], np.diag([4e-4, 1e-4]), atol=1e-12)
    assert kind.tolist() == ["corner", "corner"]
    assert strength.tolist() == [0.3, 0.1]


def test_alignment_pairs_only_features_and_landmarks_of_like_strength():
    lm = np.array([[2.0, 0.0], [3.0, 2.0], [0.5, 3.0], [4.0, -2.0]])
    cov = np.tile(np.eye(2) * 1e-4, (4, 1, 1))
    kinds = np.array(["corner"] * 4)
    pose = np.array([0.2, 0.1, 0.05])
    c, s = np.cos(pose[2]), np.sin(pose[2])
    feats = (lm - pose[:2]) @ np.array([[c, -s], [s, c]])
    strength = np.array([0.1, 0.2, 0.4, 0.8])
    prior = (pose + [0.05, -0.05, 0.01], np.diag([0.1, 0.1, 0.03]) ** 2)
    like = associate(feats, cov, kinds, lm, cov, kinds, *prior, feature_strength=1.5 * strength,
                     landmark_strength=strength)
    assert like.aligned and len(like.pairs) == 4
    np.testing.assert_allclose(like.pose, pose, atol=1e-9)
    unlike = associate(feats, cov, kinds, lm, cov, kinds, *prior,
                       feature_strength=2.5 * strength, landmark_strength=strength)
    assert not unlike.aligned


def test_a_landmark_keeps_the_geometric_mean_of_its_strengths():
    from lidarfeat.slam.run import _mean_strength

    assert _mean_strength(0.1, 1, 0.4, 1) == pytest.approx(0.2)
    assert _mean_strength(0.2, 3, 0.2, 2) == pytest.approx(0.2)
    assert _mean_strength(np.nan, 2, 0.3, 1) == 0.3
    assert _mean_strength(0.3, 2, 0.0, 1) == 0.3


def test_pairs_made_one_by_one_shrink_the_pose_uncertainty():
    """Two features cannot align the keyframe, but their pairs still say where it is."""
    lm = np.array([[3.0, 1.0], [2.0, -2.0]])
    cov = np.tile(np.eye(2) * 1e-4, (2, 1, 1))
    kinds = np.array(["corner"] * 2)
    truth = np.array([0.3, 0.0, 0.0])
    prior_cov = np.diag([0.2, 0.2, 0.02]) ** 2
    a = associate(lm - truth[:2], cov, kinds, lm, cov, kinds, truth + [0.15, -0.1, 0.0],
                  prior_cov)
    assert not a.aligned and a.pairs.tolist() == [[0, 0], [1, 1]]
    assert np.hypot(*(a.pose[:2] - truth[:2])) < 0.01
    assert np.all(np.sqrt(np.diag(a.pose_cov))[:2] < 0.1 * np.sqrt(np.diag(prior_cov))[:2])


def test_gates_and_new_landmarks_read_the_pose_covariance_in_the_same_axes():
    """iSAM2's covariance is in the robot's axes, the gates' in the world's."""
    from lidarfeat.registration import pose_jacobian
    from lidarfeat.slam.run import _axes, _world_cov

    body = np.diag([1.0, 0.01, 0.001])          # uncertain along the robot's heading
    world = _axes(np.pi / 2, body)
    np.testing.assert_allclose(np.diag(world), [0.01, 1.0, 0.001], atol=1e-12)
    np.testing.assert_allclose(_axes(np.pi / 2, world, to_world=False), body, atol=1e-12)
    pose, xy = np.array([1.0, 2.0, 0.7]), np.array([3.0, -1.0])
    c, s = np.cos(pose[2]), np.sin(pose[2])
    jac = pose_jacobian(np.array([[c * xy[0] - s * xy[1], s * xy[0] + c * xy[1]]]))[0]
    cov = np.array([[0.3, 0.05, 0.01], [0.05, 0.2, -0.02], [0.01, -0.02, 0.05]])
    np.testing.assert_allclose(_world_cov(pose, cov, xy, np.zeros((2, 2))),
                               jac @ _axes(pose[2], cov) @ jac.T, atol=1e-12)


def test_simulated_park_drive():
    """Round the building among the trees and back to the start."""
    scans, world = slam.simulated_drive("park", n_scans=100)
    r = slam.run(scans, odometry="noisy-reference:1")
    assert ate(r.poses, r.reference) <= 0.2 * ate(r.odometry, r.reference)
    assert _landmark_rmse(r, world) <= 0.05
    # The covariances are conservative here (the detector's trunk covariances and the
    # 3 cm floor): the NEES is held below the upper bound only.
    assert pose_nees(r.poses, r.pose_cov, r.reference).mean() <= 6.0


class _Failing:
    name = "failing"

    def __init__(self, inner, bad):
        self.inner, self.bad, self.calls = inner, bad, 0

    def detect(self, scan):
        self.calls += 1
        if self.calls in self.bad:
            raise ValueError("unreadable scan")
        return self.inner.detect(scan)


def test_a_scan_the_detector_rejects_costs_only_that_scan():
    from lidarfeat import StructureTensorDetector

    scans, _ = slam.simulated_drive("office", n_scans=30)
    r = slam.run(scans, detector=_Failing(StructureTensorDetector(), {5, 6}),
                 odometry="noisy-reference:1")
    assert len(r.poses) == 30


def test_features_odometry_runs_where_registration_mostly_fails():
    """The simulated corridor shows 0-5 features a scan: most steps repeat the last one."""
    scans, _ = slam.simulated_drive("office", n_scans=40)
    r = slam.run(scans, odometry="features", config=slam.SlamConfig(isotropic_sigma=0.05))
    assert r.odometry_source == "features" and len(r.poses) == 40
    # Most of the 39 steps: a registration needs three features on both sides.
    assert 20 < r.odometry_failures < 40


def test_needs_two_scans():
    scans, _ = slam.simulated_drive("office", n_scans=2)
    with pytest.raises(ValueError, match="at least 2 scans"):
        slam.run(scans[:1])


def test_the_config_takes_numpy_numbers_and_stores_python_ones():
    c = slam.SlamConfig(confirm_observations=np.int64(3), keyframe_distance=np.float32(0.25),
                        calibrate_odometry=np.bool_(False), max_range=np.inf,
                        features_odometry_sigma=np.array([0.3, 0.3, 0.2]))
    assert type(c.confirm_observations) is int and type(c.keyframe_distance) is float
    assert c.calibrate_odometry is False and c.max_range == np.inf
    assert c.features_odometry_sigma == (0.3, 0.3, 0.2)
    assert slam.SlamConfig(robust="none", robust_k=0).robust == "none"  # no kernel, no k
    with pytest.raises(ValueError, match="confirm_observations must be an integer >= 1"):
        slam.SlamConfig(confirm_observations=True)
