"""The ``lidarfeat`` command line: one sub-command per module in this package."""

from __future__ import annotations

import argparse
import sys

from . import demo, extract, evaluate

_COMMANDS = (demo, extract, evaluate)


def main(argv=None) -> int:
    """Run the ``lidarfeat`` command line; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="lidarfeat",
        description="Stable, precisely located features in 2D LIDAR scans "
        "(structure tensors of surface normals, Li & Olson 2011).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in _COMMANDS:
        module.add_parser(sub)
    args = parser.parse_args(argv)
    return int(args.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
