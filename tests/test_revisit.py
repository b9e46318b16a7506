"""Revisit repeatability: pair selection, known answers, and independent figures on Intel."""

import math

import numpy as np
import pytest

from lidarfeat import simulate
from lidarfeat.evaluate import evaluate_features, repeatability, revisit, revisit_pairs
from lidarfeat.evaluate.revisit import revisit_chance

#: A 10 m square driven twice, a pose every 0.2 m (200 a lap), the second lap
#: 0.4 m to the left of the first: more scans than one chunk of ball queries.
LAP = 200


def square_loop_twice(offset=0.4):
    s = np.arange(2 * LAP) * 0.2 % 40.0
    side, t = (s // 10.0).astype(int), s % 10.0
    corners = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0], [0.0, 0.0]])
    heading = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2])[side]
    xy = corners[side] + (corners[side + 1] - corners[side]) * (t / 10.0)[:, None]
    left = np.column_stack((-np.sin(heading), np.cos(heading)))
    xy[LAP:] += offset * left[LAP:]
    return np.column_stack((xy, heading))


def brute_force_pairs(poses, radius, min_gap, max_partners):
    """Every ordered pair, the quadratic way, cut to each scan's nearest partners."""
    d = np.sum((poses[None, :, :2] - poses[:, None, :2]) ** 2, axis=2)
    i, j = np.indices(d.shape)
    ok = (np.abs(i - j) >= min_gap) & (d <= radius ** 2)
    out = []
    for a in range(len(poses)):
        js = np.flatnonzero(ok[a])
        js = js[np.lexsort((js, d[a, js]))][:max_partners]
        out += [(a, b) for b in js]
    return np.array(out, dtype=np.int64).reshape(-1, 2)


@pytest.mark.parametrize("radius, max_partners", [(1.5, 50), (3.0, 4), (0.5, None)])
def test_pairs_of_a_loop_driven_twice_are_every_close_pair_of_other_passes(radius, max_partners):
    poses = square_loop_twice()
    pairs = revisit_pairs(poses, radius, min_gap=100, max_partners=max_partners)
    np.testing.assert_array_equal(pairs, brute_force_pairs(poses, radius, 100, max_partners))
    gap = np.abs(pairs[:, 0] - pairs[:, 1])
    dist = np.hypot(*(poses[pairs[:, 0], :2] - poses[pairs[:, 1], :2]).T)
    assert gap.min() >= 100 and dist.max() <= radius
    assert set(pairs[:, 0]) == set(range(2 * LAP))
    if max_partners is None or max_partners >= 50:
        # Every scan of either lap meets its place on the other lap, 0.4 m away.
        partner = {(a, b) for a, b in pairs.tolist()}
        assert all((i, i + LAP) in partner and (i + LAP, i) in partner for i in range(LAP))
    else:
        assert np.bincount(pairs[:, 0]).max() == max_partners


def test_pairs_are_deterministic_and_need_other_passes():
    poses = square_loop_twice()
    a = revisit_pairs(poses, 1.5)
    np.testing.assert_array_equal(a, revisit_pairs(poses.copy(), 1.5))
    # One lap only: its end meets its start (scans 190-199 against 0-9), nothing else does.
    one = revisit_pairs(poses[:LAP], 1.5)
    assert len(one) and set(np.abs(one[:, 0] - one[:, 1])) <= set(range(180, 200))
    assert not len(revisit_pairs(poses[:90], 100.0))           # nothing 100 scans apart


def test_bad_pair_arguments_are_reported():
    poses = square_loop_twice()
    for kwargs, message in (({"radius": 0.0}, "radius"), ({"radius": 1.0, "min_gap": 0},
                                                           "min_gap"),
                            ({"radius": 1.0, "max_partners": 0}, "max_partners")):
        with pytest.raises(ValueError, match=message):
            revisit_pairs(poses, **kwargs)
    bad = poses.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="pose of scan 7"):
        revisit_pairs(bad, 1.5)
    with pytest.raises(ValueError, match="scan indices"):
        repeatability([np.zeros((1, 2))] * 3, np.zeros((3, 3)), [None] * 3,
                      pairs={"x": [[0, 3]]})


def landmarks_in_sensor_frames(world_points, poses):
    out = []
    for x, y, th in poses:
        c, s = math.cos(th), math.sin(th)
        d = world_points - (x, y)
        out.append(np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1])))
    return out


@pytest.fixture(scope="module")
def hall():
    """The loop inside a 30 m hall, landmarks on a grid between the walls, scans of the walls.

    Each lap without its first and last 20 poses: then no pair joins two
    scans of one lap (the end of a lap meets its start), only the two laps.
    """
    poses = square_loop_twice()[np.r_[20:LAP - 20, LAP + 20:2 * LAP - 20]]
    walls = simulate.World(simulate.polygon([(-10, -10), (20, -10), (20, 20), (-10, 20)]),
                           np.empty((0, 3)))
    scans = [simulate.scan(walls, p, range_max=60.0, noise=0.0) for p in poses]
    # Off the lines the poses lie on: no landmark sits exactly on the edge of a field of view.
    gx, gy = np.meshgrid(np.arange(-7.0, 18.0, 3.5) + 0.123, np.arange(-7.0, 18.0, 3.5) + 0.071)
    landmarks = np.column_stack((gx.ravel(), gy.ravel()))
    return poses, scans, landmarks


def test_features_that_repeat_exactly_score_one_and_displaced_ones_zero(hall):
    poses, scans, landmarks = hall
    feats = landmarks_in_sensor_frames(landmarks, poses)
    r = revisit(feats, poses, scans, radii=(1.5, 3.0))
    np.testing.assert_array_equal(r.rate, 1.0)
    np.testing.assert_allclose(r.rms, 0.0, atol=1e-9)
    # The denominators are the landmarks in the other scan's field of view (the
    # walls lie beyond them all, so the occlusion test hides none), pair by pair.
    pairs = revisit_pairs(poses, 1.5)
    bearing = [np.arctan2(f[:, 1], f[:, 0]) for f in feats]
    in_view = sum(int(np.sum((bearing[j] >= scans[j].angle_min)
                             & (bearing[j] <= scans[j].angle_max))) for j in pairs[:, 1])
    assert r.visible[0] == in_view and r.pairs[0] == len(pairs)
    # The second lap's features 0.6 m off, beyond every epsilon: no revisit repeats.
    half = len(poses) // 2
    assert np.all((pairs[:, 0] < half) != (pairs[:, 1] < half))
    moved = feats[:half] + [f + [0.6, 0.0] for f in feats[half:]]
    m = revisit(moved, poses, scans, radii=(1.5, 3.0))
    np.testing.assert_array_equal(m.rate, 0.0)
    assert np.all(m.visible > 1000)


def test_chance_lift_and_evaluate_features(hall):
    poses, scans, landmarks = hall
    feats = landmarks_in_sensor_frames(landmarks, poses)
    feats = [f[::4] for f in feats]
    counts = [len(f) for f in feats]
    luck = revisit_chance(counts, poses, scans, radii=(1.5,), epsilons=(0.3,), draws=2)
    # A few random returns of walls 10-30 m away rarely lie within 0.3 m of each other's.
    assert 0 < luck.rate[0, 0] < 0.5 and luck.pairs[0] == 2 * len(revisit_pairs(poses, 1.5))
    out = evaluate_features(feats, scans, poses, gaps=(1,), epsilons=(0.3,), chance_draws=2,
                            revisit_radii=(1.5,))
    rv = out["revisit"]
    assert rv["repeatability"] == {"1.5": {"0.3": 1.0}}
    assert rv["chance"]["1.5"]["0.3"] == pytest.approx(luck.rate[0, 0])
    assert rv["lift"]["1.5"]["0.3"] == pytest.approx(1.0 / luck.rate[0, 0])
    assert rv["pairs"] == {"1.5": int(luck.pairs[0]) // 2} and "revisit" not in evaluate_features(
        feats, scans, poses, gaps=(1,), epsilons=(0.3,), chance_draws=1)


#: Revisit figures of the peers' keypoints on Intel at epsilon 0.3 m, from an
#: independent script with the same definitions: (repeatability, lift) at
#: 1.5 m, repeatability at 3 m.
INDEPENDENT_INTEL = {"falko_a0.3_br4": (0.725, 2.54, 0.600), "flirt_edge": (0.753, 1.66, 0.667)}


@pytest.mark.parametrize("detector", sorted(INDEPENDENT_INTEL))
def test_peers_revisit_figures_on_intel_match_independent_ones(data_dir, peers_dir, detector):
    import lidarfeat.datasets
    from lidarfeat.baselines import ExternalDetections

    scans = list(lidarfeat.datasets.open(data_dir / "intel-corrected.log.gz"))
    keypoints = ExternalDetections(peers_dir / f"intel_{detector}.txt.gz").scans
    poses = np.array([s.pose for s in scans])
    rep = revisit(keypoints, poses, scans, epsilons=(0.3,))
    luck = revisit_chance([len(k) for k in keypoints], poses, scans, radii=(1.5,),
                          epsilons=(0.3,))
    rep15, lift15, rep3 = INDEPENDENT_INTEL[detector]
    assert rep.rate[0, 0] == pytest.approx(rep15, abs=0.02)
    assert rep.rate[1, 0] == pytest.approx(rep3, abs=0.02)
    # Chance is a random draw on both sides: compare it, not the ratio.
    assert luck.rate[0, 0] == pytest.approx(rep15 / lift15, abs=0.02)
