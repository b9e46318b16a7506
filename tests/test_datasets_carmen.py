"""CARMEN reader: message types, poses, no-return, bad input, and the real logs."""

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

import lidarfeat.datasets as ds
from lidarfeat.datasets import FormatError
from lidarfeat.datasets.carmen import DEFAULT_CONVENTION, CarmenLog
from textfiles import write_text

# file, scans, beams (datasets/README.md)
REAL_LOGS = [
    ("intel-corrected.log.gz", 910, 180),
    ("aces-corrected.log.gz", 440, 180),
    ("csail-corrected.log.gz", 406, 361),
    ("freiburg-079-corrected.log.gz", 4791, 360),
    ("freiburg-campus-corrected.log.gz", 2008, 360),
    ("infinite-corridor-corrected.log.gz", 1941, 180),
    ("seattle-corrected.log.gz", 241, 361),
    ("intel-lab-flirt.log.gz", 2672, 180),
]


def flaser(ranges, pose=(0.0, 0.0, 0.0), odom=None, stamp=1.0, word="FLASER"):
    odom = pose if odom is None else odom
    fields = [word, str(len(ranges)), *map(str, ranges), *map(str, pose), *map(str, odom),
              str(stamp), "host", str(stamp)]
    return " ".join(fields)


def robotlaser(ranges, laser=(0.0, 0.0, 0.0), robot=None, start=-math.pi / 2,
               res=math.radians(1.0), max_range=50.0, stamp=1.0, word="ROBOTLASER1"):
    robot = laser if robot is None else robot
    fields = [word, "0", str(start), str(res * len(ranges)), str(res), str(max_range), "0.1",
              "0", str(len(ranges)), *map(str, ranges), "0"]
    if word.startswith("ROBOTLASER"):
        fields += [*map(str, laser), *map(str, robot), "0", "0", "0", "0", "0"]
    return " ".join(fields + [str(stamp), "host", str(stamp)])


def write(tmp_path, lines, name="t.log"):
    return write_text(tmp_path / name, "".join(line + "\n" for line in lines))


# -- format --------------------------------------------------------------------------

def test_flaser_pose_is_the_lasers_and_fields_parse(tmp_path):
    path = write(tmp_path, [
        "PARAM robot_frontlaser_offset 0.25 nohost 0",
        "ODOM 0 0 0 0 0 0 0.5 host 0.5",
        flaser([1.0, 2.0, 3.0, 4.0], pose=(1.0, 2.0, math.pi / 2), odom=(5.0, 6.0, 0.0), stamp=7.25),
    ])
    (scan,) = list(CarmenLog(path))
    np.testing.assert_allclose(scan.pose, [1.0, 2.25, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(scan.odometry, [5.25, 6.0, 0.0], atol=1e-12)
    assert scan.stamp == 7.25
    np.testing.assert_allclose(scan.ranges, [1, 2, 3, 4])
    # 4 beams over 180 degrees: the "fov/n" convention used for 180 and 360 beams
    # applies only to those counts; others default to fov/(n-1).
    np.testing.assert_allclose(np.degrees(scan.angles), [-90, -30, 30, 90])


@pytest.mark.parametrize("n, step", [(180, 1.0), (360, 0.5), (181, 1.0), (361, 0.5)])
def test_default_convention_by_beam_count(tmp_path, n, step):
    path = write(tmp_path, [flaser(np.full(n, 2.0))])
    (scan,) = list(CarmenLog(path))
    assert math.isclose(math.degrees(scan.angle_min), -90.0)
    assert math.isclose(math.degrees(scan.angle_increment), step, rel_tol=1e-9)


def test_convention_override(tmp_path):
    path = write(tmp_path, [flaser(np.full(180, 2.0))])
    (scan,) = list(CarmenLog(path, convention="fov/(n-1)"))
    assert math.isclose(math.degrees(scan.angle_max), 90.0)
    with pytest.raises(ValueError, match="unknown angle convention"):
        CarmenLog(path, convention="degrees")


def test_robotlaser_geometry_and_vertices_as_reference(tmp_path):
    # laser 0.2 m ahead of the robot; the vertex is the robot's corrected pose
    path = write(tmp_path, [
        "VERTEX2 0 10 20 1.5707963267948966",
        robotlaser([1.0, 81.83, 2.0], laser=(0.2, 0.0, 0.0), robot=(0.0, 0.0, 0.0),
                   start=-0.5, res=0.25, max_range=50.0, stamp=3.5),
        "VERTEX2 1 0 0 0",
        robotlaser([1.0, 1.0, 1.0], laser=(1.2, 0.0, 0.0), robot=(1.0, 0.0, 0.0)),
        robotlaser([1.0, 1.0, 1.0], laser=(2.2, 0.0, 0.0), robot=(2.0, 0.0, 0.0)),
        "EDGE2 0 1 1 0 0 1 0 1 1 0 0",
    ])
    scans = list(CarmenLog(path))
    assert len(scans) == 3
    first = scans[0]
    np.testing.assert_allclose(first.angles, [-0.5, 0.0])  # 81.83 >= 50: no return
    assert first.beam.tolist() == [0, 2] and first.n_beams == 3
    assert first.range_max == 50.0 and first.stamp == 3.5
    np.testing.assert_allclose(first.pose, [10.0, 20.2, math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(first.odometry, [0.2, 0.0, 0.0])
    np.testing.assert_allclose(scans[1].pose, [0.2, 0.0, 0.0], atol=1e-12)
    assert scans[2].pose is None  # no vertex 2
    np.testing.assert_allclose(scans[2].odometry, [2.2, 0.0, 0.0])


def test_rawlaser_has_no_pose(tmp_path):
    path = write(tmp_path, [robotlaser([1.0, 2.0], word="RAWLASER2", stamp=9.0)])
    (scan,) = list(CarmenLog(path))
    assert scan.pose is None and scan.odometry is None and scan.stamp == 9.0


def test_rlaser_faces_backwards(tmp_path):
    path = write(tmp_path, ["PARAM robot_rearlaser_offset 0.3",
                            flaser([1.0, 1.0, 1.0], pose=(0.0, 0.0, 0.0), word="RLASER")])
    (scan,) = list(CarmenLog(path))
    np.testing.assert_allclose(scan.pose, [-0.3, 0.0, math.pi], atol=1e-12)


def test_first_laser_type_is_read_unless_chosen(tmp_path):
    path = write(tmp_path, [flaser([1.0] * 3, stamp=1), flaser([2.0] * 3, word="RLASER", stamp=2),
                            flaser([1.0] * 3, stamp=3)])
    assert [s.stamp for s in CarmenLog(path)] == [1, 3]
    assert len(CarmenLog(path)) == 2
    assert [s.stamp for s in CarmenLog(path, message="RLASER")] == [2]
    assert len(CarmenLog(path, message="RLASER")) == 1


def test_no_return_found_in_data_over_stated_maximum(tmp_path):
    # the log states 50 m but writes 81.91 for no return, as csail does
    lines = ["PARAM robot_front_laser_max 50"]
    lines += [flaser([81.91, 60.0 + i, 81.91, 3.0]) for i in range(20)]
    scans = list(CarmenLog(write(tmp_path, lines)))
    assert all(s.ranges.tolist() == [60.0 + i, 3.0] for i, s in enumerate(scans))
    assert scans[0].range_max == 81.83


def test_stated_maximum_without_pile_up_and_user_override(tmp_path):
    lines = ["PARAM robot_front_laser_max 50"] + [flaser([1.0, 2.0 + i, 3.0]) for i in range(10)]
    path = write(tmp_path, lines)
    assert {s.range_max for s in CarmenLog(path)} == {50.0}
    scans = list(CarmenLog(path, max_range=2.5))
    assert scans[0].ranges.tolist() == [1.0, 2.0] and scans[1].ranges.tolist() == [1.0]


def test_gzip_is_read_by_content(tmp_path):
    path = write(tmp_path, [flaser([1.0, 2.0, 3.0])] * 5, name="x.log.gz")
    plain = tmp_path / "renamed.dat"
    plain.write_bytes(path.read_bytes())
    assert len(ds.open(plain, format="carmen")) == 5
    assert len(list(ds.open(path))) == 5


def test_nan_and_inf_are_no_returns(tmp_path):
    path = write(tmp_path, [flaser([1.0, float("nan"), float("inf"), 2.0])])
    (scan,) = list(CarmenLog(path))
    assert scan.beam.tolist() == [0, 3]


# -- bad input -----------------------------------------------------------------------

def bad(tmp_path, lines, name="intel.log"):
    path = write(tmp_path, lines, name=name)
    with pytest.raises(FormatError) as info:
        list(CarmenLog(path))
    return info.value


def test_wrong_beam_count_names_file_line_and_counts(tmp_path):
    good = flaser([1.0] * 180)
    short = good.replace("FLASER 180 1.0 ", "FLASER 180 ", 1)
    err = bad(tmp_path, [good, good, short], name="intel.log")
    assert str(err) == f"{tmp_path / 'intel.log'}:3: FLASER: expected 180 ranges, got 179"
    assert err.line == 3 and isinstance(err, ValueError)


def test_malformed_number(tmp_path):
    err = bad(tmp_path, [flaser([1.0, 2.0, 3.0]).replace("2.0", "2.x", 1)])
    assert err.line == 1 and "'2.x' (item 2) is not a number" in str(err)


def test_missing_fields(tmp_path):
    err = bad(tmp_path, [flaser([1.0, 2.0, 3.0]), "FLASER 3 1.0 2.0 3.0 0.0 0.0"])
    assert err.line == 2 and "truncated line" in str(err)
    err = bad(tmp_path, ["FLASER"])
    assert "missing beam count" in str(err)
    err = bad(tmp_path, ["ROBOTLASER1 0 -1.57 3.14 0.0174 50 0.1 0 3 1 2 3 0 0 0"])
    assert "ROBOTLASER1" in str(err) and "truncated line" in str(err)


def test_junk_line_is_not_silently_ignored(tmp_path):
    err = bad(tmp_path, ["# comment", "ODOM 0 0 0 0 0 0 1 h 1", "\x00\x13garbage 1 2",
                         flaser([1.0, 2.0])])
    assert err.line == 3 and "is not a CARMEN message type" in str(err)


def test_negative_range(tmp_path):
    err = bad(tmp_path, [flaser([1.0, -2.0, 3.0])])
    assert "negative range -2 at beam 1" in str(err)


def test_non_integer_beam_count_and_bad_geometry(tmp_path):
    assert "beam count 'x' is not an integer" in str(bad(tmp_path, ["FLASER x 1 2"]))
    line = robotlaser([1.0, 2.0], res=-0.1)
    assert "bad geometry" in str(bad(tmp_path, [line]))


def test_truncated_gzip_is_reported_as_such(tmp_path):
    path = write(tmp_path, [flaser([1.0] * 180, stamp=i) for i in range(300)], name="t.log.gz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="truncated gzip file"):
        list(CarmenLog(path))
    log = CarmenLog(path, skip_bad=True)
    scans = list(log)
    assert 0 < len(scans) < 300 and log.n_bad >= 1
    assert "truncated gzip" in str(log.bad[-1])
    assert [s.stamp for s in scans] == list(range(len(scans)))


def test_empty_file(tmp_path):
    err = bad(tmp_path, [], name="empty.log")
    assert str(err).endswith("empty.log: empty file")


def test_skip_bad_keeps_every_good_scan(tmp_path):
    lines = [flaser([1.0, 2.0, 3.0], stamp=i) for i in range(6)]
    lines[2] = lines[2].replace("2.0", "two", 1)
    lines[4] = "FLASER 3 1.0"
    log = CarmenLog(write(tmp_path, lines), skip_bad=True)
    assert [s.stamp for s in log] == [0, 1, 3, 5]
    assert log.n_bad == 2 and [e.line for e in log.bad] == [3, 5]


# -- real logs -----------------------------------------------------------------------

@pytest.mark.parametrize("name, count, beams", REAL_LOGS)
def test_real_log_loads_with_readme_counts(data_dir, name, count, beams):
    log = ds.open(data_dir / name)
    assert isinstance(log, CarmenLog) and len(log) == count
    n = 0
    for scan in log:
        n += 1
        assert scan.n_beams == beams and scan.pose is not None and scan.odometry is not None
        assert np.all(np.isfinite(scan.pose)) and scan.stamp is not None
        assert np.all(scan.ranges < 81.83)  # SICK no-return codes are dropped
    assert n == count


def _world(scan):
    c, s = math.cos(scan.pose[2]), math.sin(scan.pose[2])
    x, y = scan.xy.T
    return np.column_stack((scan.pose[0] + c * x - s * y, scan.pose[1] + s * x + c * y))


def _point_to_polyline(a, b, join=0.3):
    """Distance from each point of b to the polyline through consecutive points of a."""
    _, k = cKDTree(a).query(b)
    best = np.linalg.norm(b - a[k], axis=1)
    for step in (-1, 1):
        p, q = a[k], a[np.clip(k + step, 0, len(a) - 1)]
        d = q - p
        length2 = (d * d).sum(axis=1)
        t = np.clip(((b - p) * d).sum(axis=1) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
        dist = np.linalg.norm(b - p - t[:, None] * d, axis=1)
        best = np.where((length2 > 0) & (length2 < join ** 2), np.minimum(best, dist), best)
    return best


def _misfit(path, convention, limit):
    scans = itertools.islice(CarmenLog(path, convention=convention), limit)
    prev, total = None, []
    for scan in scans:
        w = _world(scan)
        if prev is not None:
            total.append(np.minimum(_point_to_polyline(prev, w), 0.2).mean())
        prev = w
    return float(np.mean(total))


@pytest.mark.parametrize("name, beams, limit", [
    ("intel-corrected.log.gz", 180, 910),
    ("freiburg-079-corrected.log.gz", 360, 1200),
    ("seattle-corrected.log.gz", 361, 241),
])
def test_default_convention_overlaps_best_on_real_logs(data_dir, name, beams, limit):
    winner = DEFAULT_CONVENTION[beams]
    loser = "fov/(n-1)" if winner == "fov/n" else "fov/n"
    assert _misfit(data_dir / name, winner, limit) < _misfit(data_dir / name, loser, limit)


def test_flirt_header_geometry_is_used(data_dir):
    scan = next(iter(CarmenLog(data_dir / "intel-lab-flirt.log.gz")))
    assert math.isclose(math.degrees(scan.angle_min), -90.0, abs_tol=1e-4)
    assert math.isclose(math.degrees(scan.angle_increment), 1.0, abs_tol=1e-4)
