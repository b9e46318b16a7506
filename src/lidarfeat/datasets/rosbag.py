"""ROS 1 bags and ROS 2 bags (sqlite3 or mcap): ``sensor_msgs/msg/LaserScan``.

Read through the ``rosbags`` library, an optional dependency
(``pip install lidarfeat[bags]``), imported only when a bag is opened.
Messages are deserialised one at a time, so memory stays flat.

ROS 2 bags written before Iron (Foxy, Galactic, Humble) store no message
definitions: their types come from the message definitions of a ROS
distribution (``ros_distro``, default Humble for ROS 2 and Noetic for
ROS 1); definitions that a bag stores win. Some scanners publish one
sweep as several LaserScan messages whose angle ranges tile it (a Pilz
PSENscan sends a 275 degree sweep as six): consecutive such fragments are
merged into one scan (``merge_fragments="auto"``). Where the bag holds
``/tf``, ``/tf_static`` or ``nav_msgs/Odometry`` messages, each scan's
``odometry`` is the pose of its laser frame in the root of the transform
tree (:mod:`.tf`).
"""

from __future__ import annotations

import itertools
import math
from contextlib import closing, contextmanager
from pathlib import Path
from typing import Iterator, NamedTuple

import numpy as np

from .._extras import require
from ..scan import Scan
from ..ros import laserscan_arrays, stamp_seconds
from .base import Dataset, FormatError
from .tf import TransformTree, yaw

__all__ = ["RosBag", "LASER_SCAN", "ROS1_DISTROS", "ROS2_DISTROS"]

LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
#: Message types of transforms, ROS 2 / ROS 1 Noetic, and older ROS 1.
TF_MESSAGES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")

#: Distributions whose message definitions can stand in for those a bag
#: lacks, the default first.
ROS1_DISTROS = ("noetic",)
ROS2_DISTROS = ("humble", "foxy", "galactic", "iron", "jazzy", "kilted")

#: A fragment joins the sweep before it when it starts this many beams
#: (or fewer) from where that ended, at the same angle increment.
FRAGMENT_TOLERANCE = 0.5
#: Longest time (s) between the first and the last fragment of a sweep
#: when the messages do not state their scan time.
FRAGMENT_PERIOD = 0.5
#: ``len()`` of a bag read with fragments merged: when none of its first
#: this many messages merge, the topic is taken to hold whole sweeps and
#: the index's message count is the answer (no pass over the bag).
FRAGMENT_PEEK = 50


def _rosbags():
    return require("rosbags.highlevel", "bags", "reading ROS bags")


def _bag_path(path: Path) -> Path:
    # A rosbag2 bag is its folder; people often point at the .db3/.mcap inside.
    if path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists():
        return path.parent
    return path


class _Piece(NamedTuple):
    """One LaserScan message, checked: ranges with no-returns as NaN, bearings increasing."""

    ranges: np.ndarray
    angle_min: float
    increment: float
    range_max: float
    stamp: float
    period: float
    odometry: np.ndarray | None
    #: The message(s) it came from: (bag time in ns, deserialised message).
    messages: tuple

    @property
    def angle_end(self) -> float:
        """Bearing of the beam after the last one."""
        return self.angle_min + len(self.ranges) * self.increment

    def continued_by(self, other: "_Piece", first: "_Piece") -> bool:
        """Whether `other` is the next fragment of the sweep that `first` began and self ends."""
        same_step = abs(other.increment - self.increment) <= 1e-6 * self.increment
        adjacent = abs(other.angle_min - self.angle_end) <= FRAGMENT_TOLERANCE * self.increment
        span = other.angle_end - first.angle_min
        return (same_step and adjacent and span <= 2 * math.pi + self.increment
                and 0 <= other.stamp - first.stamp <= first.period)


def _merge(pieces: list) -> _Piece:
    first = pieces[0]
    return first._replace(ranges=np.concatenate([p.ranges for p in pieces]),
                          range_max=max(p.range_max for p in pieces),
                          messages=sum((p.messages for p in pieces), ()))


class RosBag(Dataset):
    """The ``LaserScan`` messages of one topic of a ROS 1 or ROS 2 bag.

    Parameters
    ----------
    path : str or path-like
        A ROS 1 ``.bag`` file, or a rosbag2 folder (or the ``.db3`` /
        ``.mcap`` file in it).
    topic : str, optional
        The LaserScan topic; default the only one in the bag (an error lists
        them if there are several).
    stamp : {"header", "bag"}, default "header"
        Scan time from the message header, or the time the bag recorded it.
    ros_distro : str, optional
        Distribution whose message definitions read a bag that stores none:
        one of :data:`ROS2_DISTROS` for a ROS 2 bag (default ``"humble"``),
        of :data:`ROS1_DISTROS` for a ROS 1 bag (default ``"noetic"``).
    merge_fragments : {"auto", "off"}, default "auto"
        ``"auto"`` merges consecutive messages whose angle ranges tile one
        sweep (the next starts one increment after the last ended, at the
        same increment, within one scan period, at most a full turn) into
        one scan; ``"off"`` makes every message a scan.
    skip_bad : bool, default False
        Skip messages that cannot be read (counted in :attr:`n_bad`).

    Notes
    -----
    Each scan keeps the message's ``angle_min``, ``angle_increment``,
    ``range_min`` and ``range_max``; NaN and +-inf ranges are no-returns
    (REP 117), and so are readings below ``range_min`` (the error codes of
    some drivers) or above ``range_max``. A scan with a negative
    ``angle_increment`` (a sensor mounted upside down) is reversed so that
    its bearings increase. Bags have no reference poses: ``pose`` is None;
    ``odometry`` is the laser frame's pose in the root of the bag's
    transform tree (``/tf``, ``/tf_static``, ``nav_msgs/Odometry``; see
    :mod:`.tf`), None where the bag does not say. ``len()`` is the message count of the topic from
    the bag's index; where fragments are merged (the first
    :data:`FRAGMENT_PEEK` messages tell), the number of sweeps, which takes
    one pass over the messages the first time it is asked.
    Errors name the message by its index on the topic, from 0; any error
    of the reader library becomes a :class:`FormatError` naming the file.

    Examples
    --------
    >>> import os, tempfile
    >>> from pathlib import Path
    >>> from rosbags.rosbag2 import Writer
    >>> from rosbags.typesys import Stores, get_typestore
    >>> store = get_typestore(Stores.ROS2_HUMBLE)
    >>> T = store.types
    >>> msg = T[LASER_SCAN](
    ...     header=T["std_msgs/msg/Header"](
    ...         stamp=T["builtin_interfaces/msg/Time"](sec=3, nanosec=0), frame_id="laser"),
    ...     angle_min=-0.5, angle_max=0.5, angle_increment=0.5, time_increment=0.0,
    ...     scan_time=0.1, range_min=0.1, range_max=30.0,
    ...     ranges=np.array([1.0, np.inf, 2.0], dtype=np.float32),
    ...     intensities=np.array([], dtype=np.float32))
    >>> path = Path(tempfile.mkdtemp()) / "bag"
    >>> with Writer(path, version=9) as writer:
    ...     conn = writer.add_connection("/scan", LASER_SCAN, typestore=store)
    ...     writer.write(conn, 42, store.serialize_cdr(msg, LASER_SCAN))
    >>> bag = RosBag(path)
    >>> bag.topic, len(bag), [(len(s), s.stamp) for s in bag]
    ('/scan', 1, [(2, 3.0)])
    """

    format = "rosbag"

    def __init__(self, path, *, topic: str | None = None, stamp: str = "header",
                 ros_distro: str | None = None, merge_fragments: str = "auto",
                 skip_bad: bool = False):
        super().__init__(path, skip_bad=skip_bad)
        if stamp not in ("header", "bag"):
            raise ValueError(f"stamp must be 'header' or 'bag', got {stamp!r}")
        if merge_fragments not in ("auto", "off"):
            raise ValueError(f"merge_fragments must be 'auto' or 'off', got {merge_fragments!r}")
        self.stamp = stamp
        self.merge = merge_fragments == "auto"
        self.bag = _bag_path(self.path)
        self.ros2 = self.bag.suffix != ".bag"
        distros = ROS2_DISTROS if self.ros2 else ROS1_DISTROS
        self.ros_distro = distros[0] if ros_distro is None else str(ros_distro).lower()
        if self.ros_distro not in distros:
            raise ValueError(f"ros_distro {ros_distro!r} for a ROS {2 if self.ros2 else 1} "
                             f"bag: use one of {', '.join(distros)}")
        self._n_sweeps = None
        with self._reader() as reader:
            self.topic, self._n = self._choose_topic(reader, topic)

    def _typestore(self):
        typesys = require("rosbags.typesys", "bags", "reading ROS bags")
        prefix = "ROS2_" if self.ros2 else "ROS1_"
        return typesys.get_typestore(getattr(typesys.Stores, prefix + self.ros_distro.upper()))

    @contextmanager
    def _reader(self):
        highlevel = _rosbags()
        try:
            reader = highlevel.AnyReader([self.bag], default_typestore=self._typestore())
            reader.open()
        except Exception as exc:  # noqa: BLE001: rosbags fails by any error, asserts included
            raise FormatError(self.path, None, f"cannot read as a ROS bag ({_describe(exc)})") \
                from None
        try:
            yield reader
        finally:
            reader.close()

    def _choose_topic(self, reader, topic):
        scans = {}
        for c in reader.connections:
            if c.msgtype == LASER_SCAN:
                scans[c.topic] = scans.get(c.topic, 0) + c.msgcount
        if topic is None:
            if len(scans) == 1:
                topic = next(iter(scans))
            elif scans:
                raise FormatError(self.path, None, f"several {LASER_SCAN} topics "
                                  f"({', '.join(sorted(scans))}); choose one with --topic")
            else:
                others = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                raise FormatError(self.path, None, f"no {LASER_SCAN} topic in the bag; "
                                  f"topics: {', '.join(others) or 'none'}")
        elif topic not in scans:
            raise FormatError(self.path, None, f"no {LASER_SCAN} messages on topic {topic!r}; "
                              f"{LASER_SCAN} topics: {', '.join(sorted(scans)) or 'none'}")
        return topic, scans[topic]

    def _count(self) -> int:
        if not self.merge:
            return self._n
        if self._n_sweeps is None:
            # A topic whose first messages are whole sweeps is read as it is
            # counted in the index; only a fragmented one is counted by a pass.
            with closing(self._pieces()) as pieces:
                head = list(itertools.islice(pieces, FRAGMENT_PEEK + 1))
            in_head = sum(1 for _ in self._sweeps(head))
            if len(head) <= FRAGMENT_PEEK:  # the whole topic
                self._n_sweeps = in_head
            elif in_head < len(head):
                self._n_sweeps = sum(1 for _ in self._sweeps())
            else:
                self._n_sweeps = self._n
        return self._n_sweeps

    def _read(self) -> Iterator[Scan | FormatError]:
        for item in self._sweeps() if self.merge else self._pieces():
            if isinstance(item, FormatError):
                yield item
                continue
            yield Scan.from_ranges(item.ranges, angle_min=item.angle_min,
                                   angle_increment=item.increment, range_max=item.range_max,
                                   stamp=item.stamp, odometry=item.odometry)

    def scan_messages(self) -> Iterator[tuple]:
        """The LaserScan messages behind each scan, in the order iteration yields the scans.

        Yields
        ------
        tuple of (int, message)
            Per scan, its message(s) (several for a merged sweep) as (bag
            time in nanoseconds, message as rosbags deserialised it); bad
            records are passed over, as iteration with ``skip_bad=True``
            does.
        """
        for item in self._sweeps() if self.merge else self._pieces():
            if not isinstance(item, FormatError):
                yield item.messages

    def _sweeps(self, pieces=None) -> Iterator[_Piece | FormatError]:
        """The messages (`pieces`, default all) with each run of fragments of one sweep merged."""
        run: list = []
        for item in self._pieces() if pieces is None else pieces:
            if isinstance(item, FormatError):
                if run:
                    yield _merge(run)
                    run = []
                yield item
            elif run and run[-1].continued_by(item, run[0]):
                run.append(item)
            else:
                if run:
                    yield _merge(run)
                run = [item]
        if run:
            yield _merge(run)

    def _transforms(self, reader) -> TransformTree:
        """Every transform and odometry message of the bag, as one tree."""
        tree = TransformTree()
        tf = [c for c in reader.connections if c.msgtype in TF_MESSAGES]
        odometry = [c for c in reader.connections if c.msgtype == ODOMETRY]
        # (An empty list of connections would read every message.)
        for connection, _, raw in reader.messages(connections=tf) if tf else ():
            static = connection.topic.rstrip("/").endswith("tf_static")
            for t in reader.deserialize(raw, connection.msgtype).transforms:
                tr = t.transform
                tree.add(t.header.frame_id, t.child_frame_id, stamp_seconds(t.header.stamp),
                         (tr.translation.x, tr.translation.y, yaw(tr.rotation)), static)
        from_tf = tree.children()
        for connection, _, raw in reader.messages(connections=odometry) if odometry else ():
            msg = reader.deserialize(raw, connection.msgtype)
            if msg.child_frame_id.lstrip("/") in from_tf:
                continue  # /tf already says where the robot is
            pose = msg.pose.pose
            tree.add(msg.header.frame_id, msg.child_frame_id, stamp_seconds(msg.header.stamp),
                     (pose.position.x, pose.position.y, yaw(pose.orientation)))
        return tree

    def _pieces(self) -> Iterator[_Piece | FormatError]:
        with self._reader() as reader:
            try:
                tree = self._transforms(reader)
            except Exception as exc:  # noqa: BLE001: the poses are lost, the scans are not
                yield FormatError(self.path, None, f"cannot read the transforms and odometry "
                                  f"({_describe(exc)})")
                tree = TransformTree()
            connections = [c for c in reader.connections
                           if c.topic == self.topic and c.msgtype == LASER_SCAN]
            messages = reader.messages(connections=connections)
            index = 0
            while True:
                where = f"message {index} on {self.topic}"
                try:
                    item = next(messages, None)
                except Exception as exc:  # noqa: BLE001: damage the reader cannot step over
                    yield FormatError(self.path, where, f"cannot read the bag ({_describe(exc)})")
                    return
                if item is None:
                    return
                connection, bag_time, raw = item
                try:
                    yield self._piece(reader.deserialize(raw, connection.msgtype), bag_time,
                                      tree)
                except Exception as exc:  # noqa: BLE001: a damaged message, by any decoder error
                    yield FormatError(self.path, where, f"LaserScan: {_describe(exc)}")
                index += 1

    def _piece(self, msg, bag_time: int, tree: TransformTree) -> _Piece:
        ranges, angle_min, increment, range_max = laserscan_arrays(msg)
        header_stamp = stamp_seconds(msg.header.stamp)
        stamp = header_stamp if self.stamp == "header" else bag_time / 1e9
        scan_time = float(msg.scan_time)
        period = scan_time if math.isfinite(scan_time) and scan_time > 0 else FRAGMENT_PERIOD
        odometry = tree.pose(msg.header.frame_id, header_stamp) if tree else None
        return _Piece(ranges, angle_min, increment, range_max, stamp, period, odometry,
                      ((bag_time, msg),))


def _describe(exc: Exception) -> str:
    """An error of the reader library in a few words; a bare assertion says where it failed."""
    text = str(exc).strip()
    if text:
        return text
    frame = exc.__traceback__
    while frame is not None and frame.tb_next is not None:
        frame = frame.tb_next
    where = f" in {frame.tb_frame.f_code.co_name}" if frame is not None else ""
    return f"{type(exc).__name__}{where}: the file is damaged or of an unsupported version"
