"""What the detector finds on simple shapes: walls, corners, trunks, wall ends, at any sampling.

Every scene is simulated with 1 cm range noise and read at the default
:class:`lidarfeat.Config`, at the resolutions 2D LIDARs have (0.5 and 1
degree, 0.25 where the test is about dense sampling).
"""

import numpy as np
import pytest

import lidarfeat
from lidarfeat import simulate
from lidarfeat.contours import find_contours, free_ends
from lidarfeat.localization import localize
from lidarfeat.normals import segment_normals
from lidarfeat.simulate import World, polygon
from lidarfeat.tensor import window_candidates

NOISE = 0.01
RESOLUTIONS = (0.5, 1.0)
NO_CIRCLES = np.empty((0, 3))


def scan_of(world, pose=(0.0, 0.0, 0.0), resolution=0.5, fov=np.pi, seed=0):
    """A simulated scan at `resolution` degrees with 1 cm noise."""
    return simulate.scan(world, pose, resolution=np.radians(resolution), fov=fov, noise=NOISE,
                         rng=seed)


def walls(*polylines):
    """A world of open polylines, no trunks."""
    return World(np.concatenate([polygon(p, closed=False) for p in polylines]), NO_CIRCLES)


def corner_world(distance, bearing, convex=False, arm=3.0):
    """A right-angle corner `distance` metres away at `bearing`, its bisector facing the sensor.

    Concave: the inside of a room's corner; convex: the outside of a box's.
    """
    vertex = distance * np.array([np.cos(bearing), np.sin(bearing)])
    towards = bearing + (0.0 if convex else np.pi)
    ends = [vertex + arm * np.array([np.cos(towards + s), np.sin(towards + s)])
            for s in (np.pi / 4, -np.pi / 4)]
    return walls([ends[0], vertex, ends[1]]), vertex


def lone_trunk(rng, radius, beams, seed):
    """A trunk of `radius` alone in view where it spans about `beams` 1-degree beams, 3 cm noise.

    Returns the scan and the trunk's centre; the bearing is drawn from `rng`.
    """
    distance = 2 * radius / np.radians(1.0) / beams
    bearing = rng.uniform(-1.0, 1.0)
    centre = distance * np.array([np.cos(bearing), np.sin(bearing)])
    world = World(np.empty((0, 2, 2)), [(centre[0], centre[1], radius)])
    return simulate.scan(world, (0.0, 0.0, 0.0), resolution=np.radians(1.0), noise=0.03,
                         rng=seed), centre


def nearest(feats, point):
    """Index of the feature nearest `point` and its distance (inf without features)."""
    if not len(feats):
        return -1, np.inf
    d = np.linalg.norm(feats.xy - point, axis=1)
    return int(np.argmin(d)), float(d.min())


@pytest.mark.parametrize("resolution", RESOLUTIONS)
@pytest.mark.parametrize("distance", [0.5, 1.0, 2.0, 4.0, 8.0])
def test_a_straight_wall_gives_no_feature(distance, resolution):
    found = []
    for seed in range(10):
        angle = np.random.default_rng(seed).uniform(-0.6, 0.6)
        normal = np.array([np.cos(angle), np.sin(angle)])
        along = np.array([-normal[1], normal[0]])
        world = walls([distance * normal - 40 * along, distance * normal + 40 * along])
        feats = lidarfeat.extract(scan_of(world, resolution=resolution, seed=seed))
        found += feats.xy.round(2).tolist()
    assert not found, f"{len(found)} features on a wall {distance} m away, e.g. {found[:4]}"


@pytest.mark.parametrize("resolution", RESOLUTIONS)
def test_each_visible_corner_of_a_square_room_is_found_within_3_cm(resolution):
    rng = np.random.default_rng(1)
    checked = 0
    for i in range(12):
        side = rng.uniform(4.0, 8.0)
        position = rng.uniform(-side / 4, side / 4, size=2)
        heading = rng.uniform(-np.pi, np.pi)
        fov = (2 * np.pi - np.radians(resolution)) if i % 2 else np.radians(270.0)
        scan = simulate.square_room_scan(side=side, resolution=np.radians(resolution),
                                         noise=NOISE, position=position, heading=heading,
                                         fov=fov, rng=rng)
        h = side / 2
        room = World(polygon([(-h, -h), (h, -h), (h, h), (-h, h)]), NO_CIRCLES)
        c, s = np.cos(heading), np.sin(heading)
        to_sensor = np.array([[c, -s], [s, c]])
        visible = (simulate.visible_corners(room, scan) - position) @ to_sensor
        corners = (room.corners() - position) @ to_sensor
        feats = lidarfeat.extract(scan)
        for corner in visible:
            k, d = nearest(feats, corner)
            assert d <= 0.03, f"scan {i}: corner {corner.round(2)} found {d:.3f} m off"
            assert feats.kind[k] == "corner"
        checked += len(visible)
        # ... and nothing else: a room has no other features.
        off = np.linalg.norm(feats.xy[:, None] - corners[None], axis=2).min(axis=1) > 0.03
        assert not off.any(), f"scan {i}: features off the corners at {feats.xy[off].round(2)}"
    assert checked >= 12  # not vacuous: on average a corner per scan


@pytest.mark.parametrize("resolution", RESOLUTIONS)
@pytest.mark.parametrize("distance", [1.0, 2.0, 3.0, 4.0])
def test_a_trunk_gives_one_circle_feature_at_its_centre(distance, resolution):
    for seed in range(10):
        bearing = np.random.default_rng(seed).uniform(-1.0, 1.0)
        centre = distance * np.array([np.cos(bearing), np.sin(bearing)])
        world = World(np.empty((0, 2, 2)), [(centre[0], centre[1], 0.2)])
        feats = lidarfeat.extract(scan_of(world, resolution=resolution, seed=seed))
        assert len(feats) == 1, (f"seed {seed}: {len(feats)} features "
                                 f"(scales {feats.scale.tolist()}) for one trunk")
        assert feats.kind[0] == "circle"
        assert np.linalg.norm(feats.xy[0] - centre) <= 0.05


def test_sparsely_hit_trunks_are_circles_at_their_centre():
    """Trunks hit by five to seven beams under 3 cm noise (a park at 1 degree).

    Their smoothed normals often meet in no common centre, so the window
    residuals alone put a junction on the front face; the isolated-object
    test on the raw returns (:func:`lidarfeat.localization.isolated_circles`)
    makes them circles: 31 of these 40 trunks are found, 22 without it.
    """
    found, hits = 0, []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        radius = rng.uniform(0.2, 0.4)
        scan, centre = lone_trunk(rng, radius, rng.uniform(5.0, 7.0), seed)
        hits.append(len(scan))
        feats = lidarfeat.extract(scan)
        i, d = nearest(feats, centre)
        found += d <= 0.10 and feats.kind[i] == "circle"
    assert 5 <= np.median(hits) <= 7  # the scenes are what the test says
    assert found >= 28, f"{found} of 40 sparse trunks found as circles within 10 cm"


def test_trunks_hit_by_four_beams_are_found_and_short_boards_are_not():
    """Four returns are too few for a window, but enough for an isolated round object.

    A whole isolated contour of four returns whose returns fit a circle
    spanning its diameter is a circle feature; a flat board of four returns
    fits no such circle.
    """
    trunks = found = 0
    for seed in range(60):
        rng = np.random.default_rng(seed)
        scan, centre = lone_trunk(rng, rng.uniform(0.15, 0.35), 3.6, seed)
        if len(scan) != 4:
            continue
        trunks += 1
        feats = lidarfeat.extract(scan, lidarfeat.Config(sigma_r=0.03))
        i, d = nearest(feats, centre)
        found += d <= 0.10 and feats.kind[i] == "circle"
    assert trunks >= 30
    assert found >= 0.8 * trunks, f"{found} of {trunks} four-return trunks found"
    for noise, allowed in ((0.01, 0.0), (0.03, 0.1)):
        boards = false = 0
        for seed in range(100):
            rng = np.random.default_rng(seed)
            distance, bearing, turn = rng.uniform(4, 8), rng.uniform(-1, 1), rng.uniform(-0.6, 0.6)
            length = 3.5 * distance * np.radians(1.0) / np.cos(turn)
            centre = distance * np.array([np.cos(bearing), np.sin(bearing)])
            along = np.array([-np.sin(bearing + turn), np.cos(bearing + turn)])
            board = World(polygon([centre - length / 2 * along, centre + length / 2 * along],
                                  closed=False), NO_CIRCLES)
            scan = simulate.scan(board, (0.0, 0.0, 0.0), resolution=np.radians(1.0),
                                 noise=noise, rng=seed)
            if len(scan) == 4:
                boards += 1
                false += len(lidarfeat.extract(scan, lidarfeat.Config(sigma_r=noise)))
        assert boards >= 30
        assert false <= allowed * boards, f"{false} features on {boards} boards at {noise} m noise"


def test_far_trunks_of_two_or_three_returns_are_circles_with_sparse_objects():
    # Trunks of 0.1-0.4 m radius 8-25 m away, alone in view, 3 cm noise:
    # those hit by two or three beams are too sparse for a window.
    sparse = lidarfeat.Config(sparse_objects=True, sigma_r=0.03)
    rng = np.random.default_rng(5)
    errors, nees, by_default = [], [], 0
    for seed in range(300):
        distance, radius = rng.uniform(8.0, 25.0), rng.uniform(0.1, 0.4)
        bearing, resolution = rng.uniform(-1.0, 1.0), rng.choice([0.5, 1.0])
        centre = distance * np.array([np.cos(bearing), np.sin(bearing)])
        world = World(np.empty((0, 2, 2)), [(centre[0], centre[1], radius)])
        scan = simulate.scan(world, (0.0, 0.0, 0.0), resolution=np.radians(resolution),
                             noise=0.03, rng=seed)
        if not 2 <= len(scan.ranges) <= 3:
            continue
        by_default += len(lidarfeat.extract(scan, lidarfeat.Config(sigma_r=0.03)))
        feats = lidarfeat.extract(scan, sparse)
        for xy, cov, kind in zip(feats.xy, feats.cov, feats.kind):
            assert kind == "circle"
            e = xy - centre
            errors.append(np.linalg.norm(e))
            nees.append(e @ np.linalg.solve(cov, e))
    assert by_default == 0
    assert len(errors) >= 60, f"only {len(errors)} sparse trunks placed"
    # A spacing of up to 0.2 m places them to about 6 cm: judged by the NEES.
    assert np.mean(np.array(errors) <= 0.1) >= 0.9, f"errors {np.round(errors, 2)}"
    assert 1.0 <= np.mean(nees) <= 4.0, f"mean NEES {np.mean(nees):.2f}"
    assert np.mean(np.array(nees) > 9.21) <= 0.05  # the chi-square 99 % bound


@pytest.mark.parametrize("what", ["chair leg", "board before a wall", "edge of the view"])
def test_sparse_objects_are_only_trunk_sized_things_standing_clear(what):
    sparse = lidarfeat.Config(sparse_objects=True, sigma_r=0.01)
    if what == "chair leg":  # two or three returns, but 3 cm across
        world = World(np.empty((0, 2, 2)), [(1.5, 0.0, 0.015)])
        scan = scan_of(world, resolution=0.5)
    elif what == "board before a wall":  # 0.5 m before the wall: not clear of it
        world = walls([(12.0, -8.0), (12.0, 8.0)], [(11.5, -0.12), (11.5, 0.12)])
        scan = scan_of(world, resolution=0.5)
    else:  # cut by the edge of the field of view: it may go on
        world = World(np.empty((0, 2, 2)), [(0.0, 12.0, 0.3)])
        scan = scan_of(world, resolution=0.5, fov=np.pi)
    short = [stop - start for start, stop in find_contours(
        scan, lidarfeat.Config(sigma_r=0.01, min_contour_points=2)) if stop - start < 4]
    assert short, f"{what}: the scene should hold an object of two or three returns"
    feats = lidarfeat.extract(scan, sparse)
    assert not len(feats), f"{what}: features at {feats.xy.round(2).tolist()}"


@pytest.mark.parametrize("resolution", RESOLUTIONS)
def test_an_isolated_box_seen_corner_on_is_a_corner(resolution):
    """A 0.4 m box alone in the field of view: its vertex, not a circle behind it."""
    wrong = []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        distance, turn = rng.uniform(1.5, 4.0), rng.uniform(-0.5, 0.5)
        vertex = np.array([distance, 0.0])
        arms = [vertex + 0.4 * np.array([np.cos(turn + s), np.sin(turn + s)])
                for s in (np.pi / 4, -np.pi / 4)]
        far = arms[0] + arms[1] - vertex
        box = World(polygon([vertex, arms[0], far, arms[1]]), NO_CIRCLES)
        feats = lidarfeat.extract(scan_of(box, resolution=resolution, seed=seed))
        i, d = nearest(feats, vertex)
        if d > 0.03 or feats.kind[i] != "corner":
            wrong.append((seed, round(d, 3), feats.kind[i] if i >= 0 else None))
    assert not wrong, f"box vertices not found as corners within 3 cm: {wrong}"


@pytest.mark.parametrize("resolution", RESOLUTIONS)
@pytest.mark.parametrize("distance", [2.5, 3.0])
def test_both_visible_corners_of_a_narrow_step_are_found(distance, resolution):
    # A pillar 0.2 m wide stands 0.3 m out of a wall, off to one side, so
    # the sensor sees one of its sides: two corners 0.3 m apart. The
    # stronger one's windows reach the weaker one's neighbours; with
    # suppression by candidates that were themselves suppressed, the
    # weaker corner was lost in 1-3 of the four cases at every distance and
    # resolution here. Smoothing biases corners this close by up to 8 cm
    # (docs/tuning.md), hence 10 cm.
    missed = []
    for side in (0.5, 1.0, -0.8, -1.5):
        y0 = side * distance / 2
        y1 = y0 + (0.2 if side > 0 else -0.2)
        world = walls([(distance, -6.0), (distance, y0), (distance - 0.3, y0),
                       (distance - 0.3, y1), (distance, y1), (distance, 6.0)])
        feats = lidarfeat.extract(scan_of(world, resolution=resolution,
                                          seed=int(10 * distance)))
        for vertex in ((distance, y0), (distance - 0.3, y0)):
            d = nearest(feats, np.array(vertex))[1]
            if d > 0.1:
                missed.append((side, vertex, round(d, 2)))
    assert not missed, f"step corners missed: {missed}"


def test_only_survivors_suppress():
    from lidarfeat.suppression import suppress
    # Best first: a at 0, b 0.12 m on (within 0.75 rho of a: suppressed),
    # c 0.25 m on (within 0.75 rho of b only): c survives, b does not.
    xy = np.array([[0.0, 0.0], [0.12, 0.0], [0.25, 0.0]])
    assert suppress(xy, xy, np.full(3, 0.2), np.array([0.9, 0.8, 0.7])).tolist() == [0, 2]


def test_a_concave_corner_never_gives_a_circle():
    # Smoothing rounds the inside of a room's corner into a short arc, and
    # a 0.2 m window on it fits a circle whose centre lies in front of the
    # returns; with nothing else to silence it, 9 such circles appeared in
    # these 200 scans.
    rng = np.random.default_rng(0)
    circles = []
    for seed in range(200):
        world, vertex = corner_world(rng.uniform(0.8, 4.0), rng.uniform(-1.0, 1.0))
        feats = lidarfeat.extract(scan_of(world, resolution=1.0, seed=seed))
        circles += feats.xy[feats.kind == "circle"].round(2).tolist()
    assert not circles, f"circles at {circles}"


#: Walls whose ends are contour ends or occlusion boundaries, never corners.
WALL_ENDS = {
    "free-standing wall": [[(3.0, -1.0), (3.0, 1.0)]],
    "oblique free-standing wall": [[(2.0, -2.0), (4.0, 1.0)]],
    "doorway": [[(3.0, -6.0), (3.0, -0.5)], [(3.0, 0.5), (3.0, 6.0)]],
    "doorway onto a far wall": [[(3.0, -6.0), (3.0, -0.5)], [(3.0, 0.5), (3.0, 6.0)],
                                [(9.0, -8.0), (9.0, 8.0)]],
    "board 3 m before a wall": [[(5.0, -8.0), (5.0, 8.0)], [(2.0, -0.5), (2.0, 0.7)]],
    "oblique board before a wall": [[(6.0, -8.0), (6.0, 8.0)], [(2.0, -1.0), (3.0, 0.5)]],
    # Close enough that the board's ends and the wall behind could be
    # joined into one contour with a step in it.
    "board 0.5 m before a wall": [[(5.0, -8.0), (5.0, 8.0)], [(4.5, -1.0), (4.5, 1.0)]],
    "board 0.3 m before a wall": [[(5.0, -8.0), (5.0, 8.0)], [(4.7, -1.0), (4.7, 1.0)]],
}


@pytest.mark.parametrize("resolution", RESOLUTIONS)
@pytest.mark.parametrize("scene", list(WALL_ENDS))
def test_wall_ends_give_no_feature(scene, resolution):
    world = walls(*WALL_ENDS[scene])
    found = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        pose = (rng.uniform(-0.3, 0.3), rng.uniform(-1.0, 1.0), rng.uniform(-0.3, 0.3))
        feats = lidarfeat.extract(scan_of(world, pose, resolution, seed=seed))
        found += feats.xy.round(2).tolist()
    assert not found, f"{len(found)} features in 20 scans, e.g. at {found[:4]}"


@pytest.mark.parametrize("resolution", RESOLUTIONS)
def test_an_occluded_end_away_from_the_centre_keeps_the_window(resolution):
    # A board 1.5 m away hides the upper arm of a room corner from 0.6 m
    # past the vertex on. Windows of 0.8 m that hold that occluded end, but
    # not near their centre, still see the corner and place it; windows
    # centred near the end do not count.
    corner, vertex = corner_world(4.0, 0.0)
    board = polygon([(1.5 * np.cos(a), 1.5 * np.sin(a)) for a in np.radians([7.0, 60.0])],
                    closed=False)
    world = World(np.concatenate([corner.segments, board]), NO_CIRCLES)
    config = lidarfeat.Config(scales=(0.8,), sigma_r=NOISE, min_isotropy=0.0)
    scan = simulate.scan(world, (0.0, 0.0, 0.0), resolution=np.radians(resolution), noise=0.0)
    bounds = find_contours(scan, config)
    free = free_ends(scan.ranges, scan.beam, scan.n_beams, bounds)
    candidates = window_candidates(scan.xy, segment_normals(scan.xy), bounds, config, free)
    ends = [scan.xy[stop - 1] for (_, stop), (_, is_free) in zip(bounds, free) if not is_free]
    assert len(ends) == 1, "the board should hide the arm"
    to_end = np.linalg.norm(candidates.centre - ends[0], axis=1)
    assert to_end.min() >= 0.4  # half the radius
    xy, corner, valid = localize(candidates)
    at_vertex = valid & corner & (np.linalg.norm(xy - vertex, axis=1) <= 0.03)
    assert np.any(at_vertex & (to_end < 0.8)), "no window holding the end placed the corner"


@pytest.mark.parametrize("distance, turn, dip", [(1.0, 60.0, 0.07), (1.5, 60.0, 0.09),
                                                 (1.5, 30.0, 0.07)])
def test_a_corner_split_by_one_odd_return_is_joined_and_found(distance, turn, dip):
    # A wall facing the sensor turns away by `turn` degrees at (distance, 0);
    # the first return past the vertex sits `dip` metres in front (a mixed
    # pixel). The step across the vertex is then too long for the join rule
    # and unlike its neighbours; the two arms still meet in the gap.
    vertex = np.array([distance, 0.0])
    angles = np.radians(np.arange(-25.0, 25.5, 1.0) + 0.5)
    t = np.radians(turn)
    away = np.array([np.sin(t), -np.cos(t)])  # the arm below the vertex
    # Beams below the vertex meet the line vertex + s * away at range
    # (vertex x away) / (beam x away), x the 2D cross product.
    across = vertex[0] * away[1] - vertex[1] * away[0]
    ranges = np.where(angles > 0, distance / np.cos(angles),
                      across / (np.cos(angles) * away[1] - np.sin(angles) * away[0]))
    ranges[np.flatnonzero(angles > 0)[0]] -= dip
    scan = lidarfeat.Scan.from_ranges(ranges, angles)
    config = lidarfeat.Config(sigma_r=0.006)
    assert len(find_contours(scan, config)) == 1
    feats = lidarfeat.extract(scan, config)
    i, d = nearest(feats, vertex)
    assert d <= 0.03 and feats.kind[i] == "corner", f"nearest feature {d:.3f} m from the vertex"


@pytest.mark.parametrize("convex", [False, True], ids=["concave", "convex"])
def test_corner_strength_hardly_depends_on_the_resolution(convex):
    strength = {}
    for resolution in (0.25, 1.0):
        values = []
        for seed in range(10):
            world, vertex = corner_world(5.0, np.random.default_rng(seed).uniform(-0.5, 0.5),
                                         convex)
            feats = lidarfeat.extract(scan_of(world, resolution=resolution, seed=seed))
            k, d = nearest(feats, vertex)
            assert d <= 0.05, f"{resolution} deg, seed {seed}: corner not found ({d:.3f} m)"
            values.append(feats.strength[k])
        strength[resolution] = np.mean(values)
    change = abs(strength[1.0] - strength[0.25]) / strength[0.25]
    assert change < 0.2, f"strength {strength[0.25]:.3f} at 0.25 deg, {strength[1.0]:.3f} at 1"


@pytest.mark.parametrize("resolution", RESOLUTIONS)
@pytest.mark.parametrize("distance", [2.0, 10.0])
@pytest.mark.parametrize("convex", [False, True], ids=["concave", "convex"])
def test_a_corner_is_found_near_and_far(convex, distance, resolution):
    for seed in range(20):
        world, vertex = corner_world(distance, np.random.default_rng(seed).uniform(-0.5, 0.5),
                                     convex)
        feats = lidarfeat.extract(scan_of(world, resolution=resolution, seed=seed))
        k, d = nearest(feats, vertex)
        assert d <= 0.05, (f"seed {seed}: nearest feature {d:.3f} m from the corner "
                           f"({feats.kind[k] if k >= 0 else 'none'})")
        assert feats.kind[k] == "corner"


def test_min_information_drops_only_weak_and_imprecise_corners():
    """The filter removes exactly the corners whose strength over their mean position
    variance is below it; circles (a park's trunks) are kept whatever their strength."""
    kept_circles = dropped = 0
    for seed in range(3):
        world = simulate.park_world(seed)
        for k, pose in enumerate(simulate.free_poses(world, 10, seed=seed, clearance=0.8)):
            scan = simulate.scan(world, pose, resolution=np.radians(1.0), noise=0.03,
                                 rng=100 * seed + k)
            every = lidarfeat.extract(scan, lidarfeat.Config(min_information=0.0))
            some = lidarfeat.extract(scan, lidarfeat.Config(min_information=20.0))
            information = every.strength / (0.5 * np.trace(every.cov, axis1=1, axis2=2))
            stays = (every.kind == "circle") | (information >= 20.0)
            np.testing.assert_array_equal(some.xy, every.xy[stays])
            np.testing.assert_array_equal(some.cov, every.cov[stays])
            kept_circles += int(np.sum((every.kind == "circle") & (information < 20.0)))
            dropped += int(np.sum(~stays))
    # Both branches of the rule are met in these scans.
    assert kept_circles > 0 and dropped > 0


@pytest.mark.parametrize("resolution", RESOLUTIONS)
def test_the_stage_functions_give_what_extract_gives_junctions_placed_again(resolution):
    # A room corner with a small box on one of its walls a metre away, whose
    # sides pull the least-squares junction of the large windows along the
    # wall: the public stage functions, the junctions placed again and their
    # covariances under the frozen weights, reproduce extract's features.
    from lidarfeat.covariance import covariances
    from lidarfeat.localization import refine_junctions, vertex_chords
    from lidarfeat.smoothing import smooth_ranges

    world = walls([(3.0, -3.0), (3.0, 0.4), (3.06, 0.4), (3.06, 0.6), (3.0, 0.6), (3.0, 1.5),
                   (0.5, 1.5)])
    scan = scan_of(world, resolution=resolution, seed=5)
    config = lidarfeat.Config(sigma_r=NOISE)
    feats = lidarfeat.extract(scan, config)
    bounds = find_contours(scan, config)
    r_hat = smooth_ranges(scan.ranges, scan.angles, bounds, config)
    points = np.c_[r_hat * np.cos(scan.angles), r_hat * np.sin(scan.angles)]
    candidates = window_candidates(points, segment_normals(points), bounds, config,
                                   free=free_ends(scan.ranges, scan.beam, scan.n_beams, bounds))
    xy, corner, valid = localize(candidates, NOISE)
    cut = vertex_chords(candidates, corner, NOISE)
    placed = refine_junctions(candidates, xy, corner, cut, np.flatnonzero(corner & valid))
    cov = covariances(candidates, corner, scan.ranges, scan.angles, bounds, config)
    moved = np.linalg.norm(placed - xy, axis=1)
    assert np.nanmax(moved[corner & valid]) > 0.005  # the weights do move some junctions
    assert len(feats) and np.any(np.hypot(*(feats.xy - (3.0, 1.5)).T) < 0.05)
    for k in range(len(feats)):
        d = np.linalg.norm(placed - feats.xy[k], axis=1)
        i = int(np.nanargmin(d))
        assert d[i] < 1e-9 and corner[i] == (feats.kind[k] == "corner")
        np.testing.assert_allclose(cov[i], feats.cov[k], rtol=1e-9, atol=1e-15)
