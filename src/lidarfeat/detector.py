"""The detector interface shared by the structure-tensor detector and the baselines."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from .scan import Scan
from .features import Features

__all__ = ["Detector"]


@runtime_checkable
class Detector(Protocol):
    """Anything that finds features in one scan.

    A detector has a short ``name`` (used in tables and on the command line)
    and a ``detect`` method. Detection, description and association stay
    separate: a detector only says where the features are.

    Examples
    --------
    >>> from lidarfeat import StructureTensorDetector, simulate
    >>> detector = StructureTensorDetector()
    >>> isinstance(detector, Detector)
    True
    >>> len(detector.detect(simulate.square_room_scan()))
    4
    """

    name: str

    def detect(self, scan: Scan) -> Features:
        """Features of `scan`, in its sensor frame."""
        ...
