"""The factor graph: a thin layer over GTSAM's iSAM2, in the shape of its PlanarSLAM example.

Keys are ``X(k)`` for the pose of keyframe k and ``L(j)`` for landmark j.
Factors: a prior on the first pose, a ``BetweenFactorPose2`` per odometry
step, and one factor per landmark observation with that feature's own 2x2
covariance under a robust kernel. GTSAM's Python wrapper has no
point-in-pose factor, so an observation is either

- ``"point"``: a :class:`gtsam.CustomFactor` on ``R(theta)^T (l - t) - z``
  (the feature position in the robot frame, its covariance as measured), or
- ``"bearing-range"``: a ``BearingRangeFactor2D`` whose 2x2 covariance is
  the feature's transformed by the Jacobian of (bearing, range) with
  respect to (x, y), exact to first order.

iSAM2 solves incrementally; nothing here is a solver of its own.
"""

from __future__ import annotations

import math

import numpy as np

from .._extras import require

__all__ = ["Graph", "FACTORS", "ROBUST"]

#: Observation factor types (see the module documentation).
FACTORS = ("point", "bearing-range")
#: Robust kernels of the observation factors.
ROBUST = ("huber", "cauchy", "none")

#: The first pose is where the reference (or the origin) says; it only fixes the gauge.
PRIOR_SIGMAS = np.array([1e-3, 1e-3, 1e-4])
#: Sigma (metres) of the loose prior that holds each landmark where it was first placed.
#: Under the Cauchy kernel, which all but removes observations that are far off, iSAM2
#: found the infinite-corridor run (odometry seed 1) indeterminate without it; 10 m keeps
#: that run solvable, 1000 m does not (docs/slam.md, tuning log, step 12).
LANDMARK_PRIOR_SIGMA = 10.0


def _gtsam():
    return require("gtsam", "slam", "SLAM (lidarfeat.slam)")


class Graph:
    """iSAM2 over keyframe poses and point landmarks.

    Parameters
    ----------
    factor : {"point", "bearing-range"}, default "point"
        Observation factor type.
    robust : {"huber", "cauchy", "none"}
        Kernel of the observation factors, on the whitened error.
    robust_k : float
        Kernel threshold, in standard deviations.
    relinearize_threshold : float
        iSAM2 re-linearises a variable whose update exceeds this.

    Examples
    --------
    >>> g = Graph()
    >>> g.add_pose(0, [0.0, 0.0, 0.0])
    >>> g.add_pose(1, [1.1, 0.0, 0.0], step=[1.0, 0.0, 0.0], step_cov=np.eye(3) * 1e-2)
    >>> g.add_landmark(0, [2.0, 1.0])
    >>> g.observe(0, 0, [2.0, 1.0], np.eye(2) * 1e-4)
    >>> g.observe(1, 0, [1.0, 1.0], np.eye(2) * 1e-4)
    >>> g.update()
    >>> (np.round(g.pose(1), 3) + 0.0).tolist(), np.round(g.landmark(0), 3).tolist()
    ([1.0, 0.0, 0.0], [2.0, 1.0])
    """

    def __init__(self, factor: str = "point", robust: str = "huber", robust_k: float = 1.345,
                 relinearize_threshold: float = 0.01):
        gtsam = _gtsam()
        from gtsam.symbol_shorthand import L, X

        if factor not in FACTORS:
            raise ValueError(f"unknown observation factor {factor!r}: use one of "
                             f"{', '.join(FACTORS)}")
        if robust not in ROBUST:
            raise ValueError(f"unknown robust kernel {robust!r}: use one of {', '.join(ROBUST)}")
        self.gtsam, self.X, self.L = gtsam, X, L
        self.factor, self.robust, self.robust_k = factor, robust, robust_k
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(relinearize_threshold)
        params.relinearizeSkip = 1
        self.isam = gtsam.ISAM2(params)
        self.prior_noise = gtsam.noiseModel.Diagonal.Sigmas(PRIOR_SIGMAS)
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._initial = {}

    # --- building ---------------------------------------------------------------------------

    def add_pose(self, k: int, initial, step=None, step_cov=None) -> None:
        """Add ``X(k)`` at `initial`; with a prior (first pose) or an odometry `step` from k-1."""
        gtsam = self.gtsam
        pose = gtsam.Pose2(*(float(v) for v in initial))
        self._values.insert(self.X(k), pose)
        if step is None:
            self._graph.add(gtsam.PriorFactorPose2(self.X(k), pose, self.prior_noise))
        else:
            self._graph.add(gtsam.BetweenFactorPose2(
                self.X(k - 1), self.X(k), gtsam.Pose2(*(float(v) for v in step)),
                gtsam.noiseModel.Gaussian.Covariance(np.asarray(step_cov, dtype=np.float64))))

    def add_landmark(self, j: int, initial) -> None:
        """Add ``L(j)`` at `initial` (world frame, metres), held there by a loose prior."""
        initial = np.asarray(initial, dtype=np.float64)
        self._values.insert(self.L(j), initial)
        self._graph.add(self.gtsam.PriorFactorPoint2(
            self.L(j), initial, self.gtsam.noiseModel.Isotropic.Sigma(2, LANDMARK_PRIOR_SIGMA)))

    def observe(self, k: int, j: int, xy, cov) -> None:
        """Landmark j seen from keyframe k at `xy` (robot frame) with covariance `cov`."""
        gtsam = self.gtsam
        z = np.asarray(xy, dtype=np.float64)
        cov = np.asarray(cov, dtype=np.float64)
        if self.factor == "point":
            self._graph.add(gtsam.CustomFactor(self._noise(cov), [self.X(k), self.L(j)],
                                               _point_error(z)))
        else:
            r = math.hypot(z[0], z[1])
            jac = np.array([[-z[1] / r ** 2, z[0] / r ** 2], [z[0] / r, z[1] / r]])
            self._graph.add(gtsam.BearingRangeFactor2D(
                self.X(k), self.L(j), gtsam.Rot2(math.atan2(z[1], z[0])), r,
                self._noise(jac @ cov @ jac.T)))

    def merge(self, keep: int, merged: int, sigma: float = 0.01) -> None:
        """Tie ``L(merged)`` to ``L(keep)``: one landmark mapped twice becomes one again.

        GTSAM cannot delete a variable, so a stiff ``BetweenFactorPoint2`` of
        zero length (`sigma` metres) joins the two.
        """
        self._graph.add(self.gtsam.BetweenFactorPoint2(
            self.L(keep), self.L(merged), np.zeros(2),
            self.gtsam.noiseModel.Isotropic.Sigma(2, sigma)))

    def _noise(self, cov):
        gauss = self.gtsam.noiseModel.Gaussian.Covariance(cov)
        if self.robust == "none":
            return gauss
        m = self.gtsam.noiseModel.mEstimator
        kernel = (m.Huber if self.robust == "huber" else m.Cauchy).Create(self.robust_k)
        return self.gtsam.noiseModel.Robust.Create(kernel, gauss)

    # --- solving ----------------------------------------------------------------------------

    def update(self, extra_iterations: int = 0) -> None:
        """Hand the new factors and values to iSAM2; `extra_iterations` more relinearisations."""
        self.isam.update(self._graph, self._values)
        for _ in range(extra_iterations):
            self.isam.update()
        self._graph = self.gtsam.NonlinearFactorGraph()
        self._values = self.gtsam.Values()

    def pose(self, k: int) -> np.ndarray:
        """Current estimate of ``X(k)`` as ``(x, y, theta)``."""
        p = self.isam.calculateEstimatePose2(self.X(k))
        return np.array([p.x(), p.y(), p.theta()])

    def landmark(self, j: int) -> np.ndarray:
        """Current estimate of ``L(j)``, world frame."""
        return np.asarray(self.isam.calculateEstimatePoint2(self.L(j)), dtype=np.float64)

    def pose_cov(self, k: int) -> np.ndarray:
        """Marginal covariance of ``X(k)`` (its own frame, order x, y, theta)."""
        return np.asarray(self.isam.marginalCovariance(self.X(k)))

    def landmark_cov(self, j: int) -> np.ndarray:
        """Marginal covariance of ``L(j)``, world frame."""
        return np.asarray(self.isam.marginalCovariance(self.L(j)))

    def estimate(self, n_poses: int, n_landmarks: int):
        """All poses (n_poses, 3) and landmarks (n_landmarks, 2) of the current estimate."""
        values = self.isam.calculateEstimate()
        poses = np.array([[p.x(), p.y(), p.theta()] for p in
                          (values.atPose2(self.X(k)) for k in range(n_poses))]).reshape(-1, 3)
        points = np.array([values.atPoint2(self.L(j)) for j in range(n_landmarks)]
                          ).reshape(-1, 2)
        return poses, points


def _point_error(z: np.ndarray):
    """Error function of the point observation factor: ``R(theta)^T (l - t) - z``."""

    def error(this, values, jacobians):
        pose = values.atPose2(this.keys()[0])
        point = values.atPoint2(this.keys()[1])
        c, s = math.cos(pose.theta()), math.sin(pose.theta())
        dx, dy = point[0] - pose.x(), point[1] - pose.y()
        h = np.array([c * dx + s * dy, -s * dx + c * dy])
        if jacobians is not None:
            # Pose2 moves in its own frame: d h / d(t) = -I, d h / d(theta) = (h_y, -h_x).
            jacobians[0] = np.array([[-1.0, 0.0, h[1]], [0.0, -1.0, -h[0]]])
            jacobians[1] = np.array([[c, s], [-s, c]])
        return h - z

    return error
