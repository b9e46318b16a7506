"""One line on standard error when the detector's kernels are compiled rather than loaded,
and a second process that compiles half of them meanwhile.

numba compiles the kernels on their first call and caches them on disk
(``cache=True``); later processes load them in well under a second. The
first compile of ``lidarfeat demo --scans 2`` takes about 18 s on a 2-core
machine, and about 28 s in one process (``benchmarks/cold_start.py``), so a
user should know it is happening, and that it happens once. While an entry
point of the pipeline compiles, :mod:`lidarfeat._compile_helper` compiles
its stages from the last one backwards in a second process (on two cores
or more; ``LIDARFEAT_COMPILE_HELPER=0`` turns it off), and is stopped when
the entry point is compiled.

What keeps the compile short: numba compiles every compiled function a
kernel calls, and every signature it is called with, on its own, and then
the machine code of all of it again for each caller. So ``smooth_scan`` is
the smoothing loop itself rather than a wrapper around it, helpers with one
compiled caller and the circle fit's wrappers are inlined into it
(``inline="always"``; inlined at every call site, the helpers called from
many places cost more than they saved, and ``scan_noise``, which the stage
functions also call from Python, would compile once more for them),
``_group_starts`` takes its
direction as a run-time value (a literal ``True`` and ``False`` were two
compiles), the ranking and the noise median are a few lines each rather
than numba's sort and median (each a tree of library functions), arrays
are copied element by element rather than by slice assignment (whose
shape check compiles numba's string formatting for its error message,
about 2 s), the circle fit's 3 x 3 solve is written out rather than
``np.linalg``'s (about 1.5 s; the fit only decides whether a contour is
round, and the features of Intel, csail, Victoria Park and the simulated
scenes are the same to the bit), and the sparse objects' kernels compile
only for ``Config(sparse_objects=True)``.
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
from pathlib import Path

from numba.core import event

__all__ = ["MESSAGE"]

MESSAGE = "lidarfeat: compiling the detector kernels, first run only (under a minute)"

#: The compiled entry points whose compile starts the helper process.
ENTRY_POINTS = frozenset({"_detect", "_detect_many"})


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _start_helper():
    """:mod:`lidarfeat._compile_helper` in a new process, or None where it cannot help."""
    if os.environ.get("LIDARFEAT_COMPILE_HELPER", "1") == "0" or _cores() < 2 \
            or not sys.executable:
        return None
    package_root = str(Path(__file__).resolve().parent.parent)
    env = {**os.environ, "LIDARFEAT_COMPILE_HELPER": "0",
           # The helper must compile this copy of lidarfeat, whatever the path.
           "PYTHONPATH": os.pathsep.join(filter(None, (package_root,
                                                       os.environ.get("PYTHONPATH"))))}
    try:
        return subprocess.Popen([sys.executable, "-m", "lidarfeat._compile_helper", str(os.getpid())],
                                env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None  # the compile goes on in this process alone


def _stop_helper(helper) -> None:
    """End `helper` once this process has compiled everything: what it has not
    cached yet is cached now. It is not waited for here, only at exit."""
    if helper is None or helper.poll() is not None:
        return
    helper.terminate()
    atexit.register(_reap, helper)


def _reap(helper) -> None:
    try:
        helper.wait(timeout=1)
    except subprocess.TimeoutExpired:
        helper.kill()


class _Notice(event.Listener):
    """Prints :data:`MESSAGE` at the first compile of a lidarfeat function, and runs
    the compile helper while an entry point of the pipeline compiles."""

    def __init__(self) -> None:
        self.printed = False
        self.entry = None  # the entry point being compiled, with the helper started
        self.helper = None

    def on_start(self, ev) -> None:
        function = getattr(ev.data.get("dispatcher"), "py_func", None)
        if not getattr(function, "__module__", "").startswith("lidarfeat"):
            return
        if not self.printed:
            print(MESSAGE, file=sys.stderr, flush=True)
            self.printed = True
        if function.__name__ in ENTRY_POINTS and self.entry is None:
            self.entry = function
            self.helper = _start_helper()

    def on_end(self, ev) -> None:
        function = getattr(ev.data.get("dispatcher"), "py_func", None)
        if self.entry is not None and function is self.entry:
            _stop_helper(self.helper)
            event.unregister("numba:compile", self)


event.register("numba:compile", _Notice())
