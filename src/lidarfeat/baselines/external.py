"""Detections from another program, read from a file, as a detector.

This puts FALKO, FLIRT or any other detector into the same evaluation as
ours: run it on the log, write its keypoints in the text format below, and
name the file on the command line.

Format (``.gz`` is read transparently)::

    # comment lines start with '#'
    S <scan index> <n> [more fields]
    K <x> <y> [more fields]        (n lines: metres, sensor frame)
    S <scan index> <n> [more fields]
    ...

One ``S`` block per scan of the log, in order, indices counting from 0; extra
fields are ignored, and so are records with another alphabetic tag (the
FALKO and FLIRT runners end their files with a ``T`` timing summary).
"""

from __future__ import annotations

import gzip
import re
from pathlib import Path

import numpy as np

from ..features import Features
from ..scan import Scan

__all__ = ["ExternalDetections", "read_detections", "detector_name"]

# A suffix is an extension when it is short and alphabetic: "run_a0.3_br4.txt.gz"
# keeps its "a0.3" parameter in the name.
_EXTENSION = re.compile(r"\.[A-Za-z]{1,4}$")


def detector_name(path) -> str:
    """The name a detections file gives its detector: the file name without extensions.

    Examples
    --------
    >>> detector_name("/data/intel_falko_a0.3_br4.txt.gz")
    'intel_falko_a0.3_br4'
    >>> detector_name("mine.kp")
    'mine'
    """
    name = Path(path).name
    while True:
        stripped = _EXTENSION.sub("", name)
        if stripped == name or not stripped:
            return name
        name = stripped


def _open_text(path: Path):
    with open(path, "rb") as fh:
        magic = fh.read(2)
    if magic == b"\x1f\x8b":
        return gzip.open(path, "rt", encoding="utf-8", errors="replace")
    return open(path, "rt", encoding="utf-8", errors="replace")


def read_detections(path) -> list:
    """Read a detections file into one (n, 2) array of positions per scan.

    Parameters
    ----------
    path : str or Path
        The file, plain text or gzip-compressed.

    Returns
    -------
    list of ndarray, shape (n_i, 2)
        Keypoints of each scan in its sensor frame, metres.

    Raises
    ------
    ValueError
        On any malformed line, naming the file and line number: a line
        without a record tag, a ``K`` line outside a scan, more or fewer ``K`` lines than
        announced, a scan index out of order, a field that is not a number.
    OSError
        If the file cannot be read.

    Examples
    --------
    >>> import tempfile, os
    >>> text = "# demo\\nS 0 2 12.5\\nK 1.0 2.0 0.4\\nK 3 4\\nS 1 0\\n"
    >>> with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
    ...     _ = f.write(text)
    >>> [a.tolist() for a in read_detections(f.name)]
    [[[1.0, 2.0], [3.0, 4.0]], []]
    >>> with open(f.name, "w") as g:
    ...     _ = g.write("S 0 1\\nK 1.0 x\\n")
    >>> read_detections(f.name)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: ...:2: K line: y is not a number: 'x'
    >>> os.remove(f.name)
    """
    path = Path(path)
    scans: list = []
    points: list = []
    expected = 0
    header_line = 0

    def fail(lineno, message):
        raise ValueError(f"{path}:{lineno}: {message}")

    def number(token, what, lineno, kind=float):
        try:
            value = kind(token)
        except ValueError:
            fail(lineno, f"{what} is not a{'n integer' if kind is int else ' number'}: {token!r}")
        if kind is float and not np.isfinite(value):
            fail(lineno, f"{what} is not finite: {token!r}")
        return value

    def close(lineno):
        if len(points) != expected:
            fail(header_line, f"scan {len(scans)} announces {expected} keypoints "
                 f"but has {len(points)} (block ends at line {lineno})")
        scans.append(np.array(points, dtype=np.float64).reshape(-1, 2))

    with _open_text(path) as fh:
        lineno = 0
        in_scan = False
        for lineno, line in enumerate(fh, start=1):
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            tag = fields[0]
            if tag == "S":
                if in_scan:
                    close(lineno)
                if len(fields) < 3:
                    fail(lineno, "S line needs '<scan index> <n>'")
                index = number(fields[1], "scan index", lineno, int)
                if index != len(scans):
                    fail(lineno, f"scan index {index} out of order: expected {len(scans)}")
                expected = number(fields[2], "keypoint count", lineno, int)
                if expected < 0:
                    fail(lineno, f"keypoint count must be >= 0, got {expected}")
                points, header_line, in_scan = [], lineno, True
            elif tag == "K":
                if not in_scan:
                    fail(lineno, "K line before any S line")
                if len(points) == expected:
                    fail(lineno, f"scan {len(scans)} announces {expected} keypoints "
                         "but has more")
                if len(fields) < 3:
                    fail(lineno, "K line needs '<x> <y>'")
                points.append((number(fields[1], "K line: x", lineno),
                               number(fields[2], "K line: y", lineno)))
            elif not tag.isalpha():
                fail(lineno, f"expected a record tag ('S', 'K') or a '#' comment, got {tag!r}")
        if in_scan:
            close(lineno + 1)
    return scans


class ExternalDetections:
    """Keypoints of another detector, read from a file, behind the detector interface.

    Parameters
    ----------
    path : str or Path
        A detections file (see the module documentation for the format).
    name : str, optional
        Name in tables; defaults to the file name without extensions.

    Attributes
    ----------
    name : str
    path : Path
    scans : list of ndarray, shape (n_i, 2)
        The keypoints of each scan.

    Notes
    -----
    The file holds no time stamps, so scans are matched by order: the
    i-th call of :meth:`detect` after construction (or :meth:`rewind`)
    returns the keypoints of scan i. :meth:`features` gives them by index.
    Evaluation checks that the file has as many scans as the log.

    Examples
    --------
    >>> import tempfile, os
    >>> with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
    ...     _ = f.write("S 0 1\\nK 1.5 -0.5\\nS 1 0\\n")
    >>> det = ExternalDetections(f.name)
    >>> len(det), det.features(0).xy.tolist(), det.features(0).kind.tolist()
    (2, [[1.5, -0.5]], ['keypoint'])
    >>> os.remove(f.name)
    """

    def __init__(self, path, name: str | None = None):
        self.path = Path(path)
        self.name = name or detector_name(self.path)
        self.scans = read_detections(self.path)
        self._next = 0

    def __len__(self) -> int:
        return len(self.scans)

    def features(self, index: int) -> Features:
        """The keypoints of scan `index` as :class:`~lidarfeat.Features`."""
        if not 0 <= index < len(self.scans):
            raise IndexError(f"{self.path}: has {len(self.scans)} scans, no scan {index}")
        return Features.from_xy(self.scans[index], kind="keypoint")

    def detect(self, scan: Scan) -> Features:
        """The keypoints of the next scan in file order (`scan` itself is not read)."""
        features = self.features(self._next)
        self._next += 1
        return features

    def rewind(self) -> None:
        """Make the next :meth:`detect` return the first scan again."""
        self._next = 0

    def check_scans(self, n_scans: int, log: str = "the log") -> None:
        """Raise ValueError unless the file has exactly `n_scans` scans."""
        if len(self.scans) != n_scans:
            raise ValueError(f"{self.path}: has keypoints for {len(self.scans)} scans "
                             f"but {log} has {n_scans}")
