"""Victoria Park: range words, vehicle model, the CSV slice and the .mat files."""

import math

import numpy as np
import pytest
import scipy.io

import lidarfeat.datasets as ds
from lidarfeat.datasets import FormatError
from lidarfeat.datasets.victoria_park import DeadReckoning, VictoriaPark, decode_ranges

L, H, A, B = 2.83, 0.76, 0.95, 0.5


def laser_row(t_ms, words):
    return f'laser,{t_ms},"[{", ".join(str(w) for w in words)}]"'


def odo_row(t_ms, speed, steering):
    return f"odo,{t_ms},{steering},{speed}"  # the slice's order: steering, then speed


def write_csv(tmp_path, rows, name="vp.csv"):
    path = tmp_path / name
    path.write_text("".join(r + "\n" for r in rows))
    return path


def reference_laser_pose(samples, t):
    """Independent fine-step integration of the Guivant-Nebot model up to time t (s)."""
    x = y = phi = 0.0
    now = min(samples[0][0], t)
    controls = [(0.0, 0.0, now)] + [(v, s, ts) for ts, v, s in samples]
    for (v, s, t0), (_, _, t1) in zip(controls, controls[1:] + [(0, 0, t)]):
        t1 = min(t1, t)
        steps = 200
        dt = max(t1 - t0, 0.0) / steps
        vc = v / (1 - math.tan(s) * H / L)
        for _ in range(steps):
            x += dt * vc * math.cos(phi)
            y += dt * vc * math.sin(phi)
            phi += dt * vc * math.tan(s) / L
    return np.array([x + (L + A) * math.cos(phi) - B * math.sin(phi),
                     y + (L + A) * math.sin(phi) + B * math.cos(phi), phi])


def test_decode_masks_flags_and_gives_metres():
    np.testing.assert_allclose(decode_ranges([0, 100, 0xE000 | 250, 8191]), [0, 1.0, 2.5, 81.91])
    for bad in ([1.5], [-1], [70000], [np.nan], [np.inf]):
        with pytest.raises(ValueError, match="not a uint16 range word"):
            decode_ranges(bad)


def test_csv_scan_geometry_and_no_return(tmp_path):
    words = [500] * 361
    words[0], words[10], words[20], words[30] = 8001, 8000, 8191, 0x4000 | 300
    path = write_csv(tmp_path, [laser_row(2500, words)])
    (scan,) = list(VictoriaPark(path))
    assert scan.n_beams == 361 and scan.stamp == 2.5
    assert 0 not in scan.beam and 20 not in scan.beam  # above 8000 cm: no return
    assert scan.ranges[list(scan.beam).index(10)] == 80.0
    assert scan.ranges[list(scan.beam).index(30)] == 3.0
    assert math.isclose(math.degrees(scan.angle_min), -90.0)
    assert math.isclose(math.degrees(scan.angle_max), 90.0)
    assert math.isclose(math.degrees(scan.angle_increment), 0.5)


def test_csv_odometry_follows_the_vehicle_model(tmp_path):
    samples = [(1.0 + 0.025 * k, 3.0, 0.2 * math.sin(0.05 * k)) for k in range(120)]
    rows = [laser_row(900, [500] * 361)]
    for i, (t, v, s) in enumerate(samples):
        rows.append(odo_row(round(t * 1000), v, s))
        if i % 30 == 29:
            rows.append(laser_row(round(t * 1000) + 10, [500] * 361))
    scans = list(VictoriaPark(write_csv(tmp_path, rows)))
    assert len(scans) == 5
    np.testing.assert_allclose(scans[0].odometry, [L + A, B, 0.0])  # at rest before driving
    for scan in scans[1:]:
        ref = reference_laser_pose([s for s in samples if s[0] <= scan.stamp], scan.stamp)
        np.testing.assert_allclose(scan.odometry, ref, atol=1e-4)
    assert scans[-1].odometry[0] > 8.0  # about 3 s at 3 m/s


def test_dead_reckoning_turns_left_with_positive_steering():
    dr = DeadReckoning()
    dr.update(0.0, speed=2.0, steering=0.3)
    assert dr.laser_pose(1.0)[2] > 0


def test_mat_form_with_dead_reckoning_next_to_it(tmp_path):
    laser = np.full((4, 361), 1000, dtype=np.uint16)
    laser[2, 5] = 8191
    scipy.io.savemat(tmp_path / "aa3_lsr2.mat", {"LASER": laser,
                                                 "TLsr": np.array([[1000], [1500], [2000], [2500]],
                                                                  dtype=np.uint32)})
    t = np.arange(1000, 2600, 25, dtype=np.int32)
    scipy.io.savemat(tmp_path / "aa3_dr.mat", {"time": t[:, None], "speed": np.full((t.size, 1), 2.0),
                                               "steering": np.zeros((t.size, 1))})
    log = ds.open(tmp_path / "aa3_lsr2.mat")
    assert isinstance(log, VictoriaPark) and len(log) == 4
    scans = list(log)
    assert [s.stamp for s in scans] == [1.0, 1.5, 2.0, 2.5]
    assert 5 not in scans[2].beam and len(scans[2]) == 360
    np.testing.assert_allclose([s.odometry[0] for s in scans], [3.78, 4.78, 5.78, 6.78], atol=1e-9)
    # without dead reckoning: no odometry
    (tmp_path / "aa3_dr.mat").unlink()
    assert all(s.odometry is None for s in VictoriaPark(tmp_path / "aa3_lsr2.mat"))


# -- bad input -----------------------------------------------------------------------

BAD_ROWS = [
    (laser_row(100, [500] * 360), "laser: expected 361 ranges, got 360"),
    (laser_row(100, [500] * 360 + ["5x0"]), "'5x0' (item 361) is not a number"),
    (laser_row(100, [500] * 360 + ["nan"]), "beam 360: nan is not a uint16"),
    (laser_row(100, [500] * 360 + ["inf"]), "beam 360: inf is not a uint16"),
    (laser_row(100, [500] * 360 + [-5]), "beam 360: -5 is not a uint16"),
    ("laser,100", "laser: expected a time and values"),
    ('laser,100,"[1, 2, 3', 'expected the ranges as'),
    ("odo,100,0.1", "odo: expected finite steering and speed"),
    ("odo,abc,0.1,2.0", "odo time (ms): 'abc' (item 1) is not a number"),
    ("odo,100,nan,2.0", "odo: expected finite steering and speed"),
    ("gps,100,1,2", "row type 'gps'"),
]


@pytest.mark.parametrize("row, message", BAD_ROWS, ids=[m for _, m in BAD_ROWS])
def test_csv_bad_rows(tmp_path, row, message):
    path = write_csv(tmp_path, [laser_row(50, [500] * 361), row])
    with pytest.raises(FormatError) as info:
        list(VictoriaPark(path))
    assert info.value.line == 2 and message in str(info.value)


def test_csv_time_going_back_and_empty_file(tmp_path):
    path = write_csv(tmp_path, [odo_row(200, 1.0, 0.0), odo_row(100, 1.0, 0.0)])
    with pytest.raises(FormatError, match="goes back"):
        list(VictoriaPark(path))
    with pytest.raises(FormatError, match="empty file"):
        list(VictoriaPark(write_csv(tmp_path, [], name="empty.csv")))


def test_csv_truncated_last_row_and_skip_bad(tmp_path):
    rows = [laser_row(100 * i, [500] * 361) for i in range(4)]
    path = tmp_path / "vp.csv"
    text = "\n".join(rows)
    path.write_text(text[: len(text) - 700])  # cut inside the last row
    with pytest.raises(FormatError, match=":4: laser"):
        list(VictoriaPark(path))
    log = VictoriaPark(path, skip_bad=True)
    assert [s.stamp for s in log] == [0.0, 0.1, 0.2] and log.n_bad == 1


def test_mat_bad_layout(tmp_path):
    p = tmp_path / "aa3_lsr2.mat"
    scipy.io.savemat(p, {"LASER": np.zeros((3, 180), dtype=np.uint16), "TLsr": np.zeros((3, 1))})
    with pytest.raises(FormatError, match="expected N x 361"):
        list(VictoriaPark(p))
    scipy.io.savemat(p, {"LASER": np.zeros((3, 361), dtype=np.uint16)})
    with pytest.raises(FormatError, match="missing MATLAB variable.*TLsr"):
        list(VictoriaPark(p))
    scipy.io.savemat(p, {"LASER": np.zeros((3, 361), dtype=np.uint16), "TLsr": np.zeros((2, 1))})
    with pytest.raises(FormatError, match="2 times for 3 scans"):
        list(VictoriaPark(p))
    p.write_bytes(b"not a mat file at all")
    with pytest.raises(FormatError, match="cannot read as a MATLAB file"):
        list(VictoriaPark(p))


# -- real data -----------------------------------------------------------------------

def test_real_csv_slice(data_dir):
    log = ds.open(data_dir / "victoria-park" / "vp_first106_scans.csv")
    assert isinstance(log, VictoriaPark) and len(log) == 106
    scans = list(log)
    assert len(scans) == 106 and scans[0].stamp == 21.819 and scans[-1].stamp == 44.25
    assert all(s.n_beams == 361 and s.odometry is not None for s in scans)
    assert np.all(np.diff([s.stamp for s in scans]) > 0)
    # the car drives forward about 20 m over these 22 s
    assert 15.0 < scans[-1].odometry[0] - scans[0].odometry[0] < 30.0
    assert all(len(s) > 0 and s.ranges.max() <= 80.0 for s in scans)


def test_real_csv_and_mat_forms_agree(data_dir, tmp_path):
    """The slice as an aa3_lsr2.mat next to the real aa3_dr.mat gives the same scans."""
    rows = [line.split(",", 2) for line in
            (data_dir / "victoria-park" / "vp_first106_scans.csv").read_text().splitlines()
            if line.startswith("laser")]
    words = np.array([[int(v) for v in r[2].strip('"[]').split(",")] for r in rows], np.uint16)
    times = np.array([[int(r[1])] for r in rows], dtype=np.uint32)
    scipy.io.savemat(tmp_path / "aa3_lsr2.mat", {"LASER": words, "TLsr": times})
    from_mat = list(VictoriaPark(tmp_path / "aa3_lsr2.mat",
                                 dead_reckoning=data_dir / "victoria-park" / "aa3_dr.mat"))
    from_csv = list(VictoriaPark(data_dir / "victoria-park" / "vp_first106_scans.csv"))
    assert len(from_mat) == len(from_csv) == 106
    for a, b in zip(from_mat, from_csv):
        assert a.stamp == b.stamp and a.n_beams == b.n_beams
        np.testing.assert_array_equal(a.ranges, b.ranges)
        np.testing.assert_array_equal(a.beam, b.beam)
        np.testing.assert_allclose(a.odometry, b.odometry, atol=1e-5)
