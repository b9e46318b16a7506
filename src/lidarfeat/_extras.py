"""Optional dependencies: imported where they are used, named by their extra when missing."""

from __future__ import annotations

import importlib

__all__ = ["MissingExtra", "require"]

#: Module name -> the name it is installed by, where they differ.
_DISTRIBUTIONS = {"skimage": "scikit-image"}


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message says which extra brings it."""


def require(module: str, extra: str, purpose: str):
    """Import `module`, or raise :class:`MissingExtra` naming the extra to install.

    Parameters
    ----------
    module : str
        Dotted module name, e.g. ``"skimage.feature"``.
    extra : str
        The ``lidarfeat[...]`` extra that installs it.
    purpose : str
        What needs it, for the message ("the Kanade-Tomasi baseline").

    Examples
    --------
    >>> require("math", "none", "arithmetic").sqrt(4.0)
    2.0
    >>> require("no_such_module_here", "bags", "reading ROS bags")
    Traceback (most recent call last):
    ...
    lidarfeat._extras.MissingExtra: reading ROS bags needs no_such_module_here: pip install 'lidarfeat[bags]'
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        package = module.split(".", 1)[0]
        package = _DISTRIBUTIONS.get(package, package)
        raise MissingExtra(f"{purpose} needs {package}: "
                           f"pip install 'lidarfeat[{extra}]'") from None
