"""Parameters of the structure-tensor detector, with their defaults and units."""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

import numpy as np

__all__ = ["Config"]

#: Most smoothing iterations (each is one banded solve; two or three converge).
MAX_ITERATIONS = 100
#: Largest point count a field may ask for: the compiled stages count in int64,
#: and no scan has more returns.
MAX_POINTS = 2**31 - 1


def _as_float(value) -> float:
    """`value` as a float; NaN for a number too large for one (it is then rejected)."""
    try:
        return float(value)
    except OverflowError:
        return math.nan


@dataclass(frozen=True)
class Config:
    """Every parameter of :func:`lidarfeat.extract`, in metres and radians.

    The defaults suit a 2D LIDAR of about 1 cm range noise at 0.25-1 degree
    resolution, indoors and outdoors; ``docs/tuning.md`` says how each
    one was chosen and what it trades.

    Parameters
    ----------
    sigma_r : float or None, default None
        Standard deviation of the range noise, metres. Sets the contour
        threshold, weighs the data term of the smoothing and floors the
        covariances. ``None`` measures it on every scan
        (:func:`lidarfeat.noise.estimate_range_noise`). It also sets the
        closest spacing the detector works at: returns closer together
        than ``sigma_r`` (or than a hundredth of the smoothing length, see
        `beta`), as in dense scans or returns millimetres from the sensor,
        are merged into one before the contours, weighted by how many they
        are (:mod:`lidarfeat.spacing`). Nothing needs to be done to a dense
        scan before :func:`lidarfeat.extract`.
    beta : float, default 0.03
        Weight of the smoothness prior against one return's squared range
        error in units of `sigma_r`: m^4 for the curvature-change prior,
        m^2 for the turning-angle one. The smoothing acts over about
        ``(beta * sigma_r**2) ** (1/6)`` (``** (1/4)``) metres: 0.12 m at
        1 cm noise. ``0`` turns smoothing off.
    prior : {"curvature-change", "turning-angle"}, default "curvature-change"
        What the smoothness prior penalises: the change of curvature along
        the contour (lines and circles are free: trunks keep their shape),
        or the paper's turning angle between consecutive segments (which
        flattens small trunks). See :mod:`lidarfeat.smoothing`.
    robust : {"huber", "quadratic"}, default "huber"
        Penalty of the prior: ``"huber"`` keeps true corners sharp,
        ``"quadratic"`` is the plain least-squares prior.
    huber_threshold : float, default 100.0
        The Huber penalty turns linear beyond ``huber_threshold * sigma_r``
        (1/m^2 for the curvature-change prior, 1/m for the turning angle);
        for the curvature-change prior, lowered where the returns are dense
        (to no less than 0.3 of it, see :mod:`lidarfeat.smoothing`).
    smoothing_iterations : int, default 3
        Re-linearisations of the smoothing (each one banded solve), at most
        100.
    join_angle : float, default 0.175 (10 degrees)
        Contours: two consecutive returns join when their distance is below
        what a surface seen at this grazing angle (radians) would give,
        plus five `sigma_r`; the threshold grows with range.
    join_min : float, default 0.05
        Contours: distance (metres) below which consecutive returns always
        join.
    min_contour_points : int, default 4
        Contours with fewer returns are dropped.
    scales : tuple of float, default (0.2, 0.4, 0.8, 1.6)
        Radii of the circular windows, metres: an octave apart, from the
        size of a chair leg to that of a room corner.
    min_isotropy : float, default 0.03
        Candidates whose isotropy 2 lambda_min / trace(A) is below this are
        dropped (0 on a straight wall, 1 for normals spread evenly). Low on
        purpose: suppression, the window rules and `min_information`
        reject the weak windows that do not repeat, and a high threshold
        makes features flicker in and out between scans (docs/tuning.md).
    min_window_points : int, default 5
        Windows holding fewer contour points are rejected, except a window
        holding a whole isolated contour (of at least `min_contour_points`)
        whose returns fit a circle: a trunk hit by four beams
        (:func:`lidarfeat.localization.isolated_circles`).
    min_arc : float, default 1.0
        Windows whose contour length inside is below ``min_arc * rho`` are
        rejected (partial data).
    max_position_std : float, default 0.2
        Features whose position standard deviation (the larger axis of the
        covariance ellipse) exceeds this many metres are not reported: they
        are not located precisely enough to be landmarks. ``inf`` keeps all.
    min_information : float, default 20.0
        Corners whose strength divided by the mean variance of their
        position (half the trace of the covariance, m^2, with the residual
        of the whole window's fit as its model error: see
        :mod:`lidarfeat.covariance`) is below this (1/m^2) are not
        reported: corners both weak and imprecise, which
        come and go from scan to scan. A corner of strength 0.5 needs an
        RMS position deviation (the root of that mean variance) under 16
        cm, one of 0.05 under 5 cm. Circles are exempt: their
        strength says how much of the window a trunk fills, not how well
        it is placed. ``0`` keeps all (docs/tuning.md, step 29).
    free_ends : bool, default True
        Windows may hold a contour end that the sensor sees past (the next
        beam returns from further away, or not at all): a real edge of the
        surface. Ends hidden by something in front, and ends at the edge of
        the field of view, always reject the window. ``False`` rejects
        every window holding one end of its contour.
    sparse_objects : bool, default False
        Also report objects hit by fewer than `min_contour_points` returns
        that stand clear of their background and are the size of a trunk
        (far trunks and poles) as circles, placed from their apparent width
        (:mod:`lidarfeat.sparse`). For forests and parks: on Victoria Park
        it more than doubles the trunks found; indoors such objects are
        mostly clutter and repeat poorly.

    Examples
    --------
    >>> Config().scales
    (0.2, 0.4, 0.8, 1.6)
    >>> Config(scales=(0.3, 0.6)).scales
    (0.3, 0.6)
    >>> Config(sigma_r=-1)
    Traceback (most recent call last):
    ...
    ValueError: Config.sigma_r must be None or a finite number > 0 (metres), got -1
    """

    sigma_r: float | None = None
    beta: float = 0.03
    prior: str = "curvature-change"
    robust: str = "huber"
    huber_threshold: float = 100.0
    smoothing_iterations: int = 3
    join_angle: float = math.radians(10.0)
    join_min: float = 0.05
    min_contour_points: int = 4
    scales: tuple = (0.2, 0.4, 0.8, 1.6)
    min_isotropy: float = 0.03
    min_window_points: int = 5
    min_arc: float = 1.0
    max_position_std: float = 0.2
    min_information: float = 20.0
    free_ends: bool = True
    sparse_objects: bool = False

    def __post_init__(self):
        def need(name, ok, what):
            if not ok:
                raise ValueError(f"Config.{name} must be {what}, got {getattr(self, name)!r}")

        def real(name):
            value = getattr(self, name)
            return (isinstance(value, numbers.Real) and not isinstance(value, bool)
                    and math.isfinite(_as_float(value)))

        need("sigma_r", self.sigma_r is None or (real("sigma_r") and self.sigma_r > 0),
             "None or a finite number > 0 (metres)")
        for name in ("join_min", "huber_threshold"):
            need(name, real(name) and getattr(self, name) > 0, "a finite number > 0")
        # inf is meaningful here: keep every feature, however imprecise.
        need("max_position_std", isinstance(self.max_position_std, numbers.Real)
             and not isinstance(self.max_position_std, bool)
             and _as_float(self.max_position_std) > 0, "> 0 metres (inf keeps all)")
        for name in ("beta", "min_isotropy", "min_arc", "min_information"):
            need(name, real(name) and getattr(self, name) >= 0, "a finite number >= 0")
        need("join_angle", real("join_angle") and 0 < self.join_angle < math.pi / 2,
             "an angle in (0, pi/2) radians")
        need("robust", self.robust in ("huber", "quadratic"), "'huber' or 'quadratic'")
        need("prior", self.prior in ("curvature-change", "turning-angle"),
             "'curvature-change' or 'turning-angle'")
        for name in ("free_ends", "sparse_objects"):
            need(name, isinstance(getattr(self, name), (bool, np.bool_)), "True or False")
        for name, most in (("smoothing_iterations", MAX_ITERATIONS),
                           ("min_contour_points", MAX_POINTS), ("min_window_points", MAX_POINTS)):
            value = getattr(self, name)
            need(name, isinstance(value, numbers.Integral) and not isinstance(value, bool)
                 and 1 <= value <= most, f"an integer from 1 to {most}")
            object.__setattr__(self, name, int(value))
        # Stored as the documented floats (an int or a NumPy scalar given for
        # one converts), as the integer fields are stored as ints above.
        for name in ("sigma_r", "beta", "huber_threshold", "join_angle", "join_min",
                     "min_isotropy", "min_arc", "max_position_std", "min_information"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, float(getattr(self, name)))
        try:
            scales = tuple(float(s) for s in self.scales)
        except (TypeError, ValueError):
            scales = ()
        need("scales", len(scales) > 0 and all(s > 0 and math.isfinite(s) for s in scales)
             and len(set(scales)) == len(scales),
             "a non-empty sequence of distinct positive radii in metres")
        object.__setattr__(self, "scales", tuple(sorted(scales)))

    @classmethod
    def from_mapping(cls, values: dict, source: str = "config") -> "Config":
        """A config from a mapping (e.g. a parsed TOML file); unknown keys are an error.

        Examples
        --------
        >>> Config.from_mapping({"min_isotropy": 0.1}).min_isotropy
        0.1
        >>> Config.from_mapping({"min_isotropi": 0.1}, source="my.toml")
        Traceback (most recent call last):
        ...
        ValueError: my.toml: unknown config key(s) 'min_isotropi'; known: sigma_r, beta, prior, robust, huber_threshold, smoothing_iterations, join_angle, join_min, min_contour_points, scales, min_isotropy, min_window_points, min_arc, max_position_std, min_information, free_ends, sparse_objects
        """
        known = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in values if k not in known]
        if unknown:
            raise ValueError(
                f"{source}: unknown config key(s) {', '.join(repr(k) for k in unknown)}; "
                f"known: {', '.join(known)}")
        try:
            return cls(**values)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: {exc}") from None
