"""lidarfeat: stable, repeatable, precisely located features in 2D LIDAR scans.

The detector of Li & Olson, "Structure Tensors for General Purpose LIDAR
Feature Extraction" (ICRA 2011). One module per stage, in the order they run:
:mod:`~lidarfeat.contours`, :mod:`~lidarfeat.smoothing`,
:mod:`~lidarfeat.normals`, :mod:`~lidarfeat.tensor`,
:mod:`~lidarfeat.suppression`, :mod:`~lidarfeat.localization`;
:func:`lidarfeat.extract` runs them all.

Examples
--------
>>> import numpy as np, lidarfeat
>>> scan = lidarfeat.simulate.square_room_scan(side=6.0, resolution=np.radians(0.5))
>>> feats = lidarfeat.extract(scan)
>>> len(feats)
4
"""

from .config import Config
from .detector import Detector
from .features import Features
from .pipeline import StructureTensorDetector, extract
from .scan import Scan
from . import simulate

__all__ = ["Config", "Detector", "Features", "Scan", "StructureTensorDetector", "extract",
           "simulate"]
__version__ = "0.1.0"
