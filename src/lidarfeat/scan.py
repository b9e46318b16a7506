"""The scan model: one sweep of a 2D LIDAR, no-returns removed."""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Scan", "MAX_RANGE"]

#: Longest range (metres) taken as a return: no 2D LIDAR reaches this far,
#: and larger values are error codes (their squares would overflow).
MAX_RANGE = 1e6


@dataclass(frozen=True)
class Scan:
    """One 2D LIDAR sweep in the sensor frame (x forward, y left).

    Only valid returns are kept; ``beam`` remembers the index of each one in
    the original sweep so that a gap left by a no-return can still be seen.
    Build it with :meth:`Scan.from_ranges` rather than by hand; a scan built
    directly (or by :func:`dataclasses.replace`) is checked all the same,
    and its arrays are copied to float64 (int64 for ``beam``) where needed.

    Raises
    ------
    ValueError
        If the arrays disagree in shape, a range is not finite and in
        ``(0, min(range_max, MAX_RANGE))``, the angles are not finite and
        strictly increasing, the beams are not strictly increasing within
        ``[0, n_beams)``, or the field of view does not hold the angles.
    TypeError
        If a field is not of the documented type.

    Attributes
    ----------
    ranges : ndarray, shape (n,)
        Valid ranges in metres, in beam order.
    angles : ndarray, shape (n,)
        Bearing of each valid range in radians, strictly increasing.
    beam : ndarray of int, shape (n,)
        Index of each valid return in the original sweep.
    n_beams : int
        Number of beams in the original sweep, no-returns included.
    angle_min, angle_max : float
        Bearings of the first and last beam of the sweep (radians): the
        field of view, used when predicting what another scan can see.
    range_max : float
        Maximum range of the sensor in metres (``inf`` if unknown).
    stamp : float or None
        Time of the scan in seconds.
    pose : ndarray, shape (3,), or None
        Reference pose ``(x, y, theta)`` of the sensor in the world
        (metres, radians), where the log provides one.
    odometry : ndarray, shape (3,), or None
        Raw odometry pose of the sensor, where the log provides one.

    Examples
    --------
    >>> import numpy as np
    >>> scan = Scan.from_ranges([1.0, np.nan, 2.0, 0.0, 3.0],
    ...                         angle_min=-0.1, angle_increment=0.05)
    >>> scan.ranges
    array([1., 2., 3.])
    >>> scan.beam
    array([0, 2, 4])
    >>> scan.xy.shape
    (3, 2)
    """

    ranges: np.ndarray
    angles: np.ndarray
    beam: np.ndarray
    n_beams: int
    angle_min: float
    angle_max: float
    range_max: float = np.inf
    stamp: float | None = None
    pose: np.ndarray | None = field(default=None, compare=False)
    odometry: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self):
        def store(name, value):
            object.__setattr__(self, name, value)

        # Writable and contiguous: the compiled stages then see one array type.
        r = np.require(_real_array(self.ranges, "Scan.ranges"), np.float64, ["C", "W"])
        a = np.require(_real_array(self.angles, "Scan.angles"), np.float64, ["C", "W"])
        beam = np.asarray(self.beam)
        if beam.dtype.kind not in "iu":
            raise TypeError(f"Scan.beam must be integers, got dtype {beam.dtype}")
        beam = np.require(beam, np.int64, ["C", "W"])
        if r.ndim != 1 or a.shape != r.shape or beam.shape != r.shape:
            raise ValueError(f"Scan.ranges, angles and beam must be one-dimensional and of one "
                             f"length, got shapes {r.shape}, {a.shape}, {beam.shape}")
        n_beams = self.n_beams
        if not isinstance(n_beams, numbers.Integral) or isinstance(n_beams, bool):
            raise TypeError(f"Scan.n_beams must be an integer, got {n_beams!r}")
        if not r.shape[0] <= n_beams < 2**62:
            raise ValueError(f"Scan.n_beams ({n_beams}) must be at least the number of "
                             f"returns ({r.shape[0]}) and below 2**62")
        angle_min = _real_scalar(self.angle_min, "Scan.angle_min")
        angle_max = _real_scalar(self.angle_max, "Scan.angle_max")
        range_max = _real_scalar(self.range_max, "Scan.range_max")
        if not (np.isfinite(angle_min) and np.isfinite(angle_max) and angle_min <= angle_max):
            raise ValueError(f"Scan.angle_min ({angle_min}) and angle_max ({angle_max}) must "
                             f"be finite, in that order")
        if not range_max > 0:
            raise ValueError(f"Scan.range_max must be > 0, got {range_max}")
        if not np.all(np.isfinite(r) & (r > 0) & (r < min(range_max, MAX_RANGE))):
            raise ValueError(f"Scan.ranges must be valid returns: finite, > 0 and below "
                             f"range_max ({range_max}) and MAX_RANGE ({MAX_RANGE:g})")
        _check_increasing(a, "Scan.angles")
        if r.shape[0] and not angle_min <= a[0] <= a[-1] <= angle_max:
            raise ValueError(f"Scan.angles must lie within angle_min ({angle_min}) and "
                             f"angle_max ({angle_max})")
        if r.shape[0] and (np.any(np.diff(beam) <= 0) or beam[0] < 0 or beam[-1] >= n_beams):
            raise ValueError(f"Scan.beam must be strictly increasing beam indices in "
                             f"[0, n_beams = {n_beams})")
        store("ranges", r)
        store("angles", a)
        store("beam", beam)
        store("n_beams", int(n_beams))
        store("angle_min", angle_min)
        store("angle_max", angle_max)
        store("range_max", range_max)
        store("stamp", None if self.stamp is None else _real_scalar(self.stamp, "Scan.stamp"))
        store("pose", _pose_or_none(self.pose, "pose"))
        store("odometry", _pose_or_none(self.odometry, "odometry"))

    @classmethod
    def from_ranges(
        cls,
        ranges,
        angles=None,
        *,
        angle_min: float | None = None,
        angle_increment: float | None = None,
        range_min: float = 0.0,
        range_max: float = np.inf,
        stamp: float | None = None,
        pose=None,
        odometry=None,
    ) -> "Scan":
        """Build a scan from the raw ranges of one sweep.

        Ranges that are NaN, infinite, not positive, below `range_min`, at
        or above `range_max` or beyond ``MAX_RANGE``, or masked, are
        no-returns and are dropped.

        Parameters
        ----------
        ranges : array_like, shape (n,)
            Raw ranges in metres, in beam order: real numbers (integer or
            floating-point, any precision); masked entries of a
            :class:`numpy.ma.MaskedArray` are no-returns.
        angles : array_like, shape (n,), optional
            Bearing of every beam in radians, strictly increasing. Give
            either this or both `angle_min` and `angle_increment`.
        angle_min : float, optional
            Bearing of the first beam in radians.
        angle_increment : float, optional
            Angle between consecutive beams in radians (> 0).
        range_min : float, default 0.0
            Shortest valid range in metres.
        range_max : float, default inf
            Ranges at or above this (metres) are no-returns, as most
            sensors report "nothing seen" as their maximum range.
        stamp : float, optional
            Time of the scan in seconds.
        pose, odometry : array_like, shape (3,), optional
            Reference and odometry pose ``(x, y, theta)`` of the sensor.

        Returns
        -------
        Scan

        Raises
        ------
        ValueError
            If the shapes disagree, the angles are not strictly increasing
            or not finite, or the angle specification is incomplete.
            Masked angles are an error too (every beam has a bearing).
        TypeError
            If an argument is not real numbers (strings, complex numbers,
            booleans).

        Examples
        --------
        >>> import numpy as np
        >>> scan = Scan.from_ranges(np.full(181, 2.0), angle_min=-np.pi / 2,
        ...                         angle_increment=np.pi / 180, range_max=80.0)
        >>> len(scan), round(scan.angle_max, 4)
        (181, 1.5708)
        """
        if np.ma.isMaskedArray(ranges):
            _real_array(ranges, "ranges")
            r = np.ma.filled(ranges.astype(np.float64), np.nan)
        else:
            r = _real_array(ranges, "ranges").astype(np.float64)
        if r.ndim != 1:
            raise ValueError(f"ranges must be one-dimensional, got shape {r.shape}")
        n = r.shape[0]
        if angles is not None:
            if angle_min is not None or angle_increment is not None:
                raise ValueError("give either angles or angle_min/angle_increment, not both")
            if np.ma.is_masked(angles):
                raise ValueError("angles must not have masked entries: every beam has a "
                                 "bearing")
            a = _real_array(angles, "angles").astype(np.float64)
            if a.shape != r.shape:
                raise ValueError(
                    f"angles has shape {a.shape} but ranges has shape {r.shape}"
                )
        else:
            if angle_min is None or angle_increment is None:
                raise ValueError("give angles, or both angle_min and angle_increment")
            angle_min = _real_scalar(angle_min, "angle_min")
            angle_increment = _real_scalar(angle_increment, "angle_increment")
            if not np.isfinite(angle_min) or not np.isfinite(angle_increment):
                raise ValueError("angle_min and angle_increment must be finite")
            if angle_increment <= 0:
                raise ValueError(f"angle_increment must be > 0, got {angle_increment}")
            a = angle_min + angle_increment * np.arange(n, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            raise ValueError("angles must be finite")
        _check_increasing(a, "angles")
        range_min = _real_scalar(range_min, "range_min")
        range_max = _real_scalar(range_max, "range_max")
        if not (np.isfinite(range_min) and range_max > range_min):
            raise ValueError(f"range_max ({range_max}) must exceed range_min ({range_min}), "
                             f"which must be finite")
        with np.errstate(invalid="ignore"):
            ok = (np.isfinite(r) & (r > 0) & (r >= range_min) & (r < range_max)
                  & (r < MAX_RANGE))
        beam = np.flatnonzero(ok)
        return cls(
            ranges=r[ok],
            angles=a[ok],
            beam=beam,
            n_beams=n,
            angle_min=float(a[0]) if n else 0.0,
            angle_max=float(a[-1]) if n else 0.0,
            range_max=range_max,
            stamp=stamp,
            pose=pose,
            odometry=odometry,
        )

    @classmethod
    def from_laserscan(cls, msg, *, odometry=None) -> "Scan":
        """A scan from a ROS ``sensor_msgs/LaserScan`` message, stamped by its header.

        Any message object with the LaserScan fields will do: rclpy's,
        rospy's or the ``rosbags`` library's (no ROS installation needed).
        No-returns (NaN, +-inf, readings outside ``[range_min, range_max]``)
        are dropped, and a negative ``angle_increment`` is reversed; see
        :func:`lidarfeat.ros.laserscan_arrays`.

        Raises
        ------
        ValueError
            For a message that contradicts itself (no ranges, a negative
            range, a beam count that does not match its angles).

        Examples
        --------
        >>> from types import SimpleNamespace as M
        >>> msg = M(header=M(stamp=M(sec=7, nanosec=0), frame_id="laser"), angle_min=-0.5,
        ...         angle_max=0.5, angle_increment=0.5, range_min=0.05, range_max=10.0,
        ...         ranges=[1.0, 0.01, float("nan")])
        >>> scan = Scan.from_laserscan(msg)
        >>> scan.ranges.tolist(), scan.n_beams, scan.stamp
        ([1.0], 3, 7.0)
        """
        from .ros import scan_from_laserscan

        return scan_from_laserscan(msg, odometry=odometry)

    def __len__(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def xy(self) -> np.ndarray:
        """Cartesian points of the valid returns, shape (n, 2), metres."""
        return np.column_stack((self.ranges * np.cos(self.angles),
                                self.ranges * np.sin(self.angles)))

    @property
    def angle_increment(self) -> float:
        """Mean angle between consecutive beams of the sweep (radians)."""
        if self.n_beams < 2:
            return 0.0
        return (self.angle_max - self.angle_min) / (self.n_beams - 1)


def _real_array(value, name: str) -> np.ndarray:
    """`value` as an array of real numbers (any integer or float dtype), or an error naming
    `name`."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of numbers: {exc}") from None
    if a.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be real numbers, got dtype {a.dtype}")
    return a


def _real_scalar(value, name: str) -> float:
    """`value` as a float, or an error naming `name` (strings and booleans are not numbers)."""
    if isinstance(value, bool) or not (
            isinstance(value, numbers.Real)
            or (isinstance(value, np.ndarray) and value.ndim == 0
                and value.dtype.kind in "fiu")):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name} is too large: {value!r}") from None


def _check_increasing(a: np.ndarray, name: str) -> None:
    if a.shape[0] > 1 and not np.all(np.diff(a) > 0):
        bad = int(np.argmin(np.diff(a) > 0))
        raise ValueError(
            f"{name} must be strictly increasing (beam {bad + 1}: "
            f"{float(a[bad + 1])!r} after {float(a[bad])!r})"
        )


def _pose_or_none(value, name: str):
    if value is None:
        return None
    p = _real_array(value, name).astype(np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be three finite numbers (x, y, theta), got {value!r}")
    return p
