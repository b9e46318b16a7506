"""``lidarfeat extract``: output formats, bad input, atomicity, workers, config."""

import csv
import gzip
import io
import json
import math
import multiprocessing
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import lidarfeat
import lidarfeat.datasets as ds
from lidarfeat.cli import main


def room_ranges(x, y, theta, n=180, half=(4.0, 3.0)):
    """Ranges from (x, y, theta) to the walls of a rectangular room, "fov/n" bearings."""
    bearings = theta - math.pi / 2 + math.pi * np.arange(n) / n
    c, s = np.cos(bearings), np.sin(bearings)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half[0] - x) / c, (-half[0] - x) / c)
        ty = np.where(s > 0, (half[1] - y) / s, (-half[1] - y) / s)
    return np.minimum(np.abs(tx), np.abs(ty))


def room_log(path, n_scans=12, bad_lines=(), gz=False, blind=()):
    """A CARMEN log of a sensor moving in a room; the scans in `blind` see nothing."""
    lines = ["PARAM robot_frontlaser_offset 0.0 nohost 0"]
    for i in range(n_scans):
        x, y, th = 0.1 * i, -0.05 * i, 0.3 + 0.02 * i
        r = np.zeros(180) if i in blind else np.round(room_ranges(x, y, th), 3)
        pose = f"{x} {y} {th}"
        line = f"FLASER 180 {' '.join(map(str, r))} {pose} {pose} {i * 0.5} host {i * 0.5}"
        lines.append("FLASER 180 1.0 bad" if i in bad_lines else line)
    text = "".join(line + "\n" for line in lines)
    if gz:
        with gzip.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    return path


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    return room_log(tmp_path_factory.mktemp("logs") / "room.log")


def expected(path, every=1):
    scans = list(ds.open(path))[::every]
    return [(i * every, s.stamp, lidarfeat.extract(s)) for i, s in enumerate(scans)]


def read_csv(text):
    return list(csv.DictReader(io.StringIO(text)))


def fail_on(monkeypatch, is_bad, exc):
    """Make the detector raise `exc` on the scans `is_bad` picks: lidarfeat.extract on such
    a scan, and lidarfeat.extract_many on a batch that holds one, as a real failure would."""
    real_one, real_many = lidarfeat.extract, lidarfeat.extract_many

    def one(scan, config=None):
        if is_bad(scan):
            raise exc
        return real_one(scan, config)

    def many(scans, config=None, **options):
        scans = list(scans)
        if any(map(is_bad, scans)):
            raise exc
        return real_many(scans, config, **options)

    monkeypatch.setattr(lidarfeat, "extract", one)
    monkeypatch.setattr(lidarfeat, "extract_many", many)


def test_csv_output_matches_the_library(tmp_path, log, capsys):
    out = tmp_path / "f.csv"
    assert main(["extract", str(log), "-o", str(out), "--quiet"]) == 0
    rows = read_csv(out.read_text())
    want = [(i, t, f) for i, t, f in expected(log) for _ in range(len(f))]
    assert len(rows) == len(want) > 0
    k = 0
    for i, stamp, f in expected(log):
        for j in range(len(f)):
            r = rows[k]
            k += 1
            assert int(r["scan"]) == i and float(r["stamp"]) == stamp and r["kind"] == f.kind[j]
            assert np.abs([float(r["x"]) - f.xy[j, 0], float(r["y"]) - f.xy[j, 1]]).max() <= 5e-5
            assert float(r["cov_xy"]) == pytest.approx(f.cov[j, 0, 1], rel=5e-3)
    assert capsys.readouterr().err == ""  # --quiet


def test_stdout_without_output_and_summary(log, capsys):
    assert main(["extract", str(log)]) == 0
    captured = capsys.readouterr()
    rows = read_csv(captured.out)
    assert len(rows) == sum(len(f) for _, _, f in expected(log))
    assert "12 scans" in captured.err and "\r" not in captured.err  # no progress when piped


@pytest.mark.parametrize("suffix", [".jsonl", ".npz", ".parquet"])
def test_other_formats_hold_the_same_features(tmp_path, log, suffix):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    out = tmp_path / f"f{suffix}"
    assert main(["extract", str(log), "-o", str(out), "-q"]) == 0
    want = np.concatenate([f.xy for _, _, f in expected(log)])
    if suffix == ".jsonl":
        got = [[g["x"], g["y"]] for line in out.read_text().splitlines()
               for g in json.loads(line)["features"]]
        np.testing.assert_allclose(np.asarray(got), want, rtol=0, atol=5e-5)  # 0.1 mm
        return
    if suffix == ".npz":
        got = np.load(out)["xy"]
    else:
        import pyarrow.parquet as pq
        t = pq.read_table(out).to_pydict()
        got = np.column_stack((t["x"], t["y"]))
    np.testing.assert_array_equal(np.asarray(got), want)


def test_every_keeps_original_indices(tmp_path, log):
    out = tmp_path / "f.jsonl"
    assert main(["extract", str(log), "-o", str(out), "--every", "5", "-q"]) == 0
    assert [json.loads(x)["scan"] for x in out.read_text().splitlines()] == [0, 5, 10]


def test_workers_give_identical_output(tmp_path):
    log = room_log(tmp_path / "long.log", n_scans=60)
    one, two = tmp_path / "one.csv", tmp_path / "two.csv"
    assert main(["extract", str(log), "-o", str(one), "-q"]) == 0
    assert main(["extract", str(log), "-o", str(two), "-q", "--workers", "2"]) == 0
    assert one.read_bytes() == two.read_bytes() and len(one.read_text().splitlines()) > 60


def test_bad_record_exit_2_names_file_and_line_and_writes_nothing(tmp_path, capsys):
    log = room_log(tmp_path / "bad.log", bad_lines=(4,))
    out = tmp_path / "f.csv"
    assert main(["extract", str(log), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    # the error is the last line; a note on how the log was read may come before it
    assert err.splitlines()[-1].startswith(f"lidarfeat: error: {log}:6: FLASER: ")
    assert "Traceback" not in err and os.listdir(tmp_path) == ["bad.log"]


def test_bad_record_keeps_existing_output(tmp_path, log):
    out = tmp_path / "f.csv"
    out.write_text("old\n")
    bad = room_log(tmp_path / "bad.log", bad_lines=(8,))
    assert main(["extract", str(bad), "-o", str(out), "-q"]) == 2
    assert out.read_text() == "old\n" and sorted(os.listdir(tmp_path)) == ["bad.log", "f.csv"]


def test_skip_bad_keeps_every_good_scan(tmp_path, capsys):
    log = room_log(tmp_path / "bad.log", bad_lines=(2, 7))
    out = tmp_path / "f.jsonl"
    assert main(["extract", str(log), "-o", str(out), "--skip-bad"]) == 0
    assert len(out.read_text().splitlines()) == 10
    err = capsys.readouterr().err
    assert "skipped 2 bad record(s)" in err and f"{log}:4: FLASER" in err and f"{log}:9:" in err


def test_truncated_gzip(tmp_path, capsys):
    log = room_log(tmp_path / "t.log.gz", n_scans=150, gz=True)
    log.write_bytes(log.read_bytes()[:-200])
    assert main(["extract", str(log), "-o", str(tmp_path / "f.csv")]) == 2
    assert "truncated gzip file" in capsys.readouterr().err
    assert not (tmp_path / "f.csv").exists()
    assert main(["extract", str(log), "-o", str(tmp_path / "f.csv"), "--skip-bad", "-q"]) == 0
    assert "truncated gzip file" in capsys.readouterr().err
    assert (tmp_path / "f.csv").exists()


def test_failure_mid_run_leaves_no_output(tmp_path, log, monkeypatch, capsys):
    out = tmp_path / "f.npz"
    out.write_bytes(b"previous")
    fail_on(monkeypatch, lambda scan: scan.stamp == 2 * 0.5, RuntimeError("detector bug"))
    assert main(["extract", str(log), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "scan 2: extract failed: RuntimeError: detector bug" in err and "--skip-bad" in err
    assert out.read_bytes() == b"previous" and os.listdir(tmp_path) == ["f.npz"]


def test_interrupt_leaves_no_output(tmp_path, log, monkeypatch, capsys):
    fail_on(monkeypatch, lambda scan: True, KeyboardInterrupt())
    assert main(["extract", str(log), "-o", str(tmp_path / "f.csv")]) == 130
    assert os.listdir(tmp_path) == [] and "interrupted" in capsys.readouterr().err


def test_config_file(tmp_path, log, capsys):
    strict = tmp_path / "strict.toml"
    strict.write_text("min_isotropy = 0.49\nscales = [0.4]\n")
    out = tmp_path / "f.jsonl"
    assert main(["extract", str(log), "-o", str(out), "--config", str(strict), "-q"]) == 0
    config = lidarfeat.Config(min_isotropy=0.49, scales=(0.4,))
    want = [len(lidarfeat.extract(s, config)) for s in ds.open(log)]
    assert [len(json.loads(x)["features"]) for x in out.read_text().splitlines()] == want
    typo = tmp_path / "typo.toml"
    typo.write_text("min_strenght = 0.1\n")
    assert main(["extract", str(log), "-o", str(out), "--config", str(typo)]) == 2
    assert "unknown config key(s) 'min_strenght'" in capsys.readouterr().err
    broken = tmp_path / "broken.toml"
    broken.write_text("min_isotropy = \n")
    assert main(["extract", str(log), "--config", str(broken)]) == 2
    assert "invalid TOML" in capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    (["-o", "f.xlsx"], "unknown output format '.xlsx'"),
    (["-o", "missing/f.csv"], "does not exist"),
    (["--topic", "/scan"], "apply to ROS bag inputs only"),
    (["--format", "npz"], "not a readable .npz archive"),
])
def test_usage_errors_exit_2(tmp_path, log, capsys, monkeypatch, extra, message):
    monkeypatch.chdir(tmp_path)
    assert main(["extract", str(log), *extra]) == 2
    assert message in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_missing_input(tmp_path, capsys):
    assert main(["extract", str(tmp_path / "none.log")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_real_log(data_dir, tmp_path):
    out = tmp_path / "seattle.csv"
    assert main(["extract", str(data_dir / "seattle-corrected.log.gz"), "-o", str(out),
                 "--every", "8", "-q"]) == 0
    rows = read_csv(out.read_text())
    assert len(rows) > 0 and {int(r["scan"]) % 8 for r in rows} == {0}
    assert all(math.hypot(float(r["x"]), float(r["y"])) < 81.83 for r in rows)


def test_progress_bar_on_a_terminal(tmp_path, log, capsys, monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert main(["extract", str(log), "-o", str(tmp_path / "f.csv")]) == 0
    err = capsys.readouterr().err
    # tqdm's bar: count, elapsed<remaining (the ETA) and rate.
    assert re.search(r"\rextract: 100%.*\| 12/12 \[\d\d:\d\d<\d\d:\d\d, +[\d.]+scan/s\]", err)
    assert re.search(r"\rextract: +\d+%.*\| \d+/12 \[", err)
    assert main(["extract", str(log), "-o", str(tmp_path / "f.csv"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_output_equal_to_the_input_is_refused(tmp_path, log, capsys):
    copy = tmp_path / "room.csv"
    copy.write_bytes(log.read_bytes())
    link = tmp_path / "link.csv"
    link.symlink_to(copy)
    for out in (copy, tmp_path / "sub" / ".." / "room.csv", link, log):
        (tmp_path / "sub").mkdir(exist_ok=True)
        source = log if out == log else copy
        assert main(["extract", str(source), "--format", "carmen", "-o", str(out)]) == 2
        assert "is the input file" in capsys.readouterr().err
    assert copy.read_bytes() == log.read_bytes()


def test_sidecar_equal_to_the_input_is_refused(tmp_path, log, capsys):
    target = tmp_path / "f.csv.meta.json"
    target.write_bytes(log.read_bytes())
    assert main(["extract", str(target), "--format", "carmen", "-o",
                 str(tmp_path / "f.csv")]) == 2
    assert "is the input file" in capsys.readouterr().err


def test_an_existing_output_and_its_sidecar_are_replaced(tmp_path, log):
    out = tmp_path / "f.csv"
    out.write_text("old\n")
    (tmp_path / "f.csv.meta.json").write_text("{}")
    assert main(["extract", str(log), "-o", str(out), "-q"]) == 0
    assert out.read_text().startswith("scan,stamp,")
    assert json.loads((tmp_path / "f.csv.meta.json").read_text())["n_scans"] == 12


def test_sidecar_has_provenance_and_every_scan_even_without_features(tmp_path):
    log = room_log(tmp_path / "room.log", blind={3})
    out = tmp_path / "f.csv"
    assert main(["extract", str(log), "-o", str(out), "-q", "--sparse-objects"]) == 0
    meta = json.loads((tmp_path / "f.csv.meta.json").read_text())
    assert meta["lidarfeat"] == lidarfeat.__version__ and meta["input"] == str(log.resolve())
    assert meta["config"]["sparse_objects"] is True and meta["frame"] == "sensor"
    assert meta["config"]["scales"] == [0.2, 0.4, 0.8, 1.6]
    assert meta["scans"]["scan"] == list(range(12)) and meta["scans"]["n_features"][3] == 0
    rows = read_csv(out.read_text())
    assert {int(r["scan"]) for r in rows} == set(range(12)) - {3}
    assert [sum(int(r["scan"]) == i for r in rows) for i in range(12)] == \
        meta["scans"]["n_features"]


def test_start_and_max_scans_keep_log_indices(tmp_path, log):
    out = tmp_path / "f.jsonl"
    assert main(["extract", str(log), "-o", str(out), "-q", "--start", "3",
                 "--max-scans", "4", "--every", "2"]) == 0
    assert [json.loads(x)["scan"] for x in out.read_text().splitlines()] == [3, 5, 7, 9]
    meta = json.loads((tmp_path / "f.jsonl.meta.json").read_text())
    assert meta["options"]["start"] == 3 and meta["options"]["max_scans"] == 4


@pytest.mark.parametrize("extra, message", [
    (["--start", "12"], "--start 12: "),
    (["--start", "-1"], "--start must be >= 0"),
    (["--max-scans", "0"], "must be >= 1"),
    (["--scales", "0.2,0"], "need positive numbers"),
    (["--sigma-r", "nan"], "must be finite"),
])
def test_bad_selection_or_parameters_exit_2(tmp_path, log, capsys, extra, message):
    assert main(["extract", str(log), "-o", str(tmp_path / "f.csv"), *extra]) == 2
    assert message in capsys.readouterr().err and os.listdir(tmp_path) == []


def test_config_on_the_command_line_overrides_the_file(tmp_path, log):
    toml = tmp_path / "c.toml"
    toml.write_text("min_isotropy = 0.49\nscales = [0.4]\n")
    out = tmp_path / "f.jsonl"
    assert main(["extract", str(log), "-o", str(out), "-q", "--config", str(toml),
                 "--scales", "0.4,0.8", "--sparse-objects"]) == 0
    config = lidarfeat.Config(min_isotropy=0.49, scales=(0.4, 0.8), sparse_objects=True)
    want = [len(lidarfeat.extract(s, config)) for s in ds.open(log)]
    assert [len(json.loads(x)["features"]) for x in out.read_text().splitlines()] == want
    meta = json.loads((tmp_path / "f.jsonl.meta.json").read_text())
    assert meta["config"]["scales"] == [0.4, 0.8] and meta["config"]["min_isotropy"] == 0.49


def test_min_information_on_the_command_line(tmp_path, log):
    # So high that it drops every corner of the room: the counts show the flag was read.
    out = tmp_path / "f.jsonl"
    assert main(["extract", str(log), "-o", str(out), "-q", "--min-information", "1e9"]) == 0
    config = lidarfeat.Config(min_information=1e9)
    want = [len(lidarfeat.extract(s, config)) for s in ds.open(log)]
    got = [len(json.loads(x)["features"]) for x in out.read_text().splitlines()]
    assert got == want and sum(got) < sum(len(f) for _, _, f in expected(log))
    assert json.loads((tmp_path / "f.jsonl.meta.json").read_text())["config"][
        "min_information"] == 1e9


def test_frame_world(tmp_path, log):
    out = tmp_path / "f.csv"
    assert main(["extract", str(log), "-o", str(out), "-q", "--frame", "world"]) == 0
    rows = read_csv(out.read_text())
    scans = list(ds.open(log))
    for r in rows:
        pose = scans[int(r["scan"])].pose
        assert [float(r["pose_x"]), float(r["pose_y"]), float(r["pose_theta"])] == \
            pytest.approx(pose.tolist(), abs=1e-6)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        x, y = float(r["x"]), float(r["y"])
        assert float(r["x_world"]) == pytest.approx(pose[0] + c * x - s * y, abs=2e-4)
        assert float(r["y_world"]) == pytest.approx(pose[1] + s * x + c * y, abs=2e-4)
    meta = json.loads((tmp_path / "f.csv.meta.json").read_text())
    assert meta["frame"] == "world" and len(meta["scans"]["pose_x"]) == 12


def test_frame_world_needs_poses(tmp_path, capsys):
    rows = ["angle_min,angle_increment," + ",".join(f"r{i}" for i in range(90))]
    rows += ["-1.5,0.0349," + ",".join(["3.0"] * 90)] * 3
    log = tmp_path / "scans.csv"
    log.write_text("\n".join(rows) + "\n")
    out = tmp_path / "f.csv"
    assert main(["extract", str(log), "-o", str(out), "--frame", "world"]) == 2
    err = capsys.readouterr().err
    assert f"{log}: scan 0 has no reference pose; --frame world needs a log with poses" in err
    assert not out.exists()


@pytest.mark.parametrize("workers", ["1", "2"])
def test_skip_bad_skips_a_scan_the_detector_fails_on(tmp_path, monkeypatch, capsys, workers):
    log = room_log(tmp_path / "long.log", n_scans=40)
    fail_on(monkeypatch, lambda scan: scan.stamp == 25 * 0.5,
            ZeroDivisionError("float division by zero"))
    out = tmp_path / "f.csv"
    assert main(["extract", str(log), "-o", str(out), "--workers", workers]) == 1
    assert multiprocessing.active_children() == []  # the pool stopped with the run
    err = capsys.readouterr().err
    assert "scan 25: extract failed: ZeroDivisionError: float division by zero" in err
    assert "--skip-bad" in err and not out.exists()
    assert main(["extract", str(log), "-o", str(out), "--workers", workers, "--skip-bad"]) == 0
    err = capsys.readouterr().err
    assert "skipped 1 scan(s) the detector failed on:\n  scan 25: extract failed: " \
           "ZeroDivisionError: float division by zero" in err
    assert "39 scans" in err
    rows = read_csv(out.read_text())
    meta = json.loads((tmp_path / "f.csv.meta.json").read_text())
    assert meta["scans"]["scan"] == [i for i in range(40) if i != 25]
    assert sum(meta["scans"]["n_features"]) == len(rows) > 0
    assert {int(r["scan"]) for r in rows} <= set(meta["scans"]["scan"])
    assert meta["skipped"] == [{"scan": 25, "reason": "extract failed: ZeroDivisionError: "
                                                      "float division by zero"}]


def test_help_has_examples(capsys):
    assert main(["extract", "--help"]) == 0
    out = capsys.readouterr().out
    assert "examples:\n  lidarfeat extract intel.log.gz -o intel.csv" in out
    assert "--sparse-objects" in out and "--max-scans" in out and "--start" in out


def test_a_log_that_fails_before_its_first_scan_writes_nothing_to_standard_output(tmp_path):
    # In a process of its own: what a stream buffered reaches the terminal at exit.
    bad = tmp_path / "notes.log"
    bad.write_text("hello\nworld\n")
    done = subprocess.run([sys.executable, "-m", "lidarfeat", "extract", str(bad)],
                          capture_output=True, timeout=120, check=False)
    assert done.returncode == 2 and b"notes.log:1:" in done.stderr
    assert done.stdout == b""


def test_a_reader_that_closes_standard_output_early_ends_it_with_success(data_dir):
    # `lidarfeat extract LOG | head -1`: Intel's rows are far more than a pipe holds.
    child = subprocess.Popen([sys.executable, "-m", "lidarfeat", "extract",
                              str(data_dir / "intel-corrected.log.gz"), "-q"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert child.stdout.readline().startswith(b"scan,stamp,x,y")
    child.stdout.close()
    assert child.wait(timeout=300) == 0
    assert child.stderr.read() == b""


@pytest.mark.parametrize("argv, line", [
    (["extract", "x.log", "--min-isotropy", "-1"],
     "lidarfeat extract: error: argument --min-isotropy: must be >= 0, got -1"),
    (["extract"], "lidarfeat extract: error: the following arguments are required: input"),
    (["nosuchcommand"], "lidarfeat: error: argument COMMAND: invalid choice: 'nosuchcommand'"),
    (["slam", "--bogus"], "lidarfeat slam: error: unrecognized arguments: --bogus"),
])
def test_a_usage_error_is_one_line_with_the_way_to_help(capsys, argv, line):
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(line) and lines[0].endswith("--help')")


def test_a_log_without_scans_is_an_error_and_writes_nothing(tmp_path, capsys):
    # Odometry and parameters only: the wrong file far more often than an empty log.
    log = tmp_path / "odometry.log"
    log.write_text("PARAM robot_frontlaser_offset 0.0 nohost 0\n"
                   "ODOM 0.0 0.0 0.0 0 0 0 1.0 nohost 1.0\n")
    out = tmp_path / "f.csv"
    assert main(["extract", str(log), "-o", str(out), "-q"]) == 2
    assert "odometry.log: no scans in the log" in capsys.readouterr().err
    assert not out.exists()
    assert main(["extract", "/dev/null", "-q"]) == 2
    assert "/dev/null: not a regular file" in capsys.readouterr().err
    # Scans that are all damaged, with --skip-bad: each is listed, and the run succeeds.
    damaged = tmp_path / "damaged.log"
    damaged.write_text(("FLASER 180 " + " ".join(["1.0"] * 170) + " 0 0 0 0 0 0 1.0 h 1.0\n")
                       * 3)
    assert main(["extract", str(damaged), "--skip-bad", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "skipped 3 bad record(s)" in err and "damaged.log:3:" in err and out.exists()


def test_a_pipe_given_as_output_whose_reader_goes_away_is_a_failure(data_dir, tmp_path):
    # Unlike standard output under `| head`, the output asked for was not written.
    fifo = tmp_path / "f.csv"
    os.mkfifo(fifo)
    child = subprocess.Popen([sys.executable, "-m", "lidarfeat", "extract",
                              str(data_dir / "intel-corrected.log.gz"), "-q", "-o", str(fifo)],
                             stderr=subprocess.PIPE)
    with open(fifo, "rb") as reader:
        assert reader.read(100)
    assert child.wait(timeout=300) == 1
    assert b"the reader of an output pipe went away" in child.stderr.read()
