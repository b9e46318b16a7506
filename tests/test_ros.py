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
