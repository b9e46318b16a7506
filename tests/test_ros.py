"""ROS messages in and out, with rosbags' message classes: what a ROS node would use."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rosbags")

import lidarfeat  # noqa: E402
from lidarfeat import simulate  # noqa: E402
from lidarfeat.ros import (CLOUD_FIELDS, KIND_CODES, feature_cloud, feature_markers,  # noqa: E402
                           rosbags_maker, scan_from_laserscan)
from test_datasets_rosbag import ROS1, ROS2, laser_scan  # noqa: E402


@pytest.mark.parametrize("store", [ROS1, ROS2], ids=["ros1", "ros2"])
def test_a_laserscan_message_becomes_a_scan(store):
    msg = laser_scan(store, [1.0, 0.01, np.nan, np.inf, 2.0, 40.0], sec=12, nanosec=5_000_000,
                     angle_min=-0.5, increment=0.25)
    scan = scan_from_laserscan(msg, odometry=(1.0, 2.0, 0.5))
    assert scan.beam.tolist() == [0, 4] and scan.n_beams == 6 and scan.stamp == 12.005
    np.testing.assert_allclose(scan.angles, [-0.5, 0.5])
    assert scan.odometry.tolist() == [1.0, 2.0, 0.5]
    with pytest.raises(ValueError, match="expected 6 ranges"):
        scan_from_laserscan(laser_scan(store, [1.0] * 4, angle_max=0.75, angle_min=-0.5,
                                       increment=0.25))


@pytest.mark.parametrize("distro", ["noetic", "humble", "jazzy"])
def test_feature_messages_survive_serialisation(distro):
    scan = simulate.square_room_scan(noise=0.01, rng=3)
    feats = lidarfeat.extract(scan)
    make = rosbags_maker(distro)
    store = make.typestore
    header = make("std_msgs/msg/Header", frame_id="laser",
                  stamp=make("builtin_interfaces/msg/Time", sec=5, nanosec=7))
    ros1 = distro == "noetic"
    for msg in (feature_markers(feats, header, make), feature_cloud(feats, header, make)):
        raw = (store.serialize_ros1 if ros1 else store.serialize_cdr)(msg, msg.__msgtype__)
        back = (store.deserialize_ros1 if ros1 else store.deserialize_cdr)(raw, msg.__msgtype__)
        if msg.__msgtype__.endswith("MarkerArray"):
            spheres = [m for m in back.markers if m.type == 2]
            assert len(spheres) == len(feats) and len(back.markers) == 2 * len(feats) + 1
            assert all(m.header.frame_id == "laser" and m.header.stamp.sec == 5
                       for m in back.markers)
            xy = np.array([[m.pose.position.x, m.pose.position.y] for m in spheres])
            np.testing.assert_allclose(xy, feats.xy)
            ring = np.array([[p.x, p.y] for p in back.markers[2].points])
            # The 3-sigma ellipse: Mahalanobis distance 3 everywhere on the ring.
            d = ring - feats.xy[0]
            m2 = np.einsum("ni,ij,nj->n", d, np.linalg.inv(feats.cov[0]), d)
            np.testing.assert_allclose(np.sqrt(m2), 3.0, rtol=1e-6)
        else:
            table = np.frombuffer(np.asarray(back.data).tobytes(), "<f4").reshape(
                back.width, len(CLOUD_FIELDS))
            assert [f.name for f in back.fields] == list(CLOUD_FIELDS)
            np.testing.assert_allclose(table[:, :2], feats.xy, rtol=1e-6)
            np.testing.assert_allclose(table[:, 5], feats.cov[:, 0, 0], rtol=1e-6)
            assert table[:, 4].tolist() == [KIND_CODES[k] for k in feats.kind]


def test_an_unknown_distribution_is_named():
    with pytest.raises(ValueError, match="unknown ROS distribution 'rolling2'"):
        rosbags_maker("rolling2")


def _read_back(path):
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        out = {}
        for c, t, raw in reader.messages():
            out.setdefault(c.topic, []).append((t, reader.deserialize(raw, c.msgtype)))
        return out


def _header(msg):
    return (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id)


@pytest.mark.parametrize("kind,name,option", [("ros1", "f.bag", []),
                                              ("ros2", "f", ["--output-format", "ros2"]),
                                              ("ros2", "f", ["--output-format", "ros2-mcap"])])
def test_extract_writes_a_bag_of_scans_and_features(data_dir, tmp_path, kind, name, option):
    from lidarfeat.cli import main

    bag = data_dir / "ros" / "hokuyo-urg04lx-two-scanners-static.bag"
    out = tmp_path / name
    args = ["extract", str(bag), "--topic", "/front_scan", "--max-scans", "25", "-q", "-o",
            str(out), *option]
    assert main(args) == 0
    got = _read_back(out)
    scans, markers = got["/front_scan"], got["/front_scan/features"]
    clouds = got["/front_scan/features/cloud"]
    assert len(scans) == len(markers) == len(clouds) == 25
    want = list(lidarfeat.datasets.open(bag, topic="/front_scan"))[:25]
    for (t, scan), (tm, array), (tc, cloud), original in zip(scans, markers, clouds, want):
        assert t == tm == tc                                  # recorded with its scan
        assert _header(cloud) == _header(scan) == _header(array.markers[0])
        assert scan.header.frame_id == "front_scanner"
        feats = lidarfeat.extract(original)
        assert cloud.width == len(feats) and len(array.markers) == 2 * len(feats) + 1
        np.testing.assert_array_equal(np.asarray(scan.ranges, dtype=np.float32)[original.beam],
                                      original.ranges.astype(np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, f"{name}.meta.json"])


def test_a_fragmented_sweep_gets_one_feature_message(tmp_path):
    from lidarfeat.cli import main
    from test_datasets_rosbag_real import _fragmented_bag

    source = _fragmented_bag(tmp_path / "psen", n_sweeps=3)
    assert main(["extract", str(source), "-q", "-o", str(tmp_path / "f.bag")]) == 0
    got = _read_back(tmp_path / "f.bag")
    assert len(got["/scan"]) == 18 and len(got["/scan/features"]) == 3
    stamps = [m.header.stamp.sec for _, m in got["/scan/features/cloud"]]
    assert stamps == [10, 11, 12]


def test_bag_output_needs_a_bag_input(tmp_path, capsys):
    from lidarfeat.cli import main
    from test_cli_extract import room_log

    log = room_log(tmp_path / "room.log")
    assert main(["extract", str(log), "-o", str(tmp_path / "f.bag")]) == 2
    assert "ROS bag inputs only" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["room.log"]
