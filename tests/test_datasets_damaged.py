"""Damaged CARMEN logs: a clear error naming file and line, or a counted skip; never wrong data."""

import gzip
import logging
import math

import numpy as np
import pytest

import lidarfeat.cli
import lidarfeat.datasets as ds
from lidarfeat.datasets import FormatError
from lidarfeat.datasets.carmen import CarmenLog
from test_datasets_carmen import flaser, robotlaser, write

CARMEN_LOGGER = "lidarfeat.datasets.carmen"


def intel_like(n_scans=150, no_return=81.83, first_with_no_return=0):
    """FLASER lines whose beams 3 and 7 are no-returns from scan `first_with_no_return` on."""
    lines = []
    for i in range(n_scans):
        ranges = [1.0 + 0.01 * i + 0.1 * k for k in range(10)]
        if i >= first_with_no_return:
            ranges[3] = ranges[7] = no_return
        lines.append(flaser(ranges, pose=(0.1 * i, 0.0, 0.0), stamp=float(i)))
    return lines


def read_all(path, **options):
    log = CarmenLog(path, **options)
    return log, list(log)


def same_scans(a, b):
    assert len(a) == len(b)
    for s, t in zip(a, b):
        np.testing.assert_array_equal(s.ranges, t.ranges)
        np.testing.assert_array_equal(s.beam, t.beam)
        assert s.range_max == t.range_max and s.stamp == t.stamp
        if s.pose is None or t.pose is None:
            assert s.pose is None and t.pose is None
        else:
            np.testing.assert_array_equal(s.pose, t.pose)


# -- the no-return value -------------------------------------------------------------

@pytest.mark.parametrize("damaged", ["91.83", "1e6", "99999", "81.8"])
def test_one_damaged_reading_does_not_change_the_no_return_value(tmp_path, damaged):
    lines = intel_like()
    _, clean = read_all(write(tmp_path, lines, "clean.log"))
    lines[0] = lines[0].replace("81.83", damaged, 1)
    _, scans = read_all(write(tmp_path, lines, "damaged.log"))
    assert {s.range_max for s in scans} == {81.83}
    assert all(np.all(s.ranges < 81.83) for s in scans)  # no phantom return
    same_scans(scans[1:], clean[1:])
    assert len(scans[0]) == len(clean[0]) + (damaged == "81.8")  # 81.8 m is a real range


def test_damaged_reading_on_a_real_log(tmp_path, data_dir):
    with gzip.open(data_dir / "intel-corrected.log.gz", "rt") as f:
        lines = [line.rstrip("\n") for line in f][:2400]  # about the first 142 scans
    first = next(i for i, line in enumerate(lines) if line.startswith("FLASER") and "81.83" in line)
    _, clean = read_all(write(tmp_path, lines, "clean.log"))
    lines[first] = lines[first].replace(" 81.83 ", " 91.83 ", 1)
    _, scans = read_all(write(tmp_path, lines, "damaged.log"))
    same_scans(scans, clean)


def test_no_return_value_that_first_appears_late_in_the_log(tmp_path):
    _, scans = read_all(write(tmp_path, intel_like(250, first_with_no_return=120)))
    assert len(scans) == 250 and {s.range_max for s in scans} == {81.83}
    assert all(np.all(s.ranges < 81.83) for s in scans)
    assert len(scans[0]) == 10 and len(scans[200]) == 8


def test_what_was_inferred_is_said_once(tmp_path, caplog):
    path = write(tmp_path, intel_like(20))
    log = CarmenLog(path)
    with caplog.at_level(logging.WARNING, logger=CARMEN_LOGGER):
        len(log)
        list(log)
        list(log)
    (record,) = caplog.records
    assert record.getMessage() == (
        f"{path}: no maximum range stated; readings from 81.83 m up are taken as no-returns "
        "(the most frequent maximum of a scan, 81.83 m, in 20 of 20 scans)")


def test_stated_maximum_is_used_when_the_readings_agree(tmp_path, caplog):
    # csail: states 50 m, writes 81.91 m for no return, and reads nothing in between
    lines = ["PARAM robot_front_laser_max 50"] + intel_like(30, no_return=81.91)
    with caplog.at_level(logging.WARNING, logger=CARMEN_LOGGER):
        _, scans = read_all(write(tmp_path, lines))
    assert {s.range_max for s in scans} == {50.0} and not caplog.records
    assert all(len(s) == 8 for s in scans)


def test_stated_maximum_contradicted_by_returns_beyond_it(tmp_path, caplog):
    # freiburg-campus: states 80.99 m, yet has genuine returns up to 81.82 m
    lines = ["PARAM robot_front_laser_max 80.99"]
    lines += [flaser([81.91, 81.0 + 0.01 * (i % 80), 2.0, 81.91], stamp=i) for i in range(100)]
    with caplog.at_level(logging.WARNING, logger=CARMEN_LOGGER):
        _, scans = read_all(write(tmp_path, lines))
    assert {s.range_max for s in scans} == {81.83}
    assert [len(s) for s in scans] == [2] * 100  # the returns above 80.99 m are kept
    assert "100 readings exceed the stated maximum range 80.99 m" in caplog.text


def test_sick_codes_under_a_stated_maximum_above_them_are_no_returns(tmp_path):
    lines = ["PARAM robot_front_laser_max 100"] + intel_like(30)
    _, scans = read_all(write(tmp_path, lines))
    assert {s.range_max for s in scans} == {81.83} and all(len(s) == 8 for s in scans)


def test_robotlaser_maximum_is_the_most_frequent_stated(tmp_path):
    lines = [robotlaser([1.0, 2.0, 30.0 + i, 4.0], max_range=40.0, stamp=i) for i in range(9)]
    lines[4] = robotlaser([1.0, 2.0, 34.0, 4.0], max_range=90.0, stamp=4)  # a damaged field
    _, scans = read_all(write(tmp_path, lines))
    assert {s.range_max for s in scans} == {40.0}
    assert [len(s) for s in scans] == [4] * 9


def test_command_line_prints_the_inference_as_one_line(tmp_path, capsys):
    path = write(tmp_path, intel_like(5))
    out = tmp_path / "f.csv"
    assert lidarfeat.cli.main(["extract", str(path), "-o", str(out)]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if "no-returns" in line]
    assert notes == [f"lidarfeat: {path}: no maximum range stated; readings from 81.83 m up "
                     "are taken as no-returns (the most frequent maximum of a scan, 81.83 m, "
                     "in 5 of 5 scans)"]
    assert lidarfeat.cli.main(["extract", str(path), "-o", str(out), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


# -- damaged message types and the pose graph ------------------------------------------

@pytest.mark.parametrize("damaged", ["FLASEQ", "FLASE", "flaser", "\ufeffFLASER", "FLAS"])
def test_damaged_laser_message_type_is_a_bad_record(tmp_path, damaged):
    lines = [flaser([1.0, 2.0, 3.0], stamp=i) for i in range(5)]
    lines[2] = lines[2].replace("FLASER", damaged, 1)
    path = write(tmp_path, lines)
    with pytest.raises(FormatError) as info:
        list(CarmenLog(path))
    assert info.value.line == 3 and "a damaged FLASER line?" in str(info.value)
    log, scans = read_all(path, skip_bad=True)
    assert [s.stamp for s in scans] == [0, 1, 3, 4] and log.n_bad == 1
    assert len(log) == len(scans) + log.n_bad


def test_unknown_message_with_a_laser_layout_is_a_bad_record(tmp_path):
    lines = [flaser([1.0, 2.0, 3.0], stamp=i) for i in range(3)]
    lines[1] = lines[1].replace("FLASER", "QQQ", 1)
    log, scans = read_all(write(tmp_path, lines), skip_bad=True)
    assert log.n_bad == 1 and "a damaged FLASER line?" in str(log.bad[0])
    assert len(log) == 3


def test_unknown_messages_that_are_not_lasers_are_ignored(tmp_path):
    lines = ["LASER3 3 1 2 3 0 0 0 0 0 0 1 h 1", "ROBOTVELOCITY 0 0 1 h 1", "MYSENSOR 1 2",
             flaser([1.0, 2.0, 3.0])]
    log, scans = read_all(write(tmp_path, lines))
    assert len(scans) == 1 and len(log) == 1


def pose_graph(n=8, vertices_first=False):
    """A flirt-like log: vertex i (the corrected robot pose of scan i) and ROBOTLASER1 i."""
    vertices = [f"VERTEX2 {i} {10.0 + i} {20.0 + i} 0.{i}" for i in range(n)]
    scans = [robotlaser([1.0, 2.0, 3.0], laser=(0.1 * i, 0.0, 0.0), stamp=float(i))
             for i in range(n)]
    if vertices_first:
        return vertices + scans
    return [line for pair in zip(vertices, scans) for line in pair]


@pytest.mark.parametrize("damage", ["ROBOTLASERQ", "ROBOTLASER2", "junk", "cut"])
def test_damaged_scan_line_does_not_move_later_poses(tmp_path, damage):
    lines = pose_graph()
    _, clean = read_all(write(tmp_path, lines, "clean.log"))
    k = lines.index(next(line for line in lines if line.endswith(" 3.0 host 3.0")))
    if damage == "junk":
        lines[k] = "\x13\x00" + lines[k][:40]
    elif damage == "cut":
        lines[k] = lines[k][:4]
    else:
        lines[k] = lines[k].replace("ROBOTLASER1", damage, 1)
    log, scans = read_all(write(tmp_path, lines, "damaged.log"), skip_bad=True)
    assert [s.stamp for s in scans] == [0, 1, 2, 4, 5, 6, 7]
    same_scans(scans, [s for s in clean if s.stamp != 3.0])
    assert log.n_bad == (damage != "ROBOTLASER2")  # another laser's line is no damage


def test_damaged_scan_line_with_vertices_first(tmp_path):
    lines = pose_graph(vertices_first=True)
    _, clean = read_all(write(tmp_path, lines, "clean.log"))
    lines[8 + 3] = lines[8 + 3].replace("ROBOTLASER1", "ROBOTLASERQ", 1)
    log, scans = read_all(write(tmp_path, lines, "damaged.log"), skip_bad=True)
    same_scans(scans, [s for s in clean if s.stamp != 3.0])
    assert log.n_bad == 1 and len(log) == 8


def test_vertex_given_twice_binds_neither(tmp_path):
    lines = pose_graph()
    lines[6] = lines[6].replace("VERTEX2 3 ", "VERTEX2 1 ", 1)
    with pytest.raises(FormatError, match=r":7: VERTEX2: vertex 1 given twice \(first at line 3\)"):
        list(CarmenLog(write(tmp_path, lines)))
    log, scans = read_all(write(tmp_path, lines), skip_bad=True)
    assert scans[3].pose is None and log.n_bad == 1
    np.testing.assert_allclose(scans[4].pose[:2], [14.0, 24.0])


# -- bad numbers, encodings, binary files --------------------------------------------

def test_underscore_in_a_number_is_rejected(tmp_path):
    line = flaser([1.0, 2.68, 3.0]).replace("2.68", "2_68", 1)
    with pytest.raises(FormatError) as info:
        list(CarmenLog(write(tmp_path, [line])))
    assert str(info.value).endswith(":1: FLASER ranges: '2_68' (item 2) is not a number")


def test_non_ascii_digits_are_rejected(tmp_path):
    line = flaser([1.0, 2.0, 3.0]).replace("2.0", "\u0662.0", 1)
    with pytest.raises(FormatError, match="is not a number"):
        list(CarmenLog(write(tmp_path, [line])))


@pytest.mark.parametrize("name", ["bom.log", "bom.log.gz"])
def test_byte_order_mark_at_the_start_is_accepted(tmp_path, name):
    path = write(tmp_path, ["\ufeffPARAM robot_frontlaser_offset 0.5 nohost 0",
                            flaser([1.0, 2.0, 3.0])], name)
    log, scans = read_all(path)
    assert len(scans) == 1 and len(log) == 1 and scans[0].pose[0] == 0.5


def test_robotlaser_one_beam_short_says_the_beam_count_is_wrong(tmp_path):
    line = robotlaser([1.0] * 180).replace(" 1.0", "", 1)
    with pytest.raises(FormatError) as info:
        list(CarmenLog(write(tmp_path, [line])))
    assert str(info.value).endswith(
        ":1: ROBOTLASER1: beam count is 180, but the line holds 179 ranges")


@pytest.mark.parametrize("line", [flaser([1.0, 2.0], stamp="nan"),
                                  robotlaser([1.0, 2.0], stamp="nan"),
                                  robotlaser([1.0, 2.0], stamp="inf", word="RAWLASER1")])
def test_non_finite_timestamp_is_a_bad_record_in_every_laser_message(tmp_path, line):
    with pytest.raises(FormatError) as info:
        list(CarmenLog(write(tmp_path, [line])))
    word = line.split()[0]
    assert info.value.line == 1 and info.value.reason.startswith(f"{word}: timestamp ")
    assert info.value.reason.endswith(" is not finite")


def test_binary_file_is_not_a_text_file(tmp_path):
    path = tmp_path / "scans.log"
    path.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(FormatError) as info:
        list(CarmenLog(path))
    assert str(info.value) == f"{path}: not a text file (binary data in its first bytes)"
    log = CarmenLog(path, skip_bad=True)
    assert list(log) == [] and log.n_bad == 1 and len(log) == 0


def test_a_damaged_line_does_not_make_a_log_binary(tmp_path):
    lines = [flaser([1.0, 2.0, 3.0], stamp=i) for i in range(4)]
    lines[0] = "\x00\x01\x02\x03" * 8
    log, scans = read_all(write(tmp_path, lines), skip_bad=True)
    assert len(scans) == 3 and log.n_bad == 1 and log.bad[0].line == 1


def test_nan_pose_in_a_vertex_is_a_bad_record(tmp_path):
    lines = pose_graph(3)
    lines[2] = "VERTEX2 1 nan 0 0"
    log, scans = read_all(write(tmp_path, lines), skip_bad=True)
    assert log.n_bad == 1 and "pose of vertex 1 is not finite" in str(log.bad[0])
    assert scans[1].pose is None and math.isclose(scans[2].pose[0], 12.0)


def test_junk_splitting_the_message_word_is_a_counted_bad_record(tmp_path):
    lines = [flaser([1.0, 2.0, 3.0], stamp=i) for i in range(4)]
    lines[1] = lines[1].replace("FLASER", "F KEv\x03XLASER", 1)
    log, scans = read_all(write(tmp_path, lines), skip_bad=True)
    assert [s.stamp for s in scans] == [0, 2, 3] and log.n_bad == 1 and len(log) == 4
    assert "(a damaged FLASER line?)" in str(log.bad[0])


def test_first_scan_line_lost_in_an_interleaved_pose_graph(tmp_path):
    lines = pose_graph()
    _, clean = read_all(write(tmp_path, lines, "clean.log"))
    lines[1] = lines[1].split(" ", 1)[1]  # its message word gone: not even a damaged laser line
    log, scans = read_all(write(tmp_path, lines, "damaged.log"), skip_bad=True)
    same_scans(scans, clean[1:])
    assert log.n_bad == 1 and "'0' is not a CARMEN message type" in str(log.bad[0])


def test_underscore_in_a_csv_range_is_rejected(tmp_path):
    path = tmp_path / "scans.csv"
    path.write_text("angle_min,angle_increment,r0,r1\n0,0.1,1.0,2_68\n")
    with pytest.raises(FormatError) as info:
        list(ds.open(path))
    assert str(info.value) == f"{path}:2: r1: '2_68' is not a number"
