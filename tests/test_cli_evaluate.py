"""``lidarfeat evaluate`` end to end on a small simulated CARMEN log."""

import json
import math
import re
import sys

import numpy as np
import pytest

import lidarfeat.datasets
import lidarfeat.evaluate.run
from lidarfeat import simulate
from lidarfeat.baselines import LineCornerDetector
from lidarfeat.cli import main
from lidarfeat.evaluate import evaluate_log, run_detector

N_SCANS = 16


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """A slow drive through a room with boxes and posts, as a 181-beam FLASER log."""
    box = simulate.polygon([(0, 0), (0.8, 0), (0.8, 0.6), (0, 0.6)])
    walls = np.concatenate([simulate.polygon([(-1, -4), (12, -4), (12, 4), (-1, 4)]),
                            box + (6.0, 1.5), box + (9.0, -2.5), box + (4.0, -3.0)])
    world = simulate.World(walls, [[7.5, -0.5, 0.2], [3.0, 2.5, 0.15]])
    rng = np.random.default_rng(0)
    lines = ["# simulated", "PARAM robot_frontlaser_offset 0.0 nohost 0"]
    for i, x in enumerate(np.linspace(0.0, 2.0, N_SCANS)):
        pose = (x, 0.1 * math.sin(i / 3), 0.02 * i)
        scan = simulate.scan(world, pose, resolution=math.radians(1.0), fov=math.pi,
                             range_max=80.0, rng=rng)
        ranges = np.full(scan.n_beams, 81.83)
        ranges[scan.beam] = scan.ranges
        fields = ["FLASER", str(scan.n_beams), *(f"{r:.3f}" for r in ranges),
                  *(f"{v:.6f}" for v in pose * 2), f"{i:.1f}", "sim", f"{i:.1f}"]
        lines.append(" ".join(fields))
    path = tmp_path_factory.mktemp("log") / "office.log"
    path.write_text("\n".join(lines) + "\n")
    return path, list(lidarfeat.datasets.open(path))


def keypoint_file(path, features):
    with open(path, "w") as f:
        f.write("# copy of line-corner\n")
        for i, feats in enumerate(features):
            f.write(f"S {i} {len(feats)} 1.0\n")
            for x, y in feats.xy:
                f.write(f"K {x:.9f} {y:.9f} extra\n")
    return path


def test_table_json_and_plot(log, tmp_path, capsys):
    path, scans = log
    feats, _ = run_detector(LineCornerDetector(), scans)
    ext = keypoint_file(tmp_path / "copy.txt", feats)
    out_json, out_png = tmp_path / "r.json", tmp_path / "r.png"
    status = main(["evaluate", str(path), "--detectors", f"line-corner,tree,{ext}",
                   "--json", str(out_json), "--plot", str(out_png), "--gaps", "1,5", "-q"])
    assert status == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0].split() == ["detector", "feat/scan", "us/scan", "rep", "1", "lift", "1",
                                "rep", "5", "lift", "5", "rms", "1"]
    assert [row.split()[0] for row in table[1:4]] == ["line-corner", "tree", "copy"]
    # 16 scans never come back to a place: the revisit measure says so in one line.
    assert table[4:] == ["revisit pairs (scans >= 100 apart, <= 50 per scan): "
                         "0 within 1.5 m, 0 within 3 m"]
    result = json.loads(out_json.read_text())
    assert result["log"] == "office.log" and result["scans"] == N_SCANS
    assert result["lidarfeat"] == lidarfeat.__version__ and result["input"] == str(path.resolve())
    assert result["config"]["scales"] == [0.2, 0.4, 0.8, 1.6]
    assert result["poses"] == "pose"
    lc = result["detectors"]["line-corner"]
    assert set(lc["repeatability"]) == {"1", "5"}
    assert set(lc["repeatability"]["1"]) == {"0.1", "0.2", "0.3", "0.5"}
    assert 0 < lc["chance"]["5"]["0.3"] < lc["repeatability"]["5"]["0.3"] <= 1
    assert lc["lift"]["5"]["0.3"] == pytest.approx(
        lc["repeatability"]["5"]["0.3"] / lc["chance"]["5"]["0.3"])
    assert lc["time_per_scan_us"] > 0 and lc["features_per_scan"] > 1
    assert set(lc["redetection_rms_m"]) == {"1", "5"}
    assert lc["revisit"]["pairs"] == {"1.5": 0, "3": 0}
    assert lc["revisit"]["repeatability"]["1.5"]["0.3"] is None
    assert result["protocol"]["revisit"] == {"radii_m": [1.5, 3.0], "min_gap": 100,
                                             "max_partners": 50}
    # The external copy of line-corner's features scores exactly the same, untimed.
    copy = result["detectors"]["copy"]
    assert copy["repeatability"] == lc["repeatability"]
    assert copy["time_per_scan_us"] is None
    assert set(result["tree_agreement"]) == {"line-corner", "copy"}
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*.tmp"))


def test_every_built_in_detector_runs(log, tmp_path, capsys):
    path, _ = log
    assert main(["evaluate", str(path), "--max-scans", "6", "--gaps", "1",
                 "--json", str(tmp_path / "r.json"), "-q"]) == 0
    result = json.loads((tmp_path / "r.json").read_text())
    assert list(result["detectors"]) == ["structure-tensor", "tree", "line-corner",
                                         "kanade-tomasi"]
    assert result["scans"] == 6 and result["log_scans"] == N_SCANS


def test_occlusion_switch(log, tmp_path):
    path, _ = log
    counts = {}
    for flag in ([], ["--no-occlusion"]):
        out = tmp_path / f"r{len(flag)}.json"
        assert main(["evaluate", str(path), "--detectors", "line-corner", "--gaps", "5",
                     "--json", str(out), "-q", *flag]) == 0
        result = json.loads(out.read_text())
        counts[bool(flag)] = result["detectors"]["line-corner"]["visible"]["5"]
        assert result["protocol"]["occlusion"] is not bool(flag)
    assert counts[True] >= counts[False] > 0


@pytest.mark.parametrize("args, message", [
    (["--detectors", "sift"], "unknown detector 'sift'"),
    (["--detectors", ""], "--detectors is empty"),
    (["--json", "/no/such/folder/r.json"], "output folder /no/such/folder does not exist"),
    (["--json", "TMP"], "TMP: is a folder; give the name of a file to write"),
    (["--trajectory", "TMP"], "TMP: is a folder, not a TUM trajectory"),
    (["--trajectory", "TMP/none.tum"], "none.tum: no such file or folder"),
    (["--plot", "r.xyz"], "unknown figure format '.xyz'"),
    (["--plot", "/no/such/folder/r.png"], "does not exist"),
    (["--json", "LOG"], "is the input file"),
    (["--scales", "0.2,-1"], "need positive numbers"),
    (["--map-scan", "99", "--plot", "PNG"], "--map-scan 99"),
])
def test_bad_arguments_exit_2(log, tmp_path, capsys, monkeypatch, args, message):
    path, _ = log
    args = [{"PNG": str(tmp_path / "m.png"), "LOG": str(path)}.get(a, a).replace(
        "TMP", str(tmp_path)) for a in args]
    monkeypatch.setattr(lidarfeat.evaluate.run, "run_detector", _must_not_run)
    assert main(["evaluate", str(path), "--gaps", "1", "-q", "--detectors", "tree", *args]) == 2
    assert message.replace("TMP", str(tmp_path)) in capsys.readouterr().err
    assert not (tmp_path / "m.png").exists()


def _must_not_run(*args, **kwargs):
    raise AssertionError("a detector ran before the arguments were checked")


def test_bad_detections_file_names_file_and_line(log, tmp_path, capsys):
    path, _ = log
    bad = tmp_path / "bad.txt"
    bad.write_text("S 0 1\nK 1.0 oops\n")
    assert main(["evaluate", str(path), "--detectors", str(bad), "-q"]) == 2
    assert f"{bad}:2: K line: y is not a number" in capsys.readouterr().err


def test_wrong_scan_count_is_reported_before_any_detector_runs(log, tmp_path, capsys,
                                                              monkeypatch):
    path, _ = log
    short = tmp_path / "short.txt"
    short.write_text("S 0 0\nS 1 0\n")
    monkeypatch.setattr(lidarfeat.evaluate.run, "run_detector", _must_not_run)
    assert main(["evaluate", str(path), "--detectors", f"tree,{short}", "-q"]) == 2
    assert f"short.txt: has keypoints for 2 scans but {path} has {N_SCANS}" in \
        capsys.readouterr().err


def test_missing_log(tmp_path, capsys):
    assert main(["evaluate", str(tmp_path / "none.log"), "-q"]) == 2
    assert "none.log" in capsys.readouterr().err


def test_table_fits_100_columns_with_every_detector_and_gap(log, tmp_path, capsys):
    path, _ = log
    out = tmp_path / "r.json"
    assert main(["evaluate", str(path), "--json", str(out), "-q"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert len(table) == 6 and max(len(line) for line in table) <= 100
    assert table[0].endswith("rep 10  lift 10  rms 1") and table[5].startswith("revisit")
    # What the table leaves out is in the JSON.
    d = json.loads(out.read_text())["detectors"]["structure-tensor"]
    assert set(d["chance"]) == {"1", "5", "10"} and "thinned" in d


def test_a_log_without_poses_says_so(tmp_path, capsys):
    rows = ["angle_min,angle_increment," + ",".join(f"r{i}" for i in range(90))]
    rows += ["-1.5,0.0349," + ",".join(["3.0"] * 90)] * 3
    csv = tmp_path / "scans.csv"
    csv.write_text("\n".join(rows) + "\n")
    assert main(["evaluate", str(csv), "--detectors", "tree", "-q"]) == 2
    err = capsys.readouterr().err
    assert f"{csv}: the log has no poses (neither reference poses nor odometry)" in err
    assert "odometry" in err and "has no odometry" not in err


def test_progress_bar_per_scan_inside_each_detector(log, capsys, monkeypatch):
    path, _ = log
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert main(["evaluate", str(path), "--detectors", "line-corner,tree", "--gaps", "1"]) == 0
    err = capsys.readouterr().err
    for i, name in enumerate(("line-corner", "tree")):
        assert re.search(rf"\r{name} \({i + 1}/2\): 100%.*\| {N_SCANS}/{N_SCANS} "
                         r"\[\d\d:\d\d<\d\d:\d\d", err), err
    assert "running" not in err  # the bars replace the line per detector


def test_progress_is_called_after_every_scan(log):
    _, scans = log
    calls = []
    evaluate_log(scans[:4], [LineCornerDetector()], gaps=(1,),
                 progress=lambda name, done, total: calls.append((name, done, total)))
    assert calls == [("line-corner", i, 4) for i in range(5)]


def test_revisit_radii_option(log, tmp_path, capsys):
    path, _ = log
    out = tmp_path / "r.json"
    assert main(["evaluate", str(path), "--detectors", "line-corner", "--gaps", "1",
                 "--revisit-radii", "none", "--json", str(out), "-q"]) == 0
    assert "revisit" not in capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["protocol"]["revisit"] is None
    assert "revisit" not in result["detectors"]["line-corner"]
    assert main(["evaluate", str(path), "--detectors", "line-corner", "--gaps", "1",
                 "--revisit-radii", "2.5", "--json", str(out), "-q"]) == 0
    assert "0 within 2.5 m" in capsys.readouterr().out
    assert json.loads(out.read_text())["detectors"]["line-corner"]["revisit"]["pairs"] == {
        "2.5": 0}
    assert main(["evaluate", str(path), "--revisit-radii", "0", "-q"]) == 2
    assert "--revisit-radii" in capsys.readouterr().err


def test_the_default_detectors_leave_out_one_whose_extra_is_missing(log, tmp_path, capsys,
                                                                    monkeypatch):
    # As on a core install: scikit-image, which the Kanade-Tomasi baseline needs, is absent.
    path, _ = log
    monkeypatch.setitem(sys.modules, "skimage", None)
    monkeypatch.setitem(sys.modules, "skimage.feature", None)
    out = tmp_path / "r.json"
    assert main(["evaluate", str(path), "--gaps", "1", "-q", "--json", str(out)]) == 0
    err = capsys.readouterr().err
    assert "kanade-tomasi left out: the Kanade-Tomasi baseline needs scikit-image" in err
    assert "lidarfeat[eval]" in err
    assert "kanade-tomasi" not in json.loads(out.read_text())["detectors"]
    # Asked for by name, it is an error.
    assert main(["evaluate", str(path), "--gaps", "1", "-q", "--detectors", "kanade-tomasi"]) == 2
    assert "needs scikit-image" in capsys.readouterr().err


@pytest.mark.parametrize("spec, message", [("missing.txt", "missing.txt: no such detections file"),
                                           ("TMP", "TMP: not a detections file")])
def test_a_detections_file_that_is_not_there_is_named(log, tmp_path, capsys, spec, message):
    path, _ = log
    spec = spec.replace("TMP", str(tmp_path))
    assert main(["evaluate", str(path), "-q", "--detectors", f"tree,{spec}"]) == 2
    assert message.replace("TMP", str(tmp_path)) in capsys.readouterr().err

