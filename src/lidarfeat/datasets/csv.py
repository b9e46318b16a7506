"""Scans in a CSV file: one scan per row, its angle metadata in named columns.

Layout: lines starting with ``#`` are comments; the first other line is the
header; then one row per scan. Columns, in any order:

``r0, r1, ..., r<n-1>``, required
    The ranges of the n beams, metres. An empty cell, ``nan`` or ``inf`` is
    a no-return, as are 0 and values at or above ``range_max``.
``angle_min``, ``angle_increment``
    First bearing and step, radians; required unless given to the loader
    (``angle_min=``, ``angle_increment=``) for every row.
``stamp``, ``range_min``, ``range_max``, optional
    Seconds; metres.
``x, y, theta`` and ``odom_x, odom_y, odom_theta``, optional
    Reference and odometry pose of the sensor (metres, radians).

The file may be gzip-compressed; it is read a line at a time.
"""

from __future__ import annotations

import math
import re
from typing import Iterator

import numpy as np

from ..scan import Scan
from .base import Dataset, FormatError, check_ranges, count_lines, is_log_number, text_lines

__all__ = ["CsvScans"]

_OPTIONAL = ("stamp", "angle_min", "angle_increment", "range_min", "range_max",
             "x", "y", "theta", "odom_x", "odom_y", "odom_theta")
_RANGE_COLUMN = re.compile(r"r(\d+)$")


def _number(text: str, what: str) -> float:
    text = text.strip()
    if not text:
        return math.nan
    if not is_log_number(text):
        raise ValueError(f"{what}: {text!r} is not a number")
    return float(text)


class CsvScans(Dataset):
    """Scans of a CSV file of ranges (layout in the module docstring).

    Parameters
    ----------
    path : str or path-like
    angle_min, angle_increment : float, optional
        Bearings for every row, for files without those columns (radians).
    skip_bad : bool, default False
        Skip malformed rows (counted in :attr:`n_bad`) instead of raising.

    Notes
    -----
    ``len()`` counts the data rows in one pass without parsing them.

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "scans.csv")
    >>> with open(p, "w") as f:
    ...     _ = f.write("stamp,angle_min,angle_increment,r0,r1,r2\\n"
    ...                 "0.5,-0.1,0.1,1.0,,2.0\\n")
    >>> scans = CsvScans(p)
    >>> len(scans), [s.ranges.tolist() for s in scans], next(iter(scans)).stamp
    (1, [[1.0, 2.0]], 0.5)
    """

    format = "csv"

    def __init__(self, path, *, angle_min: float | None = None,
                 angle_increment: float | None = None, skip_bad: bool = False):
        super().__init__(path, skip_bad=skip_bad)
        if (angle_min is None) != (angle_increment is None):
            raise ValueError("give both angle_min and angle_increment, or neither")
        self.angle_min = angle_min
        self.angle_increment = angle_increment

    def _count(self) -> int:
        def is_row(line):
            line = line.lstrip()
            return bool(line) and not line.startswith(b"#")

        return max(count_lines(self.path, is_row) - 1, 0)  # less the header

    def _read(self) -> Iterator[Scan | FormatError]:
        name = str(self.path)
        columns = None
        for item in text_lines(self.path, name):
            if isinstance(item, FormatError):
                yield item
                return
            lineno, line = item
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            cells = line.split(",")
            if columns is None:
                try:
                    columns = self._header(cells)
                except ValueError as exc:
                    yield FormatError(name, lineno, str(exc))
                    return
                continue
            try:
                yield self._row(cells, columns)
            except ValueError as exc:
                yield FormatError(name, lineno, str(exc))
        if columns is None:
            yield FormatError(name, None, "empty file (no header)")

    def _header(self, cells):
        names = [c.strip().strip('"').strip() for c in cells]
        ranges, known = {}, {}
        for i, col in enumerate(names):
            match = _RANGE_COLUMN.match(col)
            if match:
                ranges[int(match.group(1))] = i
            elif col in _OPTIONAL:
                known[col] = i
            else:
                raise ValueError(f"header: unknown column {col!r}; expected r0..r<n-1> and "
                                 f"any of {', '.join(_OPTIONAL)}")
            if names.count(col) > 1:
                raise ValueError(f"header: column {col!r} appears twice")
        if not ranges:
            raise ValueError("header: no range columns r0, r1, ...")
        if sorted(ranges) != list(range(len(ranges))):
            missing = sorted(set(range(max(ranges) + 1)) - set(ranges))
            raise ValueError(f"header: range columns are not r0..r{max(ranges)} "
                             f"(missing r{missing[0]})")
        if self.angle_min is None and not {"angle_min", "angle_increment"} <= set(known):
            raise ValueError("header: no angle_min and angle_increment columns (or give "
                             "them to the loader)")
        for group in (("x", "y", "theta"), ("odom_x", "odom_y", "odom_theta")):
            if 0 < sum(k in known for k in group) < 3:
                raise ValueError(f"header: give all of {', '.join(group)} or none")
        order = [ranges[i] for i in range(len(ranges))]
        return len(names), order, known

    def _row(self, cells, columns) -> Scan:
        width, order, known = columns
        if len(cells) != width:
            raise ValueError(f"expected {width} fields ({len(order)} ranges), got {len(cells)}")
        ranges = np.array([_number(cells[i], f"r{k}") for k, i in enumerate(order)])
        check_ranges(ranges, "ranges")
        value = {k: _number(cells[i], k) for k, i in known.items()}
        for k in ("angle_min", "angle_increment", "range_min"):
            if math.isnan(value.get(k, 0.0)):
                raise ValueError(f"{k} is missing")
        pose = [value[k] for k in ("x", "y", "theta")] if "x" in value else None
        odometry = ([value[k] for k in ("odom_x", "odom_y", "odom_theta")]
                    if "odom_x" in value else None)
        range_max = value.get("range_max", math.inf)
        stamp = value.get("stamp")
        return Scan.from_ranges(
            ranges,
            angle_min=value.get("angle_min", self.angle_min),
            angle_increment=value.get("angle_increment", self.angle_increment),
            range_min=value.get("range_min", 0.0),
            range_max=math.inf if math.isnan(range_max) else range_max,
            stamp=None if stamp is None or math.isnan(stamp) else stamp,
            pose=pose, odometry=odometry)
