"""The features a detector returns: position, scale, strength, kind, covariance."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Features", "KINDS", "ellipse_ring"]

#: Kinds of feature the structure-tensor detector reports. Baselines may add
#: their own (``"tree"``, ``"keypoint"``).
KINDS = ("corner", "circle")


@dataclass(frozen=True)
class Features:
    """Features of one scan, in the sensor frame (x forward, y left).

    Attributes
    ----------
    xy : ndarray, shape (N, 2)
        Positions in metres.
    scale : ndarray, shape (N,)
        Radius of the window the feature was found at, metres (for a
        sparse object, :mod:`lidarfeat.sparse`, its apparent radius).
    strength : ndarray, shape (N,)
        Feature strength lambda_min / (2 rho), dimensionless: 0 on a
        straight wall, 0.5 at a right-angle corner whose arms cross the
        window; a contour that curls through the window (more than 2 rho
        of it inside) can exceed 0.5. 0 for a sparse object, whose two or
        three returns give no tensor.
    cov : ndarray, shape (N, 2, 2)
        Position covariance in m^2.
    kind : ndarray of str, shape (N,)
        ``"corner"`` (junction of tangent lines) or ``"circle"`` (centre of
        a curved surface, e.g. a tree trunk).

    Examples
    --------
    >>> f = Features.empty()
    >>> len(f), f.xy.shape, f.cov.shape
    (0, (0, 2), (0, 2, 2))
    """

    xy: np.ndarray
    scale: np.ndarray
    strength: np.ndarray
    cov: np.ndarray
    kind: np.ndarray

    def __post_init__(self):
        n = self.xy.shape[0]
        if (self.xy.shape != (n, 2) or self.scale.shape != (n,)
                or self.strength.shape != (n,) or self.cov.shape != (n, 2, 2)
                or self.kind.shape != (n,)):
            raise ValueError(
                "inconsistent feature arrays: xy %s, scale %s, strength %s, cov %s, kind %s"
                % (self.xy.shape, self.scale.shape, self.strength.shape,
                   self.cov.shape, self.kind.shape))

    @classmethod
    def empty(cls) -> "Features":
        """No features."""
        return cls.from_xy(np.empty((0, 2)))

    @classmethod
    def from_xy(cls, xy, *, scale=None, strength=None, cov=None, kind="keypoint") -> "Features":
        """Features from positions alone, for detectors that give nothing else.

        Missing scales and strengths are NaN, missing covariances are NaN
        matrices, and every feature gets `kind`.

        Examples
        --------
        >>> f = Features.from_xy([[1.0, 2.0]], kind="tree")
        >>> f.kind.tolist(), bool(np.isnan(f.scale[0]))
        (['tree'], True)
        """
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        n = xy.shape[0]
        nan = np.full(n, np.nan)
        return cls(
            xy=xy,
            scale=nan.copy() if scale is None else np.asarray(scale, dtype=np.float64),
            strength=nan.copy() if strength is None else np.asarray(strength, dtype=np.float64),
            cov=np.full((n, 2, 2), np.nan) if cov is None else np.asarray(cov, dtype=np.float64),
            kind=np.asarray(np.broadcast_to(np.asarray(kind, dtype=str), (n,))),
        )

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def _rows(self, start: int, stop: int) -> "Features":
        """``self[start:stop]`` without its checks, which take more than half of its
        2-3 us: :func:`lidarfeat.extract_many` makes one per scan."""
        part = object.__new__(Features)
        # A frozen dataclass: its fields are set as __init__ would set them.
        fields = part.__dict__
        fields["xy"], fields["scale"] = self.xy[start:stop], self.scale[start:stop]
        fields["strength"], fields["cov"] = self.strength[start:stop], self.cov[start:stop]
        fields["kind"] = self.kind[start:stop]
        return part

    def __getitem__(self, index) -> "Features":
        """The features selected by a boolean mask, index array or slice."""
        return Features(self.xy[index].reshape(-1, 2), self.scale[index].reshape(-1),
                        self.strength[index].reshape(-1), self.cov[index].reshape(-1, 2, 2),
                        self.kind[index].reshape(-1))

    def transformed(self, pose) -> "Features":
        """The features in the frame in which the sensor sits at `pose`.

        Parameters
        ----------
        pose : array_like, shape (3,)
            ``(x, y, theta)`` of the sensor, metres and radians.

        Examples
        --------
        >>> f = Features.from_xy([[1.0, 0.0]]).transformed([0.0, 0.0, np.pi / 2])
        >>> np.round(f.xy, 6).tolist()
        [[0.0, 1.0]]
        """
        x, y, th = (float(v) for v in pose)
        c, s = np.cos(th), np.sin(th)
        rot = np.array([[c, -s], [s, c]])
        return Features(self.xy @ rot.T + (x, y), self.scale, self.strength,
                        rot @ self.cov @ rot.T, self.kind)


def ellipse_ring(xy, cov, n_sigma: float = 3.0, points: int = 36) -> np.ndarray:
    """The closed ring (``points + 1`` vertices) of the `n_sigma` ellipse of a 2x2 `cov` at `xy`.

    Examples
    --------
    >>> ring = ellipse_ring([1.0, 0.0], np.diag([0.04, 0.01]), n_sigma=1.0, points=4)
    >>> np.round(ring, 6).tolist()[:3]
    [[1.0, 0.1], [1.2, 0.0], [1.0, -0.1]]
    """
    values, vectors = np.linalg.eigh(0.5 * (np.asarray(cov) + np.asarray(cov).T))
    t = np.linspace(0.0, 2 * np.pi, points + 1)
    unit = np.column_stack((np.cos(t), np.sin(t))) * np.sqrt(np.maximum(values, 0.0))
    return np.asarray(xy, dtype=np.float64) + n_sigma * unit @ vectors.T
