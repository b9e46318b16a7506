"""lidarfeat: stable, repeatable, precisely located features in 2D LIDAR scans.

The detector of Li & Olson, "Structure Tensors for General Purpose LIDAR
Feature Extraction" (ICRA 2011). One module per stage, in the order they run:
:mod:`~lidarfeat.noise`, :mod:`~lidarfeat.spacing`,
:mod:`~lidarfeat.contours`, :mod:`~lidarfeat.smoothing`,
:mod:`~lidarfeat.normals`, :mod:`~lidarfeat.tensor`,
:mod:`~lidarfeat.suppression`, :mod:`~lidarfeat.localization`;
:func:`lidarfeat.extract` runs them all. The parts around the detector are
subpackages: :mod:`~lidarfeat.datasets` (log readers),
:mod:`~lidarfeat.baselines`, :mod:`~lidarfeat.evaluate` and
:mod:`~lidarfeat.cli`; above the detector, :mod:`~lidarfeat.registration`
(the pose between two feature sets) and :mod:`~lidarfeat.slam` (landmark
SLAM on GTSAM, the ``slam`` extra).

Names are imported on first use, so that ``import lidarfeat`` is quick and
the compiled detector (numba) loads only when it is needed.

Examples
--------
>>> import numpy as np, lidarfeat
>>> scan = lidarfeat.simulate.square_room_scan(side=6.0, resolution=np.radians(0.5))
>>> feats = lidarfeat.extract(scan)
>>> len(feats)
4
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.2.0"

#: Public name -> module that defines it.
_NAMES = {
    "Config": "config",
    "Detector": "detector",
    "Features": "features",
    "Scan": "scan",
    "StructureTensorDetector": "pipeline",
    "extract": "pipeline",
    "extract_many": "pipeline",
    "Batch": "pipeline",
}
_SUBPACKAGES = ("baselines", "cli", "datasets", "evaluate", "registration", "simulate", "slam",
                "tum", "writers")

__all__ = sorted([*_NAMES, *_SUBPACKAGES, "__version__"])

if TYPE_CHECKING:
    from . import (baselines, cli, datasets, evaluate, registration, simulate, slam, tum,
                   writers)
    from .config import Config
    from .detector import Detector
    from .features import Features
    from .pipeline import Batch, StructureTensorDetector, extract, extract_many
    from .scan import Scan


def __getattr__(name: str):
    if name in _NAMES:
        value = getattr(importlib.import_module(f".{_NAMES[name]}", __name__), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module 'lidarfeat' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return __all__
