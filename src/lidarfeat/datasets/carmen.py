"""CARMEN logs (plain or gzip): FLASER, RLASER, ROBOTLASER1/2, RAWLASER1..4.

A CARMEN log is a text file of one message per line, the message type first.
This reader streams it line by line and yields the scans of one laser
message type; ``PARAM`` lines give the laser mounting and maximum range, and
``VERTEX2`` / ``VERTEX_SE2`` lines (a pose graph, vertex *i* being the
corrected pose of scan *i*) give reference poses. See ``docs/datasets.md``.
"""

from __future__ import annotations

import collections
import difflib
import functools
import logging
import math
import os
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..scan import Scan
from .base import Dataset, FormatError, check_ranges, is_log_number, parse_numbers, text_lines

__all__ = ["CarmenLog", "CONVENTIONS", "LASER_MESSAGES"]

#: The channel on which the reader says how it chose a log's no-return value
#: (one line per log; the command line prints it on standard error).
logger = logging.getLogger(__name__)

#: Laser message types, in the order of preference when a log has several.
LASER_MESSAGES = ("FLASER", "RLASER", "ROBOTLASER1", "ROBOTLASER2",
                  "RAWLASER1", "RAWLASER2", "RAWLASER3", "RAWLASER4")

#: Bearing of beam i of n over the front 180 degrees, for FLASER and RLASER
#: (which do not state their geometry): first beam at -90 degrees and an
#: increment of 180/n ("fov/n") or 180/(n-1) ("fov/(n-1)") degrees.
CONVENTIONS = ("fov/n", "fov/(n-1)")

#: Which convention fits each beam count, as measured on the Radish logs
#: (consecutive scans at their corrected poses overlap best; docs/datasets.md).
DEFAULT_CONVENTION = {180: "fov/n", 181: "fov/(n-1)", 360: "fov/n", 361: "fov/(n-1)"}

#: A no-return reading is written as the sensor's maximum (50 m where the
#: logger clips); corrected logs scatter it over a few centimetres
#: (51.05-51.16 m in infinite-corridor).
SATURATION_BAND = 0.15

#: A SICK LMS in centimetre mode reports errors and "nothing seen" as the codes
#: 8183-8191 cm, so everything from 81.83 m up is a no-return, while genuine
#: returns reach 81.82 m outdoors (freiburg-campus).
SICK_ERROR_CODES = 81.83

#: CARMEN messages this reader knows and does not read; an unknown word that
#: resembles a laser message type is a damaged laser line instead.
OTHER_MESSAGES = frozenset({
    "PARAM", "SYNC", "ODOM", "TRUEPOS", "NEFF", "VERTEX2", "VERTEX_SE2", "EDGE2", "EDGE_SE2",
    "LASER3", "LASER4", "SONAR", "BUMPER", "SCANMARK", "POSITIONLASER", "GPSNMEA", "NMEAGGA",
    "NMEARMC", "IMU", "ROBOTVELOCITY", "BASEVELOCITY", "VECTORMOVE"})

#: How alike (difflib ratio) an unknown word and a laser message type must be
#: for the line to count as a damaged laser line: one letter changed, added or
#: lost in any of the names, while no other CARMEN message type comes near.
LASER_LIKENESS = 0.8

#: Readings are counted per centimetre up to this range (metres) to find the
#: no-return value; farther ones share one last bin.
HISTOGRAM_RANGE = 200.0

#: A value counts as the top of a log's readings when at least this fraction
#: of the readings (and at least 2) sit at it, so that a few damaged readings
#: cannot move it; the same count of readings above a stated maximum (and
#: below the no-return value) shows the statement is wrong.
ROBUST_FRACTION = 1e-5

_FIELDS_AFTER_FLASER = 9  # x y theta odom_x odom_y odom_theta ipc_timestamp host logger_ts
_FIELDS_AFTER_ROBOTLASER = 14  # laser pose, robot pose, tv rv fsd ssd turn_axis, 3 stamps
_FIELDS_AFTER_RAWLASER = 3  # timestamp host logger_timestamp


@dataclass
class _Record:
    """One laser line, parsed but not yet turned into a Scan."""

    line: int
    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    stated_max: float | None
    mount: np.ndarray  # laser pose in the robot frame
    robot_pose: np.ndarray | None  # pose field of FLASER / RLASER
    odometry: np.ndarray | None  # laser pose from odometry
    stamp: float
    vertex: np.ndarray | None = None  # reference robot pose from the pose graph


@dataclass
class _Survey:
    """What a first pass over a log tells: the scans and their readings."""

    key: tuple  # (size, mtime) of the file it describes
    n_scans: int  # laser lines of the chosen type, bad ones included
    histogram: np.ndarray  # readings per centimetre; the last bin: all beyond
    maxima: np.ndarray  # scans per centimetre of their largest reading, binned alike
    stated: float | None  # the maximum range the log states (most frequent)
    interleaved: bool  # does each vertex come just before its scan (most scans follow one)?


@dataclass
class _NoReturn:
    """The no-return threshold of a log, and how it was chosen."""

    threshold: float
    note: str | None  # what was inferred, for the user; None when stated and borne out


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     math.atan2(math.sin(a[2] + b[2]), math.cos(a[2] + b[2]))])


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The pose b in the frame of pose a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy,
                     math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))])


def _is_count(token: str) -> bool:
    return token.isascii() and token.isdigit()


@functools.lru_cache(maxsize=256)
def _resembled(word: str) -> tuple[str, ...]:
    """The laser message types an unknown message word is a damaged form of (best first)."""
    cleaned = "".join(c for c in word.upper() if c.isascii() and (c.isalnum() or c == "_"))
    if cleaned in OTHER_MESSAGES or not any(c.isalpha() for c in cleaned):
        return ()
    # A cut-off word (three letters at least) resembles every type it begins.
    scored = sorted((-(1.0 if len(cleaned) >= 3 and name.startswith(cleaned) else
                       difflib.SequenceMatcher(None, cleaned, name).ratio()), k, name)
                    for k, name in enumerate(LASER_MESSAGES))
    alike = tuple(name for ratio, _, name in scored if -ratio >= LASER_LIKENESS)
    # Junk glued to the word leaves its "LASER" to tell what the line was.
    return alike or (LASER_MESSAGES if "LASER" in cleaned else ())


def _laser_layout(tok) -> tuple[str, ...]:
    """The laser message types whose layout an unknown line has (FLASER's or ROBOTLASER's)."""
    if len(tok) > 11 and _is_count(tok[1]) and len(tok) == 2 + int(tok[1]) + _FIELDS_AFTER_FLASER:
        return ("FLASER", "RLASER")
    if len(tok) > 9 and _is_count(tok[8]):
        n = int(tok[8])
        if len(tok) > 9 + n and _is_count(tok[9 + n]):
            rest = len(tok) - 10 - n - int(tok[9 + n])
            if rest == _FIELDS_AFTER_ROBOTLASER:
                return ("ROBOTLASER1", "ROBOTLASER2")
            if rest == _FIELDS_AFTER_RAWLASER:
                return ("RAWLASER1", "RAWLASER2", "RAWLASER3", "RAWLASER4")
    return ()


class CarmenLog(Dataset):
    """Scans of a CARMEN log, streamed.

    Parameters
    ----------
    path : str or path-like
        ``.log`` or ``.log.gz`` (gzip is recognised by its content).
    message : str, optional
        Laser message type to read, one of :data:`LASER_MESSAGES`. Default:
        the first laser message type that appears in the log (the others
        are ignored, so that two lasers are never mixed in one stream).
    max_range : float, optional
        Ranges at or above this (metres) are no-returns. Default: the
        maximum the log states, checked against its readings (see Notes).
    convention : {"fov/n", "fov/(n-1)"}, optional
        Beam bearings of FLASER / RLASER; default by beam count, as
        measured (:data:`DEFAULT_CONVENTION`). ROBOTLASER and RAWLASER
        state their own start angle and resolution, which are used as is.
    skip_bad : bool, default False
        Skip malformed records (counted in :attr:`n_bad`) instead of raising.

    Notes
    -----
    *Poses.* Every pose is the laser's, in the world: the FLASER pose
    field is the robot's and is moved by ``PARAM robot_frontlaser_offset``
    (``robot_rearlaser_offset``, facing backwards, for RLASER); ROBOTLASER
    lines carry the laser pose themselves. ``pose`` is the reference pose:
    the scan's vertex where the log has a pose graph, else the
    FLASER/RLASER pose field (the corrected pose in a "corrected" log);
    ``odometry`` is the odometry pose (FLASER odom fields, ROBOTLASER laser
    pose). RAWLASER lines have neither. Vertex *i* belongs to scan *i*,
    counting every line of the laser type, damaged ones included; in a log
    that writes each vertex just before its scan, the scan takes the id of
    that vertex, so that a scan line lost in between does not move the
    poses of the scans after it. A vertex id given twice is a bad record.

    *No-return.* "Nothing seen" is written as a maximum reading. Before
    yielding the first scan the reader reads the whole log once, counting
    its readings and the largest reading of each scan per centimetre. The
    readings show a no-return value when one value is the largest reading
    of the most scans (at least 1 % of them, and more than the scans that
    read farther), with readings piling up within 0.15 m below the top of
    its scatter (at least 0.1 % of all readings, and more than in the 0.3 m
    below that band; the top is the highest value that a 1e-5 fraction of
    the readings reach, so that damaged readings cannot move it). Such a
    pile-up at 81.83 m or above is a SICK's error codes (8183-8191 cm), and
    exactly those are no-returns, since genuine outdoor returns reach 81.82
    m; otherwise the band is. The maximum the log states (``PARAM
    robot_front_laser_max`` / ``robot_rear_laser_max``, or the ROBOTLASER
    maximum-range field, its most frequent value) is used unless the
    readings contradict it: more than a few readings between it and the
    no-return value (returns beyond the stated maximum; csail states 50 m,
    and every reading above 50 m is its no-return 81.91 m, so 50 m stands,
    while freiburg-campus has genuine returns above its stated 80.99 m), or
    SICK error codes below it. Where the log states nothing, or is
    contradicted, the readings decide, and what was inferred is said in
    one line on the ``lidarfeat.datasets.carmen`` logger (level WARNING).

    *Length.* ``len()`` is the number of laser lines of the chosen type,
    bad ones included, from the same first pass (made once per log): it is
    the number of scans iteration yields plus those it skips as bad.

    Examples
    --------
    >>> import os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "tiny.log")
    >>> with open(path, "w") as f:
    ...     _ = f.write("PARAM robot_frontlaser_offset 0.1 nohost 0\\n"
    ...                 "FLASER 5 1.0 2.0 81.83 81.83 3.0 1.0 2.0 0.0 1.1 2.0 0.0 5.5 host 5.5\\n")
    >>> log = CarmenLog(path)
    >>> len(log)
    1
    >>> scan = next(iter(log))
    >>> scan.ranges, scan.n_beams, scan.stamp
    (array([1., 2., 3.]), 5, 5.5)
    >>> scan.pose.round(3).tolist(), scan.odometry.round(3).tolist()
    ([1.1, 2.0, 0.0], [1.2, 2.0, 0.0])
    >>> np.degrees([scan.angle_min, scan.angle_increment]).round(1).tolist()
    [-90.0, 45.0]
    >>> scan.range_max  # 81.83 m and up: a SICK's no-return codes
    81.83
    """

    format = "carmen"

    def __init__(self, path, *, message: str | None = None, max_range: float | None = None,
                 convention: str | None = None, skip_bad: bool = False):
        super().__init__(path, skip_bad=skip_bad)
        if message is not None and message not in LASER_MESSAGES:
            raise ValueError(f"unknown CARMEN laser message {message!r}; "
                             f"known: {', '.join(LASER_MESSAGES)}")
        if convention is not None and convention not in CONVENTIONS:
            raise ValueError(f"unknown angle convention {convention!r}; "
                             f"known: {', '.join(CONVENTIONS)}")
        if max_range is not None and not max_range > 0:
            raise ValueError(f"max_range must be > 0, got {max_range!r}")
        self.message = message
        self.max_range = None if max_range is None else float(max_range)
        self.convention = convention
        self._surveyed: _Survey | None = None

    @classmethod
    def sniff(cls, head: str) -> bool:
        """Whether the first lines of a file look like a CARMEN log.

        Examples
        --------
        >>> CarmenLog.sniff("# CARMEN Logfile\\nPARAM robot_use_laser on\\n")
        True
        >>> CarmenLog.sniff("scan,stamp,r0\\n")
        False
        """
        words = {line.split(maxsplit=1)[0] for line in head.splitlines() if line.strip()}
        return bool(words & (set(LASER_MESSAGES) | {"PARAM", "ODOM", "VERTEX2", "VERTEX_SE2",
                                                     "SYNC", "TRUEPOS", "NEFF"}))

    def _count(self) -> int:
        return self._survey().n_scans

    # -- the first pass ------------------------------------------------------------

    def _survey(self) -> _Survey:
        """The first pass over the log (made once, again only if the file changed)."""
        stat = os.stat(self.path)
        key = (stat.st_size, stat.st_mtime_ns)
        if self._surveyed is not None and self._surveyed.key == key:
            return self._surveyed
        bins = int(HISTOGRAM_RANGE * 100) + 1
        histogram = np.zeros(bins, dtype=np.int64)
        maxima = np.zeros(bins, dtype=np.int64)
        pending: list[np.ndarray] = []
        tops: list[int] = []
        n_pending = 0
        stated: collections.Counter = collections.Counter()
        reader = _Reader(self, interleaved=False)
        for record in reader.records():
            if isinstance(record, FormatError):
                continue
            if record.stated_max is not None:
                stated[record.stated_max] += 1
            r = record.ranges
            r = r[np.isfinite(r) & (r > 0)]
            if not r.size:
                continue
            cm = np.rint(np.minimum(r, HISTOGRAM_RANGE) * 100.0).astype(np.int64)
            pending.append(cm)
            tops.append(int(cm.max()))
            n_pending += cm.size
            if n_pending > 1 << 16:  # a bounded buffer keeps the pass's memory flat
                histogram += np.bincount(np.concatenate(pending), minlength=bins)
                maxima += np.bincount(tops, minlength=bins)
                pending, tops, n_pending = [], [], 0
        if pending:
            histogram += np.bincount(np.concatenate(pending), minlength=bins)
            maxima += np.bincount(tops, minlength=bins)
        if self.message is None:
            self.message = reader.message
        self._surveyed = _Survey(key, reader.n_scans, histogram, maxima,
                                 stated.most_common(1)[0][0] if stated else None,
                                 reader.n_scans > 1 and 2 * reader.n_after_vertex > reader.n_scans)
        if self.max_range is None:
            choice = _no_return(self._surveyed)
            if choice.note is not None and histogram.any():  # nothing to say of no readings
                logger.warning("%s: %s", self.path, choice.note)
        return self._surveyed

    # -- reading -----------------------------------------------------------------

    def _read(self) -> Iterator[Scan | FormatError]:
        survey = self._survey()
        range_max = self.max_range if self.max_range is not None else \
            _no_return(survey).threshold
        for record in _Reader(self, survey.interleaved).records():
            yield record if isinstance(record, FormatError) else self._to_scan(record, range_max)

    def _to_scan(self, record: _Record, range_max: float) -> Scan | FormatError:
        if record.vertex is not None:
            pose = _compose(record.vertex, record.mount)
        elif record.robot_pose is not None:
            pose = _compose(record.robot_pose, record.mount)
        else:
            pose = None
        try:
            return Scan.from_ranges(record.ranges, angle_min=record.angle_min,
                                    angle_increment=record.angle_increment,
                                    range_max=range_max, stamp=record.stamp,
                                    pose=pose, odometry=record.odometry)
        except ValueError as exc:
            return FormatError(self.path, record.line, str(exc))


def _no_return(survey: _Survey) -> _NoReturn:
    """The no-return threshold of a surveyed log (see :class:`CarmenLog`, Notes)."""
    h = survey.histogram
    total = int(h.sum())
    enough = max(2, math.ceil(ROBUST_FRACTION * total))
    pile = _pile_up(survey, enough)
    stated = survey.stated
    if stated is not None and pile is not None and stated > pile[2] == SICK_ERROR_CODES:
        return _NoReturn(pile[2], f"the stated maximum range {stated:g} m lies above a SICK's "
                         f"no-return codes (81.83 m and up), the most frequent maximum of a "
                         f"scan ({pile[0]:g} m, in {pile[1]} scans): readings from 81.83 m up "
                         "are taken as no-returns")
    if stated is not None:
        # Readings the statement calls no-return but the data call genuine.
        upper = h.size - 1 if pile is None or pile[2] <= stated else round(pile[2] * 100)
        beyond = int(h[min(round(stated * 100), upper):upper].sum())
        if beyond < enough:
            return _NoReturn(stated, None)
        if pile is None or pile[2] <= stated:
            return _NoReturn(math.inf, f"{beyond} readings exceed the stated maximum range "
                             f"{stated:g} m, and no value piles up above it: every reading "
                             "is taken as a return")
        return _NoReturn(pile[2], f"{beyond} readings exceed the stated maximum range "
                         f"{stated:g} m; readings from {pile[2]:g} m up are taken as no-returns "
                         f"instead (the most frequent maximum of a scan, {pile[0]:g} m, "
                         f"in {pile[1]} scans)")
    if pile is None:
        return _NoReturn(math.inf, "no maximum range stated, and no value is the maximum of "
                         "many scans: every reading is taken as a return")
    return _NoReturn(pile[2], f"no maximum range stated; readings from {pile[2]:g} m up are "
                     f"taken as no-returns (the most frequent maximum of a scan, "
                     f"{pile[0]:g} m, in {pile[1]} of {survey.n_scans} scans)")


def _pile_up(survey: _Survey, enough: int) -> tuple[float, int, float] | None:
    """The no-return value the readings show: (value m, scans it tops, threshold m), or None."""
    h, maxima = survey.histogram, survey.maxima
    mode = int(np.argmax(maxima[:-1]))
    scans_at = int(maxima[mode])
    if scans_at < max(1, 0.01 * maxima.sum()):
        return None
    band = round(SATURATION_BAND * 100)
    # A corrected log scatters the value over a few centimetres: the top of
    # the scatter, where enough readings still reach, sets the band.
    reached = np.flatnonzero(h[mode:mode + band + 1] >= enough)
    top = mode + int(reached[-1]) if reached.size else mode
    in_band = int(h[max(top - band, 0):top + 1].sum())
    below = int(h[max(top - 3 * band, 0):max(top - band, 0)].sum())
    scans_beyond = int(maxima[top + band + 1:].sum())
    if in_band < max(2, 1e-3 * h.sum()) or in_band <= below or scans_beyond >= scans_at:
        return None
    value = top / 100.0
    return (mode / 100.0, scans_at,
            SICK_ERROR_CODES if value >= SICK_ERROR_CODES else value - SATURATION_BAND)


class _Reader:
    """One pass over a CARMEN log: its laser records and bad records, in order."""

    def __init__(self, log: CarmenLog, interleaved: bool):
        self.log = log
        self.interleaved = interleaved
        self.name = str(log.path)
        self.message = log.message
        self.front_offset = self.rear_offset = 0.0
        self.front_max: float | None = None
        self.rear_max: float | None = None
        self.n_scans = 0  # laser lines of the chosen type so far, bad ones included
        self.next_id = 0  # the id the next scan takes unless a vertex just before it says
        self.vertices: dict[int, np.ndarray] = {}
        self.vertex_lines: dict[int, int] = {}  # id -> line, for every vertex seen
        self.since_scan: list[int] = []  # ids of the vertices read since the last scan
        self.n_after_vertex = 0  # scans with a vertex read since the scan before them
        # laser types resembled by each damaged laser line read before the type is known
        self.damaged_first: list[tuple[str, ...]] = []

    def records(self) -> Iterator[_Record | FormatError]:
        empty = True
        for item in text_lines(self.log.path, self.name):
            if isinstance(item, FormatError):
                empty = False
                yield item
                continue
            lineno, line = item
            empty = empty and not line.strip()
            try:
                record = self._parse_line(lineno, line)
            except ValueError as exc:
                record = FormatError(self.name, lineno, str(exc))
            if record is not None:
                yield record
        if empty:
            yield FormatError(self.name, None, "empty file")

    def _scan_id(self) -> int:
        """The id of the scan now read: see :class:`CarmenLog`, Notes (poses)."""
        self.n_after_vertex += bool(self.since_scan)
        if self.interleaved and self.since_scan:
            sid = self.since_scan[-1]
        else:
            sid = self.next_id
        self.since_scan = []
        self.next_id = sid + 1
        self.n_scans += 1
        return sid

    def _parse_line(self, lineno, line) -> _Record | None:
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            return None
        word = tok[0]
        if word in LASER_MESSAGES:
            if self.message is None:
                self.message = word
                # Damaged laser lines before the first whole one: those of this type count.
                for like in self.damaged_first:
                    if word in like:
                        self.n_scans += 1
                        self.next_id += 1
            if word != self.message:
                return None
            vertex = self.vertices.pop(self._scan_id(), None)
            if word in ("FLASER", "RLASER"):
                record = self._parse_flaser(lineno, tok)
            else:
                record = self._parse_robotlaser(lineno, tok)
            record.vertex = vertex
            return record
        if word == "PARAM":
            self._parse_param(tok)
            return None
        if word in ("VERTEX2", "VERTEX_SE2"):
            self._parse_vertex(lineno, tok)
            return None
        if word in OTHER_MESSAGES:
            return None
        # An unknown word. A damaged laser line still takes its scan's place,
        # or the pose graph would shift onto the wrong scans after it.
        # Junk can also split the word, or come before it as a word of its own.
        like = (_resembled(word) or _laser_layout(tok)
                or next((r for r in map(_resembled, tok[1:3]) if r), ()))
        if like:
            if self.message is None:
                # Which laser this is becomes known with the first whole laser line.
                self.damaged_first.append(like)
                self.since_scan = []
                guess = " or ".join(like[:2])
            elif self.message in like:
                self.vertices.pop(self._scan_id(), None)
                guess = self.message
            else:
                guess = like[0]
            raise ValueError(f"{word[:20]!r} is not a CARMEN message type "
                             f"(a damaged {guess} line?)")
        # Message types are upper-case words; anything else is not a CARMEN line
        # (binary junk, a cut-off line glued to the next).
        if not (word[0].isalpha() and word.isascii() and word.isupper()
                and word.replace("_", "").isalnum()):
            raise ValueError(f"{word[:20]!r} is not a CARMEN message type")
        return None

    def _parse_vertex(self, lineno, tok) -> None:
        word = tok[0]
        if len(tok) < 5:
            raise ValueError(f"{word}: expected 'id x y theta', got {len(tok) - 1} fields")
        if not _is_count(tok[1]):
            raise ValueError(f"{word}: vertex id {tok[1]!r} is not an integer")
        vid = int(tok[1])
        pose = parse_numbers(tok[2:5], f"{word} pose")
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"{word}: pose of vertex {vid} is not finite")
        if vid in self.vertex_lines:
            # Either of the two may be the damaged one: the scan gets neither.
            self.vertices.pop(vid, None)
            raise ValueError(f"{word}: vertex {vid} given twice (first at line "
                             f"{self.vertex_lines[vid]})")
        self.vertex_lines[vid] = lineno
        self.vertices[vid] = pose
        self.since_scan.append(vid)

    def _parse_param(self, tok) -> None:
        if len(tok) < 3:
            return
        key = {"robot_frontlaser_offset": "front_offset", "robot_rearlaser_offset": "rear_offset",
               "robot_front_laser_max": "front_max", "robot_rear_laser_max": "rear_max"}.get(tok[1])
        if key is None:
            return
        value = parse_numbers(tok[2:3], f"PARAM {tok[1]}")[0]
        if not math.isfinite(value) or (key.endswith("max") and not value > 0):
            raise ValueError(f"PARAM {tok[1]}: {tok[2]!r} is not a "
                             f"{'positive ' if key.endswith('max') else ''}finite number")
        setattr(self, key, float(value))

    def _parse_flaser(self, lineno, tok) -> _Record:
        word = tok[0]
        n = self._beam_count(word, tok, 1)
        if len(tok) != 2 + n + _FIELDS_AFTER_FLASER:
            got = len(tok) - 2 - _FIELDS_AFTER_FLASER
            if got >= 0 and not is_log_number(tok[-2]):
                raise ValueError(f"{word}: expected {n} ranges, got {got}")
            raise ValueError(f"{word}: expected {2 + n + _FIELDS_AFTER_FLASER} fields "
                             f"({n} ranges), got {len(tok)} (truncated line?)")
        ranges = parse_numbers(tok[2:2 + n], f"{word} ranges")
        check_ranges(ranges, f"{word} ranges")
        tail = parse_numbers(tok[2 + n:2 + n + 7], f"{word} pose and timestamp")
        if not np.all(np.isfinite(tail[:6])):
            raise ValueError(f"{word}: pose is not finite")
        stamp = _stamp(word, tail[6], tok[2 + n + 6])
        convention = self.log.convention or DEFAULT_CONVENTION.get(n, "fov/(n-1)")
        increment = math.pi / (n if convention == "fov/n" else max(n - 1, 1))
        if word == "FLASER":
            mount = np.array([self.front_offset, 0.0, 0.0])
            stated = self.front_max
        else:
            mount = np.array([-self.rear_offset, 0.0, math.pi])
            stated = self.rear_max
        return _Record(lineno, ranges, -math.pi / 2, increment, stated, mount,
                       robot_pose=tail[0:3], odometry=_compose(tail[3:6], mount), stamp=stamp)

    def _parse_robotlaser(self, lineno, tok) -> _Record:
        word = tok[0]
        raw = word.startswith("RAWLASER")
        if len(tok) < 9:
            raise ValueError(f"{word}: expected the laser geometry and a beam count, "
                             f"got {len(tok) - 1} fields (truncated line?)")
        geometry = parse_numbers(tok[2:6], f"{word} start angle, field of view, "
                                 "resolution and maximum range")
        start, _fov, resolution, stated = (float(v) for v in geometry)
        if not (math.isfinite(start) and math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"{word}: bad geometry (start angle {start:g}, "
                             f"resolution {resolution:g})")
        n = self._beam_count(word, tok, 8)
        if not math.isfinite(start + resolution * n):
            raise ValueError(f"{word}: bad geometry ({n} beams of {resolution:g} rad)")
        after = _FIELDS_AFTER_RAWLASER if raw else _FIELDS_AFTER_ROBOTLASER
        if len(tok) < 10 + n or not _is_count(tok[9 + n]):
            raise ValueError(self._robotlaser_shape(word, tok, n, after))
        ranges = parse_numbers(tok[9:9 + n], f"{word} ranges")
        check_ranges(ranges, f"{word} ranges")
        n_rem = int(tok[9 + n])
        expected = 10 + n + n_rem + after
        if len(tok) != expected:
            raise ValueError(self._robotlaser_shape(word, tok, n, after))
        rest = tok[10 + n + n_rem:]
        stamp = _stamp(word, parse_numbers(rest[-3:-2], f"{word} timestamp")[0], rest[-3])
        if raw:
            mount, odometry, robot_pose = np.zeros(3), None, None
        else:
            poses = parse_numbers(rest[:6], f"{word} laser and robot pose")
            if not np.all(np.isfinite(poses)):
                raise ValueError(f"{word}: laser or robot pose is not finite")
            odometry, robot_odometry = poses[0:3], poses[3:6]
            mount = _relative(robot_odometry, odometry)
            robot_pose = None
        return _Record(lineno, ranges, start, resolution,
                       stated if math.isfinite(stated) and stated > 0 else None, mount,
                       robot_pose, odometry, stamp)

    @staticmethod
    def _robotlaser_shape(word, tok, n, after) -> str:
        """Why a ROBOTLASER / RAWLASER line has the wrong number of fields."""
        # The line is whole (ends with host and logger time stamp) if the beam count
        # alone is wrong: then some other count of ranges makes it add up.
        if len(tok) > after and not is_log_number(tok[-2]):
            for m in range(len(tok) - 10):
                if _is_count(tok[9 + m]) and len(tok) == 10 + m + int(tok[9 + m]) + after:
                    return f"{word}: beam count is {n}, but the line holds {m} ranges"
            return (f"{word}: expected {n} ranges, a remission count and its remissions "
                    f"before the {after} trailing fields; the counts do not add up")
        return (f"{word}: expected {n} ranges, a remission count, the remissions and "
                f"{after} trailing fields, got {len(tok)} fields in all (truncated line?)")

    @staticmethod
    def _beam_count(word, tok, at, what="beam count") -> int:
        if len(tok) <= at:
            raise ValueError(f"{word}: missing {what}")
        text = tok[at]
        if text.startswith("-") and _is_count(text[1:]):
            raise ValueError(f"{word}: negative {what} {text}")
        if not _is_count(text):
            raise ValueError(f"{word}: {what} {text!r} is not an integer")
        return int(text)


def _stamp(word: str, value: float, token: str) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{word}: timestamp {token!r} is not finite")
    return float(value)
