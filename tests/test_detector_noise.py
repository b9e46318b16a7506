"""Sensor noise: covariances that match the actual errors, and never a NaN.

The covariance of a feature is its promise to a state estimator: on
simulated corners with known positions, the normalised estimation error
squared ``e^T Sigma^-1 e`` averages 2 (two dimensions) when the promise is
kept; below 1 the covariances are far too large (an estimator would ignore
good features), above 4 far too small (it would trust bad ones).
"""

import numpy as np
import pytest

import lidarfeat
from lidarfeat import simulate
from lidarfeat.evaluate.truth import procedural_nees, truth_scores


def room_corners_in_sensor_frame(side, position, heading):
    h = side / 2
    corners = np.array([(-h, -h), (h, -h), (h, h), (-h, h)]) - position
    c, s = np.cos(heading), np.sin(heading)
    return corners @ np.array([[c, -s], [s, c]])


@pytest.mark.parametrize("resolution", [0.5, 1.0])
def test_mean_nees_of_corners_is_consistent(resolution):
    rng = np.random.default_rng(7)
    features, truths = [], []
    for _ in range(100):
        side = rng.uniform(3.0, 12.0)
        position = rng.uniform(-side / 4, side / 4, size=2)
        heading = rng.uniform(-np.pi, np.pi)
        scan = simulate.square_room_scan(side=side, resolution=np.radians(resolution),
                                         noise=0.01, position=position, heading=heading,
                                         rng=rng)
        features.append(lidarfeat.extract(scan))
        truths.append({"corner": room_corners_in_sensor_frame(side, position, heading)})
    scores = truth_scores(features, truths, radius=0.1)
    assert scores["nees_count"] >= 300  # nearly every corner of every scan
    assert 1.0 <= scores["nees_mean"] <= 4.0, (
        f"mean NEES {scores['nees_mean']:.2f} over {scores['nees_count']} corners "
        f"(position RMSE {100 * scores['rmse_m']:.2f} cm)")


@pytest.mark.parametrize("kind", ["corner", "tree"])
def test_nees_on_procedural_worlds_is_chi_square_in_shape(kind):
    # Random rooms (corners of every angle), walls, boxes and trunks, full
    # sweeps at 0.25-1 degree and 1-3 cm noise: not only the mean of a
    # consistent 2-D covariance (2) but its median (1.39) and its tail (5 %
    # beyond 5.99), within a band that 300-700 samples allow.
    sample = procedural_nees(worlds=40, poses=8, seed=11)
    s = sample.summary(sample.kind == kind)
    assert s["count"] > 250
    assert 1.5 <= s["mean"] <= 2.5, s
    assert 1.0 <= s["median"] <= 1.8, s
    assert 0.02 <= s["beyond_95"] <= 0.10, s


def test_oblique_coarsely_sampled_corners_have_no_overconfident_tail():
    # Corners 3-10 m away seen obliquely at 1 degree: one arm's returns are
    # up to 40 cm apart, and the vertex lies somewhere on the chord between
    # two of them. A consistent covariance puts 1 % of the NEES above the
    # chi-square 99 % bound; without allowing for the chord it was 5.2 %,
    # one error 20 deviations out.
    rng = np.random.default_rng(5)
    nees = []
    for _ in range(200):
        distance, bearing = rng.uniform(3.0, 10.0), rng.uniform(-1.0, 1.0)
        vertex = distance * np.array([np.cos(bearing), np.sin(bearing)])
        towards = bearing + rng.uniform(-0.7, 0.7) + (0.0 if rng.random() < 0.5 else np.pi)
        arms = [vertex + 3.0 * np.array([np.cos(towards + a), np.sin(towards + a)])
                for a in (np.pi / 4, -np.pi / 4)]
        world = simulate.World(simulate.polygon([arms[0], vertex, arms[1]], closed=False),
                               np.empty((0, 3)))
        scan = simulate.scan(world, (0.0, 0.0, 0.0), resolution=np.radians(1.0), noise=0.01,
                             rng=rng)
        feats = lidarfeat.extract(scan)
        if len(feats):
            k = np.argmin(np.linalg.norm(feats.xy - vertex, axis=1))
            e = feats.xy[k] - vertex
            if np.linalg.norm(e) < 0.1:
                nees.append(e @ np.linalg.solve(feats.cov[k], e))
    nees = np.array(nees)
    assert len(nees) >= 180
    beyond = np.mean(nees > 9.21)  # chi-square, 2 dof, 99 %
    assert beyond <= 0.025, f"{100 * beyond:.1f} % beyond the 99 % bound, max {nees.max():.0f}"
    assert nees.mean() <= 4.0, f"mean NEES {nees.mean():.2f}"


def noisy_scans():
    """Scans of every kind of scene at several noise levels, resolutions and sensors."""
    rng = np.random.default_rng(11)
    office, park = simulate.office_world(2), simulate.park_world(2)
    for world, noise in ((office, 0.0), (office, 0.01), (office, 0.05), (park, 0.03)):
        for pose in simulate.free_poses(world, 8, seed=int(rng.integers(1000))):
            resolution = np.radians(rng.choice([0.25, 0.5, 1.0]))
            yield simulate.scan(world, pose, resolution=resolution, noise=noise,
                                fov=np.radians(rng.choice([180.0, 270.0, 359.0])), rng=rng)
    # Not scenes at all: random ranges, repeated returns, a random walk.
    for kind in range(30):
        n = int(rng.integers(10, 1500))
        ranges = (rng.uniform(0.1, 30.0, n), np.repeat(rng.uniform(0.5, 10.0, n), 5)[:n],
                  np.abs(np.cumsum(rng.normal(0.0, 0.05, n))) + 0.5)[kind % 3]
        yield lidarfeat.Scan.from_ranges(ranges, angle_min=-np.pi / 2,
                                         angle_increment=np.radians(rng.choice([0.25, 1.0])))


def test_no_feature_is_ever_nan():
    total = 0
    for i, scan in enumerate(noisy_scans()):
        f = lidarfeat.extract(scan)
        total += len(f)
        for name in ("xy", "scale", "strength", "cov"):
            assert np.all(np.isfinite(getattr(f, name))), f"scan {i}: non-finite {name}"
        assert np.all(f.strength > 0), f"scan {i}: feature on a straight wall"
        assert np.all(f.scale > 0), f"scan {i}: scale not positive"
        assert np.all(np.isin(f.kind, ["corner", "circle"])), f"scan {i}: kinds {set(f.kind)}"
        # Covariances must be usable as such: symmetric, positive definite.
        np.testing.assert_allclose(f.cov, f.cov.transpose(0, 2, 1), rtol=1e-9, atol=0)
        det = f.cov[:, 0, 0] * f.cov[:, 1, 1] - f.cov[:, 0, 1] * f.cov[:, 1, 0]
        assert np.all((f.cov[:, 0, 0] > 0) & (det > 0)), f"scan {i}: covariance not positive"
    assert total > 100
