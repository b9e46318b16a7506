"""Writers of extracted features: CSV, JSON Lines, Parquet and NPZ, written atomically.

Every writer takes the features of one scan at a time, so output of any
length streams. :func:`feature_output` picks the writer from the file name
and writes into a temporary file next to the target, renamed into place only
when complete: a failed or interrupted run leaves no partial output. An
existing output is replaced, atomically, only when the new one is complete.

Feature columns (sensor frame): ``scan`` (index of the scan in the log),
``stamp`` (seconds, empty/null/NaN when unknown), ``x``, ``y`` (metres),
``scale`` (metres), ``strength``, ``kind``, ``cov_xx``, ``cov_xy``,
``cov_yy`` (m^2, sensor frame). With ``world=True`` five more follow:
``x_world``, ``y_world`` (metres) and the pose of the scan, ``pose_x``,
``pose_y`` (metres), ``pose_theta`` (radians).

Every scan written, with or without features, is in the per-scan table:
``scan``, ``stamp``, ``n_features`` (and ``pose_x``, ``pose_y``,
``pose_theta`` in the world frame), so that a scan with no features can be
told from a scan that is missing (not read, or skipped: those are listed
under ``skipped``). Where it goes, with the provenance (``lidarfeat``
version, ``input`` file, the full detector ``config``, ``options``):

- CSV and JSON Lines: the sidecar ``OUT.meta.json`` (e.g.
  ``features.csv.meta.json``), written atomically just before the output;
  ``pd.DataFrame(json.load(f)["scans"])`` is the per-scan table. The CSV
  itself stays plain (``pd.read_csv(OUT)`` reads it); each JSON line is a
  scan anyway, empty ones included. CSV on standard output has no sidecar.
- Parquet: the same JSON in the file's key-value metadata, key
  ``lidarfeat`` (``pyarrow.parquet.read_metadata(OUT).metadata[b"lidarfeat"]``).
- NPZ: arrays ``scans``, ``scans_stamp``, ``scans_n_features`` (and
  ``scans_pose``, shape (n, 3)), and the JSON as the string array ``metadata``.

The text formats write floats with the precision they carry
(:data:`DECIMALS`, :data:`SIGNIFICANT`): positions, scales and poses to
0.1 mm, strengths to 1e-4, angles to 1 microradian, stamps to the
microsecond and covariances to 3 significant digits, well inside the
features' own uncertainty (millimetres at best). Parquet and NPZ keep
float64 values as computed.
"""

from __future__ import annotations

import io
import json
import math
import os
import sys
import tempfile
import zipfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ._extras import require
from .features import Features

__all__ = ["COLUMNS", "WORLD_COLUMNS", "DECIMALS", "SIGNIFICANT", "WRITERS", "CsvWriter",
           "JsonlWriter", "NpzWriter", "ParquetWriter", "atomic_file", "atomic_path",
           "check_output_file", "feature_output", "is_stream",
           "json_ready", "sidecar_path", "writer_for"]

COLUMNS = ("scan", "stamp", "x", "y", "scale", "strength", "kind", "cov_xx", "cov_xy", "cov_yy")
#: Columns added in the world frame: the feature's position and its scan's pose.
WORLD_COLUMNS = ("x_world", "y_world", "pose_x", "pose_y", "pose_theta")
_POSE = ("pose_x", "pose_y", "pose_theta")

#: Decimal places of each float column in the text formats.
DECIMALS = {"stamp": 6, "x": 4, "y": 4, "scale": 4, "strength": 4, "x_world": 4,
            "y_world": 4, "pose_x": 4, "pose_y": 4, "pose_theta": 6}
#: Significant digits of the covariance columns in the text formats.
SIGNIFICANT = {"cov_xx": 3, "cov_xy": 3, "cov_yy": 3}


def _text_value(column: str, v) -> float | None:
    """`v` rounded as the text formats write `column`; None for a missing value.

    Examples
    --------
    >>> _text_value("x", 1.234567891), _text_value("cov_xy", -1.23456e-5)
    (1.2346, -1.23e-05)
    >>> _text_value("stamp", float("nan")) is None, _text_value("y", -1e-9)
    (True, 0.0)
    """
    if v is None:
        return None
    v = float(v)
    if math.isnan(v):
        return None
    if column in SIGNIFICANT:
        return float(format(v, f".{SIGNIFICANT[column]}g"))
    # round() gives the double nearest the decimal value, whose repr is that
    # decimal; adding 0.0 turns a rounded -0.0 into 0.0.
    return round(v, DECIMALS[column]) + 0.0


def _csv_cell(column: str, v) -> str:
    v = _text_value(column, v)
    return "" if v is None else repr(v)


def sidecar_path(path) -> Path:
    """Where the metadata of a CSV or JSON Lines output goes: ``OUT.meta.json``.

    Examples
    --------
    >>> str(sidecar_path("out/features.csv"))
    'out/features.csv.meta.json'
    """
    path = Path(path)
    return path.with_name(path.name + ".meta.json")


class FeatureWriter:
    """Base of the writers: ``write(scan, stamp, features[, pose])`` per scan, then ``close()``.

    Parameters
    ----------
    file : binary file object
        Where to write; the writer does not close it.
    world : bool, default False
        Also write world-frame positions and the pose of each scan
        (:data:`WORLD_COLUMNS`); every scan then needs its pose.
    provenance : dict, optional
        What made the output (e.g. ``input``, ``config``, ``options``),
        stored in its metadata with the lidarfeat version.

    Attributes
    ----------
    n_scans, n_features : int
        Written so far.
    skipped : list of dict
        Scans left out (:meth:`skip`), with the reason.
    """

    #: File name ending that selects the writer.
    suffix = ""
    #: Whether the metadata goes to a sidecar file rather than into the output.
    sidecar = False

    def __init__(self, file, *, world: bool = False, provenance: dict | None = None):
        self.file = file
        self.world = bool(world)
        self.provenance = dict(provenance or {})
        self.columns = COLUMNS + (WORLD_COLUMNS if self.world else ())
        self.n_scans = 0
        self.n_features = 0
        self.skipped: list[dict] = []
        self.scans: dict[str, list] = {k: [] for k in ("scan", "stamp", "n_features")
                                       + (_POSE if self.world else ())}

    def write(self, scan: int, stamp: float | None, features: Features, pose=None) -> None:
        """Write the features of one scan (`pose`: its ``(x, y, theta)``, for ``world``)."""
        scan = int(scan)
        stamp = None if stamp is None or math.isnan(stamp) else float(stamp)
        if not self.world:
            pose = ()
        elif pose is None:
            raise ValueError(f"scan {scan} has no pose: world coordinates need one")
        else:
            pose = tuple(float(v) for v in pose)
        self._write(scan, stamp, features, pose)
        self.n_scans += 1
        self.n_features += len(features)
        for k, v in zip(self.scans, (scan, stamp, len(features)) + pose):
            self.scans[k].append(v)

    def skip(self, scan: int, reason: str) -> None:
        """Record that `scan` is left out of the output, and why."""
        self.skipped.append({"scan": int(scan), "reason": str(reason)})

    def metadata(self) -> dict:
        """Provenance, columns, precision, the per-scan table and the skipped scans."""
        from . import __version__

        return {"lidarfeat": __version__, **self.provenance,
                "frame": "world" if self.world else "sensor", "columns": list(self.columns),
                "text_precision": {"decimals": DECIMALS, "significant_digits": SIGNIFICANT},
                "n_scans": self.n_scans, "n_features": self.n_features,
                "scans": self.scans, "skipped": self.skipped}

    def metadata_json(self) -> str:
        """:meth:`metadata` as JSON text (NaN as null)."""
        return json.dumps(json_ready(self.metadata()), allow_nan=False)

    def _rows(self, scan, stamp, f, pose):
        """Per feature, the values of :attr:`columns` (floats as computed)."""
        cols = [np.full(len(f), scan), np.full(len(f), np.nan if stamp is None else stamp),
                f.xy[:, 0], f.xy[:, 1], f.scale, f.strength, f.kind.astype(str),
                f.cov[:, 0, 0], f.cov[:, 0, 1], f.cov[:, 1, 1]]
        if self.world:
            xy = f.transformed(pose).xy
            cols += [xy[:, 0], xy[:, 1]] + [np.full(len(f), v) for v in pose]
        return cols

    def _write(self, scan, stamp, features, pose):
        raise NotImplementedError

    def close(self) -> None:
        """Finish the output (flushes; does not close the file object)."""

    def abort(self) -> None:
        """Release what the writer holds after a failure; the output is discarded."""

    @classmethod
    def check_available(cls) -> None:
        """Raise ImportError if an optional dependency is missing."""


def json_ready(value):
    """`value` with NumPy scalars made Python ones, tuples lists, NaN and infinity None.

    Examples
    --------
    >>> json_ready({"a": (np.int64(1), float("nan")), 2: np.float32(0.5), "b": np.bool_(True)})
    {'a': [1, None], '2': 0.5, 'b': True}
    """
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


class _TextWriter(FeatureWriter):
    sidecar = True

    def __init__(self, file, **options):
        super().__init__(file, **options)
        self.text = io.TextIOWrapper(file, encoding="utf-8", newline="\n", write_through=False)

    def metadata(self):
        # The sidecar is text too: its stamps and poses rounded as the rows are.
        meta = super().metadata()
        meta["scans"] = {k: v if k in ("scan", "n_features") else
                         [_text_value(k, x) for x in v] for k, v in meta["scans"].items()}
        return meta

    def close(self):
        self.text.flush()
        self.text.detach()  # the caller owns the file (it may be stdout)


class CsvWriter(_TextWriter):
    """One row per feature, with a header; floats rounded as :data:`DECIMALS` says.

    Examples
    --------
    >>> import io
    >>> out = io.BytesIO()
    >>> w = CsvWriter(out)
    >>> w.write(0, 1.5, Features.from_xy([[1.0, 2.0 / 3.0]], kind="corner"))
    >>> w.close()
    >>> print(out.getvalue().decode())
    scan,stamp,x,y,scale,strength,kind,cov_xx,cov_xy,cov_yy
    0,1.5,1.0,0.6667,,,corner,,,
    <BLANKLINE>
    """

    suffix = ".csv"

    def __init__(self, file, **options):
        super().__init__(file, **options)
        # The header waits for the first row (or the end): a log that fails before
        # its first scan writes nothing, also to standard output.
        self._header = False

    def _head(self):
        if not self._header:
            self.text.write(",".join(self.columns) + "\n")
            self._header = True

    def close(self):
        self._head()
        super().close()

    def _write(self, scan, stamp, f, pose):
        self._head()
        cols = self._rows(scan, stamp, f, pose)
        head = f"{scan},{_csv_cell('stamp', stamp)},"
        for i in range(len(f)):
            cells = [str(c[i]) if k == "kind" else _csv_cell(k, c[i])
                     for k, c in zip(self.columns[2:], cols[2:])]
            self.text.write(head + ",".join(cells) + "\n")


class JsonlWriter(_TextWriter):
    """One JSON object per scan, every scan included; NaN becomes null.

    In the world frame each object also has ``pose`` ``[x, y, theta]`` and
    each feature ``x_world``, ``y_world``.

    Examples
    --------
    >>> import io
    >>> out = io.BytesIO()
    >>> w = JsonlWriter(out)
    >>> w.write(3, None, Features.from_xy([[1.0, 2.0]], kind="circle"))
    >>> w.close()
    >>> print(out.getvalue().decode().strip())
    {"scan": 3, "stamp": null, "features": [{"x": 1.0, "y": 2.0, "scale": null, "strength": null, "kind": "circle", "cov": [[null, null], [null, null]]}]}
    """

    suffix = ".jsonl"

    def _write(self, scan, stamp, f, pose):
        c = dict(zip(self.columns, self._rows(scan, stamp, f, pose)))

        def num(k, i):
            return _text_value(k, c[k][i])

        feats = []
        for i in range(len(f)):
            cxy = num("cov_xy", i)
            feat = {"x": num("x", i), "y": num("y", i), "scale": num("scale", i),
                    "strength": num("strength", i), "kind": str(c["kind"][i]),
                    "cov": [[num("cov_xx", i), cxy], [cxy, num("cov_yy", i)]]}
            if self.world:
                feat.update(x_world=num("x_world", i), y_world=num("y_world", i))
            feats.append(feat)
        record = {"scan": scan, "stamp": _text_value("stamp", stamp)}
        if self.world:
            record["pose"] = [_text_value(k, v) for k, v in zip(_POSE, pose)]
        record["features"] = feats
        self.text.write(json.dumps(record, allow_nan=False) + "\n")


class ParquetWriter(FeatureWriter):
    """One row per feature, through pyarrow (optional: ``pip install lidarfeat[parquet]``).

    Rows are written in row groups of about 64k features; a missing stamp
    is null. The metadata (provenance, per-scan table) is the JSON value of
    the key ``lidarfeat`` in the file's key-value metadata.
    """

    suffix = ".parquet"
    ROW_GROUP = 65536

    @classmethod
    def check_available(cls):
        cls._pyarrow()

    @staticmethod
    def _pyarrow():
        require("pyarrow.parquet", "parquet", "writing Parquet")
        return require("pyarrow", "parquet", "writing Parquet")

    def __init__(self, file, **options):
        super().__init__(file, **options)
        pa = self._pyarrow()
        self.pa = pa
        types = {"scan": pa.int64(), "kind": pa.string()}
        self.schema = pa.schema([(k, types.get(k, pa.float64())) for k in self.columns])
        self.writer = pa.parquet.ParquetWriter(file, self.schema)
        self.pending: list[list] = []
        self.n_pending = 0

    def _write(self, scan, stamp, f, pose):
        if len(f):
            self.pending.append(self._rows(scan, stamp, f, pose))
            self.n_pending += len(f)
        if self.n_pending >= self.ROW_GROUP:
            self._flush()

    def _flush(self):
        if not self.pending:
            return
        arrays = [self.pa.array(np.concatenate([p[j] for p in self.pending]),
                                type=self.schema.field(k).type, from_pandas=(k == "stamp"))
                  for j, k in enumerate(self.columns)]
        self.writer.write_table(self.pa.Table.from_arrays(arrays, schema=self.schema))
        self.pending, self.n_pending = [], 0

    def close(self):
        self._flush()
        self.writer.add_key_value_metadata({"lidarfeat": self.metadata_json()})
        self.writer.close()

    def abort(self):
        # Closed while its file is still open, so it does not write into a closed one later.
        self.writer.close()


class NpzWriter(FeatureWriter):
    """Arrays ``scan, stamp, xy (N, 2), scale, strength, cov (N, 2, 2), kind``, and the scans.

    One entry per feature, like a :class:`~lidarfeat.Features` with the scan
    index and stamp of each (and ``xy_world`` (N, 2), ``pose`` (N, 3) in
    the world frame). Per scan written: ``scans``, ``scans_stamp``,
    ``scans_n_features`` (and ``scans_pose`` (n, 3)). ``metadata`` is the
    JSON of :meth:`~FeatureWriter.metadata`. Columns go to temporary files
    as they come and are zipped at the end, so memory stays flat.

    Examples
    --------
    >>> import io
    >>> out = io.BytesIO()
    >>> w = NpzWriter(out)
    >>> w.write(0, 0.5, Features.from_xy([[1.0, 2.0], [3.0, 4.0]], kind="corner"))
    >>> w.write(1, 0.6, Features.empty())
    >>> w.write(2, 0.7, Features.from_xy([[5.0, 6.0]], kind="circle"))
    >>> w.close()
    >>> d = np.load(io.BytesIO(out.getvalue()))
    >>> d["scan"].tolist(), d["xy"].shape, d["kind"].tolist()
    ([0, 0, 2], (3, 2), ['corner', 'corner', 'circle'])
    >>> d["scans"].tolist(), d["scans_n_features"].tolist()
    ([0, 1, 2], [2, 0, 1])
    """

    suffix = ".npz"
    _LAYOUT = {"scan": ((), np.int64), "stamp": ((), np.float64), "xy": ((2,), np.float64),
               "scale": ((), np.float64), "strength": ((), np.float64),
               "cov": ((2, 2), np.float64), "kind": ((), np.int32)}
    _WORLD = {"xy_world": ((2,), np.float64), "pose": ((3,), np.float64)}

    def __init__(self, file, **options):
        super().__init__(file, **options)
        self.layout = {**self._LAYOUT, **(self._WORLD if self.world else {})}
        self.parts = {k: tempfile.TemporaryFile() for k in self.layout}
        self.kinds: dict[str, int] = {}

    def _write(self, scan, stamp, f, pose):
        n = len(f)
        codes = np.array([self.kinds.setdefault(str(k), len(self.kinds)) for k in f.kind],
                         dtype=np.int32)
        values = {"scan": np.full(n, scan), "stamp": np.full(n, np.nan if stamp is None else stamp),
                  "xy": f.xy, "scale": f.scale, "strength": f.strength, "cov": f.cov,
                  "kind": codes}
        if self.world:
            values.update(xy_world=f.transformed(pose).xy, pose=np.tile(pose, (n, 1)))
        for k, (_, dtype) in self.layout.items():
            self.parts[k].write(np.ascontiguousarray(values[k], dtype=dtype).tobytes())

    def close(self):
        names = np.array(sorted(self.kinds, key=self.kinds.get) or [""])
        stamps = [np.nan if s is None else s for s in self.scans["stamp"]]
        per_scan = {"scans": np.array(self.scans["scan"], dtype=np.int64),
                    "scans_stamp": np.array(stamps, dtype=np.float64),
                    "scans_n_features": np.array(self.scans["n_features"], dtype=np.int64),
                    "metadata": np.array(self.metadata_json())}
        if self.world:
            per_scan["scans_pose"] = np.array([self.scans[k] for k in _POSE],
                                              dtype=np.float64).T.reshape(-1, 3)
        with zipfile.ZipFile(self.file, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
            for k, (shape, dtype) in self.layout.items():
                part = self.parts[k]
                out_dtype = names.dtype if k == "kind" else np.dtype(dtype)
                with zf.open(f"{k}.npy", "w", force_zip64=True) as out:
                    np.lib.format.write_array_header_1_0(out, {
                        "descr": np.lib.format.dtype_to_descr(out_dtype),
                        "fortran_order": False, "shape": (self.n_features,) + shape})
                    part.seek(0)
                    item = np.dtype(dtype).itemsize * int(np.prod(shape, dtype=np.int64))
                    while chunk := part.read(item * 65536):
                        if k == "kind":
                            chunk = names[np.frombuffer(chunk, dtype=dtype)].tobytes()
                        out.write(chunk)
                part.close()
            for k, array in per_scan.items():
                with zf.open(f"{k}.npy", "w", force_zip64=True) as out:
                    np.lib.format.write_array(out, array, allow_pickle=False)

    def abort(self):
        for part in self.parts.values():
            part.close()


#: File name ending -> writer class.
WRITERS = {cls.suffix: cls for cls in (CsvWriter, JsonlWriter, ParquetWriter, NpzWriter)}


def writer_for(path) -> type[FeatureWriter]:
    """The writer class for an output file name.

    Examples
    --------
    >>> writer_for("out/feats.JSONL").__name__
    'JsonlWriter'
    >>> writer_for("feats.txt")
    Traceback (most recent call last):
    ...
    ValueError: feats.txt: unknown output format '.txt'; use one of .csv, .jsonl, .parquet, .npz
    """
    suffix = Path(path).suffix.lower()
    try:
        return WRITERS[suffix]
    except KeyError:
        what = (f"unknown output format {suffix!r}" if suffix else
                "no extension to tell the output format by (nor a folder that exists)")
        raise ValueError(f"{path}: {what}; use one of {', '.join(WRITERS)}") from None


#: Temporary files being written by :func:`atomic_file`, and the files it
#: has completed: what an interrupt must remove, and what it may report.
PARTIAL: set[str] = set()
WRITTEN: list[str] = []
#: Outputs that other processes (Dask workers) may be writing: an interrupt
#: that ends them removes their temporary files too (see :func:`partial_files`).
PLANNED: set[str] = set()


def partial_files(path) -> list[Path]:
    """The temporary files and folders that :func:`atomic_file` or :func:`atomic_path` of any
    process may have left for the output `path` (``.NAME.*.part`` beside it)."""
    path = Path(path)
    return sorted(path.parent.glob(f".{path.name}.*.part"))


@contextmanager
def atomic_file(path):
    """A binary file that appears at `path` only if the block completes.

    The data goes to a hidden temporary file in the same folder (so the
    final rename is atomic), is flushed to disk, then renamed over `path`.
    On any exception, KeyboardInterrupt included, the temporary file is
    removed and `path` is left as it was. While it is written, its name is
    in :data:`PARTIAL`, so that a signal handler that ends the process at
    once (:mod:`lidarfeat.cli.interrupts`) can remove it too. A path that
    is a device or a pipe (``/dev/null``) is written to directly: renaming
    over it would replace it, and a stream has no half-written state to hide.
    A symbolic link stays: the file it points to is the one replaced.

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "out.bin")
    >>> with atomic_file(p) as f:
    ...     _ = f.write(b"complete")
    >>> try:
    ...     with atomic_file(p) as f:
    ...         _ = f.write(b"part")
    ...         raise RuntimeError("boom")
    ... except RuntimeError:
    ...     pass
    >>> open(p, "rb").read(), sorted(os.listdir(os.path.dirname(p)))
    (b'complete', ['out.bin'])
    """
    path = check_output_file(path)
    if is_stream(path):
        with open(path, "wb") as f:
            yield f
        return
    if path.is_symlink():  # the file it points to is replaced, not the link
        path = path.resolve()
    folder = path.parent
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".part")
    except OSError as error:
        raise ValueError(f"{path}: cannot create a file in {folder}: "
                         f"{error.strerror or error}") from None
    PARTIAL.add(tmp)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private; give it a normal file's mode
        with _signals_held():
            os.replace(tmp, path)
            PARTIAL.discard(tmp)
            WRITTEN.append(str(path))
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    finally:
        PARTIAL.discard(tmp)


def check_output_file(path) -> Path:
    """`path` as a :class:`~pathlib.Path`, or ValueError naming it if no file can be written there.

    For the command line to say so before any work is done: a folder, or a
    file in a folder that does not exist or cannot be written in. A device or
    a pipe (``/dev/null``) may be written to.

    Examples
    --------
    >>> import tempfile
    >>> folder = tempfile.mkdtemp()
    >>> check_output_file(folder)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: ...: is a folder; give the name of a file to write
    >>> check_output_file(folder + "/no/such/out.csv")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: ...out.csv: output folder ... does not exist
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: is a folder; give the name of a file to write")
    folder = path.resolve().parent
    if not folder.is_dir():
        raise ValueError(f"{path}: output folder {folder} does not exist")
    if not is_stream(path) and not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{path}: cannot write in folder {folder}")
    return path


def is_stream(path) -> bool:
    """Whether `path` (links followed) is a device or a pipe, which is written in place.

    Examples
    --------
    >>> is_stream("/dev/null"), is_stream("/no/such/file")
    (True, False)
    """
    path = Path(path)
    return path.exists() and not path.is_file() and not path.is_dir()


@contextmanager
def atomic_path(path):
    """A path to create a file or folder at, that appears at `path` only if the block completes.

    Yields a path that does not exist yet, inside a hidden temporary folder
    beside `path`, for writers that create their output themselves (a ROS 2
    bag is a folder). When the block completes, what it made there is
    renamed to `path`, replacing what was there (a file replaces a file, a
    folder a folder); on any exception nothing is left behind. While it is
    written, the temporary folder is in :data:`PARTIAL`, as
    :func:`atomic_file`'s files are.

    Examples
    --------
    >>> import os, tempfile
    >>> top = tempfile.mkdtemp()
    >>> with atomic_path(os.path.join(top, "bag")) as folder:
    ...     os.mkdir(folder)
    ...     _ = open(os.path.join(folder, "metadata.yaml"), "w").write("x")
    >>> sorted(os.listdir(top)), os.listdir(os.path.join(top, "bag"))
    (['bag'], ['metadata.yaml'])
    """
    import shutil

    path = Path(path)
    parent = path.resolve().parent
    if not parent.is_dir():
        raise ValueError(f"{path}: output folder {parent} does not exist")
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=f".{path.name}.", suffix=".part"))
    PARTIAL.add(str(tmp))
    try:
        yield tmp / path.name
        made = tmp / path.name
        if path.exists() and path.is_dir() != made.is_dir():
            raise ValueError(f"{path}: exists and is a {'folder' if path.is_dir() else 'file'}; "
                             "choose another output")
        with _signals_held():
            if path.is_dir():
                os.replace(path, tmp / ".replaced")
            os.replace(made, path)
            WRITTEN.append(str(path))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        PARTIAL.discard(str(tmp))


@contextmanager
def _signals_held():
    """Hold Ctrl-C and SIGTERM back while the block runs (the main thread only)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextmanager
def feature_output(path=None, *, world: bool = False, provenance: dict | None = None,
                   source=None, bag_format: str | None = None):
    """A feature writer for `path` (format from its extension), committed atomically.

    Parameters
    ----------
    path : str or path-like, optional
        Output file; None or ``"-"`` writes CSV to standard output (not
        atomic: a stream cannot be taken back; no sidecar). An existing
        file is replaced when the new output is complete.
    world, provenance
        As for :class:`FeatureWriter`.
    source, bag_format
        For a ROS bag of the scans and their features
        (:class:`lidarfeat.ros.FeatureBagWriter`): the
        :class:`~lidarfeat.datasets.rosbag.RosBag` read, and ``"ros1"``,
        ``"ros2"`` or ``"ros2-mcap"``.

    Yields
    ------
    FeatureWriter

    Examples
    --------
    >>> import json, os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "f.csv")
    >>> with feature_output(p, provenance={"input": "room.log"}) as w:
    ...     w.write(0, 0.0, Features.from_xy([[1.0, 1.0]], kind="corner"))
    ...     w.write(1, 0.1, Features.empty())
    >>> len(open(p).read().splitlines())
    2
    >>> meta = json.load(open(p + ".meta.json"))
    >>> meta["input"], meta["scans"]["n_features"]
    ('room.log', [1, 0])
    """
    options = {"world": world, "provenance": provenance}
    if path is None or str(path) == "-":
        writer = CsvWriter(sys.stdout.buffer, **options)
        yield writer
        writer.close()
        sys.stdout.buffer.flush()
        return
    if bag_format is not None:
        from .ros import FeatureBagWriter

        # A bag writer makes its file or folder itself, at a fresh path.
        cls, target = FeatureBagWriter, atomic_path(path)
        options.update(source=source, kind=bag_format)
    else:
        cls, target = writer_for(path), atomic_file(path)
    cls.check_available()
    with target as f:
        writer = cls(f, **options)
        try:
            yield writer
        except BaseException:
            writer.abort()
            raise
        writer.close()
        if cls.sidecar:
            # Before the output itself is renamed into place: an output never
            # appears without its metadata.
            with atomic_file(sidecar_path(path)) as meta:
                meta.write((writer.metadata_json() + "\n").encode("utf-8"))
