"""Odometry for the SLAM back-end: where it comes from, and how uncertain it is.

Three sources, chosen by name (:func:`parse_source`):

``"log"``
    The log's own odometry (``Scan.odometry``), where it is independent of
    the reference poses: Victoria Park's dead reckoning, a bag's ``/odom``.
``"features"``
    Registration (:func:`lidarfeat.registration.register`) of each keyframe's
    features against the previous keyframe's: lidar odometry from features
    alone, computed as the run goes (:mod:`lidarfeat.slam.run`).
``"noisy-reference:SEED"``
    For logs whose odometry fields equal their reference poses (the corrected
    CARMEN logs): the reference increments corrupted by
    :class:`OdometryModel`, an uncalibrated wheeled robot, seeded so that runs
    repeat and compare across programs.

The same :class:`OdometryModel` gives the covariance of every odometry
factor, whatever the source of the increments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..evaluate.repeatability import relative_pose

__all__ = ["OdometryModel", "OdometryCalibration", "Source", "parse_source", "compose",
           "increments", "integrate", "noisy_reference", "log_odometry"]


@dataclass(frozen=True)
class OdometryModel:
    """Error model of wheel odometry, per step ``(dx, dy, dtheta)`` in the robot frame.

    With ``d = hypot(dx, dy)`` (metres, radians):

    - forward: ``dx * forward_scale + N(0, forward_sigma[0] d + forward_sigma[1])``
    - lateral: ``dy + N(0, lateral_sigma[0] d + lateral_sigma[1])``
    - heading: ``dtheta + heading_bias d + N(0, heading_sigma[0] d +
      heading_sigma[1] |dtheta| + heading_sigma[2])``

    The defaults are those of an uncalibrated robot: 2 % scale error and
    0.01 rad/m heading bias (what makes odometry drift), 3 % forward and
    1 % lateral noise.

    Examples
    --------
    >>> m = OdometryModel()
    >>> np.sqrt(np.diag(m.covariance([1.0, 0.0, 0.0]))).round(4).tolist()
    [0.032, 0.012, 0.022]
    """

    forward_scale: float = 1.02
    forward_sigma: tuple = (0.03, 0.002)
    lateral_sigma: tuple = (0.01, 0.002)
    heading_bias: float = 0.01
    heading_sigma: tuple = (0.02, 0.03, 0.002)

    def sigmas(self, step) -> np.ndarray:
        """Standard deviations (forward m, lateral m, heading rad) of one step."""
        dx, dy, dth = (float(v) for v in step)
        d = math.hypot(dx, dy)
        return np.array([self.forward_sigma[0] * d + self.forward_sigma[1],
                         self.lateral_sigma[0] * d + self.lateral_sigma[1],
                         self.heading_sigma[0] * d + self.heading_sigma[1] * abs(dth)
                         + self.heading_sigma[2]])

    def covariance(self, step) -> np.ndarray:
        """Covariance (3x3, robot frame of the step's start) of a step's noise.

        The biases are not in it: they are unknown to the estimator, and
        the noise terms are larger than them.
        """
        return np.diag(self.sigmas(step) ** 2)

    def corrupt(self, step, rng: np.random.Generator) -> np.ndarray:
        """The step as this robot's odometry would measure it (biases and noise)."""
        dx, dy, dth = (float(v) for v in step)
        d = math.hypot(dx, dy)
        n = self.sigmas(step) * rng.standard_normal(3)
        return np.array([dx * self.forward_scale + n[0], dy + n[1],
                         dth + self.heading_bias * d + n[2]])


class OdometryCalibration:
    """Online estimate of the two systematic errors of wheel odometry, and their correction.

    A wheeled robot's odometry drifts mostly through two biases: a scale error
    of the distance travelled (wheel radius) and a heading change per metre
    (wheel base, unequal wheels). Unlike the noise, they do not average out,
    and over a stretch without landmarks they turn the estimate the same way
    step after step. Fitted by least squares to the measured steps against
    the steps of the current SLAM estimate, as
    ``forward = scale * dx`` and ``dtheta_measured = dtheta + heading_bias * d``,
    they are taken out of every later step (:meth:`correct`).

    The fit waits for `min_distance` metres of path, and its values are
    bounded (`max_scale_error`, `max_heading_bias`), so a wrong estimate
    early in a run cannot turn the odometry around. Where the estimate itself
    follows the odometry (no landmarks), the fit would see no error: it is
    to learn from the stretches the landmarks fix, which `use` selects
    (:func:`lidarfeat.slam.run` marks the steps between keyframes that both
    paired features with landmarks).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> true = np.column_stack((rng.uniform(0.2, 0.4, 200), np.zeros(200),
    ...                         rng.uniform(-0.1, 0.1, 200)))
    >>> d = np.hypot(true[:, 0], true[:, 1])
    >>> measured = np.column_stack((1.02 * true[:, 0], true[:, 1], true[:, 2] + 0.01 * d))
    >>> c = OdometryCalibration()
    >>> c.fit(measured, true)
    >>> round(c.scale, 4), round(c.heading_bias, 4)
    (1.02, 0.01)
    >>> np.allclose(c.correct(measured[0]), true[0])
    True
    """

    def __init__(self, min_distance: float = 10.0, max_scale_error: float = 0.1,
                 max_heading_bias: float = 0.05):
        self.min_distance = float(min_distance)
        self.max_scale_error = float(max_scale_error)
        self.max_heading_bias = float(max_heading_bias)
        self.scale = 1.0
        self.heading_bias = 0.0

    def fit(self, measured, estimated, use=None) -> None:
        """Fit the biases to the `measured` odometry steps against the `estimated` ones
        (both (K, 3), robot frame), over the steps `use` marks (boolean, all by default);
        nothing changes before `min_distance` metres of them."""
        m = np.asarray(measured, dtype=np.float64).reshape(-1, 3)
        e = np.asarray(estimated, dtype=np.float64).reshape(-1, 3)
        if use is not None:
            m, e = m[use], e[use]
        d = np.hypot(e[:, 0], e[:, 1])
        if d.sum() < self.min_distance:
            return
        scale = float(np.dot(m[:, 0], e[:, 0]) / max(np.dot(e[:, 0], e[:, 0]), 1e-12))
        turn = np.arctan2(np.sin(m[:, 2] - e[:, 2]), np.cos(m[:, 2] - e[:, 2]))
        bias = float(np.dot(turn, d) / np.dot(d, d))
        self.scale = float(np.clip(scale, 1.0 - self.max_scale_error, 1.0 + self.max_scale_error))
        self.heading_bias = float(np.clip(bias, -self.max_heading_bias, self.max_heading_bias))

    def correct(self, step) -> np.ndarray:
        """A measured step with the fitted biases taken out."""
        dx, dy, dth = (float(v) for v in step)
        dx /= self.scale
        return np.array([dx, dy, dth - self.heading_bias * math.hypot(dx, dy)])


def compose(pose, step) -> np.ndarray:
    """``pose (+) step``: the pose reached by `step` (robot frame) from `pose`.

    Examples
    --------
    >>> compose([1.0, 0.0, np.pi / 2], [1.0, 0.0, 0.0]).round(6).tolist()
    [1.0, 1.0, 1.570796]
    """
    x, y, th = (float(v) for v in pose)
    dx, dy, dth = (float(v) for v in step)
    c, s = math.cos(th), math.sin(th)
    t = th + dth
    return np.array([x + c * dx - s * dy, y + s * dx + c * dy, math.atan2(math.sin(t),
                                                                          math.cos(t))])


def increments(poses) -> np.ndarray:
    """Steps between consecutive poses, each in the frame of the first, shape (N-1, 3)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    return np.array([relative_pose(p[i + 1], p[i]) for i in range(len(p) - 1)]).reshape(-1, 3)


def integrate(start, steps) -> np.ndarray:
    """Poses reached from `start` by `steps` in turn, `start` included, shape (N+1, 3)."""
    out = [np.asarray(start, dtype=np.float64)]
    for step in steps:
        out.append(compose(out[-1], step))
    return np.array(out)


def noisy_reference(poses, seed: int, model: OdometryModel | None = None) -> np.ndarray:
    """Dead-reckoned poses from the reference `poses` corrupted step by step by `model`.

    Examples
    --------
    >>> ref = np.column_stack((np.arange(11.0), np.zeros(11), np.zeros(11)))
    >>> odo = noisy_reference(ref, seed=1)
    >>> odo[0].tolist(), bool(9.9 < odo[-1, 0] < 10.5)
    ([0.0, 0.0, 0.0], True)
    """
    model = model or OdometryModel()
    rng = np.random.default_rng(seed)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    return integrate(p[0], [model.corrupt(s, rng) for s in increments(p)])


def log_odometry(scans) -> np.ndarray:
    """The odometry poses of the scans, checked to be usable as an independent source.

    Raises
    ------
    ValueError
        If a scan has no odometry, or the odometry equals the reference
        poses (it would be the answer, not a measurement).
    """
    missing = [i for i, s in enumerate(scans) if s.odometry is None]
    if missing:
        raise ValueError(f"scan {missing[0]} has no odometry (and {len(missing) - 1} more); "
                         "use the odometry source 'features' or 'noisy-reference[:SEED]'")
    odo = np.array([s.odometry for s in scans])
    if all(s.pose is not None for s in scans):
        ref = np.array([s.pose for s in scans])
        if np.allclose(odo, ref, atol=1e-6):
            raise ValueError("the log's odometry equals its reference poses, so it is not a "
                             "measurement; use the odometry source 'noisy-reference[:SEED]' "
                             "or 'features'")
    return odo


@dataclass(frozen=True)
class Source:
    """A parsed odometry source: ``kind`` is "log", "features" or "noisy-reference"."""

    kind: str
    seed: int = 1

    def __str__(self) -> str:
        return f"noisy-reference:{self.seed}" if self.kind == "noisy-reference" else self.kind


def parse_source(text: str, scans=None) -> Source:
    """The odometry source named by `text`; ``"auto"`` picks one for `scans`.

    ``"auto"`` is ``noisy-reference:1`` when every scan has a reference pose
    (so that figures compare across programs), else ``log`` when every scan
    has odometry, else ``features``.

    Examples
    --------
    >>> parse_source("noisy-reference:3")
    Source(kind='noisy-reference', seed=3)
    >>> str(parse_source("noisy-reference"))
    'noisy-reference:1'
    >>> parse_source("gps")
    Traceback (most recent call last):
    ...
    ValueError: unknown odometry 'gps': expected auto, log, features or noisy-reference[:SEED]
    """
    if text == "auto":
        if scans is None:
            raise ValueError("odometry 'auto' needs the scans to choose from")
        if all(s.pose is not None for s in scans):
            return Source("noisy-reference", 1)
        if all(s.odometry is not None for s in scans):
            return Source("log")
        return Source("features")
    if text in ("log", "features"):
        return Source(text)
    name, _, seed = text.partition(":")
    if name == "noisy-reference":
        if not seed:
            return Source(name, 1)
        try:
            return Source(name, int(seed))
        except ValueError:
            raise ValueError(f"odometry {text!r}: the seed must be an integer") from None
    raise ValueError(f"unknown odometry {text!r}: expected auto, log, features or "
                     "noisy-reference[:SEED]")
