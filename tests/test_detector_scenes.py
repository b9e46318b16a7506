"""Whole simulated scenes: recall, precision and accuracy against the simulator's exact truth.

An office (rooms, corridor, doorways, boxes, pillars; 1 cm range noise) and a
park (trunks of 0.1-0.4 m radius around a building; 3 cm noise), each seen
from random poses at 0.5 and 1 degree with a 180 degree field of view.

- recall: of the corners a scan shows (:func:`lidarfeat.simulate.visible_corners`),
  the fraction with a feature within 5 cm; of the trunks it shows
  (:func:`~lidarfeat.simulate.visible_trees`), the fraction with one within 10 cm
  of the centre;
- precision: the fraction of features within 10 cm of a true corner or trunk
  centre of the world;
- corner RMSE: position error of the features paired with true corners.
"""

import functools

import numpy as np
import pytest

import lidarfeat
from lidarfeat import simulate
from lidarfeat.evaluate.truth import scan_truth, truth_scores

SCENES = {"office": (simulate.office_world, 0.01), "park": (simulate.park_world, 0.03)}
RESOLUTIONS = (0.5, 1.0)
N_SCANS = 40


@functools.cache
def scores(scene: str, resolution: float) -> dict:
    """Truth scores of the detector on `N_SCANS` scans of `scene`, computed once per test run."""
    make_world, noise = SCENES[scene]
    world = make_world(0)
    rng = np.random.default_rng(3)
    features, truths, corner_truths = [], [], []
    for pose in simulate.free_poses(world, N_SCANS, seed=3):
        scan = simulate.scan(world, pose, resolution=np.radians(resolution), noise=noise,
                             rng=rng)
        features.append(lidarfeat.extract(scan))
        truths.append(scan_truth(world, scan, pose))
        corner_truths.append({"corner": truths[-1]["corner"],
                              "all": simulate.to_sensor(world.corners(), pose)})
    return {
        "corner": truth_scores(features, truths, radius=0.05)["corner"],
        "tree": truth_scores(features, truths, radius=0.10)["tree"],
        "all": truth_scores(features, truths, radius=0.10),
        "corners only": truth_scores([f[f.kind == "corner"] for f in features], corner_truths,
                                     radius=0.10),
        "corners within 5 cm": truth_scores([f[f.kind == "corner"] for f in features],
                                            corner_truths, radius=0.05),
    }


@pytest.mark.parametrize("resolution", RESOLUTIONS)
# The office's few pillars are too rarely visible (3-4 in 40 scans) for a
# recall of their own; they count in its precision.
@pytest.mark.parametrize("scene, cls", [("office", "corner"), ("park", "tree")])
def test_recall_of_visible_corners_and_trunks(scene, cls, resolution):
    s = scores(scene, resolution)[cls]
    assert s["truth"] >= 10, f"only {s['truth']} visible {cls}s: the test says little"
    assert s["recall"] >= 0.85, f"recall {s['recall']:.3f} ({s['found']} of {s['truth']})"


@pytest.mark.parametrize("resolution", RESOLUTIONS)
@pytest.mark.parametrize("scene", list(SCENES))
def test_precision(scene, resolution):
    s = scores(scene, resolution)["all"]
    assert s["features"] >= N_SCANS  # the detector does fire here
    assert s["precision"] >= 0.80, (f"precision {s['precision']:.3f} "
                                    f"({s['matched']} of {s['features']} features)")


@pytest.mark.parametrize("resolution", RESOLUTIONS)
@pytest.mark.parametrize("scene", list(SCENES))
def test_corner_rmse(scene, resolution):
    s = scores(scene, resolution)["corners only"]
    assert s["matched"] >= 5  # the park has but one building
    # Over every corner feature within 10 cm of a true corner the office
    # achieves 1.0-1.5 cm; the park's building corners, 10-22 m away under
    # 3 cm noise, 4.3-4.5 cm over 6-10 corners on this world: the worst have
    # one face seen at a grazing angle by three returns or fewer, and say so
    # through their covariance (docs/tuning.md). Held at 3 cm, the park at 4.5.
    limit = 0.045 if scene == "park" else 0.03
    assert s["rmse_m"] <= limit, (
        f"corner RMSE {100 * s['rmse_m']:.2f} cm over {s['matched']} corners")
    # Paired within the 5 cm recall radius, the RMSE the corners are judged
    # by, every scene is held to 3 cm (park: 2.0 / 2.7 cm on this world).
    near = scores(scene, resolution)["corners within 5 cm"]
    assert near["rmse_m"] <= 0.03, (
        f"corner RMSE within 5 cm {100 * near['rmse_m']:.2f} cm over {near['matched']} corners")


def test_dense_noisy_walls_close_by_give_no_feature():
    # At 0.25 degrees a wall 0.5 m away is sampled every 2 mm, well below the
    # 1 cm noise: single-return normals point anywhere.
    found = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        distance, angle = rng.uniform(0.5, 1.0), rng.uniform(-np.pi, np.pi)
        normal = np.array([np.cos(angle), np.sin(angle)])
        along = np.array([-normal[1], normal[0]])
        wall = simulate.World([[distance * normal - 30 * along, distance * normal + 30 * along]],
                              np.empty((0, 3)))
        scan = simulate.scan(wall, (0.0, 0.0, 0.0), resolution=np.radians(0.25),
                             fov=np.radians(270.0), noise=0.01, rng=rng)
        found += lidarfeat.extract(scan).xy.round(2).tolist()
    assert not found, f"{len(found)} features on near walls in 40 scans, e.g. {found[:4]}"


@pytest.mark.parametrize("fov, resolution, noise", [(180, 1.0, 0.01), (240, 0.36, 0.02)])
def test_corners_lie_on_a_surface_in_corridors_with_recesses(fov, resolution, noise):
    # A window over a door recess holds the wall, the recess's sides and its
    # back: the junction of their tangent lines lies off every surface.
    # Before the surface rule, a few percent of such scans held one.
    corners, off = 0, []
    for seed in range(3):
        world = simulate.corridor_world(seed)
        rng = np.random.default_rng(seed)
        for k, pose in enumerate(simulate.corridor_poses(world, 25, seed=seed + 50)):
            scan = simulate.scan(world, pose, resolution=np.radians(resolution),
                                 fov=np.radians(fov), noise=noise, rng=rng, range_max=5.6)
            found = lidarfeat.extract(scan)
            xy = found.xy[found.kind == "corner"]
            returns = np.c_[scan.ranges * np.cos(scan.angles), scan.ranges * np.sin(scan.angles)]
            gap = np.linalg.norm(xy[:, None] - returns[None], axis=2).min(axis=1, initial=np.inf)
            corners += len(xy)
            off += [(seed, k, round(float(d), 3)) for d in gap[gap > 0.15]]
    assert corners > 300
    assert off == []
