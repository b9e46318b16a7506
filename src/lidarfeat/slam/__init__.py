"""Landmark SLAM on GTSAM: the features of a log turned into a trajectory and a map.

Needs the ``slam`` extra (``pip install 'lidarfeat[slam]'``, GTSAM 4.3+).
One module per part, in the order they act:

- :mod:`.odometry`: the odometry sources and the noise model of a wheeled robot;
- :mod:`.association`: which landmark each feature is (alignment to the
  local map, consensus, gating, new landmarks);
- :mod:`.graph`: the factor graph over GTSAM's iSAM2 (``X(k)``, ``L(j)``);
- :mod:`.run`: :func:`run` and its :class:`SlamResult`;
- :mod:`.drives`: simulated drives with exact truth;
- :mod:`.figure`: the map figure.

Examples
--------
>>> from lidarfeat import slam
>>> from lidarfeat.evaluate.trajectory import ate
>>> scans, world = slam.simulated_drive("office", n_scans=40)
>>> result = slam.run(scans, odometry="noisy-reference:1")
>>> bool(ate(result.poses, result.reference) < ate(result.odometry, result.reference))
True
"""

from .drives import simulated_drive
from .run import SlamConfig, SlamResult, run

__all__ = ["SlamConfig", "SlamResult", "run", "simulated_drive"]
