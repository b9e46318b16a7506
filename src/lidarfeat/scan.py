"""The scan model: one sweep of a 2D LIDAR, no-returns removed."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Scan"]


@dataclass(frozen=True)
class Scan:
    """One 2D LIDAR sweep in the sensor frame (x forward, y left).

    Only valid returns are kept; ``beam`` remembers the index of each one in
    the original sweep so that a gap left by a no-return can still be seen.
    Build it with :meth:`Scan.from_ranges` rather than by hand.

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

        Ranges that are NaN, infinite, not positive, below `range_min` or at
        or above `range_max` are no-returns and are dropped.

        Parameters
        ----------
        ranges : array_like, shape (n,)
            Raw ranges in metres, in beam order.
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

        Examples
        --------
        >>> import numpy as np
        >>> scan = Scan.from_ranges(np.full(181, 2.0), angle_min=-np.pi / 2,
        ...                         angle_increment=np.pi / 180, range_max=80.0)
        >>> len(scan), round(scan.angle_max, 4)
        (181, 1.5708)
        """
        try:
            r = np.asarray(ranges, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"ranges must be numbers: {exc}") from None
        if r.ndim != 1:
            raise ValueError(f"ranges must be one-dimensional, got shape {r.shape}")
        n = r.shape[0]
        if angles is not None:
            if angle_min is not None or angle_increment is not None:
                raise ValueError("give either angles or angle_min/angle_increment, not both")
            try:
                a = np.asarray(angles, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"angles must be numbers: {exc}") from None
            if a.shape != r.shape:
                raise ValueError(
                    f"angles has shape {a.shape} but ranges has shape {r.shape}"
                )
        else:
            if angle_min is None or angle_increment is None:
                raise ValueError("give angles, or both angle_min and angle_increment")
            if not np.isfinite(angle_min) or not np.isfinite(angle_increment):
                raise ValueError("angle_min and angle_increment must be finite")
            if angle_increment <= 0:
                raise ValueError(f"angle_increment must be > 0, got {angle_increment}")
            a = angle_min + angle_increment * np.arange(n, dtype=np.float64)
        if not np.all(np.isfinite(a)):
            raise ValueError("angles must be finite")
        if n > 1 and not np.all(np.diff(a) > 0):
            bad = int(np.argmin(np.diff(a) > 0))
            raise ValueError(
                f"angles must be strictly increasing (beam {bad + 1}: "
                f"{a[bad + 1]!r} after {a[bad]!r})"
            )
        if not range_max > range_min:
            raise ValueError(f"range_max ({range_max}) must exceed range_min ({range_min})")
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r > 0) & (r >= range_min) & (r < range_max)
        beam = np.flatnonzero(ok)
        return cls(
            ranges=r[ok],
            angles=a[ok],
            beam=beam,
            n_beams=n,
            angle_min=float(a[0]) if n else 0.0,
            angle_max=float(a[-1]) if n else 0.0,
            range_max=float(range_max),
            stamp=None if stamp is None else float(stamp),
            pose=_pose_or_none(pose, "pose"),
            odometry=_pose_or_none(odometry, "odometry"),
        )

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


def _pose_or_none(value, name: str):
    if value is None:
        return None
    p = np.asarray(value, dtype=np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be three finite numbers (x, y, theta), got {value!r}")
    return p
