"""The interface every loader shares, and the helpers they have in common."""

from __future__ import annotations

import gzip
import io
import zlib
from pathlib import Path
from typing import Iterator

import numpy as np

from ..scan import Scan

__all__ = ["Dataset", "FormatError", "check_ranges", "count_lines", "is_gzip", "is_log_number",
           "parse_numbers", "text_lines"]

#: How many skipped records a loader keeps for the report; the count is exact.
MAX_KEPT_ERRORS = 20


class FormatError(ValueError):
    """A record of a log that cannot be read.

    Parameters
    ----------
    file : str or path-like
        The file, as the user named it.
    where : int or str or None
        Line number (1-based) for text formats, or a description such as
        ``"message 12"`` for binary ones; None when it concerns the whole file.
    reason : str
        What is wrong, starting with the record type where there is one.

    Examples
    --------
    >>> err = FormatError("intel.log.gz", 1234, "FLASER: expected 180 ranges, got 179")
    >>> str(err)
    'intel.log.gz:1234: FLASER: expected 180 ranges, got 179'
    >>> err.line, err.reason
    (1234, 'FLASER: expected 180 ranges, got 179')
    >>> str(FormatError("run.bag", "message 7", "LaserScan: no ranges"))
    'run.bag: message 7: LaserScan: no ranges'
    """

    def __init__(self, file, where, reason: str):
        self.file = str(file)
        self.where = where
        self.reason = reason
        if where is None:
            text = f"{self.file}: {reason}"
        elif isinstance(where, int):
            text = f"{self.file}:{where}: {reason}"
        else:
            text = f"{self.file}: {where}: {reason}"
        super().__init__(text)

    @property
    def line(self) -> int | None:
        """The line number, for text formats (None otherwise)."""
        return self.where if isinstance(self.where, int) else None

    def __reduce__(self):
        # Keeps the error picklable, so it survives a trip through a worker pool.
        return (type(self), (self.file, self.where, self.reason))


class Dataset:
    """A log of 2D LIDAR scans, read one scan at a time.

    Subclasses implement :meth:`_read`, which yields each scan as a
    :class:`~lidarfeat.Scan` and each bad record as a :class:`FormatError`
    (yielded, not raised, so that iteration can go on past it); they may
    implement :meth:`_count` when the number of scans is cheap to know.
    Iterating raises the first error, or, with ``skip_bad=True``, skips it
    and counts it in :attr:`n_bad`.

    Parameters
    ----------
    path : str or path-like
        The log.
    skip_bad : bool, default False
        Skip bad records instead of raising :class:`FormatError`.

    Attributes
    ----------
    path : pathlib.Path
    n_bad : int
        Bad records skipped by the last iteration.
    bad : list of FormatError
        The first few of them (at most 20), for the report.

    Examples
    --------
    >>> import numpy as np
    >>> class Two(Dataset):
    ...     format = "two"
    ...     def _read(self):
    ...         yield Scan.from_ranges([1.0, 2.0], angle_min=0.0, angle_increment=0.1)
    ...         yield FormatError(self.path, 2, "broken")
    ...         yield Scan.from_ranges([3.0, 4.0], angle_min=0.0, angle_increment=0.1)
    >>> [len(s) for s in Two("x.log", skip_bad=True)]
    [2, 2]
    >>> list(Two("x.log"))
    Traceback (most recent call last):
    ...
    lidarfeat.datasets.base.FormatError: x.log:2: broken
    """

    #: Name of the format, as given to ``open(format=...)``.
    format: str = ""

    def __init__(self, path, *, skip_bad: bool = False):
        self.path = Path(path)
        self.skip_bad = bool(skip_bad)
        self.n_bad = 0
        self.bad: list[FormatError] = []

    def __iter__(self) -> Iterator[Scan]:
        self.n_bad = 0
        self.bad = []
        for item in self._read():
            if isinstance(item, FormatError):
                if not self.skip_bad:
                    raise item
                self.n_bad += 1
                if len(self.bad) < MAX_KEPT_ERRORS:
                    self.bad.append(item)
                continue
            yield item

    def __len__(self) -> int:
        n = self._count()
        if n is None:
            raise TypeError(f"the number of scans in a {self.format} log is not known "
                            "without reading it")
        return n

    def _read(self) -> Iterator[Scan | FormatError]:
        raise NotImplementedError

    def _count(self) -> int | None:
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.path)!r})"


def is_gzip(path) -> bool:
    """Whether the file starts with the gzip magic number."""
    with open(path, "rb") as f:
        return f.read(2) == b"\x1f\x8b"


def count_lines(path, predicate) -> int:
    """Lines (bytes) of a plain or gzip file for which `predicate` is true, in one pass.

    Used for ``len()``; a damaged gzip stream ends the count (iterating the
    log reports the damage).

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "x.txt")
    >>> with open(p, "w") as f:
    ...     _ = f.write("a 1\\nb 2\\na 3\\n")
    >>> count_lines(p, lambda line: line.startswith(b"a"))
    2
    """
    n = 0
    with (gzip.open(path, "rb") if is_gzip(path) else open(path, "rb")) as f:
        try:
            for line in f:
                n += bool(predicate(line))
        except (EOFError, OSError, zlib.error):
            pass
    return n


#: Bytes read from the start of a file to tell text from binary data.
TEXT_PROBE = 4096

#: A file whose first bytes are more than this fraction of control
#: characters and undecodable bytes is not a text file (a text log with a
#: damaged line in it stays far below).
BINARY_FRACTION = 0.3


def _binary_fraction(data: bytes) -> float:
    """Share of `data` that is control characters (other than whitespace) or not UTF-8."""
    if not data:
        return 0.0
    text = data.decode("utf-8", errors="replace")
    bad = sum(1 for c in text if c == "\ufffd" or (c < " " and c not in "\t\n\r\x0b\x0c"))
    return bad / len(text)


def text_lines(path, file=None) -> Iterator[tuple[int, str] | FormatError]:
    """The lines of a text file, plain or gzip, numbered from 1, streamed.

    A UTF-8 byte order mark at the start is dropped. Undecodable bytes
    become U+FFFD, so that they show up as a malformed record rather than
    a decoding traceback; a file that starts with binary data is reported
    as ``not a text file`` without its bytes. A damaged gzip stream ends
    the lines with a :class:`FormatError` saying so.

    Parameters
    ----------
    path : str or path-like
    file : str, optional
        Name for error messages (default: `path`).

    Examples
    --------
    >>> import gzip, os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "a.log.gz")
    >>> with gzip.open(p, "wt") as f:
    ...     _ = f.write("one\\ntwo\\n")
    >>> list(text_lines(p))
    [(1, 'one'), (2, 'two')]
    >>> with open(p, "r+b") as f:
    ...     _ = f.truncate(os.path.getsize(p) - 6)
    >>> [str(x) if isinstance(x, FormatError) else x for x in text_lines(p)][-1]
    '...a.log.gz:3: truncated gzip file (the compressed stream ends early)'
    >>> with open(p, "wb") as f:
    ...     _ = f.write(bytes(range(256)))
    >>> [str(x) for x in text_lines(p)]
    ['...a.log.gz: not a text file (binary data in its first bytes)']
    """
    name = str(path) if file is None else file
    raw = gzip.open(path, "rb") if is_gzip(path) else open(path, "rb")
    lineno = 0
    try:
        try:
            head = raw.peek(TEXT_PROBE)[:TEXT_PROBE]
        except (EOFError, OSError, zlib.error):
            head = b""  # a damaged gzip stream: reported below, where it breaks
        if _binary_fraction(head) > BINARY_FRACTION:
            yield FormatError(name, None, "not a text file (binary data in its first bytes)")
            return
        with io.TextIOWrapper(raw, encoding="utf-8-sig", errors="replace", newline=None) as f:
            while True:
                try:
                    line = f.readline()
                except EOFError:
                    yield FormatError(name, lineno + 1,
                                      "truncated gzip file (the compressed stream ends early)")
                    return
                except (gzip.BadGzipFile, zlib.error) as exc:
                    yield FormatError(name, lineno + 1, f"corrupt gzip file ({exc})")
                    return
                if not line:
                    return
                lineno += 1
                yield lineno, line.rstrip("\r\n")
    finally:
        raw.close()


def is_log_number(token: str) -> bool:
    """Whether `token` is a number as a log writes it.

    ``float`` and NumPy also read ``2_68`` as 268 and non-ASCII digits as
    digits; in a log those are damage.

    Examples
    --------
    >>> [is_log_number(t) for t in ("2.68", "-1e6", "nan", "2_68", "\u0662", "x")]
    [True, True, True, False, False, False]
    """
    if "_" in token or not token.isascii():
        return False
    try:
        float(token)
    except ValueError:
        return False
    return True


def parse_numbers(tokens, what: str) -> np.ndarray:
    """Tokens as float64, or a ValueError naming the first bad one.

    Only numbers as a log writes them are accepted (:func:`is_log_number`).

    Examples
    --------
    >>> parse_numbers(["1", "2.5", "nan"], "ranges")
    array([1. , 2.5, nan])
    >>> parse_numbers(["1", "x"], "ranges")
    Traceback (most recent call last):
    ...
    ValueError: ranges: 'x' (item 2) is not a number
    >>> parse_numbers(["1", "2_68"], "ranges")
    Traceback (most recent call last):
    ...
    ValueError: ranges: '2_68' (item 2) is not a number
    """
    try:
        values = np.array(tokens, dtype=np.float64)
        joined = "".join(tokens)
        if "_" not in joined and joined.isascii():
            return values
    except ValueError:
        pass
    i, tok = next((i, tok) for i, tok in enumerate(tokens) if not is_log_number(tok))
    raise ValueError(f"{what}: {tok.strip()!r} (item {i + 1}) is not a number")


def check_ranges(ranges: np.ndarray, what: str) -> None:
    """Raise ValueError for a negative range; NaN and +-inf are no-returns.

    The infinities follow ROS REP 117 (+inf: nothing within range, -inf:
    too close to measure); a negative finite range has no such meaning and
    marks a damaged record.

    Examples
    --------
    >>> check_ranges(np.array([1.0, np.nan, np.inf, -np.inf]), "ranges")
    >>> check_ranges(np.array([1.0, -0.5]), "ranges")
    Traceback (most recent call last):
    ...
    ValueError: ranges: negative range -0.5 at beam 1
    """
    with np.errstate(invalid="ignore"):
        neg = np.flatnonzero(np.isfinite(ranges) & (ranges < 0))
    if neg.size:
        raise ValueError(f"{what}: negative range {ranges[neg[0]]:g} at beam {neg[0]}")
