"""Victoria Park (Sydney; Guivant & Nebot): the MATLAB files and the CSV slice.

The laser is a SICK at the front of a utility car: 361 beams over the front
180 degrees, beam k at ``-90 + 0.5 k`` degrees in the sensor frame (x
forward), each a uint16 whose low 13 bits are the range in centimetres (the
high bits are flags) and where anything above 8000 cm is no return.

The car has no reference poses; each scan's ``odometry`` is the laser pose
integrated from the dead reckoning (speed of the rear-left wheel, steering
angle) through the vehicle model of Guivant & Nebot, see :class:`DeadReckoning`
and ``docs/datasets.md``. The GPS (``aa3_gpsx.mat``, positions only, in a
frame of its own) is read by :func:`read_gps`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Iterator

import numpy as np

from ..scan import Scan
from .base import Dataset, FormatError, count_lines, parse_numbers, text_lines

__all__ = ["VictoriaPark", "DeadReckoning", "decode_ranges", "read_gps"]

N_BEAMS = 361
ANGLE_MIN = -math.pi / 2
ANGLE_INCREMENT = math.radians(0.5)
RANGE_MASK = 0x1FFF
#: Ranges above 8000 cm are no-returns; Scan drops ranges at or above range_max.
RANGE_MAX = 80.01

#: Vehicle geometry, metres: wheelbase, encoder offset from the centre line,
#: laser position ahead of the front axle and to the left.
WHEELBASE, ENCODER_OFFSET, LASER_A, LASER_B = 2.83, 0.76, 0.95, 0.5


def decode_ranges(values) -> np.ndarray:
    """Ranges in metres from the raw uint16 words of one sweep.

    Parameters
    ----------
    values : array_like of int
        Raw words; the low 13 bits are centimetres, the rest flags.

    Returns
    -------
    ndarray of float64

    Raises
    ------
    ValueError
        If a word is not an integer in 0..65535.

    Examples
    --------
    >>> decode_ranges([83, 8191, 0x2000 | 150]).tolist()
    [0.83, 81.91, 1.5]
    """
    raw = np.asarray(values, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        bad = ~(np.isfinite(raw) & (raw >= 0) & (raw <= 0xFFFF) & (raw == np.round(raw)))
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"beam {i}: {raw[i]:g} is not a uint16 range word")
    return (raw.astype(np.uint16) & RANGE_MASK) / 100.0


class DeadReckoning:
    """The laser pose of the Victoria Park car from its dead reckoning.

    The encoder is on the rear-left wheel, `H` from the centre line, so the
    speed of the rear-axle centre is ``vc = v / (1 - tan(steer) H / L)``;
    the rear axle then moves as ``x' = vc cos(phi)``, ``y' = vc sin(phi)``,
    ``phi' = vc tan(steer) / L``, and the laser sits at ``(L + a, b)`` from
    the rear-axle centre. Each sample's speed and steering hold until the
    next (the car logged them every 25 ms), and the motion in between is
    integrated exactly (an arc of constant curvature). The rear axle starts
    at (0, 0, 0), at rest, at the time of the first call (a sample or a
    scan, whichever comes first).

    Examples
    --------
    >>> dr = DeadReckoning()
    >>> np.round(dr.laser_pose(0.0), 6).tolist()  # at rest at the start
    [3.78, 0.5, 0.0]
    >>> dr.update(0.0, speed=2.0, steering=0.0)
    >>> dr.update(1.0, speed=2.0, steering=0.0)
    >>> np.round(dr.laser_pose(1.5), 6).tolist()  # rear axle at x = 3, laser 3.78 ahead
    [6.78, 0.5, 0.0]
    """

    def __init__(self, wheelbase=WHEELBASE, encoder_offset=ENCODER_OFFSET, laser_a=LASER_A,
                 laser_b=LASER_B):
        self.L, self.H, self.a, self.b = wheelbase, encoder_offset, laser_a, laser_b
        self.state = None  # x, y, phi of the rear axle at time self.t
        self.t = None
        self.control = (0.0, 0.0)

    def _advance(self, t: float) -> tuple[float, float, float]:
        if self.state is None:
            self.state, self.t = (0.0, 0.0, 0.0), t
        x, y, phi = self.state
        dt = max(t - self.t, 0.0)
        speed, steering = self.control
        tan = math.tan(steering)
        vc = speed / (1.0 - tan * self.H / self.L)
        turn = dt * vc * tan / self.L
        # Constant speed and steering drive an arc; its chord is exact where an
        # Euler step would drift by millimetres per second in a turn.
        half = 0.5 * turn
        chord = dt * vc * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)
        return (x + chord * math.cos(phi + half), y + chord * math.sin(phi + half), phi + turn)

    def update(self, t: float, speed: float, steering: float) -> None:
        """Take one dead-reckoning sample (time in s, speed in m/s, steering in rad)."""
        self.state = self._advance(t)
        self.t = t
        self.control = (speed, steering)

    def laser_pose(self, t: float) -> np.ndarray:
        """Laser pose ``(x, y, theta)`` at time `t` (s)."""
        x, y, phi = self._advance(t)
        c, s = math.cos(phi), math.sin(phi)
        fx = self.L + self.a
        return np.array([x + c * fx - s * self.b, y + s * fx + c * self.b,
                         math.atan2(math.sin(phi), math.cos(phi))])


def _scan(ranges, stamp, odometry) -> Scan:
    return Scan.from_ranges(ranges, angle_min=ANGLE_MIN, angle_increment=ANGLE_INCREMENT,
                            range_max=RANGE_MAX, stamp=stamp, odometry=odometry)


class VictoriaPark(Dataset):
    """Scans of Victoria Park: ``aa3_lsr2.mat`` or the CSV of laser and odo rows.

    Parameters
    ----------
    path : str or path-like
        ``aa3_lsr2.mat`` (variables ``LASER``, uint16 N x 361, and ``TLsr``,
        ms), or a CSV whose rows are ``laser,<ms>,"[v0, ..., v360]"`` and
        ``odo,<ms>,<steering rad>,<speed m/s>``.
    dead_reckoning : str or path-like, optional
        ``aa3_dr.mat`` (``time`` ms, ``speed``, ``steering``) for the .mat
        form; default: the file of that name next to `path`, if there.
        Without it, scans have no odometry. Not used for the CSV, whose odo
        rows are the dead reckoning.
    skip_bad : bool, default False
        Skip malformed rows (counted in :attr:`n_bad`) instead of raising.

    Notes
    -----
    The CSV slice in the shared data has its odo columns in the order
    steering, speed: they match ``aa3_dr.mat`` to 5e-7 that way round.

    The .mat form is read whole by scipy (MATLAB v5 files cannot be read in
    part), 722 bytes a scan; the CSV is streamed. ``len()`` is exact for the
    .mat form and counts ``laser`` rows for the CSV.

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "vp.csv")
    >>> row = '"[' + ", ".join(["500"] * 180 + ["8191"] + ["500"] * 180) + ']"'
    >>> with open(p, "w") as f:
    ...     _ = f.write("odo,1000,0.0,2.0\\nlaser,1500," + row + "\\n")
    >>> vp = VictoriaPark(p)
    >>> len(vp)
    1
    >>> scan = next(iter(vp))
    >>> len(scan), scan.n_beams, scan.stamp
    (360, 361, 1.5)
    >>> np.round(scan.odometry, 3).tolist()
    [4.78, 0.5, 0.0]
    """

    format = "victoria-park"

    def __init__(self, path, *, dead_reckoning=None, skip_bad: bool = False):
        super().__init__(path, skip_bad=skip_bad)
        self.is_mat = self.path.suffix.lower() == ".mat"
        if dead_reckoning is None and self.is_mat:
            sibling = self.path.with_name("aa3_dr.mat")
            dead_reckoning = sibling if sibling.exists() else None
        self.dead_reckoning = None if dead_reckoning is None else Path(dead_reckoning)

    def _count(self) -> int:
        if self.is_mat:
            return int(self._load_mat()[0].shape[0])
        return count_lines(self.path, lambda line: line.startswith(b"laser"))

    def _read(self) -> Iterator[Scan | FormatError]:
        if self.is_mat:
            yield from self._read_mat()
        else:
            yield from self._read_csv()

    # -- CSV slice ----------------------------------------------------------------------

    def _read_csv(self) -> Iterator[Scan | FormatError]:
        name = str(self.path)
        dr = DeadReckoning()
        empty = True
        for item in text_lines(self.path, name):
            if isinstance(item, FormatError):
                yield item
                return
            lineno, line = item
            if not line.strip():
                continue
            empty = False
            try:
                scan = self._parse_row(line, dr)
            except ValueError as exc:
                yield FormatError(name, lineno, str(exc))
                continue
            if scan is not None:
                yield scan
        if empty:
            yield FormatError(name, None, "empty file")

    @staticmethod
    def _parse_row(line: str, dr: DeadReckoning) -> Scan | None:
        kind, _, rest = line.partition(",")
        kind = kind.strip()
        stamp_text, _, rest = rest.partition(",")
        if kind not in ("laser", "odo"):
            raise ValueError(f"row type {kind!r} is neither 'laser' nor 'odo'")
        if not rest:
            raise ValueError(f"{kind}: expected a time and values, got {line.strip()!r}")
        stamp = parse_numbers([stamp_text], f"{kind} time (ms)")[0] / 1000.0
        if not math.isfinite(stamp):
            raise ValueError(f"{kind}: time is not finite")
        if kind == "odo":
            values = parse_numbers(rest.split(","), "odo steering and speed")
            if values.shape != (2,) or not np.all(np.isfinite(values)):
                raise ValueError(f"odo: expected finite steering and speed, got {rest!r}")
            if dr.t is not None and stamp < dr.t:
                raise ValueError(f"odo: time {stamp:g} s goes back from {dr.t:g} s")
            dr.update(stamp, speed=float(values[1]), steering=float(values[0]))
            return None
        body = rest.strip().strip('"').strip()
        if not (body.startswith("[") and body.endswith("]")):
            raise ValueError("laser: expected the ranges as \"[v0, ..., v360]\"")
        tokens = body[1:-1].split(",")
        if len(tokens) != N_BEAMS:
            raise ValueError(f"laser: expected {N_BEAMS} ranges, got {len(tokens)}")
        ranges = decode_ranges(parse_numbers(tokens, "laser ranges"))
        return _scan(ranges, stamp, dr.laser_pose(stamp))

    # -- MATLAB files -------------------------------------------------------------------

    def _load_mat(self):
        laser = _mat_variables(self.path, ("LASER", "TLsr"))
        scans, times = laser["LASER"], laser["TLsr"].ravel()
        if scans.ndim != 2 or scans.shape[1] != N_BEAMS:
            raise FormatError(self.path, None,
                              f"LASER: expected N x {N_BEAMS} range words, got shape {scans.shape}")
        if times.shape[0] != scans.shape[0]:
            raise FormatError(self.path, None, f"TLsr has {times.shape[0]} times for "
                              f"{scans.shape[0]} scans")
        return scans, times

    def _read_mat(self) -> Iterator[Scan | FormatError]:
        try:
            scans, times = self._load_mat()
            dr_rows = self._load_dead_reckoning()
        except FormatError as exc:
            yield exc
            return
        if scans.shape[0] == 0:
            yield FormatError(self.path, None, "LASER holds no scans")
            return
        dr = DeadReckoning()
        k = 0
        for i in range(scans.shape[0]):
            stamp = float(times[i]) / 1000.0
            while dr_rows is not None and k < len(dr_rows[0]) and dr_rows[0][k] <= stamp:
                dr.update(dr_rows[0][k], speed=dr_rows[1][k], steering=dr_rows[2][k])
                k += 1
            try:
                ranges = decode_ranges(scans[i])
                yield _scan(ranges, stamp, dr.laser_pose(stamp) if dr_rows is not None else None)
            except ValueError as exc:
                yield FormatError(self.path, f"scan {i}", str(exc))

    def _load_dead_reckoning(self):
        if self.dead_reckoning is None:
            return None
        d = _mat_variables(self.dead_reckoning, ("time", "speed", "steering"))
        t, v, s = (np.asarray(d[k], dtype=np.float64).ravel()
                   for k in ("time", "speed", "steering"))
        if not (t.shape == v.shape == s.shape):
            raise FormatError(self.dead_reckoning, None,
                              f"time, speed and steering differ in length "
                              f"({t.size}, {v.size}, {s.size})")
        if not np.all(np.isfinite(t) & np.isfinite(v) & np.isfinite(s)):
            raise FormatError(self.dead_reckoning, None, "non-finite dead-reckoning sample")
        if np.any(np.diff(t) < 0):
            raise FormatError(self.dead_reckoning, None, "time is not sorted")
        return t / 1000.0, v, s


def _mat_variables(path, names) -> dict:
    import scipy.io

    try:
        data = scipy.io.loadmat(path, variable_names=list(names))
    except Exception as exc:  # scipy's reader raises whatever its decoder trips on
        raise FormatError(path, None, f"cannot read as a MATLAB file ({exc})") from None
    missing = [n for n in names if n not in data]
    if missing:
        raise FormatError(path, None, f"missing MATLAB variable(s) {', '.join(missing)}")
    return data


def read_gps(path) -> tuple[np.ndarray, np.ndarray]:
    """The GPS fixes of ``aa3_gpsx.mat``: times (s) and positions (m, its own frame).

    The file holds ``timeGps`` (ms, the clock of the laser and the dead
    reckoning) and ``Lo_m``, ``La_m`` (east and north, metres, from an
    origin of the dataset's). There is no heading, and the fixes have gaps
    and jumps: the file is returned as it is.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    times : ndarray, shape (N,)
        Seconds, sorted.
    xy : ndarray, shape (N, 2)
        ``(Lo_m, La_m)`` of each fix.

    Raises
    ------
    FormatError
        If the file cannot be read, a variable is missing, the three differ
        in length, a value is not finite or the times are not sorted.

    Examples
    --------
    >>> import os, tempfile, scipy.io
    >>> p = os.path.join(tempfile.mkdtemp(), "aa3_gpsx.mat")
    >>> scipy.io.savemat(p, {"timeGps": [[1000], [1200]], "Lo_m": [[-67.6], [-67.4]],
    ...                      "La_m": [[-41.7], [-41.5]]})
    >>> times, xy = read_gps(p)
    >>> times.tolist(), xy.tolist()
    ([1.0, 1.2], [[-67.6, -41.7], [-67.4, -41.5]])
    """
    d = _mat_variables(path, ("timeGps", "Lo_m", "La_m"))
    t, x, y = (np.asarray(d[k], dtype=np.float64).ravel() for k in ("timeGps", "Lo_m", "La_m"))
    if not (t.shape == x.shape == y.shape):
        raise FormatError(path, None, f"timeGps, Lo_m and La_m differ in length "
                          f"({t.size}, {x.size}, {y.size})")
    bad = ~(np.isfinite(t) & np.isfinite(x) & np.isfinite(y))
    if np.any(bad):
        raise FormatError(path, f"fix {int(np.flatnonzero(bad)[0])}", "non-finite GPS value")
    if np.any(np.diff(t) < 0):
        raise FormatError(path, f"fix {int(np.flatnonzero(np.diff(t) < 0)[0]) + 1}",
                          "timeGps goes back")
    return t / 1000.0, np.column_stack((x, y))
