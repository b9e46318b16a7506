"""External detections files: parsing, validation, naming, and the peers' files."""


import numpy as np
import pytest

from lidarfeat import simulate
from lidarfeat.baselines import ExternalDetections, make_detector
from lidarfeat.baselines.external import detector_name, read_detections
from lidarfeat.evaluate import run_detector
from textfiles import write_text

GOOD = """# my detector, run 3
S 0 2 12.5 extra
K 1.0 2.0 0.4 7
K -3.5 4.25

S 1 0 10.0
# a comment between scans
S 2 1
K 0.5 0.5
T total_us=33.0
"""


def write(tmp_path, text, name="det.txt"):
    return write_text(tmp_path / name, text)


@pytest.mark.parametrize("name", ["det.txt", "det.txt.gz"])
def test_reads_plain_and_gzip(tmp_path, name):
    scans = read_detections(write(tmp_path, GOOD, name))
    assert [s.shape for s in scans] == [(2, 2), (0, 2), (1, 2)]
    np.testing.assert_array_equal(scans[0], [[1.0, 2.0], [-3.5, 4.25]])


@pytest.mark.parametrize("text, line, message", [
    ("K 1 2\n", 1, "K line before any S line"),
    ("S 0 2\nK 1 2\nS 1 0\n", 1, "announces 2 keypoints but has 1"),
    ("S 0 1\nK 1 2\nK 3 4\n", 3, "announces 1 keypoints but has more"),
    ("S 0 1\nK 1 2\n", None, None),
    ("S 0 1\nK 1.0 abc\n", 2, "y is not a number: 'abc'"),
    ("S 0 1\nK 1.0 nan\n", 2, "y is not finite"),
    ("S 0 1\nK 1.0\n", 2, "K line needs"),
    ("S 1 0\n", 1, "scan index 1 out of order: expected 0"),
    ("S 0 0\nS 0 0\n", 2, "scan index 0 out of order: expected 1"),
    ("S 0 -1\n", 1, "keypoint count must be >= 0"),
    ("S 0 two\n", 1, "keypoint count is not an integer"),
    ("S 0\n", 1, "S line needs"),
    ("S 0 0\n1.0 2.0\n", 2, "expected a record tag"),
])
def test_bad_lines_name_file_and_line(tmp_path, text, line, message):
    path = write(tmp_path, text)
    if message is None:
        assert len(read_detections(path)) == 1
        return
    with pytest.raises(ValueError) as err:
        read_detections(path)
    assert str(err.value).startswith(f"{path}:{line}: ")
    assert message in str(err.value)


def test_detector_name_keeps_dotted_parameters():
    assert detector_name("intel_falko_a0.3_br4.txt.gz") == "intel_falko_a0.3_br4"
    assert detector_name("/x/y/flirt.kp") == "flirt"
    assert detector_name("noext") == "noext"


def test_detector_interface_in_file_order(tmp_path):
    det = ExternalDetections(write(tmp_path, GOOD, "mine.txt"))
    assert det.name == "mine" and len(det) == 3
    scan = simulate.square_room_scan()
    assert [len(det.detect(scan)) for _ in range(3)] == [2, 0, 1]
    with pytest.raises(IndexError, match="has 3 scans, no scan 3"):
        det.detect(scan)
    det.rewind()
    f = det.detect(scan)
    assert f.kind.tolist() == ["keypoint", "keypoint"]


def test_scan_count_must_match_the_log(tmp_path):
    path = write(tmp_path, GOOD)
    det = make_detector(str(path))
    scan = simulate.square_room_scan()
    with pytest.raises(ValueError, match="keypoints for 3 scans but the log has 2"):
        run_detector(det, [scan, scan])
    feats, seconds = run_detector(det, [scan, scan], log_scans=3)
    assert [len(f) for f in feats] == [2, 0] and np.isnan(seconds).all()


def test_missing_file_is_named_as_a_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="absent.txt: no such detections file"):
        make_detector(str(tmp_path / "absent.txt"))
    with pytest.raises(ValueError, match="unknown detector 'harris'"):
        make_detector("harris")


def test_peer_files_parse(peers_dir):
    counts = {"intel": 910, "csail": 406, "aces": 440}
    for path in sorted(peers_dir.glob("*.txt.gz")):
        det = ExternalDetections(path)
        assert len(det) == counts[path.name.split("_")[0]], path.name
