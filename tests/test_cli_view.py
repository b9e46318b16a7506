"""``lidarfeat view``: one scan or scans accumulated, as a figure; bad input exits 2."""

import math
import struct

import numpy as np
import pytest

from lidarfeat import Features, simulate
from lidarfeat.cli import main
from lidarfeat.evaluate import report

N_SCANS = 8


def carmen_log(path, poses=True):
    """A drive past boxes and a post, as a 181-beam FLASER log (poses written as given)."""
    box = simulate.polygon([(0, 0), (0.8, 0), (0.8, 0.6), (0, 0.6)])
    walls = np.concatenate([simulate.polygon([(-1, -4), (12, -4), (12, 4), (-1, 4)]),
                            box + (6.0, 1.5), box + (9.0, -2.5)])
    world = simulate.World(walls, [[7.5, -0.5, 0.2]])
    rng = np.random.default_rng(0)
    lines = ["PARAM robot_frontlaser_offset 0.0 nohost 0"]
    for i, x in enumerate(np.linspace(0.0, 1.5, N_SCANS)):
        pose = np.array([x, 0.1 * math.sin(i / 3), 0.02 * i])
        scan = simulate.scan(world, pose, resolution=math.radians(1.0), fov=math.pi,
                             range_max=80.0, rng=rng)
        ranges = np.full(scan.n_beams, 81.83)
        ranges[scan.beam] = scan.ranges
        lines.append(" ".join(["FLASER", str(scan.n_beams), *(f"{r:.3f}" for r in ranges),
                               *(f"{v:.6f}" for v in np.r_[pose, pose]), f"{i:.1f}", "sim",
                               f"{i:.1f}"]))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    return carmen_log(tmp_path_factory.mktemp("log") / "drive.log")


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[-8:-4] == b"IEND"
    return struct.unpack(">II", data[16:24])


@pytest.mark.parametrize("which", [["--scan", "3"], ["--scans", "0:8"], []],
                         ids=["one scan", "scans accumulated", "the first scan by default"])
def test_writes_a_figure_alone_in_its_folder(log, tmp_path, capsys, which):
    out = tmp_path / "v.png"
    assert main(["view", str(log), *which, "-o", str(out)]) == 0
    width, height = png_size(out)
    assert width >= 800 and height >= 800
    assert [p.name for p in tmp_path.iterdir()] == ["v.png"]
    assert capsys.readouterr().err.endswith(f"figure {out}\n")


def test_default_output_is_view_png(log, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["view", str(log), "--scan", "0", "-q", "--sparse-objects"]) == 0
    png_size(tmp_path / "view.png")


def test_ellipses_are_sigma_times_the_standard_deviations():
    from matplotlib.figure import Figure

    cov = np.array([[[4e-4, 0.0], [0.0, 1e-4]]])  # 2 cm along x, 1 cm along y
    f = Features.from_xy([[1.0, 2.0]], scale=[0.4], cov=cov, kind="corner")
    ax = Figure().add_subplot()
    report.draw_features(ax, f, ellipse_sigma=3.0, ellipse_scale=10.0)
    ellipse = ax.collections[-1].get_paths()[0].transformed(ax.collections[-1].get_transform())
    xy = ax.transData.inverted().transform(ellipse.vertices)
    np.testing.assert_allclose(xy.min(axis=0), [1.0 - 0.6, 2.0 - 0.3], atol=1e-6)
    np.testing.assert_allclose(xy.max(axis=0), [1.0 + 0.6, 2.0 + 0.3], atol=1e-6)
    assert report.ellipse_magnification(f, 3.0, 0.6) == 10.0


@pytest.mark.parametrize("args, message", [
    (["--scan", "99"], "has no scan 99 (it has 8 scans)"),
    (["--scans", "5:2"], "need 0 <= I < J"),
    (["--scans", "a:b"], "is not I:J"),
    (["--scan", "1", "-o", "v.xyz"], "unknown figure format '.xyz'"),
    (["--scan", "1", "-o", "no/v.png"], "does not exist"),
    (["--scan", "1", "-o", "LOG"], "is the input file"),
    (["--scan", "1", "--scans", "0:2"], "not allowed with argument"),
])
def test_bad_arguments_exit_2(log, tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    args = [str(log) if a == "LOG" else a for a in args]
    assert main(["view", str(log), *args]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_accumulating_needs_poses(tmp_path, capsys):
    rows = ["angle_min,angle_increment," + ",".join(f"r{i}" for i in range(90))]
    rows += ["-1.5,0.0349," + ",".join(["3.0"] * 90)] * 3
    csv = tmp_path / "scans.csv"
    csv.write_text("\n".join(rows) + "\n")
    assert main(["view", str(csv), "--scans", "0:3", "-o", str(tmp_path / "v.png")]) == 2
    assert f"{csv}: the log has no poses" in capsys.readouterr().err
    assert main(["view", str(csv), "--scan", "1", "-o", str(tmp_path / "v.png"), "-q"]) == 0


def test_help_has_examples(capsys):
    assert main(["view", "--help"]) == 0
    assert "examples:\n  lidarfeat view intel.log.gz --scan 100" in capsys.readouterr().out
