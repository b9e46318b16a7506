"""ROS bags as robots record them: real scanners' bags, pre-Iron ROS 2 bags, damaged bags, split sweeps."""

from __future__ import annotations

import math
import sqlite3

import numpy as np
import pytest

pytest.importorskip("rosbags")
from rosbags.highlevel import AnyReader  # noqa: E402

import lidarfeat  # noqa: E402
import lidarfeat.datasets as ds  # noqa: E402
from lidarfeat.cli import main  # noqa: E402
from lidarfeat.datasets import FormatError  # noqa: E402
from lidarfeat.datasets.rosbag import LASER_SCAN, RosBag  # noqa: E402
from test_datasets_rosbag import ROS2, laser_scan, write_bag  # noqa: E402

SICK = ("sick-lms1xx-static.bag", "/sick_lms_1xx/scan", 89, 541)
URG_FRONT = ("hokuyo-urg04lx-two-scanners-static.bag", "/front_scan", 331, 726)
URG_REAR = ("hokuyo-urg04lx-two-scanners-static.bag", "/rear_scan", 330, 726)


def raw_messages(path, topic):
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]


@pytest.mark.parametrize("name,topic,count,beams", [SICK, URG_FRONT, URG_REAR])
def test_every_message_of_a_real_bag_keeps_its_geometry(data_dir, name, topic, count, beams):
    path = data_dir / "ros" / name
    bag = ds.open(path, topic=topic)
    scans = list(bag)
    raw = raw_messages(path, topic)
    assert len(bag) == len(scans) == len(raw) == count
    for i, (scan, msg) in enumerate(zip(scans, raw)):
        r = np.asarray(msg.ranges, dtype=np.float64)
        assert scan.n_beams == len(r) == beams, i
        # The "+1" convention: the last bearing is angle_max.
        last = scan.angle_min + (scan.n_beams - 1) * scan.angle_increment
        assert math.isclose(last, msg.angle_max, abs_tol=1e-5), i
        np.testing.assert_allclose(scan.angles, msg.angle_min + scan.beam * msg.angle_increment,
                                   atol=1e-9)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(r) & (r >= msg.range_min) & (r <= msg.range_max)
        assert scan.beam.tolist() == np.flatnonzero(valid).tolist(), i
        np.testing.assert_array_equal(scan.ranges, r[valid])
        assert scan.stamp == msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_no_returns_and_error_codes_are_dropped(data_dir):
    sick = list(ds.open(data_dir / "ros" / SICK[0]))
    urg = list(ds.open(data_dir / "ros" / URG_FRONT[0], topic=URG_FRONT[1]))
    assert min(s.ranges.min() for s in sick) >= 0.05      # 0.0 and sub-range_min readings
    assert min(s.ranges.min() for s in urg) >= 0.02       # 0.006 / 0.007 / 0.019 m codes
    assert all(np.all(np.isfinite(s.ranges)) for s in sick + urg)
    assert all(len(s) < s.n_beams for s in urg)           # every URG scan has no-returns


def test_two_laser_topics_need_a_choice(data_dir, capsys):
    path = data_dir / "ros" / URG_FRONT[0]
    with pytest.raises(FormatError, match="several .*/front_scan, /rear_scan.*--topic"):
        ds.open(path)
    assert main(["extract", str(path), "--topic", "/rear_scan", "-q"]) == 0
    assert capsys.readouterr().out.count("\n") > 330


def _humble_layout(path):
    """Rewrite a rosbag2 folder as ROS 2 Humble writes it: no message definitions stored."""
    (db_file,) = path.glob("*.db3")
    with sqlite3.connect(db_file) as db:
        db.execute("DROP TABLE message_definitions")
        db.execute("DELETE FROM schema")
        db.execute("INSERT INTO schema VALUES (3, 'humble')")
    meta = path / "metadata.yaml"
    meta.write_text(meta.read_text().replace("version: 9", "version: 5"))
    return path


def test_a_humble_bag_opens_without_options(tmp_path):
    msgs = [("/scan", laser_scan(ROS2, [1.0, 2.0, 3.0], sec=5 + i)) for i in range(3)]
    path = _humble_layout(write_bag(tmp_path / "humble", msgs))
    scans = list(ds.open(path))
    assert [s.stamp for s in scans] == [5.0, 6.0, 7.0] and len(scans[0]) == 3
    assert len(list(RosBag(path, ros_distro="foxy"))) == 3
    with pytest.raises(ValueError, match="ros_distro 'noetic' for a ROS 2 bag"):
        RosBag(path, ros_distro="noetic")


def _flipped(data: bytes, at: int) -> bytes:
    return data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1:]


def test_a_damaged_ros1_bag_is_a_format_error_never_a_traceback(tmp_path):
    from test_datasets_rosbag import ROS1

    msgs = [("/scan", laser_scan(ROS1, [1.0, 2.0, 3.0, 4.0], sec=1 + i)) for i in range(4)]
    good = write_bag(tmp_path / "good.bag", msgs, "ros1").read_bytes()
    outcomes = set()
    # The index records at the end (where old bags differ), and a sample of the rest.
    for at in sorted(set(range(0, len(good), 97)) | set(range(len(good) - 300, len(good), 3))):
        bad = tmp_path / "bad.bag"
        bad.write_bytes(_flipped(good, at))
        try:
            log = ds.open(bad, skip_bad=True)
            scans = list(log)
            outcomes.add("read" if not log.n_bad else "skipped")
            assert all(np.all(np.isfinite(s.ranges)) for s in scans)
        except FormatError as exc:
            assert str(exc).startswith(str(bad)), exc
            outcomes.add("error")
    assert "error" in outcomes and "read" in outcomes


def test_a_damaged_bag_on_the_command_line(tmp_path, capsys):
    from test_datasets_rosbag import ROS1

    msgs = [("/scan", laser_scan(ROS1, [1.0, 2.0, 3.0, 4.0], sec=1))]
    data = write_bag(tmp_path / "good.bag", msgs, "ros1").read_bytes()
    bad = tmp_path / "bad.bag"
    bad.write_bytes(data[:-30])  # the index at the end is cut short
    status = main(["extract", str(bad), "-o", str(tmp_path / "f.csv")])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1 and str(bad) in err, err
    assert "Traceback" not in err


def _fragmented_bag(path, n_sweeps, parts=(500, 500, 500, 325, 675, 250), noise=0.0, seed=0):
    """Sweeps of a square room split over six messages, as a PSENscan publishes them.

    The fourth fragment ends at +45 degrees, on the room's corner (2, 2).
    """
    rng = np.random.default_rng(seed)
    increment = math.radians(0.1)
    start = -math.radians(137.5)
    n = sum(parts)
    bearings = start + increment * np.arange(n)
    # A square room around the sensor: 2 m to each wall.
    ranges = 2.0 / np.maximum(np.abs(np.cos(bearings)), np.abs(np.sin(bearings)))
    msgs = []
    for k in range(n_sweeps):
        first = 0
        for j, size in enumerate(parts):
            r = ranges[first:first + size] + noise * rng.standard_normal(size)
            msg = laser_scan(ROS2, r, sec=10 + k, nanosec=5_000_000 * j,
                             angle_min=start + first * increment, increment=increment)
            msgs.append(("/scan", msg))
            first += size
    return write_bag(path, msgs)


def test_fragments_of_one_sweep_become_one_scan(tmp_path):
    path = _fragmented_bag(tmp_path / "psen", n_sweeps=4, noise=0.005)
    bag = ds.open(path)
    scans = list(bag)
    assert len(bag) == len(scans) == 4
    for k, scan in enumerate(scans):
        assert scan.n_beams == 2750 and scan.stamp == 10 + k
        assert math.isclose(scan.angle_min, -math.radians(137.5), abs_tol=1e-6)
        assert math.isclose(scan.angles[-1], -math.radians(137.5) + 2749 * math.radians(0.1),
                            abs_tol=1e-5)
    pieces = list(RosBag(path, merge_fragments="off"))
    assert len(RosBag(path, merge_fragments="off")) == len(pieces) == 24
    np.testing.assert_array_equal(np.concatenate([p.ranges for p in pieces[:6]]),
                                  scans[0].ranges)
    # The room's four corners, the one on the edge of two fragments once.
    feats = lidarfeat.extract(scans[0])
    corners = feats.xy[feats.kind == "corner"]
    assert len(feats) == len(corners) == 4
    edge = np.hypot(*(corners - [2.0, 2.0]).T)
    assert edge.min() < 0.03 and np.sum(edge < 0.3) == 1


def test_every_nth_sweep_is_a_whole_sweep(tmp_path, capsys):
    path = _fragmented_bag(tmp_path / "psen", n_sweeps=6)
    assert main(["extract", str(path), "--every", "2", "-q", "-o", str(tmp_path / "f.jsonl")]) == 0
    import json

    lines = [json.loads(x) for x in (tmp_path / "f.jsonl").read_text().splitlines()]
    assert [x["scan"] for x in lines] == [0, 2, 4]
    assert all(len(x["features"]) == 4 for x in lines)


def test_fragments_are_merged_only_when_they_tile(tmp_path):
    # Full scans, one after the other: never merged.
    msgs = [("/scan", laser_scan(ROS2, [1.0, 2.0, 3.0], sec=i)) for i in range(3)]
    assert len(list(ds.open(write_bag(tmp_path / "a", msgs)))) == 3
    # Adjacent angles but a second apart (longer than the scan period of 0.1 s).
    msgs = [("/scan", laser_scan(ROS2, [1.0, 2.0], sec=i, angle_min=-1.0 + i, increment=0.5))
            for i in range(3)]
    assert len(list(ds.open(write_bag(tmp_path / "b", msgs)))) == 3
    # Tiling and close in time: one scan.
    msgs = [("/scan", laser_scan(ROS2, [1.0, 2.0], sec=1, nanosec=1000 * i,
                                 angle_min=-1.0 + i, increment=0.5)) for i in range(3)]
    (scan,) = ds.open(write_bag(tmp_path / "c", msgs))
    assert scan.n_beams == 6


def _moving_robot_bag(path, odometry_on):
    """A robot driving along x at 1 m/s and turning at 0.5 rad/s, its laser 0.2 m ahead."""
    from rosbags.rosbag2 import Writer

    T = ROS2.types
    stamp = lambda t: T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=int(round(t % 1 * 1e9)))
    header = lambda t, frame: T["std_msgs/msg/Header"](stamp=stamp(t), frame_id=frame)
    vec = T["geometry_msgs/msg/Vector3"]
    quat = lambda th: T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2),
                                                       w=math.cos(th / 2))

    def transform(t, parent, child, x, th):
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=vec(x=x, y=0.0, z=0.0),
                                                       rotation=quat(th)))

    tf_type, odom_type = "tf2_msgs/msg/TFMessage", "nav_msgs/msg/Odometry"
    with Writer(path, version=9) as w:
        scan_c = w.add_connection("/scan", LASER_SCAN, typestore=ROS2)
        static_c = w.add_connection("/tf_static", tf_type, typestore=ROS2)
        moving = {"/tf": [w.add_connection("/tf", tf_type, typestore=ROS2)],
                  "/odom": [w.add_connection("/odom", odom_type, typestore=ROS2)]}
        moving["both"] = moving["/tf"] + moving["/odom"]
        w.write(static_c, 0, ROS2.serialize_cdr(
            T[tf_type](transforms=[transform(0.0, "base_link", "laser", 0.2, 0.0)]), tf_type))
        for k in range(21):  # odometry at 20 Hz over one second
            t = 10.0 + 0.05 * k
            x, th = t - 10.0, 0.5 * (t - 10.0)
            for c in moving[odometry_on]:
                if c.topic == "/tf":
                    msg = T[tf_type](transforms=[transform(t, "odom", "base_link", x, th)])
                    w.write(c, int(t * 1e9), ROS2.serialize_cdr(msg, tf_type))
                    continue
                # Odometry that disagrees with /tf where both are present: /tf wins.
                if odometry_on == "both":
                    x, th = x + 5.0, th + 1.0
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0), orientation=quat(th))
                msg = T[odom_type](
                    header=header(t, "odom"), child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose,
                                                                   covariance=np.zeros(36)),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=T["geometry_msgs/msg/Twist"](linear=vec(x=1.0, y=0.0, z=0.0),
                                                           angular=vec(x=0.0, y=0.0, z=0.5)),
                        covariance=np.zeros(36)))
                w.write(c, int(t * 1e9), ROS2.serialize_cdr(msg, odom_type))
        for t in (10.0, 10.33, 10.5, 11.0, 12.0):
            scan = laser_scan(ROS2, [1.0, 2.0, 3.0], sec=int(t), nanosec=int(round(t % 1 * 1e9)))
            w.write(scan_c, int(t * 1e9), ROS2.serialize_cdr(scan, LASER_SCAN))
    return path


@pytest.mark.parametrize("odometry_on", ["/odom", "/tf", "both"])
def test_scan_poses_come_from_odometry_and_tf(tmp_path, odometry_on):
    scans = list(ds.open(_moving_robot_bag(tmp_path / "robot", odometry_on)))
    for scan, t in zip(scans[:4], (10.0, 10.33, 10.5, 11.0)):
        x, th = t - 10.0, 0.5 * (t - 10.0)
        want = [x + 0.2 * math.cos(th), 0.2 * math.sin(th), th]  # the laser, not the base
        np.testing.assert_allclose(scan.odometry, want, atol=2e-3)
        assert scan.pose is None
    assert scans[4].odometry is None  # a second after the last odometry message


def test_the_static_sick_scanner_finds_its_room_corner_in_every_scan(data_dir):
    from lidarfeat.evaluate.stability import stability

    scans = list(ds.open(data_dir / "ros" / SICK[0]))
    sites = stability([lidarfeat.extract(s) for s in scans], radius=0.05)
    # The detector finds it in 89 of 89 scans with 0.6 cm of scatter (1.0 cm before its
    # junction was placed again with robust weights, docs/tuning.md step 30).
    assert sites.kind[0] == "corner" and sites.stability[0] == 1.0
    assert sites.spread[0] < 0.01 and np.hypot(*(sites.xy[0] - [1.34, 1.26])) < 0.05


def test_evaluate_a_static_bag(data_dir, tmp_path, capsys):
    import json

    bag = data_dir / "ros" / URG_FRONT[0]
    assert main(["evaluate", str(bag), "--topic", "/front_scan", "-q"]) == 2
    assert "--poses static" in capsys.readouterr().err
    out = tmp_path / "r.json"
    assert main(["evaluate", str(bag), "--topic", "/front_scan", "--poses", "static",
                 "--detectors", "structure-tensor", "--max-scans", "60", "-q",
                 "--json", str(out)]) == 0
    assert "stability (static sensor" in capsys.readouterr().out
    figures = json.loads(out.read_text())["detectors"]["structure-tensor"]
    # The URG's walls wobble by about 3 cm: 4 sites recur in half of the first 60 scans,
    # and 0.77 of the features repeat in the next scan.
    assert figures["stability"]["sites_50"] >= 3 and figures["repeatability"]["1"]["0.3"] > 0.7


def test_merge_fragments_off_on_the_command_line(tmp_path):
    path = _fragmented_bag(tmp_path / "psen", n_sweeps=2)
    assert main(["extract", str(path), "-q", "-o", str(tmp_path / "f.jsonl"),
                 "--merge-fragments", "off"]) == 0
    assert len((tmp_path / "f.jsonl").read_text().splitlines()) == 12


def test_len_of_a_long_fragmented_bag(tmp_path):
    # More messages than the first look at the topic takes: counted by a pass.
    path = _fragmented_bag(tmp_path / "psen", n_sweeps=10)
    assert len(ds.open(path)) == 10 == len(list(ds.open(path)))
    assert len(RosBag(path, merge_fragments="off")) == 60
