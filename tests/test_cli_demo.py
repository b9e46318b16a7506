"""``lidarfeat demo``: runs without data, prints a line per scan and a summary, saves a PNG."""

import contextlib
import io
import re
import struct

import pytest

from lidarfeat.cli import main


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """One short demo run: (exit status, standard output, figure path)."""
    folder = tmp_path_factory.mktemp("demo")
    out = folder / "drive.png"
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        status = main(["demo", "-o", str(out), "--scans", "6", "--seed", "1"])
    return status, buffer.getvalue(), out


def test_exit_status_is_zero(demo_run):
    status, _, _ = demo_run
    assert status == 0


def test_the_figure_is_a_valid_png_and_alone_in_its_folder(demo_run):
    _, _, out = demo_run
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert width >= 600 and height >= 600
    assert data[-8:-4] == b"IEND"
    # Written atomically: no temporary file left beside it.
    assert [p.name for p in out.parent.iterdir()] == [out.name]


def test_one_line_per_scan_with_pose_kinds_and_time(demo_run):
    _, text, _ = demo_run
    lines = [line for line in text.splitlines() if line.startswith("scan ")]
    assert len(lines) == 6
    pattern = re.compile(r"scan +(\d+) +pose \( *-?[\d.]+, *-?[\d.]+, *-?[\d.]+ deg\) +(\d+) "
                         r"features: +(\d+) corner, +(\d+) circle +(\d+) us$")
    for i, line in enumerate(lines):
        m = pattern.match(line)
        assert m, line
        index, total, corners, circles, _ = map(int, m.groups())
        assert index == i and total == corners + circles


def test_summary_reports_density_time_and_truth(demo_run):
    _, text, out = demo_run
    assert re.search(r"^summary: 6 scans .*[\d.]+ features per scan .*median \d+ us per scan$",
                     text, re.M)
    m = re.search(r"^truth \(within 0.1 m\): precision ([\d.]+), recall corners ", text, re.M)
    assert m and 0.0 <= float(m.group(1)) <= 1.0
    assert text.rstrip().endswith(f"figure: {out}")


def test_a_missing_output_folder_is_an_error_before_any_work(tmp_path, capsys):
    status = main(["demo", "-o", str(tmp_path / "no" / "demo.png"), "--scans", "2"])
    assert status == 2
    captured = capsys.readouterr()
    assert "does not exist" in captured.err and "scan " not in captured.out


def test_an_unknown_figure_format_is_an_error(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path / "demo.xyz"), "--scans", "2"]) == 2
    assert "unknown figure format" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("option", [["--scans", "0"], ["--resolution", "-1"],
                                    ["--noise", "nan"], ["--scans", "many"]])
def test_bad_arguments_exit_with_status_2(option, capsys):
    assert main(["demo", *option]) == 2
    assert "error" in capsys.readouterr().err
