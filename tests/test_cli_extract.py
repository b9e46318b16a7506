"""``lidarfeat extract``: output formats, bad input, atomicity, workers, config."""

import csv
import gzip
import io
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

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


def room_log(path, n_scans=12, bad_lines=(), gz=False):
    lines = ["PARAM robot_frontlaser_offset 0.0 nohost 0"]
    for i in range(n_scans):
        x, y, th = 0.1 * i, -0.05 * i, 0.3 + 0.02 * i
        r = np.round(room_ranges(x, y, th), 3)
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
            assert [float(r["x"]), float(r["y"])] == f.xy[j].tolist()
            assert float(r["cov_xy"]) == f.cov[j, 0, 1]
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
    elif suffix == ".npz":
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
    real = lidarfeat.extract
    calls = []

    def failing(scan, config=None):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("detector bug")
        return real(scan, config)

    monkeypatch.setattr(lidarfeat, "extract", failing)
    assert main(["extract", str(log), "-o", str(out)]) == 1
    assert "scan 2: extract failed: RuntimeError: detector bug" in capsys.readouterr().err
    assert out.read_bytes() == b"previous" and os.listdir(tmp_path) == ["f.npz"]


def test_interrupt_leaves_no_output(tmp_path, log, monkeypatch, capsys):
    def interrupted(scan, config=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(lidarfeat, "extract", interrupted)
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
    (["--topic", "/scan"], "--topic applies to ROS bags only"),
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
    assert "\rextract: 12/12 scans, " in err and " scans/s" in err
    assert main(["extract", str(log), "-o", str(tmp_path / "f.csv"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_sigterm_mid_run_leaves_no_output(tmp_path):
    log = room_log(tmp_path / "long.log", n_scans=3000)
    out = tmp_path / "f.csv"
    out.write_text("old\n")
    repo = Path(__file__).resolve().parents[1]
    path = os.pathsep.join(filter(None, [str(repo / "src"), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "PYTHONPATH": path}
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from lidarfeat.cli import main; sys.exit(main())",
         "extract", str(log), "-o", str(out)], env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not any(p.suffix == ".part" for p in tmp_path.iterdir()):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.02)
    time.sleep(0.2)
    proc.terminate()
    assert proc.wait(timeout=30) == 130
    assert "interrupted; no output written" in proc.stderr.read()
    assert out.read_text() == "old\n" and sorted(os.listdir(tmp_path)) == ["f.csv", "long.log"]
