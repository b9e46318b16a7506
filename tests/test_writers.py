"""Feature writers: every format round-trips, and output is atomic."""

import csv
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

import lidarfeat
from lidarfeat import Features
from lidarfeat.writers import COLUMNS, WORLD_COLUMNS, atomic_file, feature_output, writer_for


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


def assert_rows_equal(got, text=False):
    """Rows equal to the features; `text`: within the rounding of the text formats."""
    want = expected_rows()
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g[0] == w[0] and g[6] == w[6]
        g_num = np.array(g[1:6] + g[7:], dtype=float)
        w_num = np.array(w[1:6] + w[7:], dtype=float)
        if not text:
            np.testing.assert_array_equal(g_num, w_num)
            continue
        # stamp, x, y, scale, strength to their decimals; covariances to 3 digits.
        assert abs(g_num[0] - w_num[0]) <= 5e-7 or (np.isnan(g_num[0]) and np.isnan(w_num[0]))
        np.testing.assert_allclose(g_num[1:5], w_num[1:5], rtol=0, atol=5e-5)
        np.testing.assert_allclose(g_num[5:], w_num[5:], rtol=5e-3, atol=0)


def test_csv_round_trip_to_the_written_precision(tmp_path):
    out = write_all(tmp_path / "f.csv")
    assert out.n_scans == 3 and out.n_features == 5
    with open(tmp_path / "f.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == COLUMNS
    assert_rows_equal([(int(r[0]), float(r[1] or "nan"), *map(float, r[2:6]), r[6],
                        *map(float, r[7:])) for r in rows[1:]], text=True)
    # No float written with more digits than it carries.
    for r in rows[1:]:
        assert all(len(c.split(".")[-1]) <= 4 for c in r[2:6])
        assert all(len(c.replace("-", "").split("e")[0].replace(".", "").lstrip("0")) <= 3
                   for c in r[7:])


def test_jsonl_keeps_every_scan(tmp_path):
    write_all(tmp_path / "f.jsonl")
    lines = [json.loads(line) for line in (tmp_path / "f.jsonl").read_text().splitlines()]
    assert [(d["scan"], d["stamp"], len(d["features"])) for d in lines] == [
        (0, 1.25, 3), (1, None, 0), (5, 2.5, 2)]
    rows = [(d["scan"], np.nan if d["stamp"] is None else d["stamp"], f["x"], f["y"], f["scale"],
             f["strength"], f["kind"], f["cov"][0][0], f["cov"][0][1], f["cov"][1][1])
            for d in lines for f in d["features"]]
    assert_rows_equal(rows, text=True)


def test_npz_round_trip(tmp_path):
    write_all(tmp_path / "f.npz")
    d = np.load(tmp_path / "f.npz")
    assert sorted(d.files) == sorted(["scan", "stamp", "xy", "scale", "strength", "cov", "kind",
                                      "scans", "scans_stamp", "scans_n_features", "metadata"])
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


def test_atomic_file_writes_a_pipe_in_place_and_refuses_a_folder(tmp_path):
    # Renaming over a device or a pipe would replace it: such a path is written to directly.
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    read = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        with atomic_file(fifo) as f:
            f.write(b"streamed")
        assert os.read(read, 100) == b"streamed"
    finally:
        os.close(read)
    assert sorted(os.listdir(tmp_path)) == ["pipe"]  # still a pipe, no temporary file left
    with pytest.raises(ValueError, match="is a folder; give the name of a file to write"), \
            atomic_file(tmp_path) as f:
        f.write(b"x")


def test_atomic_file_through_a_link_replaces_the_file_it_points_to(tmp_path):
    (tmp_path / "b").mkdir()
    (tmp_path / "a").mkdir()
    target = tmp_path / "b" / "real.csv"
    target.write_bytes(b"old")
    link = tmp_path / "a" / "link.csv"
    link.symlink_to(Path("..") / "b" / "real.csv")
    with atomic_file(link) as f:
        f.write(b"new")
    assert link.is_symlink() and target.read_bytes() == b"new"
    assert sorted(os.listdir(tmp_path / "b")) == ["real.csv"]


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


PROVENANCE = {"input": "/logs/room.log", "config": {"scales": [0.2, 0.4]}, "options": {}}
POSES = {0: (1.0, 2.0, 0.5), 1: (1.5, 2.0, 0.6), 5: (3.0, -1.0, -2.0)}


def write_world(path):
    with feature_output(path, world=True, provenance=PROVENANCE) as out:
        for scan, stamp, f in SCANS:
            out.write(scan, stamp, f, POSES[scan])
        out.skip(3, "extract failed: ZeroDivisionError")
    return out


def world_xy():
    return np.concatenate([f.transformed(POSES[s]).xy for s, _, f in SCANS])


def assert_metadata(meta, world=True):
    assert meta["lidarfeat"] == lidarfeat.__version__ and meta["input"] == "/logs/room.log"
    assert meta["config"] == {"scales": [0.2, 0.4]} and meta["frame"] == "world"
    # The empty scan 1 is there with no features; the skipped scan 3 is listed as such.
    assert meta["scans"]["scan"] == [0, 1, 5] and meta["scans"]["n_features"] == [3, 0, 2]
    assert meta["scans"]["stamp"] == [1.25, None, 2.5]
    assert meta["scans"]["pose_theta"] == [0.5, 0.6, -2.0]
    assert meta["skipped"] == [{"scan": 3, "reason": "extract failed: ZeroDivisionError"}]


@pytest.mark.parametrize("suffix", [".csv", ".jsonl"])
def test_text_formats_have_a_sidecar_with_provenance_and_every_scan(tmp_path, suffix):
    path = tmp_path / f"f{suffix}"
    write_world(path)
    assert sorted(os.listdir(tmp_path)) == [path.name, path.name + ".meta.json"]
    assert_metadata(json.loads((tmp_path / (path.name + ".meta.json")).read_text()))


def test_world_columns_in_csv_read_plainly_by_pandas(tmp_path):
    pd = pytest.importorskip("pandas")
    write_world(tmp_path / "f.csv")
    df = pd.read_csv(tmp_path / "f.csv")
    assert tuple(df.columns) == COLUMNS + WORLD_COLUMNS and len(df) == 5
    np.testing.assert_allclose(df[["x_world", "y_world"]].to_numpy(), world_xy(), atol=5e-5)
    assert df["pose_theta"].tolist() == [0.5] * 3 + [-2.0] * 2


def test_csv_without_pandas_has_one_header_and_equal_rows(tmp_path):
    write_world(tmp_path / "f.csv")
    rows = list(csv.reader(open(tmp_path / "f.csv", newline="")))
    assert tuple(rows[0]) == COLUMNS + WORLD_COLUMNS
    assert {len(r) for r in rows} == {len(rows[0])} and len(rows) == 6


def test_world_jsonl(tmp_path):
    write_world(tmp_path / "f.jsonl")
    lines = [json.loads(x) for x in (tmp_path / "f.jsonl").read_text().splitlines()]
    assert [d["pose"] for d in lines] == [list(POSES[s]) for s, _, _ in SCANS]
    got = [[f["x_world"], f["y_world"]] for d in lines for f in d["features"]]
    np.testing.assert_allclose(got, world_xy(), atol=5e-5)


def test_world_npz_has_provenance_and_every_scan(tmp_path):
    write_world(tmp_path / "f.npz")
    d = np.load(tmp_path / "f.npz")
    np.testing.assert_array_equal(d["xy_world"], world_xy())
    assert d["pose"].shape == (5, 3) and d["scans"].tolist() == [0, 1, 5]
    assert d["scans_n_features"].tolist() == [3, 0, 2]
    assert d["scans_pose"].tolist() == [list(POSES[s]) for s in (0, 1, 5)]
    assert_metadata(json.loads(str(d["metadata"])))


def test_world_parquet_has_provenance_and_every_scan(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    write_world(tmp_path / "f.parquet")
    table = pq.read_table(tmp_path / "f.parquet")
    assert tuple(table.column_names) == COLUMNS + WORLD_COLUMNS
    cols = table.to_pydict()
    np.testing.assert_array_equal(np.column_stack((cols["x_world"], cols["y_world"])),
                                  world_xy())
    assert_metadata(json.loads(pq.read_metadata(tmp_path / "f.parquet").metadata[b"lidarfeat"]))
    assert os.listdir(tmp_path) == ["f.parquet"]


def test_world_needs_a_pose(tmp_path):
    with pytest.raises(ValueError, match="scan 4 has no pose"):
        with feature_output(tmp_path / "f.csv", world=True) as out:
            out.write(4, 0.0, Features.empty())
    assert os.listdir(tmp_path) == []


def test_failure_keeps_the_old_sidecar(tmp_path):
    write_world(tmp_path / "f.csv")
    before = {p: (tmp_path / p).read_bytes() for p in os.listdir(tmp_path)}
    with pytest.raises(RuntimeError):
        with feature_output(tmp_path / "f.csv") as out:
            out.write(*SCANS[0])
            raise RuntimeError
    assert {p: (tmp_path / p).read_bytes() for p in os.listdir(tmp_path)} == before


def test_rounding_is_far_below_the_features_uncertainty(tmp_path):
    from lidarfeat import extract, simulate

    scans = [simulate.square_room_scan(side=6.0, noise=0.01, rng=i) for i in range(3)]
    feats = [extract(s) for s in scans]
    with feature_output(tmp_path / "f.csv") as out:
        for i, f in enumerate(feats):
            out.write(i, 1e9 + 0.123456789 * i, f)
    rows = list(csv.DictReader(open(tmp_path / "f.csv", newline="")))
    f = Features(*(np.concatenate([getattr(g, k) for g in feats])
                   for k in ("xy", "scale", "strength", "cov", "kind")))
    assert len(rows) == len(f) >= 12
    xy = np.array([[float(r["x"]), float(r["y"])] for r in rows])
    smallest_std = np.sqrt(np.linalg.eigvalsh(f.cov)[:, 0])
    # Position error at most 0.05 mm: under 1/20 of the smallest standard deviation.
    assert np.all(np.abs(xy - f.xy).max(axis=1) <= 5e-5 + 1e-12)
    assert np.all(np.abs(xy - f.xy).max(axis=1) < smallest_std / 20)
    cov = np.array([[float(r["cov_xx"]), float(r["cov_xy"]), float(r["cov_yy"])] for r in rows])
    want = np.column_stack((f.cov[:, 0, 0], f.cov[:, 0, 1], f.cov[:, 1, 1]))
    np.testing.assert_allclose(cov, want, rtol=5e-3)
    stamps = [float(r["stamp"]) for r in rows]
    assert max(abs(s - (1e9 + 0.123456789 * int(r["scan"]))) for s, r in zip(stamps, rows)) < 1e-6
