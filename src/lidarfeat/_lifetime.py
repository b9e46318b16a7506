"""Child processes that end with the process that started them.

A worker of the extraction pool, or the compile helper, must not outlive
its parent: an interrupted command ends with ``os._exit``, and a process
it did not reap would run on, or wait for ever on a pipe whose other end
its siblings still hold. The interrupt handler kills the children it
knows, but a pool replaces a killed worker from a thread of its own, and
a worker may have children (a compile helper) of its own. On Linux the
kernel can do it: ``prctl(PR_SET_PDEATHSIG)`` sends a signal to a process
when the thread that created it ends. Elsewhere this does nothing, and
the other means stay.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

__all__ = ["end_with_parent"]

_PR_SET_PDEATHSIG = 1


def end_with_parent(parent: int | None = None) -> bool:
    """Have this process killed when its parent ends; True where that is set up.

    Parameters
    ----------
    parent : int, optional
        The parent's process id as the parent saw it. If the parent has
        already ended (this process has another parent by now), this
        process ends at once.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if parent is not None and os.getppid() != parent:
        os._exit(1)
    return True
