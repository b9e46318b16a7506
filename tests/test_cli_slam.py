"""``lidarfeat slam``: the simulated drive by default, its outputs, and clear errors."""

import contextlib
import io
import re

import pytest

pytest.importorskip("gtsam", reason="lidarfeat slam needs the slam extra (gtsam)")

from lidarfeat.cli import main  # noqa: E402
from lidarfeat.tum import read_tum  # noqa: E402


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(argv)
    return status, out.getvalue(), err.getvalue()


def test_features_odometry_says_how_often_registration_failed():
    status, out, _ = _run(["slam", "-q", "--odometry", "features"])
    assert status == 0
    # The office corridor shows two or three features a scan: most registrations fail.
    failed = re.search(r"odometry features \(registration failed on (\d+) keyframes, placed on "
                       r"the previous step\)", out)
    assert failed and 50 < int(failed.group(1)) < 100


def test_default_run_writes_trajectory_landmarks_and_map(tmp_path):
    tum, lm, png = tmp_path / "t.tum", tmp_path / "lm.csv", tmp_path / "map.png"
    status, out, _ = _run(["slam", "-q", "-o", str(tum), "--landmarks", str(lm),
                           "--map", str(png)])
    assert status == 0
    assert out.startswith("simulated office drive: 100 keyframes, ")
    assert "loop closures" in out and "ATE" in out and "odometry alone" in out
    _, poses = read_tum(tum)
    assert poses.shape == (100, 3)
    assert lm.read_text().splitlines()[0] == "landmark,x,y,kind,cov_xx,cov_xy,cov_yy,observations"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lm.csv", "map.png", "t.tum"]


@pytest.mark.parametrize("argv, message", [
    (["--odometry", "gps"], "unknown odometry 'gps'"),
    (["--detector", "harris"], "unknown detector 'harris'"),
    (["--detector", "missing.txt"], "missing.txt: no such detections file"),
    (["--map", "m.xyz"], "unknown figure format"),
    (["-o", "/no/such/folder/t.tum"], "output folder"),
    (["--landmarks", "/"], "/: is a folder; give the name of a file to write"),
    (["-o", "TMP/t.tum", "--landmarks", "TMP/t.tum"], "TMP/t.tum: given for two outputs"),
    (["/no/such/log.log"], "no such file"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, argv, message):
    status, out, err = _run(["slam", "-q", *(a.replace("TMP", str(tmp_path)) for a in argv)])
    assert status == 2 and out == ""
    assert message.replace("TMP", str(tmp_path)) in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())


def test_log_odometry_that_is_the_reference_is_refused(data_dir):
    status, _, err = _run(["slam", "-q", str(data_dir / "aces-corrected.log.gz"),
                           "--odometry", "log"])
    assert status == 2 and "equals its reference poses" in err


def test_bad_config_key_is_named(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text("keyframe_distanse = 0.5\n")
    status, _, err = _run(["slam", "-q", "--config", str(cfg)])
    assert status == 2 and "keyframe_distanse" in err and "s.toml" in err


@pytest.mark.parametrize("line, message", [
    ("robust_k = -5", "SlamConfig.robust_k must be a finite number > 0, got -5"),
    ('keyframe_distance = "abc"', "SlamConfig.keyframe_distance must be a finite number"),
    ("merge_distance = -1", "SlamConfig.merge_distance must be a finite number >= 0"),
    ("confirm_observations = 0", "SlamConfig.confirm_observations must be an integer >= 1"),
    ("max_range = 0", "SlamConfig.max_range must be a number > 0 (inf for no limit)"),
    ('factor = "xyz"', "SlamConfig.factor must be one of 'point', 'bearing-range'"),
    ("features_odometry_sigma = [0.3, 0.3]",
     "SlamConfig.features_odometry_sigma must be three finite numbers > 0"),
])
def test_bad_top_level_values_name_the_file_and_field(tmp_path, line, message):
    cfg = tmp_path / "s.toml"
    cfg.write_text(line + "\n")
    status, out, err = _run(["slam", "-q", "--config", str(cfg)])
    assert status == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert f"{cfg}: the top level: {message}" in err
