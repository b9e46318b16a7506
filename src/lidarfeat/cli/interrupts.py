"""Ctrl-C and SIGTERM: end the command at once, with one line, exit status 130 and no partial output.

A signal can land anywhere: inside the import of numba, inside the
compiler, inside a compiled kernel's call (where an exception raised by
the handler comes out of numba as a ``SystemError``), or inside the worker
pool's bookkeeping. Raising an exception there can leave that machinery
half-done, so the handler raises nothing: it stops the worker processes
(a pool's, a local Dask cluster's) and the compile helper
(:mod:`lidarfeat._compile_helper`), removes the temporary files of the
outputs being written (:data:`lidarfeat.writers.PARTIAL`, and those of
:data:`lidarfeat.writers.PLANNED` that workers were writing), prints one
line and ends the process.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import sys
from contextlib import contextmanager

__all__ = ["EXIT_STATUS", "handled"]

#: Exit status after an interrupt, as a shell reports Ctrl-C (128 + SIGINT).
EXIT_STATUS = 130

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Outputs completed before the current command started (lidarfeat.writers.WRITTEN).
_written_before = 0


def _handler(signum, frame) -> None:
    # Other threads (a Dask client's) would log the workers' end: say nothing more.
    logging.disable(logging.CRITICAL)
    # The workers first, so that none of them writes a file after the sweep;
    # a local Dask cluster's nannies told first not to start new ones. A pool's
    # replacements end with this process (lidarfeat._lifetime).
    fleet = sys.modules.get("lidarfeat.cli.fleet")
    if fleet is not None:
        fleet.stop_restarts()
    multiprocessing = sys.modules.get("multiprocessing")
    if multiprocessing is not None:
        for child in multiprocessing.active_children():
            child.kill()
            child.join(timeout=5)
    # A signal during numba's import finds the notice module half imported,
    # before it defines kill_helpers: it has started no helper then.
    kill_helpers = getattr(sys.modules.get("lidarfeat._compile_notice"), "kill_helpers", None)
    if kill_helpers is not None:
        kill_helpers()
    writers = sys.modules.get("lidarfeat.writers")
    # Absent, or still importing (its last name used here not yet defined):
    # then it has written nothing.
    if not hasattr(writers, "partial_files"):
        writers = None
    partial = set(writers.PARTIAL) if writers else set()
    for planned in list(writers.PLANNED) if writers else ():
        for output in (planned, writers.sidecar_path(planned)):
            partial.update(str(p) for p in writers.partial_files(output))
    for path in partial:
        if os.path.isdir(path):
            shutil.rmtree(path, ignore_errors=True)
            continue
        try:
            os.unlink(path)
        except OSError:
            pass
    written = writers.WRITTEN[_written_before:] if writers else []
    message = (f"interrupted; wrote only {', '.join(written)}" if written
               else "interrupted; no output written")
    try:
        sys.stdout.flush()
    except Exception:  # a closed or broken pipe: nothing more to say there
        pass
    os.write(2, f"lidarfeat: {message}\n".encode())
    os._exit(EXIT_STATUS)


@contextmanager
def handled():
    """Install the handler for the block (main thread only), then restore the previous ones.

    Forked worker processes inherit it: they must set their own
    (:func:`lidarfeat.cli.extract` ignores SIGINT there and restores SIGTERM's
    default, so that the parent alone decides).
    """
    global _written_before
    writers = sys.modules.get("lidarfeat.writers")
    _written_before = len(writers.WRITTEN) if writers else 0
    try:
        previous = [signal.signal(s, _handler) for s in _SIGNALS]
    except ValueError:  # not the main thread: signals are not ours to handle
        yield
        return
    try:
        yield
    finally:
        for s, handler in zip(_SIGNALS, previous):
            signal.signal(s, handler)
