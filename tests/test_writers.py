"""Feature writers: every format round-trips, and output is atomic."""

import csv
import json
import os
import sys

import numpy as np
import pytest

from lidarfeat import Features
from lidarfeat.writers import COLUMNS, atomic_file, feature_output, writer_for


def sample_features(seed, n):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, 2, 2))
    return Features(xy=rng.normal(size=(n, 2)), scale=rng.choice([0.2, 0.4], n),
                    strength=rng.uniform(0, 0.5, n), cov=a @ a.transpose(0, 2, 1),
                    kind=rng.choice(["corner", "circle"], n))


SCANS = [(0, 1.25, sample_features(0, 3)), (1, None, Features.empty()),
         (5, 2.5, sample_features(1, 2))]


def expected_rows():
    rows = []
    for scan, stamp, f in SCANS:
        for i in range(len(f)):
            rows.append((scan, np.nan if stamp is None else stamp, *f.xy[i], f.scale[i],
                         f.strength[i], f.kind[i], f.cov[i, 0, 0], f.cov[i, 0, 1], f.cov[i, 1, 1]))
    return rows


def write_all(path):
    with feature_output(path) as out:
        for scan, stamp, f in SCANS:
            out.write(scan, stamp, f)
    return out


def assert_rows_equal(got):
    want = expected_rows()
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g[0] == w[0] and g[6] == w[6]
        np.testing.assert_array_equal(np.array(g[1:6] + g[7:], dtype=float),
                                      np.array(w[1:6] + w[7:], dtype=float))


def test_csv_round_trip_is_exact(tmp_path):
    out = write_all(tmp_path / "f.csv")
    assert out.n_scans == 3 and out.n_features == 5
    with open(tmp_path / "f.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == COLUMNS
    assert_rows_equal([(int(r[0]), float(r[1] or "nan"), *map(float, r[2:6]), r[6],
                        *map(float, r[7:])) for r in rows[1:]])


def test_jsonl_keeps_every_scan(tmp_path):
    write_all(tmp_path / "f.jsonl")
    lines = [json.loads(line) for line in (tmp_path / "f.jsonl").read_text().splitlines()]
    assert [(d["scan"], d["stamp"], len(d["features"])) for d in lines] == [
        (0, 1.25, 3), (1, None, 0), (5, 2.5, 2)]
    rows = [(d["scan"], np.nan if d["stamp"] is None else d["stamp"], f["x"], f["y"], f["scale"],
             f["strength"], f["kind"], f["cov"][0][0], f["cov"][0][1], f["cov"][1][1])
            for d in lines for f in d["features"]]
    assert_rows_equal(rows)


def test_npz_round_trip(tmp_path):
    write_all(tmp_path / "f.npz")
    d = np.load(tmp_path / "f.npz")
    assert sorted(d.files) == sorted(["scan", "stamp", "xy", "scale", "strength", "cov", "kind"])
    rows = [(d["scan"][i], d["stamp"][i], *d["xy"][i], d["scale"][i], d["strength"][i],
             str(d["kind"][i]), d["cov"][i, 0, 0], d["cov"][i, 0, 1], d["cov"][i, 1, 1])
            for i in range(len(d["scan"]))]
    assert_rows_equal(rows)
    assert d["cov"].shape == (5, 2, 2) and d["kind"].dtype.kind == "U"


def test_npz_with_no_features(tmp_path):
    with feature_output(tmp_path / "f.npz") as out:
        out.write(0, 0.0, Features.empty())
    d = np.load(tmp_path / "f.npz")
    assert d["xy"].shape == (0, 2) and d["kind"].shape == (0,)


def test_parquet_round_trip(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    write_all(tmp_path / "f.parquet")
    table = pq.read_table(tmp_path / "f.parquet")
    assert tuple(table.column_names) == COLUMNS
    cols = table.to_pydict()
    assert cols["stamp"][3] == 2.5 and all(s == 1.25 for s in cols["stamp"][:3])
    rows = list(zip(*(cols[k] for k in COLUMNS)))
    assert_rows_equal(rows)


def test_parquet_without_pyarrow_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    with pytest.raises(ImportError, match=r"pip install 'lidarfeat\[parquet\]'"):
        with feature_output(tmp_path / "f.parquet"):
            pass
    assert os.listdir(tmp_path) == []


def test_unknown_extension():
    with pytest.raises(ValueError, match="unknown output format '.xlsx'"):
        writer_for("f.xlsx")


@pytest.mark.parametrize("suffix", [".csv", ".jsonl", ".npz", ".parquet"])
@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_failure_mid_write_leaves_nothing_and_keeps_old_output(tmp_path, suffix, error):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    fresh, old = tmp_path / f"new{suffix}", tmp_path / f"old{suffix}"
    old.write_bytes(b"previous complete output")
    for target in (fresh, old):
        with pytest.raises(error):
            with feature_output(target) as out:
                out.write(*SCANS[0])
                raise error()
    assert sorted(os.listdir(tmp_path)) == [old.name]
    assert old.read_bytes() == b"previous complete output"


def test_atomic_file_replaces_only_on_success(tmp_path):
    target = tmp_path / "x.bin"
    with atomic_file(target) as f:
        f.write(b"one")
        assert not target.exists()  # nothing visible until complete
    assert target.read_bytes() == b"one"
    with atomic_file(target) as f:
        f.write(b"two")
    assert target.read_bytes() == b"two" and os.listdir(tmp_path) == ["x.bin"]
    assert (target.stat().st_mode & 0o777) == (0o666 & ~_umask())


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask
