"""ROS 1 and ROS 2 bags, written with rosbags' own writers."""

import math
import sys

import numpy as np
import pytest

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

import lidarfeat.datasets as ds  # noqa: E402
from lidarfeat.datasets import FormatError  # noqa: E402
from lidarfeat.datasets.rosbag import LASER_SCAN, RosBag  # noqa: E402

ROS1 = get_typestore(Stores.ROS1_NOETIC)
ROS2 = get_typestore(Stores.ROS2_HUMBLE)


def laser_scan(store, ranges, sec=1, nanosec=0, angle_min=-1.0, increment=0.5, angle_max=None,
               range_min=0.1, range_max=30.0):
    T = store.types
    header = {"stamp": T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
              "frame_id": "laser"}
    if "seq" in T["std_msgs/msg/Header"].__dataclass_fields__:
        header["seq"] = 0
    n = len(ranges)
    return T[LASER_SCAN](
        header=T["std_msgs/msg/Header"](**header), angle_min=angle_min,
        angle_max=angle_min + (n - 1) * increment if angle_max is None else angle_max,
        angle_increment=increment, time_increment=0.0, scan_time=0.1, range_min=range_min,
        range_max=range_max, ranges=np.asarray(ranges, dtype=np.float32),
        intensities=np.array([], dtype=np.float32))


def write_bag(path, messages, kind="ros2", other_topics=()):
    """messages: list of (topic, msg or raw bytes); kind: ros1, ros2 (sqlite3) or mcap."""
    store = ROS1 if kind == "ros1" else ROS2
    serialize = store.serialize_ros1 if kind == "ros1" else store.serialize_cdr
    if kind == "ros1":
        writer = Writer1(path)
    else:
        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
    with writer:
        conns = {}
        for topic in dict.fromkeys([t for t, _ in messages]):
            conns[topic] = writer.add_connection(topic, LASER_SCAN, typestore=store)
        for topic, msgtype in other_topics:
            writer.add_connection(topic, msgtype, typestore=store)
        for i, (topic, msg) in enumerate(messages):
            raw = msg if isinstance(msg, bytes) else serialize(msg, LASER_SCAN)
            writer.write(conns[topic], 1000 + i, raw)
    return path


@pytest.mark.parametrize("kind", ["ros1", "ros2", "mcap"])
def test_reads_every_kind_of_bag(tmp_path, kind):
    store = ROS1 if kind == "ros1" else ROS2
    msgs = [("/scan", laser_scan(store, [1.0, 2.0, np.nan, np.inf, 3.0], sec=10 + i,
                                 nanosec=250_000_000)) for i in range(3)]
    path = write_bag(tmp_path / ("b.bag" if kind == "ros1" else "b"), msgs, kind)
    log = ds.open(path)
    assert isinstance(log, RosBag) and log.topic == "/scan" and len(log) == 3
    scans = list(log)
    assert [s.stamp for s in scans] == [10.25, 11.25, 12.25]
    scan = scans[0]
    assert scan.beam.tolist() == [0, 1, 4] and scan.n_beams == 5
    np.testing.assert_allclose(scan.angles, [-1.0, -0.5, 1.0])
    assert scan.pose is None and scan.odometry is None
    assert [s.stamp for s in RosBag(path, stamp="bag")] == [1e-6, 1.001e-6, 1.002e-6]


def test_storage_file_inside_rosbag2_folder(tmp_path):
    path = write_bag(tmp_path / "b", [("/scan", laser_scan(ROS2, [1.0, 2.0]))], "mcap")
    (member,) = path.glob("*.mcap")
    assert len(ds.open(member)) == 1


def test_range_limits_and_reversed_increment(tmp_path):
    msgs = [("/scan", laser_scan(ROS2, [0.05, 1.0, 30.0, 31.0], angle_min=1.0, increment=-0.5))]
    (scan,) = list(RosBag(write_bag(tmp_path / "b", msgs)))
    # below range_min and above range_max are no-returns; range_max itself is kept
    np.testing.assert_allclose(scan.ranges, [30.0, 1.0])
    np.testing.assert_allclose(scan.angles, [-0.0, 0.5])
    assert scan.beam.tolist() == [1, 2]


def test_topic_choice(tmp_path):
    msgs = [("/front", laser_scan(ROS2, [1.0])), ("/rear", laser_scan(ROS2, [2.0])),
            ("/front", laser_scan(ROS2, [3.0]))]
    path = write_bag(tmp_path / "b", msgs)
    with pytest.raises(FormatError, match=r"several .*LaserScan topics \(/front, /rear\)"):
        RosBag(path)
    front = RosBag(path, topic="/front")
    assert len(front) == 2 and [s.ranges.tolist() for s in front] == [[1.0], [3.0]]
    with pytest.raises(FormatError, match="no .* messages on topic '/side'.*: /front, /rear"):
        RosBag(path, topic="/side")


def test_bag_without_laser_scans_lists_topics(tmp_path):
    path = tmp_path / "b"
    with Writer2(path, version=9) as writer:
        writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ROS2)
    with pytest.raises(FormatError, match=r"no sensor_msgs/msg/LaserScan topic.*/odom \(nav_msgs"):
        RosBag(path)


def test_empty_bag(tmp_path):
    path = write_bag(tmp_path / "b.bag", [], "ros1")
    with pytest.raises(FormatError, match="no sensor_msgs/msg/LaserScan topic"):
        RosBag(path)


@pytest.mark.parametrize("kind", ["ros1", "ros2"])
def test_bad_messages_are_named_by_index(tmp_path, kind):
    store = ROS1 if kind == "ros1" else ROS2
    good = laser_scan(store, [1.0, 2.0, 3.0])
    msgs = [("/scan", good),
            ("/scan", laser_scan(store, [1.0, -2.0, 3.0])),             # negative range
            ("/scan", laser_scan(store, [1.0] * 3, angle_max=5.0)),     # wrong beam count
            ("/scan", b"\x00\x01\x02"),                                 # truncated message
            ("/scan", laser_scan(store, [1.0] * 3, increment=math.nan)),  # bad angles
            ("/scan", laser_scan(store, [])),                           # no ranges
            ("/scan", good)]
    path = write_bag(tmp_path / ("b.bag" if kind == "ros1" else "b"), msgs, kind)
    with pytest.raises(FormatError) as info:
        list(RosBag(path))
    assert str(info.value).endswith(
        "message 1 on /scan: LaserScan: ranges: negative range -2 at beam 1")
    log = RosBag(path, skip_bad=True)
    assert len(list(log)) == 2 and log.n_bad == 5
    reasons = [e.reason for e in log.bad]
    assert "expected 13 ranges from angle_min, angle_max and angle_increment, got 3" in reasons[1]
    assert reasons[2].startswith("LaserScan: ")
    assert "bad angles" in reasons[3] and "no ranges" in reasons[4]
    assert [e.where for e in log.bad] == [f"message {i} on /scan" for i in range(1, 6)]


def test_truncated_and_garbage_bag_files(tmp_path):
    msgs = [("/scan", laser_scan(ROS1, [1.0] * 100, sec=i)) for i in range(50)]
    path = write_bag(tmp_path / "b.bag", msgs, "ros1")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="cannot read"):
        list(RosBag(path))
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\nthis is not a bag")
    with pytest.raises(FormatError, match="cannot read as a ROS bag"):
        RosBag(junk)


def test_missing_rosbags_says_what_to_install(tmp_path, monkeypatch):
    path = write_bag(tmp_path / "b", [("/scan", laser_scan(ROS2, [1.0]))])
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(ImportError, match=r"pip install 'lidarfeat\[bags\]'"):
        RosBag(path)
