"""Writers of extracted features: CSV, JSON Lines, Parquet and NPZ, written atomically.

Every writer takes the features of one scan at a time, so output of any
length streams. :func:`feature_output` picks the writer from the file name
and writes into a temporary file next to the target, renamed into place only
when complete: a failed or interrupted run leaves no partial output and
never clobbers an existing one.

Columns (sensor frame): ``scan`` (index of the scan in the run), ``stamp``
(seconds, empty/null/NaN when unknown), ``x``, ``y`` (metres), ``scale``
(metres), ``strength``, ``kind``, ``cov_xx``, ``cov_xy``, ``cov_yy`` (m^2).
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

__all__ = ["COLUMNS", "WRITERS", "CsvWriter", "JsonlWriter", "NpzWriter", "ParquetWriter",
           "atomic_file", "feature_output", "writer_for"]

COLUMNS = ("scan", "stamp", "x", "y", "scale", "strength", "kind", "cov_xx", "cov_xy", "cov_yy")


def _float(v) -> str:
    # repr is the shortest text that reads back as the same double.
    return "" if v is None or math.isnan(v) else repr(float(v))


class FeatureWriter:
    """Base of the writers: ``write(scan, stamp, features)`` per scan, then ``close()``.

    Parameters
    ----------
    file : binary file object
        Where to write; the writer does not close it.

    Attributes
    ----------
    n_scans, n_features : int
        Written so far.
    """

    #: File name ending that selects the writer.
    suffix = ""

    def __init__(self, file):
        self.file = file
        self.n_scans = 0
        self.n_features = 0

    def write(self, scan: int, stamp: float | None, features: Features) -> None:
        """Write the features of one scan."""
        self._write(int(scan), None if stamp is None else float(stamp), features)
        self.n_scans += 1
        self.n_features += len(features)

    def _write(self, scan, stamp, features):
        raise NotImplementedError

    def close(self) -> None:
        """Finish the output (flushes; does not close the file object)."""

    def abort(self) -> None:
        """Release what the writer holds after a failure; the output is discarded."""

    @classmethod
    def check_available(cls) -> None:
        """Raise ImportError if an optional dependency is missing."""


class _TextWriter(FeatureWriter):
    def __init__(self, file):
        super().__init__(file)
        self.text = io.TextIOWrapper(file, encoding="utf-8", newline="\n", write_through=False)

    def close(self):
        self.text.flush()
        self.text.detach()  # the caller owns the file (it may be stdout)


class CsvWriter(_TextWriter):
    """One row per feature, with a header.

    Examples
    --------
    >>> import io
    >>> out = io.BytesIO()
    >>> w = CsvWriter(out)
    >>> w.write(0, 1.5, Features.from_xy([[1.0, 2.0]], kind="corner"))
    >>> w.close()
    >>> print(out.getvalue().decode())
    scan,stamp,x,y,scale,strength,kind,cov_xx,cov_xy,cov_yy
    0,1.5,1.0,2.0,,,corner,,,
    <BLANKLINE>
    """

    suffix = ".csv"

    def __init__(self, file):
        super().__init__(file)
        self.text.write(",".join(COLUMNS) + "\n")

    def _write(self, scan, stamp, f):
        head = f"{scan},{_float(stamp)},"
        for i in range(len(f)):
            c = f.cov[i]
            self.text.write(head + ",".join((
                _float(f.xy[i, 0]), _float(f.xy[i, 1]), _float(f.scale[i]),
                _float(f.strength[i]), str(f.kind[i]), _float(c[0, 0]), _float(c[0, 1]),
                _float(c[1, 1]))) + "\n")


class JsonlWriter(_TextWriter):
    """One JSON object per scan, every scan included; NaN becomes null.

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

    def _write(self, scan, stamp, f):
        def num(v):
            v = float(v)
            return None if math.isnan(v) else v

        feats = [{"x": num(f.xy[i, 0]), "y": num(f.xy[i, 1]), "scale": num(f.scale[i]),
                  "strength": num(f.strength[i]), "kind": str(f.kind[i]),
                  "cov": [[num(f.cov[i, 0, 0]), num(f.cov[i, 0, 1])],
                          [num(f.cov[i, 1, 0]), num(f.cov[i, 1, 1])]]}
                 for i in range(len(f))]
        self.text.write(json.dumps({"scan": scan, "stamp": stamp, "features": feats},
                                   allow_nan=False) + "\n")


def _columns(scan, stamp, f) -> dict:
    n = len(f)
    return {"scan": np.full(n, scan, dtype=np.int64),
            "stamp": np.full(n, np.nan if stamp is None else stamp),
            "x": f.xy[:, 0], "y": f.xy[:, 1], "scale": f.scale, "strength": f.strength,
            "kind": f.kind.astype(str), "cov_xx": f.cov[:, 0, 0], "cov_xy": f.cov[:, 0, 1],
            "cov_yy": f.cov[:, 1, 1]}


class ParquetWriter(FeatureWriter):
    """One row per feature, through pyarrow (optional: ``pip install lidarfeat[parquet]``).

    Rows are written in row groups of about 64k features; a missing stamp
    is null.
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

    def __init__(self, file):
        super().__init__(file)
        pa = self._pyarrow()
        self.pa = pa
        self.schema = pa.schema([("scan", pa.int64()), ("stamp", pa.float64()),
                                 ("x", pa.float64()), ("y", pa.float64()),
                                 ("scale", pa.float64()), ("strength", pa.float64()),
                                 ("kind", pa.string()), ("cov_xx", pa.float64()),
                                 ("cov_xy", pa.float64()), ("cov_yy", pa.float64())])
        self.writer = pa.parquet.ParquetWriter(file, self.schema)
        self.pending: list[dict] = []
        self.n_pending = 0

    def _write(self, scan, stamp, f):
        if len(f):
            self.pending.append(_columns(scan, stamp, f))
            self.n_pending += len(f)
        if self.n_pending >= self.ROW_GROUP:
            self._flush()

    def _flush(self):
        if not self.pending:
            return
        cols = {k: np.concatenate([p[k] for p in self.pending]) for k in COLUMNS}
        arrays = [self.pa.array(cols[k], type=self.schema.field(k).type,
                                from_pandas=(k == "stamp")) for k in COLUMNS]
        self.writer.write_table(self.pa.Table.from_arrays(arrays, schema=self.schema))
        self.pending, self.n_pending = [], 0

    def close(self):
        self._flush()
        self.writer.close()

    def abort(self):
        # Closed while its file is still open, so it does not write into a closed one later.
        self.writer.close()


class NpzWriter(FeatureWriter):
    """Arrays ``scan, stamp, xy (N, 2), scale, strength, cov (N, 2, 2), kind``.

    One entry per feature, like a :class:`~lidarfeat.Features` with the scan
    index and stamp of each. Columns go to temporary files as they come and
    are zipped at the end, so memory stays flat.

    Examples
    --------
    >>> import io
    >>> out = io.BytesIO()
    >>> w = NpzWriter(out)
    >>> w.write(0, 0.5, Features.from_xy([[1.0, 2.0], [3.0, 4.0]], kind="corner"))
    >>> w.write(1, 0.6, Features.from_xy([[5.0, 6.0]], kind="circle"))
    >>> w.close()
    >>> d = np.load(io.BytesIO(out.getvalue()))
    >>> d["scan"].tolist(), d["xy"].shape, d["kind"].tolist()
    ([0, 0, 1], (3, 2), ['corner', 'corner', 'circle'])
    """

    suffix = ".npz"
    _LAYOUT = {"scan": ((), np.int64), "stamp": ((), np.float64), "xy": ((2,), np.float64),
               "scale": ((), np.float64), "strength": ((), np.float64),
               "cov": ((2, 2), np.float64), "kind": ((), np.int32)}

    def __init__(self, file):
        super().__init__(file)
        self.parts = {k: tempfile.TemporaryFile() for k in self._LAYOUT}
        self.kinds: dict[str, int] = {}

    def _write(self, scan, stamp, f):
        n = len(f)
        codes = np.array([self.kinds.setdefault(str(k), len(self.kinds)) for k in f.kind],
                         dtype=np.int32)
        values = {"scan": np.full(n, scan), "stamp": np.full(n, np.nan if stamp is None else stamp),
                  "xy": f.xy, "scale": f.scale, "strength": f.strength, "cov": f.cov,
                  "kind": codes}
        for k, (_, dtype) in self._LAYOUT.items():
            self.parts[k].write(np.ascontiguousarray(values[k], dtype=dtype).tobytes())

    def close(self):
        names = np.array(sorted(self.kinds, key=self.kinds.get) or [""])
        with zipfile.ZipFile(self.file, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
            for k, (shape, dtype) in self._LAYOUT.items():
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
        raise ValueError(f"{path}: unknown output format {suffix!r}; use one of "
                         f"{', '.join(WRITERS)}") from None


#: Temporary files being written by :func:`atomic_file`, and the files it
#: has completed: what an interrupt must remove, and what it may report.
PARTIAL: set[str] = set()
WRITTEN: list[str] = []


@contextmanager
def atomic_file(path):
    """A binary file that appears at `path` only if the block completes.

    The data goes to a hidden temporary file in the same folder (so the
    final rename is atomic), is flushed to disk, then renamed over `path`.
    On any exception, KeyboardInterrupt included, the temporary file is
    removed and `path` is left as it was. While it is written, its name is
    in :data:`PARTIAL`, so that a signal handler that ends the process at
    once (:mod:`lidarfeat.cli.interrupts`) can remove it too.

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
    path = Path(path)
    folder = path.resolve().parent
    if not folder.is_dir():
        raise ValueError(f"{path}: output folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{path.name}.", suffix=".part")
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
def feature_output(path=None):
    """A feature writer for `path` (format from its extension), committed atomically.

    Parameters
    ----------
    path : str or path-like, optional
        Output file; None or ``"-"`` writes CSV to standard output (not
        atomic: a stream cannot be taken back).

    Yields
    ------
    FeatureWriter

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "f.csv")
    >>> with feature_output(p) as w:
    ...     w.write(0, 0.0, Features.from_xy([[1.0, 1.0]], kind="corner"))
    >>> len(open(p).read().splitlines())
    2
    """
    if path is None or str(path) == "-":
        writer = CsvWriter(sys.stdout.buffer)
        yield writer
        writer.close()
        sys.stdout.buffer.flush()
        return
    cls = writer_for(path)
    cls.check_available()
    with atomic_file(path) as f:
        writer = cls(f)
        try:
            yield writer
        except BaseException:
            writer.abort()
            raise
        writer.close()
