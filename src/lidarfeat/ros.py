"""ROS messages: LaserScan in, features out as a ``MarkerArray`` (RViz, Foxglove) and a ``PointCloud2``.

:func:`scan_from_laserscan` reads any ``sensor_msgs/LaserScan`` message
object (rclpy's, rospy's, rosbags') by its field names.

The builders need no ROS installation: they take a ``make(type_name,
**fields)`` callable that builds a message, so that the same code serves
the message classes of rclpy or rospy (whose constructors fill the fields
left out) and those of the ``rosbags`` library (:func:`rosbags_maker`,
which fills them from the distribution's message definitions), with which
:mod:`lidarfeat.writers` writes feature bags.

``PointCloud2`` fields, all float32, in this order: ``x, y`` (metres, the
scan's frame), ``scale`` (window radius, m), ``strength``, ``kind``
(:data:`KIND_CODES`: 0 corner, 1 circle), ``cov_xx, cov_xy, cov_yy`` (m^2).
"""

from __future__ import annotations

import math

import numpy as np

from ._extras import require
from .features import Features, ellipse_ring
from .scan import Scan
from .writers import FeatureWriter

__all__ = ["BAG_FORMATS", "CLOUD_FIELDS", "FeatureBagWriter", "ELLIPSE_SIGMA", "KIND_CODES", "MARKER_NAMESPACE", "feature_cloud",
           "feature_markers", "laserscan_arrays", "rosbags_maker", "scan_from_laserscan",
           "stamp_seconds"]

#: Numeric code of each kind in the point cloud's ``kind`` field.
KIND_CODES = {"corner": 0, "circle": 1}
CLOUD_FIELDS = ("x", "y", "scale", "strength", "kind", "cov_xx", "cov_xy", "cov_yy")
#: The covariance ellipses are drawn at this many standard deviations.
ELLIPSE_SIGMA = 3.0
MARKER_NAMESPACE = "lidarfeat"
#: RGBA of each kind's markers (the colours of the project's figures).
_COLOURS = {"corner": (0.84, 0.15, 0.16, 1.0), "circle": (0.17, 0.63, 0.17, 1.0)}
_OTHER = (0.5, 0.5, 0.5, 1.0)
#: A sphere's diameter is this fraction of its feature's scale (window radius).
_SPHERE = 0.25
_ELLIPSE_POINTS = 36
# visualization_msgs/Marker constants (identical in ROS 1 and ROS 2).
_SPHERE_TYPE, _LINE_STRIP, _ADD, _DELETEALL = 2, 4, 0, 3
_FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32


def stamp_seconds(stamp) -> float:
    """A ROS time (``sec``/``nanosec`` in ROS 2, ``secs``/``nsecs`` in rospy) in seconds.

    Examples
    --------
    >>> from types import SimpleNamespace as T
    >>> stamp_seconds(T(sec=3, nanosec=500_000_000)), stamp_seconds(T(secs=3, nsecs=250_000_000))
    (3.5, 3.25)
    """
    if hasattr(stamp, "sec"):
        return stamp.sec + 1e-9 * stamp.nanosec
    return stamp.secs + 1e-9 * stamp.nsecs


def laserscan_arrays(msg) -> tuple[np.ndarray, float, float, float]:
    """The ranges and geometry of a LaserScan: ``(ranges, angle_min, angle_increment, range_max)``.

    Ranges are float64 with every no-return as NaN: NaN and +-inf (REP
    117), readings below ``range_min`` (the error codes of some drivers) and
    above ``range_max`` (`range_max` is returned just above the message's,
    since a driver reports its maximum as a valid reading). A negative
    increment (a sensor mounted upside down) is reversed, so that bearings
    increase. The beam count follows the "+1" convention (the last bearing
    is ``angle_max``), within one beam.

    Raises
    ------
    ValueError
        For a message that contradicts itself: no ranges, a negative range,
        non-finite or zero angles, or a beam count off by more than one.
    """
    from .datasets.base import check_ranges

    ranges = np.array(msg.ranges, dtype=np.float64)
    check_ranges(ranges, "ranges")
    n = ranges.shape[0]
    if n == 0:
        raise ValueError("no ranges")
    angle_min, increment = float(msg.angle_min), float(msg.angle_increment)
    if not (math.isfinite(angle_min) and math.isfinite(increment)) or increment == 0:
        raise ValueError(f"bad angles (angle_min {angle_min:g}, "
                         f"angle_increment {increment:g})")
    expected = (float(msg.angle_max) - angle_min) / increment + 1
    if math.isfinite(expected) and abs(expected - n) > 1.5:
        raise ValueError(f"expected {round(expected)} ranges from angle_min, angle_max and "
                         f"angle_increment, got {n}")
    if increment < 0:
        ranges = ranges[::-1].copy()
        angle_min, increment = angle_min + (n - 1) * increment, -increment
    range_min = float(msg.range_min) if math.isfinite(msg.range_min) else 0.0
    range_max = float(msg.range_max)
    if not math.isfinite(range_max) or range_max <= range_min:
        range_max = math.inf
    range_max = math.nextafter(range_max, math.inf)
    with np.errstate(invalid="ignore"):
        ranges[~(ranges >= range_min) | ~(ranges < range_max)] = np.nan
    return ranges, angle_min, increment, range_max


def scan_from_laserscan(msg, *, odometry=None) -> Scan:
    """A :class:`~lidarfeat.Scan` from a ``sensor_msgs/LaserScan`` message, stamped by its header.

    Parameters
    ----------
    msg : LaserScan message
        Of rclpy, rospy or rosbags: any object with the LaserScan fields.
    odometry : array_like, shape (3,), optional
        The sensor's odometry pose, if known.

    Raises
    ------
    ValueError
        For a message that contradicts itself (see :func:`laserscan_arrays`).

    Examples
    --------
    >>> from types import SimpleNamespace as M
    >>> msg = M(header=M(stamp=M(sec=7, nanosec=0), frame_id="laser"), angle_min=-0.5,
    ...         angle_max=0.5, angle_increment=0.5, range_min=0.05, range_max=10.0,
    ...         scan_time=0.1, ranges=[1.0, 0.01, float("nan")])
    >>> scan = scan_from_laserscan(msg)  # the same as lidarfeat.Scan.from_laserscan(msg)
    >>> scan.ranges.tolist(), scan.n_beams, scan.stamp
    ([1.0], 3, 7.0)
    """
    ranges, angle_min, increment, range_max = laserscan_arrays(msg)
    return Scan.from_ranges(ranges, angle_min=angle_min, angle_increment=increment,
                            range_max=range_max, stamp=stamp_seconds(msg.header.stamp),
                            odometry=odometry)


def feature_markers(features: Features, header, make):
    """A ``visualization_msgs/MarkerArray`` of `features`: a sphere and a covariance ellipse each.

    The array starts with a DELETEALL marker, so that a viewer drops the
    previous scan's markers; then, per feature, a sphere (diameter a quarter
    of its scale, coloured by kind: corners red, circles green) and a line
    strip of its :data:`ELLIPSE_SIGMA`-sigma position ellipse.

    Parameters
    ----------
    features : Features
        In the frame named by `header`.
    header : std_msgs/Header message
        Stamp and ``frame_id`` of the scan (the header of its LaserScan).
    make : callable
        ``make(type_name, **fields)`` returns a message of ROS type
        `type_name` (``"visualization_msgs/msg/Marker"``, ...).

    Examples
    --------
    >>> make = rosbags_maker("humble")
    >>> header = make("std_msgs/msg/Header", frame_id="laser")
    >>> array = feature_markers(Features.from_xy([[1.0, 2.0]], kind="corner"), header, make)
    >>> [(m.ns, m.type, m.action) for m in array.markers]  # DELETEALL, SPHERE, LINE_STRIP
    [('lidarfeat', 0, 3), ('lidarfeat', 2, 0), ('lidarfeat/covariance', 4, 0)]
    >>> array.markers[1].pose.position.x, len(array.markers[2].points)
    (1.0, 37)
    """
    markers = [make("visualization_msgs/msg/Marker", header=header, ns=MARKER_NAMESPACE, id=0,
                    action=_DELETEALL)]
    for i in range(len(features)):
        colour = make("std_msgs/msg/ColorRGBA",
                      **dict(zip("rgba", _COLOURS.get(str(features.kind[i]), _OTHER))))
        x, y = (float(v) for v in features.xy[i])
        size = _SPHERE * float(features.scale[i])
        markers.append(make(
            "visualization_msgs/msg/Marker", header=header, ns=MARKER_NAMESPACE, id=2 * i + 1,
            type=_SPHERE_TYPE, action=_ADD, pose=_pose(make, x, y),
            scale=make("geometry_msgs/msg/Vector3", x=size, y=size, z=size), color=colour))
        ring = ellipse_ring(features.xy[i], features.cov[i], ELLIPSE_SIGMA, _ELLIPSE_POINTS)
        markers.append(make(
            "visualization_msgs/msg/Marker", header=header, ns=f"{MARKER_NAMESPACE}/covariance",
            id=2 * i + 2, type=_LINE_STRIP, action=_ADD, pose=_pose(make, 0.0, 0.0),
            scale=make("geometry_msgs/msg/Vector3", x=0.01, y=0.0, z=0.0), color=colour,
            points=[make("geometry_msgs/msg/Point", x=float(px), y=float(py), z=0.0)
                    for px, py in ring]))
    return make("visualization_msgs/msg/MarkerArray", markers=markers)


def feature_cloud(features: Features, header, make):
    """A ``sensor_msgs/PointCloud2`` with one point per feature and the fields of :data:`CLOUD_FIELDS`.

    Examples
    --------
    >>> make = rosbags_maker("humble")
    >>> f = Features.from_xy([[1.0, 2.0], [3.0, 4.0]], kind=["corner", "circle"])
    >>> cloud = feature_cloud(f, make("std_msgs/msg/Header", frame_id="laser"), make)
    >>> cloud.width, cloud.point_step, [p.name for p in cloud.fields][:5]
    (2, 32, ['x', 'y', 'scale', 'strength', 'kind'])
    >>> np.frombuffer(cloud.data.tobytes(), np.float32).reshape(2, 8)[:, [0, 1, 4]].tolist()
    [[1.0, 2.0, 0.0], [3.0, 4.0, 1.0]]
    """
    kind = np.array([KIND_CODES.get(str(k), -1) for k in features.kind], dtype=np.float32)
    table = np.column_stack((features.xy, features.scale, features.strength, kind,
                             features.cov[:, 0, 0], features.cov[:, 0, 1],
                             features.cov[:, 1, 1])).astype("<f4")
    step = 4 * len(CLOUD_FIELDS)
    fields = [make("sensor_msgs/msg/PointField", name=name, offset=4 * i, datatype=_FLOAT32,
                   count=1) for i, name in enumerate(CLOUD_FIELDS)]
    return make("sensor_msgs/msg/PointCloud2", header=header, height=1, width=len(features),
                fields=fields, is_bigendian=False, point_step=step,
                row_step=step * len(features),
                data=np.frombuffer(table.tobytes(), dtype=np.uint8), is_dense=True)


def _pose(make, x: float, y: float):
    return make("geometry_msgs/msg/Pose",
                position=make("geometry_msgs/msg/Point", x=x, y=y, z=0.0),
                orientation=make("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0))


def rosbags_maker(distro: str = "humble"):
    """A ``make`` for the builders that builds ``rosbags`` messages of a ROS distribution.

    Fields left out get their zero value (empty strings and sequences,
    zero numbers, zero-valued nested messages), as rclpy's constructors do.

    Parameters
    ----------
    distro : str, default "humble"
        ``"noetic"`` for ROS 1, or a ROS 2 distribution (``"humble"``,
        ``"jazzy"``, ...).

    Examples
    --------
    >>> make = rosbags_maker("noetic")
    >>> h = make("std_msgs/msg/Header", frame_id="laser")
    >>> h.seq, h.stamp.sec, h.frame_id
    (0, 0, 'laser')
    """
    typesys = require("rosbags.typesys", "bags", "writing ROS messages")
    prefix = "ROS1_" if distro == "noetic" else "ROS2_"
    try:
        store = typesys.get_typestore(getattr(typesys.Stores, prefix + distro.upper()))
    except AttributeError:
        raise ValueError(f"unknown ROS distribution {distro!r}") from None

    def make(type_name: str, /, **fields):
        for field, (node, detail) in store.fielddefs[type_name][1]:
            if field not in fields:
                fields[field] = _zero(store, node, detail, make)
        return store.types[type_name](**fields)

    make.typestore = store
    return make


def _zero(store, node: int, detail, make):
    """The zero value of a field, from rosbags' field definition (node type, detail)."""
    base, name, array = 1, 2, 3  # rosbags' Nodetype values; 4, a sequence, is the rest
    if node == base:
        kind = detail[0]
        return "" if kind == "string" else False if kind == "bool" else (
            0.0 if kind.startswith("float") else 0)
    if node == name:
        return make(detail)
    (inner_node, inner_detail), size = detail
    n = size if node == array else 0
    if inner_node == base and inner_detail[0] not in ("string", "bool"):
        kind = inner_detail[0]
        return np.zeros(n, dtype=np.uint8 if kind in ("char", "byte", "octet") else kind)
    return [_zero(store, inner_node, inner_detail, make) for _ in range(n)]


#: Output kinds of :class:`FeatureBagWriter`: ROS 1 bag file, ROS 2 bag folder.
BAG_FORMATS = ("ros1", "ros2", "ros2-mcap")


class FeatureBagWriter(FeatureWriter):
    """A ROS bag of the scans and their features, written scan by scan like the other writers.

    For each scan written, its LaserScan message(s) from the input bag are
    copied under their topic, and two feature messages are added, stamped
    with the scan's header (stamp and ``frame_id``) and recorded at the
    scan's bag time: ``TOPIC/features``, a ``visualization_msgs/MarkerArray``
    (:func:`feature_markers`), and ``TOPIC/features/cloud``, a
    ``sensor_msgs/PointCloud2`` (:func:`feature_cloud`). A ROS 1 bag is
    written with Noetic's message definitions, a ROS 2 bag with those of
    the input's distribution (Humble for a ROS 1 input); messages of the
    other ROS version are converted field by field. The per-scan table and
    provenance go to the sidecar ``OUT.meta.json``, as for CSV.

    Parameters
    ----------
    path : path-like
        Where to create the bag, which must not exist yet (a file for
        ``"ros1"``, a folder for the ROS 2 kinds; :func:`lidarfeat.writers.feature_output`
        passes a temporary one and renames it when complete).
    source : lidarfeat.datasets.rosbag.RosBag
        The bag the scans come from.
    kind : {"ros1", "ros2", "ros2-mcap"}
    world, provenance
        As for :class:`lidarfeat.writers.FeatureWriter`.
    """

    sidecar = True

    def __init__(self, path, *, source, kind: str, world: bool = False,
                 provenance: dict | None = None):
        if kind not in BAG_FORMATS:
            raise ValueError(f"unknown bag format {kind!r}; use one of {', '.join(BAG_FORMATS)}")
        super().__init__(None, world=world, provenance=provenance)
        self.source = source
        self.make = rosbags_maker("noetic" if kind == "ros1" else
                                  (source.ros_distro if source.ros2 else "humble"))
        store = self.make.typestore
        if kind == "ros1":
            self.bag = require("rosbags.rosbag1", "bags", "writing ROS bags").Writer(path)
            self._serialize = store.serialize_ros1
        else:
            rosbag2 = require("rosbags.rosbag2", "bags", "writing ROS bags")
            plugin = (rosbag2.StoragePlugin.MCAP if kind == "ros2-mcap"
                      else rosbag2.StoragePlugin.SQLITE3)
            self.bag = rosbag2.Writer(path, version=9, storage_plugin=plugin)
            self._serialize = store.serialize_cdr
        self.bag.open()
        topic = source.topic.rstrip("/")
        self._connections = {
            msgtype: self.bag.add_connection(name, msgtype, typestore=store)
            for name, msgtype in ((source.topic, "sensor_msgs/msg/LaserScan"),
                                  (f"{topic}/features", "visualization_msgs/msg/MarkerArray"),
                                  (f"{topic}/features/cloud", "sensor_msgs/msg/PointCloud2"))}
        self._messages = source.scan_messages()
        self._next = 0

    def _write(self, scan, stamp, features, pose):
        # The source is read alongside: skip to the scan's messages.
        for self._next in range(self._next, scan + 1):
            messages = next(self._messages, None)
            if messages is None:
                raise ValueError(f"{self.source.path}: has no scan {scan} to copy")
        self._next = scan + 1
        first_time, first = messages[0]
        for bag_time, msg in messages:
            self._put("sensor_msgs/msg/LaserScan", bag_time, _converted(msg, self.make))
        header = self.make("std_msgs/msg/Header", frame_id=first.header.frame_id,
                           stamp=self.make("builtin_interfaces/msg/Time",
                                           sec=int(first.header.stamp.sec),
                                           nanosec=int(first.header.stamp.nanosec)))
        self._put("visualization_msgs/msg/MarkerArray", first_time,
                  feature_markers(features, header, self.make))
        self._put("sensor_msgs/msg/PointCloud2", first_time,
                  feature_cloud(features, header, self.make))

    def _put(self, msgtype: str, bag_time: int, msg) -> None:
        self.bag.write(self._connections[msgtype], int(bag_time), self._serialize(msg, msgtype))

    def close(self) -> None:
        self._messages.close()
        self.bag.close()

    abort = close

    @classmethod
    def check_available(cls) -> None:
        require("rosbags.rosbag2", "bags", "writing ROS bags")


def _converted(value, make):
    """A rosbags message rebuilt with `make`'s message definitions (ROS 1 <-> ROS 2)."""
    msgtype = getattr(value, "__msgtype__", None)
    if msgtype is None:
        return [_converted(v, make) for v in value] if isinstance(value, list) else value
    fields = {name: _converted(getattr(value, name), make)
              for name, _ in make.typestore.fielddefs[msgtype][1] if hasattr(value, name)}
    return make(msgtype, **fields)
