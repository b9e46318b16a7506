"""Scans in a NumPy ``.npz`` archive: a ranges matrix plus angle metadata.

Layout (one scan per row; N scans of n beams):

``ranges`` (N, n), float, required
    Metres; NaN, inf, 0 and values at or above ``range_max`` are no-returns.
``angles`` (n,) *or* ``angle_min`` and ``angle_increment``, required
    Bearings in radians: every beam's, or first beam and step (scalars, or
    (N,) arrays for one per scan).
``stamps`` (N,), ``poses`` (N, 3), ``odometry`` (N, 3), optional
    Seconds; sensor poses ``(x, y, theta)`` in the world.
``range_min``, ``range_max``, optional
    Scalars in metres.

Rows are read from the archive a block at a time, so memory stays flat
however many scans it holds (``np.savez`` and ``np.savez_compressed``
archives both stream; a Fortran-ordered array is read whole).
"""

from __future__ import annotations

import zipfile
from typing import Iterator

import numpy as np

from ..scan import Scan
from .base import Dataset, FormatError, check_ranges

__all__ = ["NpzScans"]

_PER_SCAN = ("ranges", "stamps", "poses", "odometry", "angle_min", "angle_increment")
_SCALARS = ("range_min", "range_max")
_BLOCK = 256


class _NpyRows:
    """Rows of one ``.npy`` member of a zip archive, read a block at a time."""

    def __init__(self, zf: zipfile.ZipFile, member: str, file):
        self.name = member[:-4]
        self.stream = zf.open(member)
        try:
            version = np.lib.format.read_magic(self.stream)
            header = {(1, 0): np.lib.format.read_array_header_1_0,
                      (2, 0): np.lib.format.read_array_header_2_0}.get(version)
            if header is None:
                raise ValueError(f".npy format version {version} is not supported")
            shape, fortran, dtype = header(self.stream)
        except ValueError as exc:
            raise FormatError(file, self.name, f"not a NumPy array ({exc})") from None
        if dtype.hasobject:
            raise FormatError(file, self.name, "object arrays are not read (they need pickle)")
        self.shape, self.dtype = shape, dtype
        # Rows of a Fortran-ordered array are not contiguous: read it whole.
        self.whole = (np.lib.format.read_array(zf.open(member))
                      if fortran and len(shape) > 1 else None)
        self.file = file
        self.row_items = int(np.prod(shape[1:], dtype=np.int64))
        self.done = 0

    def read(self, n: int) -> np.ndarray:
        """The next `n` rows (fewer at the end)."""
        n = min(n, self.shape[0] - self.done)
        if self.whole is not None:
            out = self.whole[self.done:self.done + n]
        else:
            nbytes = n * self.row_items * self.dtype.itemsize
            data = self.stream.read(nbytes)
            if len(data) != nbytes:
                raise FormatError(self.file, self.name, f"truncated array: ends before row "
                                  f"{self.done + n} of {self.shape[0]}")
            out = np.frombuffer(data, dtype=self.dtype).reshape((n,) + tuple(self.shape[1:]))
        self.done += n
        return out


class NpzScans(Dataset):
    """Scans of an ``.npz`` archive (layout in the module docstring).

    Parameters
    ----------
    path : str or path-like
    skip_bad : bool, default False
        Skip bad scans (e.g. a negative range) instead of raising; an
        archive whose arrays disagree is an error either way.

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "scans.npz")
    >>> np.savez(p, ranges=[[1.0, np.nan, 2.0], [1.5, 1.5, 1.5]], angle_min=-0.1,
    ...          angle_increment=0.1, stamps=[0.0, 0.1])
    >>> scans = NpzScans(p)
    >>> len(scans), [len(s) for s in scans], [s.stamp for s in scans]
    (2, [2, 3], [0.0, 0.1])
    """

    format = "npz"

    def _open(self):
        try:
            zf = zipfile.ZipFile(self.path)
        except (zipfile.BadZipFile, OSError) as exc:
            raise FormatError(self.path, None, f"not a readable .npz archive ({exc})") from None
        members = {m[:-4]: m for m in zf.namelist() if m.endswith(".npy")}
        if "ranges" not in members:
            zf.close()
            raise FormatError(self.path, None, "missing array 'ranges' (arrays: "
                              f"{', '.join(sorted(members)) or 'none'})")
        return zf, members

    def _count(self) -> int:
        zf, members = self._open()
        with zf:
            return int(_NpyRows(zf, members["ranges"], self.path).shape[0])

    def _read(self) -> Iterator[Scan | FormatError]:
        try:
            zf, members = self._open()
        except FormatError as exc:
            yield exc
            return
        with zf:
            try:
                rows, fixed = self._layout(zf, members)
            except (FormatError, zipfile.BadZipFile, EOFError, OSError) as exc:
                yield exc if isinstance(exc, FormatError) else FormatError(
                    self.path, None, f"damaged archive ({exc})")
                return
            total = rows["ranges"].shape[0]
            if total == 0:
                yield FormatError(self.path, None, "'ranges' holds no scans")
                return
            index = 0
            while index < total:
                try:
                    block = {k: r.read(_BLOCK) for k, r in rows.items()}
                except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
                    yield exc if isinstance(exc, FormatError) else FormatError(
                        self.path, f"scan {index}", f"damaged archive ({exc})")
                    return
                for j in range(block["ranges"].shape[0]):
                    yield self._scan(index, {k: v[j] for k, v in block.items()}, fixed)
                    index += 1

    def _layout(self, zf, members):
        rows = {k: _NpyRows(zf, members[k], self.path) for k in _PER_SCAN if k in members}
        fixed = {k: np.lib.format.read_array(zf.open(members[k])) for k in ("angles", *_SCALARS)
                 if k in members}
        for k in ("angle_min", "angle_increment"):
            if k in rows and rows[k].shape == ():
                del rows[k]
                fixed[k] = np.lib.format.read_array(zf.open(members[k]))
        ranges = rows["ranges"]
        if len(ranges.shape) != 2:
            raise FormatError(self.path, "ranges",
                              f"expected (scans, beams), got shape {ranges.shape}")
        n, beams = ranges.shape
        expect = {"stamps": (n,), "poses": (n, 3), "odometry": (n, 3), "angle_min": (n,),
                  "angle_increment": (n,)}
        for k, r in rows.items():
            if k != "ranges" and tuple(r.shape) != expect[k]:
                raise FormatError(self.path, k, f"expected shape {expect[k]}, got {r.shape}")
        if "angles" in fixed:
            if fixed["angles"].shape != (beams,):
                raise FormatError(self.path, "angles", f"expected shape ({beams},) for "
                                  f"{beams} beams, got {fixed['angles'].shape}")
            if "angle_min" in members or "angle_increment" in members:
                raise FormatError(self.path, None, "give 'angles' or 'angle_min' and "
                                  "'angle_increment', not both")
        elif not all(k in rows or k in fixed for k in ("angle_min", "angle_increment")):
            raise FormatError(self.path, None, "missing the beam angles: give 'angles', or "
                              "'angle_min' and 'angle_increment'")
        for k in _SCALARS:
            if k in fixed and fixed[k].shape != ():
                raise FormatError(self.path, k, f"expected a scalar, got shape {fixed[k].shape}")
        return rows, fixed

    def _scan(self, index, row, fixed) -> Scan | FormatError:
        values = {**fixed, **row}
        try:
            ranges = np.asarray(values["ranges"], dtype=np.float64)
            check_ranges(ranges, "ranges")
            angles = {"angles": values["angles"]} if "angles" in values else {
                "angle_min": float(values["angle_min"]),
                "angle_increment": float(values["angle_increment"])}
            return Scan.from_ranges(
                ranges, **angles,
                range_min=float(values.get("range_min", 0.0)),
                range_max=float(values.get("range_max", np.inf)),
                stamp=float(values["stamps"]) if "stamps" in values else None,
                pose=values.get("poses"), odometry=values.get("odometry"))
        except (TypeError, ValueError) as exc:
            return FormatError(self.path, f"scan {index}", str(exc))
