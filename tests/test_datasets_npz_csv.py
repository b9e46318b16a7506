"""The .npz and .csv scan formats, and format guessing."""


import numpy as np
import pytest

import lidarfeat.datasets as ds
from lidarfeat.datasets import FormatError
from lidarfeat.datasets.csv import CsvScans
from lidarfeat.datasets.npz import NpzScans
from textfiles import write_text


# -- npz -----------------------------------------------------------------------------

def test_npz_full_layout_streams_past_one_block(tmp_path):
    n, beams = 600, 7
    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.5, 5.0, (n, beams)).astype(np.float32)
    ranges[5, 2] = np.nan
    ranges[6, 3] = np.inf
    poses = rng.normal(size=(n, 3))
    path = tmp_path / "s.npz"
    np.savez_compressed(path, ranges=ranges, angles=np.linspace(-1, 1, beams),
                        stamps=np.arange(n) * 0.1, poses=poses, odometry=poses + 1,
                        range_min=0.6, range_max=4.9)
    log = ds.open(path)
    assert isinstance(log, NpzScans) and len(log) == n
    scans = list(log)
    assert len(scans) == n
    for i in (0, 5, 6, 255, 256, 599):
        r = ranges[i].astype(np.float64)
        keep = np.isfinite(r) & (r >= 0.6) & (r < 4.9)
        np.testing.assert_array_equal(scans[i].ranges, r[keep])
        np.testing.assert_allclose(scans[i].pose, poses[i])
        np.testing.assert_allclose(scans[i].odometry, poses[i] + 1)
        assert scans[i].stamp == pytest.approx(0.1 * i)
    assert 2 not in scans[5].beam and 3 not in scans[6].beam


def test_npz_per_scan_angles(tmp_path):
    path = tmp_path / "s.npz"
    np.savez(path, ranges=np.ones((2, 3)), angle_min=[-1.0, -0.5], angle_increment=[0.5, 0.25])
    a, b = NpzScans(path)
    np.testing.assert_allclose(a.angles, [-1.0, -0.5, 0.0])
    np.testing.assert_allclose(b.angles, [-0.5, -0.25, 0.0])
    assert a.stamp is None and a.pose is None


def npz_error(path, **arrays):
    np.savez(path, **arrays)
    with pytest.raises(FormatError) as info:
        list(NpzScans(path))
    return str(info.value)


@pytest.mark.parametrize("arrays, message", [
    ({"angles": [0.0, 1.0]}, "missing array 'ranges' (arrays: angles)"),
    ({"ranges": np.ones(3), "angles": [0.0]}, "ranges: expected (scans, beams), got shape (3,)"),
    ({"ranges": np.ones((2, 3)), "angles": [0.0, 1.0]}, "expected shape (3,) for 3 beams"),
    ({"ranges": np.ones((2, 3))}, "missing the beam angles"),
    ({"ranges": np.ones((2, 3)), "angles": [0, 1, 2], "angle_min": 0.0}, "not both"),
    ({"ranges": np.ones((2, 3)), "angles": [0, 1, 2], "stamps": [0.0]},
     "stamps: expected shape (2,), got (1,)"),
    ({"ranges": np.ones((2, 3)), "angles": [0, 1, 2], "poses": np.ones((2, 2))},
     "poses: expected shape (2, 3)"),
    ({"ranges": np.ones((0, 3)), "angles": [0, 1, 2]}, "'ranges' holds no scans"),
    ({"ranges": np.ones((2, 3)), "angles": [0, 1, 2], "range_max": [1.0, 2.0]},
     "range_max: expected a scalar"),
])
def test_npz_bad_layouts(tmp_path, arrays, message):
    assert message in npz_error(tmp_path / "s.npz", **arrays)


def test_npz_bad_scans_and_skip_bad(tmp_path):
    ranges = np.ones((4, 3))
    ranges[1, 1] = -1.0
    path = tmp_path / "s.npz"
    poses = np.zeros((4, 3))
    poses[2, 0] = np.nan
    message = npz_error(path, ranges=ranges, angles=[0.0, 0.1, 0.2], poses=poses)
    assert message.endswith("s.npz: scan 1: ranges: negative range -1 at beam 1")
    log = NpzScans(path, skip_bad=True)
    assert len(list(log)) == 2 and [e.where for e in log.bad] == ["scan 1", "scan 2"]
    assert "pose must be three finite numbers" in log.bad[1].reason


def test_npz_not_increasing_angles(tmp_path):
    assert "strictly increasing" in npz_error(tmp_path / "s.npz", ranges=np.ones((1, 3)),
                                              angles=[0.0, 0.2, 0.1])


def test_npz_truncated_garbage_and_empty_files(tmp_path):
    path = tmp_path / "s.npz"
    np.savez(path, ranges=np.ones((2000, 50)), angles=np.arange(50.0))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match="not a readable .npz archive"):
        list(NpzScans(path))
    path.write_bytes(b"")
    with pytest.raises(FormatError, match="not a readable .npz archive"):
        list(NpzScans(path))


def test_npz_object_arrays_are_refused(tmp_path):
    path = tmp_path / "s.npz"
    np.savez(path, ranges=np.array([[1.0, "x"]], dtype=object), angles=[0.0, 1.0])
    with pytest.raises(FormatError, match="object arrays are not read"):
        list(NpzScans(path))


# -- csv -----------------------------------------------------------------------------

HEADER = "stamp,angle_min,angle_increment,x,y,theta,r0,r1,r2,r3"


def write_csv(tmp_path, lines, name="s.csv"):
    return write_text(tmp_path / name, "".join(line + "\n" for line in lines))


def test_csv_rows_with_metadata(tmp_path):
    path = write_csv(tmp_path, ["# my scanner", HEADER,
                                "1.5,-1.0,0.5,1,2,0.5,1.0,,nan,inf",
                                "2.0,-1.0,0.5,1,2,0.5,1.0,2.0,3.0,4.0"])
    log = ds.open(path)
    assert isinstance(log, CsvScans) and len(log) == 2
    a, b = list(log)
    assert a.beam.tolist() == [0] and a.stamp == 1.5 and b.n_beams == 4
    np.testing.assert_allclose(b.angles, [-1.0, -0.5, 0.0, 0.5])
    np.testing.assert_allclose(b.pose, [1, 2, 0.5])


def test_csv_angles_from_the_loader_and_gzip(tmp_path):
    path = write_csv(tmp_path, ["r0,r1,range_max", "1.0,5.0,4.0"], name="s.csv.gz")
    (scan,) = list(ds.open(path, angle_min=0.0, angle_increment=0.1))
    assert scan.ranges.tolist() == [1.0] and scan.range_max == 4.0
    with pytest.raises(FormatError, match="no angle_min and angle_increment"):
        list(CsvScans(path))


CSV_BAD = [
    ([HEADER, "1.5,-1.0,0.5,1,2,0.5,1.0,2.0,3.0"], 2, "expected 10 fields (4 ranges), got 9"),
    ([HEADER, "1.5,-1.0,0.5,1,2,0.5,1.0,2.x,3.0,4"], 2, "r1: '2.x' is not a number"),
    ([HEADER, "1.5,-1.0,0.5,1,2,0.5,1.0,-2,3.0,4"], 2, "negative range -2 at beam 1"),
    ([HEADER, "1.5,,0.5,1,2,0.5,1.0,2,3.0,4"], 2, "angle_min is missing"),
    ([HEADER, "1.5,-1,0.5,1,,0.5,1.0,2,3.0,4"], 2, "pose must be three finite numbers"),
    (["stamp,r0,r2"], 1, "range columns are not r0..r2 (missing r1)"),
    (["stamp,angle_min,angle_increment,r0,speed"], 1, "unknown column 'speed'"),
    (["stamp,angle_min,angle_increment"], 1, "no range columns"),
    (["angle_min,angle_increment,x,y,r0"], 1, "give all of x, y, theta or none"),
    ([], None, "empty file (no header)"),
]


@pytest.mark.parametrize("lines, line, message", CSV_BAD, ids=[m for _, _, m in CSV_BAD])
def test_csv_bad_input(tmp_path, lines, line, message):
    with pytest.raises(FormatError) as info:
        list(CsvScans(write_csv(tmp_path, lines)))
    assert info.value.line == line and message in str(info.value)


def test_csv_skip_bad_and_truncated_gzip(tmp_path):
    rows = [HEADER] + [f"{i},-1.0,0.5,0,0,0,1,2,3,4" for i in range(2000)]
    rows[3] = rows[3].replace(",1,2,", ",1,x,")
    path = write_csv(tmp_path, rows)
    log = CsvScans(path, skip_bad=True)
    assert len(list(log)) == 1999 and log.n_bad == 1 and log.bad[0].line == 4
    gz = write_csv(tmp_path, rows, name="t.csv.gz")
    gz.write_bytes(gz.read_bytes()[:-100])
    log = CsvScans(gz, skip_bad=True)
    scans = list(log)
    assert 1000 < len(scans) < 1999 and log.n_bad == 2
    assert "truncated gzip file" in str(log.bad[-1])
    assert [s.stamp for s in scans[:4]] == [0.0, 1.0, 3.0, 4.0]


# -- format guessing -----------------------------------------------------------------

def test_guess_format(tmp_path):
    vp = tmp_path / "vp.csv"
    vp.write_text("odo,1,0.0,0.0\n")
    plain = write_csv(tmp_path, ["r0,angle_min,angle_increment"], name="r.csv")
    carmen = tmp_path / "robot.dat"
    carmen.write_text("# CARMEN\nODOM 0 0 0 0 0 0 0 h 0\n")
    unknown = tmp_path / "notes.dat"
    unknown.write_text("hello\n")
    assert ds.guess_format(vp) == "victoria-park"
    assert ds.guess_format(plain) == "csv"
    assert ds.guess_format(carmen) == "carmen"
    assert ds.guess_format(tmp_path) == "rosbag"
    with pytest.raises(ValueError, match="cannot tell the log format"):
        ds.guess_format(unknown)
    with pytest.raises(FileNotFoundError):
        ds.open(tmp_path / "missing.log")
    with pytest.raises(ValueError, match="unknown format 'gpx'"):
        ds.open(plain, format="gpx")
    with pytest.raises(ValueError, match="unexpected keyword argument 'topic'"):
        ds.open(plain, topic="/scan")


def test_loaders_share_one_interface():
    import importlib

    for name, (module, cls) in ds.FORMATS.items():
        loader = getattr(importlib.import_module(f"lidarfeat.datasets.{module}"), cls)
        assert issubclass(loader, ds.Dataset) and loader.format == name


def test_len_not_known_is_a_type_error(tmp_path):
    class Endless(ds.Dataset):
        format = "endless"

    with pytest.raises(TypeError, match="not known without reading"):
        len(Endless(tmp_path))
