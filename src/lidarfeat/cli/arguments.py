"""Argument types shared by the sub-commands (clear errors for bad numbers), the options of a
ROS bag input, and config files."""

from __future__ import annotations

import argparse
import math
import sys

__all__ = ["positive_int", "finite_float", "positive_float", "non_negative_float",
           "positive_floats", "add_bag_options", "bag_options", "read_toml"]

#: The options of a ROS bag input, as their argparse destinations.
BAG_OPTIONS = ("topic", "ros_distro", "merge_fragments")


def positive_int(text: str) -> int:
    """An integer of at least 1, for argparse's ``type=``.

    Examples
    --------
    >>> positive_int("3")
    3
    >>> positive_int("0")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be >= 1, got 0
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def finite_float(text: str) -> float:
    """A finite number, for argparse's ``type=``.

    Examples
    --------
    >>> finite_float("0.25")
    0.25
    >>> finite_float("nan")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be finite, got 'nan'
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0, for argparse's ``type=``.

    Examples
    --------
    >>> positive_float("-1")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be > 0, got -1
    """
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number >= 0, for argparse's ``type=``.

    Examples
    --------
    >>> non_negative_float("0")
    0.0
    """
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def positive_floats(text: str) -> tuple:
    """A comma-separated list of numbers > 0, for argparse's ``type=``.

    Examples
    --------
    >>> positive_floats("0.2,0.4")
    (0.2, 0.4)
    >>> positive_floats("0.2,x")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: '0.2,x' is not a list of numbers
    """
    try:
        values = tuple(float(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list of numbers") from None
    if not values or any(not (v > 0 and math.isfinite(v)) for v in values):
        raise argparse.ArgumentTypeError(f"need positive numbers, got {text!r}")
    return values


def add_bag_options(p: argparse.ArgumentParser) -> None:
    """Add ``--topic``, ``--merge-fragments`` and ``--ros-distro`` (ROS bag inputs) to `p`."""
    p.add_argument("--topic", help="LaserScan topic of a ROS bag (default: the only one)")
    p.add_argument("--merge-fragments", choices=("auto", "off"),
                   help="ROS bags: merge messages that split one sweep into one scan "
                   "(default auto) or keep every message a scan (off)")
    p.add_argument("--ros-distro", metavar="NAME",
                   help="message definitions for a bag that stores none (default: humble "
                   "for ROS 2, noetic for ROS 1)")


def bag_options(args: argparse.Namespace) -> dict:
    """The ROS bag options given on the command line, as keywords of
    :func:`lidarfeat.datasets.open`."""
    return {k: getattr(args, k) for k in BAG_OPTIONS if getattr(args, k) is not None}


def read_toml(path) -> dict:
    """The table of a TOML file, or a ValueError naming the file and what is wrong.

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "c.toml")
    >>> with open(p, "w") as f:
    ...     _ = f.write("scales = [0.3, 0.6]\\n")
    >>> read_toml(p)
    {'scales': [0.3, 0.6]}
    """
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # the same parser, before it joined the standard library
        import tomli as tomllib
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read config: {exc.strerror}") from None
