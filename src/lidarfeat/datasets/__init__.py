"""Loaders for 2D LIDAR logs: one module per format, one interface.

:func:`open` guesses the format of a log from its name and content and
returns a :class:`Dataset`: an iterable of :class:`~lidarfeat.Scan`, streamed,
with ``len()`` where the format tells it cheaply. A record that cannot be
read raises :class:`FormatError` naming the file, line and reason.

========================  =====================================  ================
format                    files                                  module
========================  =====================================  ================
``"carmen"``              ``.log``, ``.log.gz``, ``.clf``        :mod:`.carmen`
``"victoria-park"``       ``aa3_lsr2.mat``, the CSV slice        :mod:`.victoria_park`
``"rosbag"``              ``.bag``, rosbag2 folders              :mod:`.rosbag`
``"npz"``                 ``.npz``                               :mod:`.npz`
``"csv"``                 ``.csv`` of ranges                     :mod:`.csv`
========================  =====================================  ================
"""

from __future__ import annotations

import builtins
import gzip
import importlib
from pathlib import Path

from .base import Dataset, FormatError

__all__ = ["Dataset", "FormatError", "FORMATS", "guess_format", "open"]

#: Format name -> (module, class) of its loader; modules load on first use so
#: that optional dependencies (rosbags) are only needed for their format.
FORMATS = {
    "carmen": ("carmen", "CarmenLog"),
    "victoria-park": ("victoria_park", "VictoriaPark"),
    "rosbag": ("rosbag", "RosBag"),
    "npz": ("npz", "NpzScans"),
    "csv": ("csv", "CsvScans"),
}


def _loader(format: str) -> type[Dataset]:
    try:
        module, cls = FORMATS[format]
    except KeyError:
        raise ValueError(f"unknown format {format!r}; known: {', '.join(FORMATS)}") from None
    return getattr(importlib.import_module(f".{module}", __name__), cls)


def _head(path: Path, size: int = 4096) -> str:
    with builtins.open(path, "rb") as f:
        data = f.read(size)
    if data[:2] == b"\x1f\x8b":
        try:
            with gzip.open(path, "rb") as f:
                data = f.read(size)
        except (OSError, EOFError):
            return ""
    return data.decode("utf-8", errors="replace")


def guess_format(path) -> str:
    """The format of a log, from its name and, where that is ambiguous, its content.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    str
        A key of :data:`FORMATS`.

    Raises
    ------
    ValueError
        If the format cannot be told; pass ``format=`` to :func:`open`.

    Examples
    --------
    >>> import os, tempfile
    >>> d = tempfile.mkdtemp()
    >>> p = os.path.join(d, "run.txt")
    >>> with builtins.open(p, "w") as f:
    ...     _ = f.write("PARAM robot_frontlaser_offset 0.0\\n")
    >>> guess_format(p), guess_format("scans.npz"), guess_format("aa3_lsr2.mat")
    ('carmen', 'npz', 'victoria-park')
    """
    path = Path(path)
    name = path.name.lower()
    if path.is_dir() or name.endswith((".bag", ".db3", ".mcap")):
        return "rosbag"
    if name.endswith(".npz"):
        return "npz"
    if name.endswith(".mat"):
        return "victoria-park"
    if name.endswith((".log", ".log.gz", ".clf", ".clf.gz", ".carmen", ".carmen.gz")):
        return "carmen"
    if not path.is_file():
        raise ValueError(f"{path}: not a regular file" if path.exists() else
                         f"{path}: no such file")
    head = _head(path)
    if name.endswith((".csv", ".csv.gz")):
        first = head.lstrip().split(",", 1)[0].strip().strip('"')
        return "victoria-park" if first in ("laser", "odo") else "csv"
    if _loader("carmen").sniff(head):
        return "carmen"
    raise ValueError(f"{path}: cannot tell the log format from its name or content; "
                     f"give one of: {', '.join(FORMATS)}")


def open(path, format: str | None = None, **options) -> Dataset:
    """Open a log of 2D LIDAR scans.

    Parameters
    ----------
    path : str or path-like
        File (or rosbag2 folder).
    format : str, optional
        One of :data:`FORMATS`; guessed by :func:`guess_format` if omitted.
    **options
        Passed to the loader (see each module), e.g. ``topic=`` for bags,
        ``max_range=`` for CARMEN, ``skip_bad=True`` for all.

    Returns
    -------
    Dataset
        Iterable of :class:`~lidarfeat.Scan`, read as it goes.

    Raises
    ------
    ValueError
        Unknown format or option; :class:`FormatError` for a bad file.
    FileNotFoundError
        If `path` does not exist.

    Examples
    --------
    >>> import os, tempfile
    >>> import lidarfeat.datasets as ds
    >>> p = os.path.join(tempfile.mkdtemp(), "tiny.log")
    >>> with builtins.open(p, "w") as f:
    ...     _ = f.write("FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 1.5 host 1.5\\n")
    >>> log = ds.open(p)
    >>> type(log).__name__, len(log), [s.stamp for s in log]
    ('CarmenLog', 1, [1.5])
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file or folder")
    cls = _loader(format if format is not None else guess_format(path))
    try:
        return cls(path, **options)
    except TypeError as exc:
        raise ValueError(f"{cls.format} loader: {exc}") from None
