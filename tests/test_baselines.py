"""Baseline detectors: each finds what it is made for, and nothing where there is nothing."""

import math

import numpy as np
import pytest

from lidarfeat import Detector, Features, Scan, simulate
from lidarfeat.baselines import (BUILT_IN, KanadeTomasiDetector, LineCornerDetector,
                                 TreeDetector, make_detector)
from lidarfeat.baselines.line_corner import split_and_merge
from lidarfeat.baselines.segmentation import breakpoint_segments
from lidarfeat.evaluate.truth import evaluate_truth, simulated_truth

BASELINES = [TreeDetector, LineCornerDetector, KanadeTomasiDetector]
ROOM_CORNERS = np.array([[3.0, 3.0], [3.0, -3.0], [-3.0, 3.0], [-3.0, -3.0]])


def nearest(found, truth):
    d = np.hypot(*(np.asarray(found)[:, None, :] - np.asarray(truth)[None]).transpose(2, 0, 1))
    return d.min(axis=0)


@pytest.mark.parametrize("cls", BASELINES)
def test_interface_and_empty_scan(cls):
    det = cls()
    assert isinstance(det, Detector) and det.name in BUILT_IN
    nothing = Scan.from_ranges(np.full(181, 80.0), angle_min=-math.pi / 2,
                               angle_increment=math.radians(1), range_max=80.0)
    f = det.detect(nothing)
    assert isinstance(f, Features) and len(f) == 0


@pytest.mark.parametrize("cls", BASELINES)
def test_nothing_on_a_straight_wall(cls):
    world = simulate.World(simulate.polygon([(3, -40), (3, 40)], closed=False), np.empty((0, 3)))
    scan = simulate.scan(world, (0, 0, 0), fov=math.radians(120), noise=0.01, rng=1)
    f = cls().detect(scan)
    # Shi-Tomasi answers to the ends of a drawn line; nothing else may fire.
    if cls is KanadeTomasiDetector:
        ends = scan.xy[[0, -1]]
        assert np.all(nearest(ends, f.xy) < 0.3) if len(f) else True
        assert len(f) <= 2
    else:
        assert len(f) == 0


def test_tree_detector_finds_simulated_trunks():
    scans, truths = simulated_truth(simulate.park_world(2), n_scans=12, seed=5,
                                    resolution=math.radians(0.5))
    s = evaluate_truth(TreeDetector(), scans, truths)
    assert s["tree"]["truth"] > 40
    assert s["tree"]["recall"] > 0.9
    assert s["precision"] > 0.9
    assert s["rmse_m"] < 0.1


def test_tree_diameter_and_centre():
    world = simulate.World(np.empty((0, 2, 2)), [[8.0, 1.0, 0.3]])
    scan = simulate.scan(world, (0, 0, 0), resolution=math.radians(0.5), noise=0.005, rng=0)
    f = TreeDetector().detect(scan)
    assert len(f) == 1
    np.testing.assert_allclose(f.xy[0], [8.0, 1.0], atol=0.1)
    assert 2 * f.scale[0] == pytest.approx(0.6, rel=0.25)
    assert f.kind.tolist() == ["tree"]


def test_tree_detector_rejects_wide_and_hidden_objects():
    # A 3 m box is too wide; a trunk half hidden behind a nearer post is partial.
    box = simulate.polygon([(6, -1.5), (7, -1.5), (7, 1.5), (6, 1.5)])
    world = simulate.World(box, [[10.0, 5.0, 0.3], [7.0, 3.6, 0.1]])
    scan = simulate.scan(world, (0, 0, 0), resolution=math.radians(0.5), noise=0.0)
    f = TreeDetector().detect(scan)
    assert not np.any(np.hypot(*(f.xy - [6.0, 0.0]).T) < 1.6)
    assert not np.any(np.hypot(*(f.xy - [10.0, 5.0]).T) < 0.5)


def test_line_corner_finds_square_room_corners():
    for seed in range(5):
        scan = simulate.square_room_scan(side=6.0, resolution=math.radians(0.5),
                                         noise=0.01, rng=seed)
        f = LineCornerDetector().detect(scan)
        assert len(f) == 4
        assert np.all(nearest(f.xy, ROOM_CORNERS) < 0.02)
        assert set(f.kind) == {"corner"}


def test_line_corner_covariance_is_consistent():
    # NEES of the corner of a room over repeated noisy scans: about 2 for 2-D.
    nees = []
    for seed in range(40):
        scan = simulate.square_room_scan(side=6.0, noise=0.01, rng=seed)
        f = LineCornerDetector().detect(scan)
        for x, c in zip(f.xy, f.cov):
            e = x - ROOM_CORNERS[np.argmin(np.hypot(*(ROOM_CORNERS - x).T))]
            nees.append(e @ np.linalg.solve(c, e))
    assert 1.0 < np.mean(nees) < 4.0


def test_line_corner_ignores_shallow_bends():
    # Two walls meeting at 160 degrees: a bend of 20 degrees is not a corner.
    bend = math.radians(20)
    world = simulate.World(simulate.polygon(
        [(4, -6), (4, 0), (4 + 6 * math.sin(bend), 6 * math.cos(bend))], closed=False),
        np.empty((0, 3)))
    scan = simulate.scan(world, (0, 0, 0), noise=0.005, rng=0)
    assert len(LineCornerDetector().detect(scan)) == 0
    assert len(LineCornerDetector(min_angle=math.radians(15)).detect(scan)) == 1


def test_split_and_merge_on_a_noisy_l():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 2, 41)
    xy = np.r_[np.c_[t, 0 * t], np.c_[np.full(40, 2.0), t[1:]]] + rng.normal(0, 0.003, (81, 2))
    pieces = split_and_merge(xy, 0.02)
    assert len(pieces) == 2
    assert abs(pieces[0][1] - 41) <= 2


def test_breakpoints_split_at_jumps_and_wide_gaps():
    def segments(n_missing):
        r = np.r_[np.full(10, 2.0), np.full(10, 5.0), np.full(n_missing, np.nan),
                  np.full(10, 5.0)]
        return breakpoint_segments(Scan.from_ranges(r, angle_min=0.0,
                                                    angle_increment=math.radians(0.5)))
    # A few no-returns on a surface do not cut it; a gap wider than the
    # grazing angle (10 degrees) does.
    assert segments(5).tolist() == [[0, 10], [10, 30]]
    assert segments(25).tolist() == [[0, 10], [10, 20], [20, 30]]


def test_kanade_tomasi_finds_square_room_corners():
    scan = simulate.square_room_scan(side=6.0, resolution=math.radians(0.5), noise=0.01, rng=3)
    f = KanadeTomasiDetector().detect(scan)
    assert np.all(nearest(f.xy, ROOM_CORNERS) < 0.05)
    # Apart from the seam of the sweep (a drawn line end), nothing else.
    assert len(f) <= 6


def test_kanade_tomasi_tiles_match_one_image():
    # Tiles only cut the work: a corner straddling tile borders is found once, in place.
    from lidarfeat.baselines import kanade_tomasi

    det = KanadeTomasiDetector(levels=1)
    corner = 0.02 * kanade_tomasi.TILE  # on a tile border at the finest level
    world = simulate.World(simulate.polygon([(corner, -3), (corner, corner), (-3, corner)],
                                            closed=False), np.empty((0, 3)))
    scan = simulate.scan(world, (0.5, 0.5, math.pi / 4), resolution=math.radians(0.25),
                         noise=0.0)
    f = det.detect(scan)
    pose = np.array([0.5, 0.5, math.pi / 4])
    world_xy = f.transformed(pose).xy
    assert np.sum(np.hypot(*(world_xy - corner).T) < 0.05) == 1


def test_make_detector_names():
    assert [make_detector(n).name for n in ("tree", "line-corner", "kanade-tomasi")] == [
        "tree", "line-corner", "kanade-tomasi"]
    assert make_detector("structure-tensor").name == "structure-tensor"
    with pytest.raises(ValueError, match="unknown detector 'sift'"):
        make_detector("sift")
