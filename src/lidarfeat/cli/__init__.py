"""The ``lidarfeat`` command line: one sub-command per module in this package.

This module imports nothing slow, so that :func:`main` has its interrupt
handler (:mod:`.interrupts`) in place before numba and matplotlib load:
Ctrl-C at any moment ends the command with one line.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from .interrupts import handled

__all__ = ["main"]

#: Sub-command modules, in the order ``--help`` lists them.
_COMMANDS = ("demo", "extract", "evaluate", "view", "slam")


class _NoteLines(logging.Handler):
    """The library's notes (warnings such as what a loader inferred), one line each on stderr.

    It writes to the standard error of the moment, not the one at start-up,
    so that a caller that redirects it (tests, a notebook) gets the lines.
    """

    def emit(self, record: logging.LogRecord) -> None:
        print(f"lidarfeat: {record.getMessage()}", file=sys.stderr)


def main(argv=None) -> int:
    """Run the ``lidarfeat`` command line; returns the exit status.

    0 on success, 1 when the work failed, 2 on bad input or a missing
    optional dependency, 130 when interrupted. Set ``LIDARFEAT_DEBUG=1``
    to see the traceback of an unexpected error.

    Examples
    --------
    >>> main(["--version"])  # doctest: +ELLIPSIS
    lidarfeat ...
    0
    """
    with handled():
        return _main(argv)


def _reader_gone(stream) -> bool:
    """Whether `stream` is a pipe whose reading end is closed."""
    import select

    try:
        poll = select.poll()
        poll.register(stream.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poll.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll, or no file descriptor
        return False


class _Parser(argparse.ArgumentParser):
    """A parser whose usage errors are one line (the sub-commands' parsers are of its class)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _main(argv) -> int:
    import importlib

    from .. import __version__
    from .._extras import MissingExtra

    parser = _Parser(
        prog="lidarfeat",
        description="Stable, precisely located features in 2D LIDAR scans "
        "(structure tensors of surface normals, Li & Olson 2011).",
        epilog="Run 'lidarfeat COMMAND --help' for the options and examples of a command.")
    parser.add_argument("--version", action="version", version=f"lidarfeat {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    commands = {name: importlib.import_module(f".{name}", __name__).add_parser(sub)
                for name in _COMMANDS}
    try:
        args, unknown = parser.parse_known_args(argv)
        if unknown:  # the command's own parser says so, and points to its help
            commands[args.command].error(f"unrecognized arguments: {' '.join(unknown)}")
    except SystemExit as exc:  # --help, --version, or a usage error (status 2)
        return int(exc.code or 0)
    # While a command runs, the library's notes are its lines on stderr; with --quiet
    # they go nowhere (not to logging's last-resort handler either).
    quiet = getattr(args, "quiet", False)
    notes = logging.NullHandler() if quiet else _NoteLines(logging.WARNING)
    package = logging.getLogger("lidarfeat")
    package.addHandler(notes)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:  # raised by code, or where the signals are not ours
        print("lidarfeat: interrupted; no output written", file=sys.stderr)
        return 130
    except MissingExtra as exc:
        print(f"lidarfeat: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        if _reader_gone(sys.stdout):
            # The reader of standard output went away (``| head``): it has what it
            # wanted, so stop quietly with success (a script under ``set -o pipefail``
            # would fail otherwise), and keep Python from failing again when it
            # flushes stdout at exit.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 0
        print("lidarfeat: error: the reader of an output pipe went away before the output "
              "was complete", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: one line for the user, the traceback on request
        if os.environ.get("LIDARFEAT_DEBUG"):
            raise
        print(f"lidarfeat: internal error: {type(exc).__name__}: {exc} "
              "(set LIDARFEAT_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1
    finally:
        package.removeHandler(notes)

