"""What a new user meets first: the package imports quickly, names what it lacks, knows its version."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import lidarfeat
from lidarfeat.cli import main

REPO = Path(__file__).resolve().parents[1]


def _python(code: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def test_subpackages_are_reachable_from_the_top():
    assert lidarfeat.datasets.open.__module__ == "lidarfeat.datasets"
    assert callable(lidarfeat.extract) and lidarfeat.Config().scales
    assert {"Scan", "Config", "extract", "datasets", "evaluate"} <= set(dir(lidarfeat))
    with pytest.raises(AttributeError, match="no attribute 'Extract'"):
        lidarfeat.Extract


def test_import_loads_neither_numba_nor_matplotlib(tmp_path):
    done = _python("import sys, lidarfeat; lidarfeat.Scan; lidarfeat.datasets; "
                   "print(sorted(m for m in ('numba', 'matplotlib', 'skimage', 'rosbags') "
                   "if m in sys.modules))", tmp_path)
    assert done.stdout.strip() == "[]", done.stderr


def test_a_folder_named_lidarfeat_does_not_shadow_the_package(tmp_path):
    # As in the parent folder of a clone called lidarfeat.
    (tmp_path / "lidarfeat" / "docs").mkdir(parents=True)
    done = _python("import lidarfeat; print(lidarfeat.Scan.__name__)", tmp_path)
    assert done.stdout.strip() == "Scan", done.stderr


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"lidarfeat {lidarfeat.__version__}"
    text = (REPO / "CHANGELOG.md").read_text()
    assert f"## {lidarfeat.__version__}" in text


def test_typed_and_licensed():
    assert (REPO / "src" / "lidarfeat" / "py.typed").is_file()
    assert "MIT License" in (REPO / "LICENSE").read_text()


@pytest.mark.parametrize("blocked,argv,extra", [
    ("skimage", ["evaluate", "{log}", "--detectors", "kanade-tomasi"], "eval"),
    ("pyarrow", ["extract", "{log}", "-o", "{tmp}/f.parquet"], "parquet"),
])
def test_a_missing_extra_is_named_in_one_line(tmp_path, monkeypatch, capsys, blocked, argv,
                                              extra):
    from test_cli_extract import room_log

    log = room_log(tmp_path / "room.log")
    for name in list(sys.modules):
        if name == blocked or name.startswith(blocked + "."):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, blocked, None)  # import fails, as when not installed
    argv = [a.format(log=log, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"pip install 'lidarfeat[{extra}]'" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["room.log"]


def test_the_bag_reader_names_its_extra(tmp_path, monkeypatch):
    from lidarfeat._extras import MissingExtra

    bag = tmp_path / "run.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    monkeypatch.setitem(sys.modules, "rosbags", None)
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(MissingExtra, match=r"pip install 'lidarfeat\[bags\]'"):
        list(lidarfeat.datasets.open(bag))
