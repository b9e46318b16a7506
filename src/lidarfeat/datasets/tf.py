"""The transform tree of a ROS bag in the plane: where the laser was, from ``/tf`` and odometry.

A scan's pose is that of its ``header.frame_id`` in the root of the tree
(``odom`` on most robots): the chain of transforms from the laser frame up
to the root, each either static (``/tf_static``, or a ``/tf`` transform
that never changes, such as base to laser) or a time series
(``odom -> base_link`` from ``/tf`` or from ``nav_msgs/Odometry``),
interpolated linearly (angles along the shorter way) at the scan's stamp.
Only x, y and the yaw about z are kept.
"""

from __future__ import annotations

import math

import numpy as np

from .. import se2

__all__ = ["TransformTree", "yaw"]

#: How far (s) past the first or last sample of a moving transform a
#: stamp may lie and still be given the nearest sample's pose.
EXTRAPOLATION = 0.05


def yaw(q) -> float:
    """Rotation about z of a quaternion with fields ``x, y, z, w``.

    Examples
    --------
    >>> from types import SimpleNamespace as Q
    >>> round(yaw(Q(x=0.0, y=0.0, z=math.sin(0.25), w=math.cos(0.25))), 6)
    0.5
    """
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class TransformTree:
    """Transforms parent -> child, static or over time; poses of a frame in the root.

    Examples
    --------
    >>> tree = TransformTree()
    >>> tree.add("base_link", "laser", 0.0, (0.2, 0.0, 0.0), static=True)
    >>> for t in (0.0, 1.0):
    ...     tree.add("odom", "base_link", t, (t, 0.0, t * math.pi / 2))
    >>> np.round(tree.pose("laser", 0.5), 4).tolist()
    [0.6414, 0.1414, 0.7854]
    >>> tree.pose("laser", 3.0) is None  # long after the last odometry
    True
    >>> tree.root("laser"), tree.pose("camera", 0.5) is None
    ('odom', True)
    """

    def __init__(self):
        self._parent: dict[str, str] = {}
        self._static: dict[str, np.ndarray] = {}
        self._samples: dict[str, list] = {}
        self._series: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def add(self, parent: str, child: str, stamp: float, pose, static: bool = False) -> None:
        """A transform: the pose ``(x, y, theta)`` of `child` in `parent` at `stamp` (s)."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        if not parent or not child or parent == child:
            return
        self._parent[child] = parent
        if static:
            self._static[child] = np.asarray(pose, dtype=np.float64)
            return
        self._samples.setdefault(child, []).append((float(stamp), *map(float, pose)))
        self._series.pop(child, None)

    def __bool__(self) -> bool:
        return bool(self._parent)

    def children(self) -> set[str]:
        """The frames whose pose in a parent is known."""
        return set(self._parent)

    def root(self, frame: str) -> str:
        """The frame at the top of `frame`'s chain."""
        frame, seen = frame.lstrip("/"), set()
        while frame in self._parent and frame not in seen:
            seen.add(frame)
            frame = self._parent[frame]
        return frame

    def pose(self, frame: str, stamp: float) -> np.ndarray | None:
        """Pose of `frame` in its root at `stamp`; None for a frame not in the tree, or
        where a moving link of its chain has no data at `stamp`."""
        frame, pose, seen = frame.lstrip("/"), np.zeros(3), set()
        if frame not in self._parent:
            return None
        while frame in self._parent and frame not in seen:
            seen.add(frame)
            link = self._link(frame, stamp)
            if link is None:
                return None
            pose = se2.compose(link, pose)
            frame = self._parent[frame]
        return pose

    def _link(self, child: str, stamp: float) -> np.ndarray | None:
        if child in self._static and child not in self._samples:
            return self._static[child]
        times, poses = self._series_of(child)
        if len(times) == 1 or stamp <= times[0]:
            return poses[0] if abs(stamp - times[0]) <= EXTRAPOLATION else None
        if stamp >= times[-1]:
            return poses[-1] if stamp - times[-1] <= EXTRAPOLATION else None
        k = int(np.searchsorted(times, stamp))
        w = (stamp - times[k - 1]) / (times[k] - times[k - 1])
        a, b = poses[k - 1], poses[k]
        return np.array([a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]),
                         float(se2.wrap(a[2] + w * se2.wrap(b[2] - a[2])))])

    def _series_of(self, child: str):
        if child not in self._series:
            samples = np.array(sorted(self._samples[child]))
            # A repeated stamp keeps its last sample, so that times increase.
            keep = np.r_[np.diff(samples[:, 0]) > 0, True]
            self._series[child] = (samples[keep, 0], samples[keep, 1:])
        return self._series[child]
