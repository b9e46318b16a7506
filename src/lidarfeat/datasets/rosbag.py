"""ROS 1 bags and ROS 2 bags (sqlite3 or mcap): ``sensor_msgs/msg/LaserScan``.

Read through the ``rosbags`` library, an optional dependency
(``pip install lidarfeat[bags]``), imported only when a bag is opened.
Messages are deserialised one at a time, so memory stays flat.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np

from .._extras import require
from ..scan import Scan
from .base import Dataset, FormatError, check_ranges

__all__ = ["RosBag", "LASER_SCAN"]

LASER_SCAN = "sensor_msgs/msg/LaserScan"


def _rosbags():
    highlevel = require("rosbags.highlevel", "bags", "reading ROS bags")
    return highlevel.AnyReader, highlevel.AnyReaderError


def _bag_path(path: Path) -> Path:
    # A rosbag2 bag is its folder; people often point at the .db3/.mcap inside.
    if path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").exists():
        return path.parent
    return path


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
    skip_bad : bool, default False
        Skip messages that cannot be read (counted in :attr:`n_bad`).

    Notes
    -----
    Each scan keeps the message's ``angle_min``, ``angle_increment``,
    ``range_min`` and ``range_max``; NaN and +-inf ranges are no-returns
    (REP 117). A scan with a negative ``angle_increment`` (a sensor mounted
    upside down) is reversed so that its bearings increase. Bags have no
    reference poses here: ``pose`` and ``odometry`` are None. ``len()`` is
    the message count of the topic from the bag's index.
    Errors name the message by its index on the topic, from 0.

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
                 skip_bad: bool = False):
        super().__init__(path, skip_bad=skip_bad)
        if stamp not in ("header", "bag"):
            raise ValueError(f"stamp must be 'header' or 'bag', got {stamp!r}")
        self.stamp = stamp
        self.bag = _bag_path(self.path)
        with self._reader() as reader:
            self.topic, self._n = self._choose_topic(reader, topic)

    @contextmanager
    def _reader(self):
        AnyReader, AnyReaderError = _rosbags()
        try:
            reader = AnyReader([self.bag])
            reader.open()
        except (AnyReaderError, OSError, ValueError, KeyError) as exc:
            raise FormatError(self.path, None, f"cannot read as a ROS bag ({exc})") from None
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
        return self._n

    def _read(self) -> Iterator[Scan | FormatError]:
        _, AnyReaderError = _rosbags()
        with self._reader() as reader:
            connections = [c for c in reader.connections
                           if c.topic == self.topic and c.msgtype == LASER_SCAN]
            messages = reader.messages(connections=connections)
            index = 0
            while True:
                where = f"message {index} on {self.topic}"
                try:
                    item = next(messages, None)
                except (AnyReaderError, OSError, ValueError, KeyError, EOFError) as exc:
                    yield FormatError(self.path, where, f"cannot read the bag ({exc})")
                    return
                if item is None:
                    return
                connection, bag_time, raw = item
                try:
                    msg = reader.deserialize(raw, connection.msgtype)
                    yield self._scan(msg, bag_time)
                except (AnyReaderError, ValueError, IndexError, TypeError, AttributeError) as exc:
                    # rosbags reports a damaged message by whichever error its decoder hits.
                    yield FormatError(self.path, where, f"LaserScan: {exc}")
                index += 1

    def _scan(self, msg, bag_time: int) -> Scan:
        ranges = np.asarray(msg.ranges, dtype=np.float64)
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
            ranges = ranges[::-1]
            angle_min, increment = angle_min + (n - 1) * increment, -increment
        range_min = float(msg.range_min) if math.isfinite(msg.range_min) else 0.0
        range_max = float(msg.range_max)
        if not math.isfinite(range_max) or range_max <= range_min:
            range_max = math.inf
        # A driver reports its maximum as a valid reading; only beyond it is no return.
        range_max = math.nextafter(range_max, math.inf)
        if self.stamp == "header":
            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        else:
            stamp = bag_time / 1e9
        return Scan.from_ranges(ranges, angle_min=angle_min, angle_increment=increment,
                                range_min=max(range_min, 0.0), range_max=range_max, stamp=stamp)
