"""Simulated 2D LIDAR scans of worlds made of walls and round trunks, with exact truth.

The worlds here are the built-in input of ``lidarfeat demo`` and the
ground truth of the tests and of the evaluation: walls are line segments,
trees and round pillars are circles, and every corner is known exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scan import Scan

__all__ = ["World", "scan", "to_sensor", "visible_corners", "visible_trees", "office_world",
           "park_world", "corridor_world", "corridor_poses", "random_world", "demo_world", "demo_drive", "free_poses", "square_room_scan"]


@dataclass(frozen=True)
class World:
    """Walls and trunks in a 2D plane, metres.

    Parameters
    ----------
    segments : ndarray, shape (M, 2, 2)
        Wall segments, each as its two end points.
    circles : ndarray, shape (K, 3)
        Trunks and round pillars as ``(cx, cy, radius)``.
    """

    segments: np.ndarray
    circles: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "segments", np.asarray(self.segments, float).reshape(-1, 2, 2))
        object.__setattr__(self, "circles", np.asarray(self.circles, float).reshape(-1, 3))

    def corners(self, min_turn: float = np.radians(30.0)) -> np.ndarray:
        """Points where two walls meet at a turn of at least `min_turn` radians.

        Returns
        -------
        ndarray, shape (C, 2)
            Corner positions, metres (T-junctions count once).

        Examples
        --------
        >>> square = polygon([(0, 0), (2, 0), (2, 2), (0, 2)])
        >>> World(square, np.empty((0, 3))).corners().tolist()
        [[0.0, 0.0], [0.0, 2.0], [2.0, 0.0], [2.0, 2.0]]
        """
        found = [p for p in np.unique(np.round(self.segments.reshape(-1, 2), 9), axis=0)
                 if _forms_corner(self.directions_at(p), min_turn)]
        return np.array(found, dtype=float).reshape(-1, 2)


    def directions_at(self, p) -> np.ndarray:
        """Unit directions leaving point `p` along every wall through it, shape (D, 2).

        Away from the walls that end at `p`, and both ways along those that
        pass through it (a T-junction has three).
        """
        a, e = self.segments[:, 0], self.segments[:, 1] - self.segments[:, 0]
        unit = e / np.linalg.norm(e, axis=1, keepdims=True)
        t = np.sum((p - a) * e, axis=1) / np.sum(e * e, axis=1)
        on = np.linalg.norm(a + t[:, None] * e - p, axis=1) < 1e-6
        at_start = on & (np.abs(t) < 1e-9)
        at_end = on & (np.abs(t - 1) < 1e-9)
        inside = on & (t > 1e-9) & (t < 1 - 1e-9)
        return np.concatenate((unit[at_start], -unit[at_end], unit[inside], -unit[inside]))


def _forms_corner(directions, min_turn=np.radians(30.0)) -> bool:
    """Whether two of `directions` (leaving one point) are not opposite."""
    cos = np.clip(directions @ directions.T, -1.0, 1.0)
    return bool(np.any(np.arccos(-cos[np.triu_indices(len(directions), 1)]) >= min_turn))


def polygon(vertices, closed: bool = True) -> np.ndarray:
    """Segments joining `vertices` in order (and back to the first if `closed`)."""
    v = np.asarray(vertices, dtype=float)
    w = np.roll(v, -1, axis=0) if closed else v[1:]
    return np.stack((v[: len(w)], w), axis=1)


def _box(cx, cy, w, h, angle=0.0):
    c, s = np.cos(angle), np.sin(angle)
    local = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
    return polygon(local @ np.array([[c, s], [-s, c]]) + (cx, cy))


def raycast(world: World, origin, directions) -> np.ndarray:
    """Distance along each unit direction from `origin` to the first surface (inf if none)."""
    o = np.asarray(origin, dtype=float)
    d = np.asarray(directions, dtype=float)
    best = np.full(d.shape[0], np.inf)
    if len(world.segments):
        a = world.segments[:, 0] - o
        e = world.segments[:, 1] - world.segments[:, 0]
        den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a[None, :, 0] * e[None, :, 1] - a[None, :, 1] * e[None, :, 0]) / den
            u = (a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]) / den
        hit = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
        best = np.minimum(best, np.where(hit, t, np.inf).min(axis=1))
    if len(world.circles):
        c = world.circles[:, :2] - o
        proj = d @ c.T
        disc = proj**2 - (np.sum(c**2, axis=1) - world.circles[:, 2] ** 2)[None, :]
        with np.errstate(invalid="ignore"):
            t = proj - np.sqrt(disc)
        hit = (disc >= 0) & (t > 1e-9)
        best = np.minimum(best, np.where(hit, t, np.inf).min(axis=1))
    return best


def _beams(pose, resolution, fov):
    n = int(round(fov / resolution)) + 1
    angles = -fov / 2 + resolution * np.arange(n)
    world_angles = angles + pose[2]
    return angles, np.column_stack((np.cos(world_angles), np.sin(world_angles)))


def scan(world: World, pose, *, resolution: float = np.radians(1.0), fov: float = np.pi,
         noise: float = 0.01, range_max: float = 30.0, rng=None) -> Scan:
    """A simulated scan of `world` from the sensor pose `pose`.

    Parameters
    ----------
    world : World
    pose : array_like, shape (3,)
        Sensor pose ``(x, y, theta)``, metres and radians.
    resolution : float, default 1 degree
        Angle between beams, radians.
    fov : float, default pi
        Field of view, radians, centred on the sensor's x axis.
    noise : float, default 0.01
        Standard deviation of the Gaussian range noise, metres.
    range_max : float, default 30.0
        Sensor range, metres; beams that hit nothing within it are no-returns.
    rng : numpy.random.Generator or int, optional
        Source of the noise.

    Returns
    -------
    Scan
        With `pose` set to the true pose.

    Examples
    --------
    >>> w = World(polygon([(-1, -1), (3, -1), (3, 1), (-1, 1)]), np.empty((0, 3)))
    >>> s = scan(w, (0, 0, 0), noise=0.0)
    >>> round(float(s.ranges[90]), 6)  # straight ahead
    3.0
    """
    rng = np.random.default_rng(rng)
    pose = np.asarray(pose, dtype=float)
    angles, dirs = _beams(pose, resolution, fov)
    r = raycast(world, pose[:2], dirs)
    r = r + noise * rng.standard_normal(r.shape)
    r[~np.isfinite(r) | (r >= range_max)] = range_max
    return Scan.from_ranges(r, angles, range_max=range_max, pose=pose)


def to_sensor(points, pose) -> np.ndarray:
    """World points (metres, shape (N, 2)) in the frame of a sensor at `pose` (x, y, theta).

    Examples
    --------
    >>> to_sensor([[1.0, 2.0]], (1.0, 0.0, np.pi / 2)).round(6).tolist()
    [[2.0, 0.0]]
    """
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = np.asarray(points, dtype=np.float64).reshape(-1, 2) - np.asarray(pose[:2], dtype=float)
    return np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]))


def _hits_near(world, sc, point, radius):
    """Beam end points of scan `sc` (world frame) within `radius` of `point`."""
    pose = sc.pose
    ang = sc.angles + pose[2]
    xy = pose[:2] + sc.ranges[:, None] * np.column_stack((np.cos(ang), np.sin(ang)))
    return xy[np.linalg.norm(xy - point, axis=1) < radius]


def visible_corners(world: World, sc: Scan, *, radius: float = 0.5, min_hits: int = 4,
                    tolerance: float = 0.1) -> np.ndarray:
    """True corners a detector can be expected to find in scan `sc`, world frame.

    A corner counts as visible when the line of sight to it is clear and
    two of the walls that meet there, at an angle, are each hit by at least
    `min_hits` beams within `radius` metres of it (a convex corner seen from
    one side only is an occlusion boundary, not a corner).

    Returns
    -------
    ndarray, shape (C, 2)
    """
    pose = sc.pose
    found = []
    for p in world.corners():
        rel = to_sensor(p[None], pose)[0]
        rng_, bearing = np.hypot(*rel), np.arctan2(rel[1], rel[0])
        if not (sc.angle_min <= bearing <= sc.angle_max) or rng_ >= sc.range_max:
            continue
        ray = raycast(world, pose[:2], [[np.cos(bearing + pose[2]), np.sin(bearing + pose[2])]])
        if ray[0] < rng_ - 0.05:
            continue
        hits = _hits_near(world, sc, p, radius)
        seen = []
        for e in world.directions_at(p):
            # Walk along the arm away from the corner: hits on its line, clear
            # of the corner (where the other arm's hits lie too).
            along = (hits - p) @ e
            across = np.abs((hits - p) @ (-e[1], e[0]))
            if np.sum((across < tolerance) & (along > tolerance)) >= min_hits:
                seen.append(e)
        if len(seen) >= 2 and _forms_corner(np.array(seen)):
            found.append(p)
    return np.array(found, dtype=float).reshape(-1, 2)


def visible_trees(world: World, sc: Scan, *, min_hits: int = 5,
                  min_coverage: float = 0.7) -> np.ndarray:
    """Circles (trees, pillars) a detector can be expected to find in scan `sc`.

    A circle counts as visible when at least `min_hits` beams hit it and at
    least `min_coverage` of the beams inside its silhouette hit it (not
    mostly hidden behind something else).

    Returns
    -------
    ndarray, shape (K, 3)
        ``(cx, cy, radius)`` in the world frame.
    """
    pose = sc.pose
    ang = sc.angles + pose[2]
    xy = pose[:2] + sc.ranges[:, None] * np.column_stack((np.cos(ang), np.sin(ang)))
    found = []
    for cx, cy, r in world.circles:
        rel = to_sensor([[cx, cy]], pose)[0]
        dist = np.hypot(*rel)
        if dist <= r or dist - r >= sc.range_max:
            continue
        half = np.arcsin(r / dist)
        bearing = np.arctan2(rel[1], rel[0])
        inside = np.abs(sc.angles - bearing) < half
        n_beams_inside = max(1, int(round(2 * half / sc.angle_increment)))
        on = np.abs(np.linalg.norm(xy[inside] - (cx, cy), axis=1) - r) < 0.1
        if on.sum() >= min_hits and on.sum() >= min_coverage * n_beams_inside:
            found.append((cx, cy, r))
    return np.array(found, dtype=float).reshape(-1, 3)


def office_world(seed: int = 0) -> World:
    """An office: rooms off a corridor, doorways, T-junctions, boxes and pillars.

    Examples
    --------
    >>> w = office_world(0)
    >>> len(w.corners()) > 20, len(w.circles) > 0
    (True, True)
    """
    rng = np.random.default_rng(seed)
    segs = [polygon([(0, 0), (24, 0), (24, 14), (0, 14)])]
    # Corridor along y = 6..8, rooms above and below, each with a doorway.
    for y_wall, sign in ((6.0, -1), (8.0, 1)):
        x = 0.0
        while x < 24.0:
            right = x + rng.uniform(4.0, 7.0)
            if right > 21.0:  # no sliver of a room at the end
                right = 24.0
            door = rng.uniform(x + 0.8, right - 1.8)
            segs.append(polygon([(x, y_wall), (door, y_wall)], closed=False))
            segs.append(polygon([(door + 1.0, y_wall), (right, y_wall)], closed=False))
            if right < 24.0:
                far = 0.0 if sign < 0 else 14.0
                segs.append(polygon([(right, y_wall), (right, far)], closed=False))
            x = right
    circles = []
    placed = 0
    while placed < 10:
        centre = np.array([rng.uniform(1.5, 22.5),
                           rng.choice([rng.uniform(1.5, 4.5), rng.uniform(9.5, 12.5)])])
        size = rng.uniform(0.4, 1.0, size=2)
        so_far = World(np.concatenate(segs), np.array(circles).reshape(-1, 3))
        if _clearance(so_far, centre) < np.hypot(*size) / 2 + 0.4:
            continue  # free-standing: boxes and pillars keep clear of walls and each other
        if rng.random() < 0.5:
            segs.append(_box(*centre, *size, rng.uniform(0, np.pi)))
        else:
            circles.append((*centre, size[0] / 3))
        placed += 1
    return World(np.concatenate(segs), np.array(circles).reshape(-1, 3))


def corridor_world(seed: int = 0, length: float = 30.0) -> World:
    """A corridor whose walls are broken by door recesses and niches.

    The corridor is 1.8-2.6 m wide; along each wall, stretches of 0.3-3 m
    alternate with rectangular recesses 0.6-1.5 m wide and 0.1-0.6 m deep:
    the scene where one large window spans a recess and both walls beside
    it, whose tangent lines meet off every surface.

    Examples
    --------
    >>> w = corridor_world(0)
    >>> bool(len(w.corners()) > 20), len(w.circles)
    (True, 0)
    """
    rng = np.random.default_rng(seed)
    width = rng.uniform(1.8, 2.6)
    segs = [polygon([(0.0, 0.0), (0.0, width)], closed=False),
            polygon([(length, 0.0), (length, width)], closed=False)]
    for y, outward in ((0.0, -1.0), (width, 1.0)):
        x, vertices = 0.0, [(0.0, y)]
        while True:
            x += rng.uniform(0.3, 3.0)
            wide = rng.uniform(0.6, 1.5)
            if x + wide > length - 0.6:
                break
            back = y + outward * rng.uniform(0.1, 0.6)
            vertices += [(x, y), (x, back), (x + wide, back), (x + wide, y)]
            x += wide
        vertices.append((length, y))
        segs.append(polygon(vertices, closed=False))
    return World(np.concatenate(segs), np.empty((0, 3)))


def corridor_poses(world: World, n: int, *, seed: int = 0) -> np.ndarray:
    """`n` poses of a robot driving along a :func:`corridor_world`: at least 0.5 m from
    every wall, heading along the corridor either way within 17 degrees.

    Examples
    --------
    >>> poses = corridor_poses(corridor_world(1), 5)
    >>> poses.shape, bool(np.all(np.cos(poses[:, 2]) ** 2 > 0.9))
    ((5, 3), True)
    """
    rng = np.random.default_rng(seed)
    top = world.segments[:, :, 1].max()
    length = world.segments[:, :, 0].max()
    poses = free_poses(world, n, clearance=0.5, bounds=((0.5, 0.0), (length - 0.5, top)),
                       seed=seed)
    poses[:, 2] = rng.choice([0.0, np.pi], n) + rng.uniform(-0.3, 0.3, n)
    return poses


def park_world(seed: int = 0, n_trees: int = 60) -> World:
    """A park: trunks of 0.1-0.4 m radius scattered around a building.

    Examples
    --------
    >>> w = park_world(0)
    >>> len(w.circles), len(w.corners())
    (60, 4)
    """
    rng = np.random.default_rng(seed)
    segs = _box(20.0, 30.0, 12.0, 6.0)
    trees = []
    while len(trees) < n_trees:
        c = rng.uniform(0, 40, size=2)
        r = rng.uniform(0.1, 0.4)
        if abs(c[0] - 20) < 7.5 and abs(c[1] - 30) < 4.5:
            continue
        if all(np.hypot(*(c - t[:2])) > r + t[2] + 1.5 for t in trees):
            trees.append((c[0], c[1], r))
    return World(segs, np.array(trees))


def random_world(seed: int = 0) -> World:
    """A procedurally generated indoor or outdoor scene, different for every seed.

    A room whose outline joins 5-9 vertices at random bearings and 3-12 m
    from its centre (corners of every angle, convex and concave, walls of
    every length), with 0-3 free-standing walls of 0.5-4 m, 0-6 boxes of
    0.2-1.2 m sides at any orientation and 0-12 round trunks or pillars of
    0.05-0.5 m radius, all at least 0.4 m apart. For checks that must
    hold in general rather than in a few fixed worlds (covariance
    consistency).

    Examples
    --------
    >>> w = random_world(3)
    >>> bool(len(w.corners()) >= 5), bool(np.array_equal(w.segments, random_world(3).segments))
    (True, True)
    """
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 10))
    bearings = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    while np.max(np.diff(np.r_[bearings, bearings[0] + 2 * np.pi])) > 0.45 * np.pi:
        bearings = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    radii = rng.uniform(3.0, 12.0, n)
    segs = [polygon(np.c_[radii * np.cos(bearings), radii * np.sin(bearings)])]
    circles = []
    # The outline holds the disc of 0.76 times its smallest radius (no two
    # vertices more than 0.45 pi apart): everything is placed inside 0.6.
    inner = 0.6 * radii.min()
    for kind, count in (("wall", rng.integers(0, 4)), ("box", rng.integers(0, 7)),
                        ("trunk", rng.integers(0, 13))):
        placed = tries = 0
        while placed < count and tries < 200:
            tries += 1
            at, far = rng.uniform(0, 2 * np.pi), inner * np.sqrt(rng.uniform())
            centre = far * np.array([np.cos(at), np.sin(at)])
            if kind == "wall":
                half, angle = rng.uniform(0.25, 2.0), rng.uniform(0, np.pi)
                d = half * np.array([np.cos(angle), np.sin(angle)])
                shape, reach = polygon([centre - d, centre + d], closed=False), half
            elif kind == "box":
                size = rng.uniform(0.2, 1.2, 2)
                shape, reach = _box(*centre, *size, rng.uniform(0, np.pi)), np.hypot(*size) / 2
            else:
                radius = rng.uniform(0.05, 0.5)
                shape, reach = None, radius
            so_far = World(np.concatenate(segs), np.array(circles).reshape(-1, 3))
            if _clearance(so_far, centre) < reach + 0.4:
                continue
            if shape is None:
                circles.append((*centre, reach))
            else:
                segs.append(shape)
            placed += 1
    return World(np.concatenate(segs), np.array(circles).reshape(-1, 3))


def demo_world() -> World:
    """The built-in world of ``lidarfeat demo``: offices opening onto a park."""
    office = office_world(3)
    park = park_world(4, n_trees=40)
    shift = np.array([0.0, 14.0])
    segs = np.concatenate((office.segments, park.segments + shift))
    circles = np.concatenate((office.circles, park.circles + np.r_[shift, 0.0]))
    # The office's north wall gets a wide gate into the park.
    north = np.all(np.isclose(segs[:, :, 1], 14.0), axis=1) & (np.ptp(segs[:, :, 0], axis=1) > 20)
    segs = np.concatenate((segs[~north], polygon([(0, 14), (9, 14)], closed=False),
                           polygon([(13, 14), (24, 14)], closed=False)))
    keep = ~((circles[:, 1] > 14) & (circles[:, 1] < 17.5))  # no trunk in the gateway
    return World(segs, circles[keep])


def free_poses(world: World, n: int, *, clearance: float = 0.6, bounds=None, seed: int = 0):
    """`n` random sensor poses at least `clearance` metres from every surface."""
    rng = np.random.default_rng(seed)
    pts = np.concatenate((world.segments.reshape(-1, 2), world.circles[:, :2]))
    lo, hi = (pts.min(axis=0), pts.max(axis=0)) if bounds is None else bounds
    out = []
    while len(out) < n:
        p = rng.uniform(lo, hi)
        if _clearance(world, p) > clearance:
            out.append((p[0], p[1], rng.uniform(-np.pi, np.pi)))
    return np.array(out)


def _clearance(world, p):
    d = np.inf
    if len(world.segments):
        a, b = world.segments[:, 0], world.segments[:, 1]
        e = b - a
        t = np.clip(np.sum((p - a) * e, axis=1) / np.sum(e * e, axis=1), 0, 1)
        d = np.min(np.linalg.norm(a + t[:, None] * e - p, axis=1))
    if len(world.circles):
        d = min(d, np.min(np.linalg.norm(world.circles[:, :2] - p, axis=1) - world.circles[:, 2]))
    return d


def demo_drive(n_scans: int = 60):
    """Poses of the demo's short drive: along the corridor, then out into the park."""
    way = np.array([(1.5, 7.0), (11.0, 7.0), (11.0, 20.0), (25.0, 24.0)])
    seg_len = np.linalg.norm(np.diff(way, axis=0), axis=1)
    s = np.linspace(0, seg_len.sum(), n_scans)
    idx = np.minimum(np.searchsorted(np.cumsum(seg_len), s, side="right"), len(seg_len) - 1)
    start = np.r_[0.0, np.cumsum(seg_len)][idx]
    d = (way[idx + 1] - way[idx]) / seg_len[idx, None]
    xy = way[idx] + (s - start)[:, None] * d
    return np.column_stack((xy, np.arctan2(d[:, 1], d[:, 0])))


def square_room_scan(side: float = 6.0, resolution: float = np.radians(1.0),
                     noise: float = 0.0, position=(0.0, 0.0), heading: float = 0.0,
                     fov: float | None = None, rng=None) -> Scan:
    """A scan from inside a square room centred on the origin.

    The default field of view is all around but one beam, so the sensor sees
    all four corners, and the seam of the sweep lies behind it on a wall.

    Examples
    --------
    >>> s = square_room_scan()
    >>> s.n_beams
    360
    """
    h = side / 2
    fov = 2 * np.pi - resolution if fov is None else fov
    room = World(polygon([(-h, -h), (h, -h), (h, h), (-h, h)]), np.empty((0, 3)))
    return scan(room, (position[0], position[1], heading), resolution=resolution, fov=fov,
                noise=noise, range_max=4 * side, rng=rng)
