"""Simulated drives with exact truth, for testing and benchmarking the SLAM back-end.

Each drive is a list of :class:`~lidarfeat.Scan` from
:func:`lidarfeat.simulate.scan` with the true sensor pose in ``Scan.pose``
(and no odometry: use the ``noisy-reference`` source, whose noise model is
the same as on the real logs). The sensor is a 270 degree scanner at 0.5
degree resolution, 1 cm range noise, 30 m range.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import simulate

__all__ = ["simulated_drive", "PLACES", "FOV", "RESOLUTION", "RANGE_MAX"]

#: Field of view (radians), beam spacing (radians) and range (metres) of the sensor.
FOV = math.radians(270.0)
RESOLUTION = math.radians(0.5)
RANGE_MAX = 30.0

#: Drives: world and waypoints (x, y). The office drive goes down the corridor and back
#: (the way back sees every corner again from the other side); the park drive circles
#: the building and returns to its start (a loop closure).
PLACES = {
    "office": (lambda: simulate.office_world(0),
               [(1.5, 7.0), (22.5, 7.0), (22.5, 7.4), (1.5, 7.4)]),
    "park": (lambda: simulate.park_world(0),
             [(8.0, 20.0), (32.0, 20.0), (32.0, 40.0), (8.0, 40.0), (8.0, 20.5)]),
}


def _path(waypoints, n):
    way = np.asarray(waypoints, dtype=float)
    seg = np.linalg.norm(np.diff(way, axis=0), axis=1)
    s = np.linspace(0, seg.sum(), n)
    idx = np.minimum(np.searchsorted(np.cumsum(seg), s, side="right"), len(seg) - 1)
    start = np.r_[0.0, np.cumsum(seg)][idx]
    d = (way[idx + 1] - way[idx]) / seg[idx, None]
    return np.column_stack((way[idx] + (s - start)[:, None] * d, np.arctan2(d[:, 1], d[:, 0])))


def simulated_drive(place: str = "office", n_scans: int = 100, seed: int = 0):
    """Scans of a drive through a simulated office or park, with their true poses.

    Parameters
    ----------
    place : {"office", "park"}
    n_scans : int, default 100
        Scans along the drive, evenly spaced in distance.
    seed : int, default 0
        Seed of the range noise.

    Returns
    -------
    scans : list of Scan
    world : lidarfeat.simulate.World
        The world, for its exact corners and trunks.

    Examples
    --------
    >>> scans, world = simulated_drive("park", n_scans=5)
    >>> len(scans), scans[0].pose.tolist()
    (5, [8.0, 20.0, 0.0])
    """
    if place not in PLACES:
        raise ValueError(f"unknown place {place!r}: use one of {', '.join(PLACES)}")
    if n_scans < 2:
        raise ValueError(f"a drive needs at least 2 scans, got {n_scans}")
    make_world, waypoints = PLACES[place]
    world = make_world()
    rng = np.random.default_rng(seed)
    scans = [dataclasses.replace(simulate.scan(world, p, resolution=RESOLUTION, fov=FOV,
                                               noise=0.01, range_max=RANGE_MAX, rng=rng),
                                 stamp=0.1 * i)
             for i, p in enumerate(_path(waypoints, n_scans))]
    return scans, world
