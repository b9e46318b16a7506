"""CARMEN logs (plain or gzip): FLASER, RLASER, ROBOTLASER1/2, RAWLASER1..4.

A CARMEN log is a text file of one message per line, the message type first.
This reader streams it line by line and yields the scans of one laser
message type; ``PARAM`` lines give the laser mounting and maximum range, and
``VERTEX2`` / ``VERTEX_SE2`` lines (a pose graph, vertex *i* being the
corrected pose of scan *i*) give reference poses. See ``docs/datasets.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..scan import Scan
from .base import Dataset, FormatError, check_ranges, count_lines, parse_numbers, text_lines

__all__ = ["CarmenLog", "CONVENTIONS", "LASER_MESSAGES"]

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

_FIELDS_AFTER_FLASER = 9  # x y theta odom_x odom_y odom_theta ipc_timestamp host logger_ts
_FIELDS_AFTER_ROBOTLASER = 14  # laser pose, robot pose, tv rv fsd ssd turn_axis, 3 stamps
_FIELDS_AFTER_RAWLASER = 3  # timestamp host logger_timestamp


@dataclass
class _Record:
    """One laser line, parsed but not yet turned into a Scan."""

    line: int
    index: int
    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    stated_max: float | None
    mount: np.ndarray  # laser pose in the robot frame
    robot_pose: np.ndarray | None  # pose field of FLASER / RLASER
    odometry: np.ndarray | None  # laser pose from odometry
    stamp: float | None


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


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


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
        Ranges at or above this (metres) are no-returns. Default: found in
        the data (see Notes), else the stated maximum, else none.
    convention : {"fov/n", "fov/(n-1)"}, optional
        Beam bearings of FLASER / RLASER; default by beam count, as
        measured (:data:`DEFAULT_CONVENTION`). ROBOTLASER and RAWLASER
        state their own start angle and resolution, which are used as is.
    sample : int, default 100
        Number of leading scans read ahead to find the no-return value.
    skip_bad : bool, default False
        Skip malformed records (counted in :attr:`n_bad`) instead of raising.

    Notes
    -----
    *Poses.* Every pose is the laser's, in the world: the FLASER pose
    field is the robot's and is moved by ``PARAM robot_frontlaser_offset``
    (``robot_rearlaser_offset``, facing backwards, for RLASER); ROBOTLASER
    lines carry the laser pose themselves. ``pose`` is the reference pose:
    the vertex of the same index where the log has a pose graph, else the
    FLASER/RLASER pose field (the corrected pose in a "corrected" log);
    ``odometry`` is the odometry pose (FLASER odom fields, ROBOTLASER laser
    pose). RAWLASER lines have neither.

    *No-return.* A reading of "nothing seen" is written as the sensor's
    maximum, which ``PARAM robot_front_laser_max`` or the ROBOTLASER
    maximum-range field do not always give (csail states 50 m and writes
    81.91 m). The reader takes the largest reading of the first `sample`
    scans; if readings pile up within 0.15 m below it (at least 0.1 % of
    the readings, and more than in the 0.3 m below that band), the band is
    no-return, else the stated maximum applies. A pile-up at 81.83 m or
    above is a SICK's error codes (8183-8191 cm), and exactly those are
    no-returns, since genuine outdoor returns reach 81.82 m.

    *Length.* ``len()`` counts the laser lines of the chosen type in one
    pass over the file without parsing them (bad lines included).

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
                 convention: str | None = None, sample: int = 100, skip_bad: bool = False):
        super().__init__(path, skip_bad=skip_bad)
        if message is not None and message not in LASER_MESSAGES:
            raise ValueError(f"unknown CARMEN laser message {message!r}; "
                             f"known: {', '.join(LASER_MESSAGES)}")
        if convention is not None and convention not in CONVENTIONS:
            raise ValueError(f"unknown angle convention {convention!r}; "
                             f"known: {', '.join(CONVENTIONS)}")
        if max_range is not None and not max_range > 0:
            raise ValueError(f"max_range must be > 0, got {max_range!r}")
        if int(sample) < 1:
            raise ValueError(f"sample must be >= 1, got {sample!r}")
        self.message = message
        self.max_range = None if max_range is None else float(max_range)
        self.convention = convention
        self.sample = int(sample)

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
        lasers = tuple(m.encode() for m in LASER_MESSAGES)
        wanted = None if self.message is None else self.message.encode()

        def is_scan(line):
            nonlocal wanted
            word = line.split(None, 1)[0] if line.strip() else b""
            if wanted is None and word in lasers:
                wanted = word
            return word == wanted

        return count_lines(self.path, is_scan)

    # -- reading -----------------------------------------------------------------

    def _read(self) -> Iterator[Scan | FormatError]:
        name = str(self.path)
        state = {"front_offset": 0.0, "rear_offset": 0.0, "front_max": None, "rear_max": None,
                 "message": self.message, "index": 0}
        vertices: dict[int, np.ndarray] = {}
        # The first `sample` scans wait here until the no-return value is known.
        ahead: list[_Record | FormatError] = []
        n_ahead = 0
        range_max = self.max_range
        empty = True
        for item in text_lines(self.path, name):
            empty = empty and isinstance(item, tuple) and not item[1].strip()
            if isinstance(item, FormatError):
                record = item
            else:
                lineno, line = item
                try:
                    record = self._parse_line(lineno, line, state, vertices)
                except ValueError as exc:
                    record = FormatError(name, lineno, str(exc))
                if record is None:
                    continue
            if range_max is not None:
                yield self._to_scan(record, range_max, vertices)
                continue
            ahead.append(record)
            n_ahead += isinstance(record, _Record)
            if n_ahead == self.sample:
                range_max = self._find_max_range(ahead)
                yield from (self._to_scan(r, range_max, vertices) for r in ahead)
                ahead = []
        if ahead:
            range_max = self._find_max_range(ahead)
            yield from (self._to_scan(r, range_max, vertices) for r in ahead)
        if empty:
            yield FormatError(name, None, "empty file")

    def _parse_line(self, lineno, line, state, vertices) -> _Record | None:
        tok = line.split()
        if not tok or tok[0].startswith("#"):
            return None
        word = tok[0]
        # Message types are upper-case words; anything else is not a CARMEN line
        # (binary junk, a cut-off line glued to the next).
        if not (word[0].isalpha() and word.isupper() and word.replace("_", "").isalnum()):
            raise ValueError(f"{word[:20]!r} is not a CARMEN message type")
        if word == "PARAM":
            self._parse_param(tok, state)
            return None
        if word in ("VERTEX2", "VERTEX_SE2"):
            if len(tok) < 5:
                raise ValueError(f"{word}: expected 'id x y theta', got {len(tok) - 1} fields")
            try:
                vid = int(tok[1])
            except ValueError:
                raise ValueError(f"{word}: vertex id {tok[1]!r} is not an integer") from None
            vertices[vid] = parse_numbers(tok[2:5], f"{word} pose")
            return None
        if word not in LASER_MESSAGES:
            return None
        if state["message"] is None:
            state["message"] = word
        if word != state["message"]:
            return None
        index = state["index"]
        state["index"] += 1
        if word in ("FLASER", "RLASER"):
            return self._parse_flaser(lineno, index, tok, state)
        return self._parse_robotlaser(lineno, index, tok)

    @staticmethod
    def _parse_param(tok, state) -> None:
        if len(tok) < 3:
            return
        key = {"robot_frontlaser_offset": "front_offset", "robot_rearlaser_offset": "rear_offset",
               "robot_front_laser_max": "front_max", "robot_rear_laser_max": "rear_max"}.get(tok[1])
        if key is None:
            return
        try:
            state[key] = float(tok[2])
        except ValueError:
            raise ValueError(f"PARAM {tok[1]}: {tok[2]!r} is not a number") from None

    def _parse_flaser(self, lineno, index, tok, state) -> _Record:
        word = tok[0]
        n = self._beam_count(word, tok, 1)
        if len(tok) != 2 + n + _FIELDS_AFTER_FLASER:
            got = len(tok) - 2 - _FIELDS_AFTER_FLASER
            if got >= 0 and not _is_number(tok[-2]):
                raise ValueError(f"{word}: expected {n} ranges, got {got}")
            raise ValueError(f"{word}: expected {2 + n + _FIELDS_AFTER_FLASER} fields "
                             f"({n} ranges), got {len(tok)} (truncated line?)")
        ranges = parse_numbers(tok[2:2 + n], f"{word} ranges")
        check_ranges(ranges, f"{word} ranges")
        tail = parse_numbers(tok[2 + n:2 + n + 7], f"{word} pose and timestamp")
        if not np.all(np.isfinite(tail)):
            raise ValueError(f"{word}: pose or timestamp is not finite")
        convention = self.convention or DEFAULT_CONVENTION.get(n, "fov/(n-1)")
        increment = math.pi / (n if convention == "fov/n" else max(n - 1, 1))
        if word == "FLASER":
            mount = np.array([state["front_offset"], 0.0, 0.0])
            stated = state["front_max"]
        else:
            mount = np.array([-state["rear_offset"], 0.0, math.pi])
            stated = state["rear_max"]
        return _Record(lineno, index, ranges, -math.pi / 2, increment, stated, mount,
                       robot_pose=tail[0:3], odometry=_compose(tail[3:6], mount),
                       stamp=float(tail[6]))

    def _parse_robotlaser(self, lineno, index, tok) -> _Record:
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
        if len(tok) < 10 + n:
            raise ValueError(f"{word}: expected {n} ranges and a remission count, "
                             f"got {len(tok) - 9} fields (truncated line?)")
        ranges = parse_numbers(tok[9:9 + n], f"{word} ranges")
        check_ranges(ranges, f"{word} ranges")
        n_rem = self._beam_count(word, tok, 9 + n, what="remission count")
        after = _FIELDS_AFTER_RAWLASER if raw else _FIELDS_AFTER_ROBOTLASER
        expected = 10 + n + n_rem + after
        if len(tok) != expected:
            if not _is_number(tok[-2]) and len(tok) > after:
                raise ValueError(f"{word}: expected {n} ranges and {n_rem} remissions "
                                 f"before the {after} trailing fields, got "
                                 f"{len(tok) - 10 - after} values")
            raise ValueError(f"{word}: expected {expected} fields, got {len(tok)} "
                             "(truncated line?)")
        rest = tok[10 + n + n_rem:]
        stamp = parse_numbers(rest[-3:-2], f"{word} timestamp")[0]
        if raw:
            mount, odometry, robot_pose = np.zeros(3), None, None
        else:
            poses = parse_numbers(rest[:6], f"{word} laser and robot pose")
            if not np.all(np.isfinite(poses)):
                raise ValueError(f"{word}: laser or robot pose is not finite")
            odometry, robot_odometry = poses[0:3], poses[3:6]
            mount = _relative(robot_odometry, odometry)
            robot_pose = None
        return _Record(lineno, index, ranges, start, resolution,
                       stated if stated > 0 else None, mount, robot_pose, odometry,
                       float(stamp) if math.isfinite(stamp) else None)

    @staticmethod
    def _beam_count(word, tok, at, what="beam count") -> int:
        if len(tok) <= at:
            raise ValueError(f"{word}: missing {what}")
        try:
            n = int(tok[at])
        except ValueError:
            raise ValueError(f"{word}: {what} {tok[at]!r} is not an integer") from None
        if n < 0:
            raise ValueError(f"{word}: negative {what} {n}")
        return n

    def _find_max_range(self, records) -> float:
        good = [r for r in records if isinstance(r, _Record)]
        stated = [r.stated_max for r in good if r.stated_max is not None]
        fallback = min(stated) if stated else math.inf
        if not good:
            return fallback
        values = np.concatenate([r.ranges for r in good])
        values = values[np.isfinite(values) & (values > 0)]
        if values.size == 0:
            return fallback
        top = float(values.max())
        in_band = np.count_nonzero(values >= top - SATURATION_BAND)
        below = np.count_nonzero((values < top - SATURATION_BAND)
                                 & (values >= top - 3 * SATURATION_BAND))
        if in_band >= max(2, 1e-3 * values.size) and in_band > below:
            if top >= SICK_ERROR_CODES:
                return SICK_ERROR_CODES
            return top - SATURATION_BAND
        return fallback

    def _to_scan(self, record, range_max: float, vertices) -> Scan | FormatError:
        if isinstance(record, FormatError):
            return record
        vertex = vertices.pop(record.index, None)
        if vertex is not None:
            pose = _compose(vertex, record.mount)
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
