"""The detector's parameters as the compiled kernels take them, and every value derived from them.

A :class:`~lidarfeat.Config` is checked and documented for users; the
kernels take its values as one typed :class:`Params` (a NamedTuple that
numba compiles as a struct), built once per Config by :func:`params_of`.
What the range noise of a scan changes (the contour's noise slack, the
smoothing's weight and length, the Huber threshold, the merge spacing) is
derived here, in :func:`noise_terms`, for :func:`lidarfeat.extract` and the
per-stage functions alike.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ._kernel import kernel
from .config import Config
from .noise import noise_kernel

__all__ = ["Params", "Noise", "params_of", "noise_terms", "scan_noise", "prior_length",
           "min_spacing", "NOISE_SLACK", "SHORTEST_STEP", "MERGE_NOISE"]

#: Range-noise deviations added to the join threshold: a split by noise
#: alone is then rarer than one in a thousand pairs.
NOISE_SLACK = 5.0

#: Shortest distance between points (of the averaged geometry) that the prior
#: resolves, as a fraction of its length: its coefficients grow as the
#: inverse cube of that distance, and below it the normal matrix, whose
#: entries grow as (length / distance) ** 6 (** 4 for the turning angle),
#: cannot be factored in double precision. :mod:`lidarfeat.spacing` merges returns closer than this.
SHORTEST_STEP = 0.01

#: Returns closer than this many range-noise deviations are merged (or closer
#: than ``SHORTEST_STEP`` smoothing lengths).
MERGE_NOISE = 1.0


class Params(NamedTuple):
    """The fields of a :class:`~lidarfeat.Config` in the types the kernels take.

    `sigma_r` is -1 where the Config's is None (measured on every scan);
    `change` and `huber` stand for ``prior == "curvature-change"`` and
    ``robust == "huber"``, `allow_free` for `free_ends`; `scales` is a float64
    array. `sparse_objects` is not a field: :func:`lidarfeat.extract` passes it
    as a type, so that the kernels of sparse objects compile only for it.
    """

    sigma_r: float
    beta: float
    change: bool
    huber: bool
    huber_threshold: float
    iterations: int
    join_angle: float
    join_min: float
    min_contour_points: int
    scales: np.ndarray
    min_isotropy: float
    min_window_points: int
    min_arc: float
    max_position_std: float
    min_information: float
    allow_free: bool


class Noise(NamedTuple):
    """What the range noise `sigma` (metres) of one scan sets.

    `slack` is the contours' join slack and the merge tolerance (metres),
    `weight` the smoothness prior's weight ``beta * sigma**2``, `length`
    its reach (metres), `threshold` the Huber threshold and `spacing` the
    distance below which returns are merged (metres).
    """

    sigma: float
    slack: float
    weight: float
    length: float
    threshold: float
    spacing: float


def params_of(config: Config) -> Params:
    """The :class:`Params` of `config`, built on first use and kept with it.

    Examples
    --------
    >>> from lidarfeat import Config
    >>> p = params_of(Config(scales=(0.4, 0.2)))
    >>> p.scales.tolist(), p.sigma_r, p.change
    ([0.2, 0.4], -1.0, True)
    >>> params_of(Config()) is params_of(Config())
    False
    """
    try:
        return config.__dict__["_params"]
    except KeyError:
        pass
    scales = np.asarray(config.scales, dtype=np.float64)
    scales.flags.writeable = False  # shared by every call with this Config
    params = Params(
        -1.0 if config.sigma_r is None else float(config.sigma_r), float(config.beta),
        config.prior == "curvature-change", config.robust == "huber",
        float(config.huber_threshold), int(config.smoothing_iterations),
        float(config.join_angle), float(config.join_min), int(config.min_contour_points),
        scales, float(config.min_isotropy), int(config.min_window_points),
        float(config.min_arc), float(config.max_position_std),
        float(config.min_information), bool(config.free_ends))
    # A Config is frozen: its Params never change after this.
    object.__setattr__(config, "_params", params)
    return params


@kernel
def prior_length(beta, sigma_r, change):
    """Reach (metres) of a prior of weight `beta`: the curvature change or the turning angle."""
    return (beta * sigma_r**2) ** (1 / 6 if change else 1 / 4)


# Inlined into its one caller: see lidarfeat._compile_notice.
@kernel(inline="always")
def min_spacing(sigma, beta, change):
    """Spacing (metres) below which returns are merged, for range noise `sigma` and a prior
    of weight `beta` (the curvature change if `change`, else the turning angle).

    Examples
    --------
    >>> round(min_spacing(0.01, 0.03, True), 4)
    0.01
    """
    return max(MERGE_NOISE * sigma, SHORTEST_STEP * prior_length(beta, sigma, change))


@kernel
def noise_terms(p, sigma):
    """The :class:`Noise` of range noise `sigma` (metres) under :class:`Params` `p`.

    Examples
    --------
    >>> from lidarfeat import Config
    >>> n = noise_terms(params_of(Config()), 0.01)
    >>> round(n.slack, 3), round(n.weight, 8), round(n.length, 3), round(n.threshold, 3)
    (0.05, 3e-06, 0.12, 1.0)
    """
    return Noise(sigma, NOISE_SLACK * sigma, p.beta * sigma * sigma,
                 prior_length(p.beta, sigma, p.change), p.huber_threshold * sigma,
                 min_spacing(sigma, p.beta, p.change))


@kernel
def scan_noise(p, ranges, angles, beam):
    """The :class:`Noise` of one scan: at ``p.sigma_r``, or as measured on the scan if unset."""
    sigma = p.sigma_r
    if sigma < 0:
        sigma = noise_kernel(ranges, angles, beam, p.join_angle)
    return noise_terms(p, sigma)
