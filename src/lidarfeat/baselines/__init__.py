"""The classical detectors the paper compares against, behind the same interface.

Each one is a class with a ``name`` and a ``detect(scan) -> Features``
method, like :class:`lidarfeat.StructureTensorDetector`, so the evaluation
treats all detectors alike:

=================================  ===================  =========================
class                              ``name``             finds
=================================  ===================  =========================
:class:`TreeDetector`              ``"tree"``           trunk centres (Guivant & Nebot)
:class:`LineCornerDetector`        ``"line-corner"``    intersections of split-and-merge lines
:class:`KanadeTomasiDetector`      ``"kanade-tomasi"``  multi-scale Shi-Tomasi corners of the rasterised scan
:class:`ExternalDetections`        the file's name      keypoints another program wrote to a file
=================================  ===================  =========================

:func:`make_detector` builds one from its command-line name.
"""

from .external import ExternalDetections
from .kanade_tomasi import KanadeTomasiDetector
from .line_corner import LineCornerDetector
from .tree import TreeDetector

__all__ = ["ExternalDetections", "KanadeTomasiDetector", "LineCornerDetector",
           "TreeDetector", "make_detector", "BUILT_IN"]

#: Names of the detectors built into lidarfeat, as used on the command line.
BUILT_IN = ("structure-tensor", "tree", "line-corner", "kanade-tomasi")


def make_detector(spec: str, config=None, *, offered: tuple = BUILT_IN):
    """The detector a command-line name stands for.

    Parameters
    ----------
    spec : str
        One of :data:`BUILT_IN`, or the path of a detections file
        (:class:`ExternalDetections`).
    config : lidarfeat.Config, optional
        Configuration of the structure-tensor detector.
    offered : tuple of str, default BUILT_IN
        The names the caller offers, listed when `spec` is neither a name nor a file.

    Raises
    ------
    ValueError
        If `spec` is neither a known name nor a file (or is a folder).
    FileNotFoundError
        If `spec` names a file (it has an extension or a folder) that does not exist.

    Examples
    --------
    >>> make_detector("line-corner").name
    'line-corner'
    >>> make_detector("harris")
    Traceback (most recent call last):
    ...
    ValueError: unknown detector 'harris': expected one of structure-tensor, tree, line-corner, kanade-tomasi, or a detections file
    """
    from pathlib import Path

    if spec == "structure-tensor":
        from ..pipeline import StructureTensorDetector

        return StructureTensorDetector(config)
    built_in = {"tree": TreeDetector, "line-corner": LineCornerDetector,
                "kanade-tomasi": KanadeTomasiDetector}
    if spec in built_in:
        return built_in[spec]()
    path = Path(spec)
    if path.is_file():
        return ExternalDetections(spec)
    if path.exists():
        raise ValueError(f"{spec}: not a detections file")
    if path.suffix or len(path.parts) > 1:  # meant as a file
        raise FileNotFoundError(f"{spec}: no such detections file")
    raise ValueError(f"unknown detector {spec!r}: expected one of {', '.join(offered)}, "
                     "or a detections file")
