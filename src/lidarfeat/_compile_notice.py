"""One line on standard error when the detector's kernels are compiled rather than loaded,
and a second process that compiles half of them meanwhile.

numba compiles the kernels on their first call and caches them on disk
(``cache=True``); later processes load them in well under a second. The
first compile of ``lidarfeat demo --scans 2`` takes 15-18 s on a 2-core
machine, and 25-28 s in one process (``benchmarks/cold_start.py``), so a
user should know it is happening, and that it happens once. While an entry
point of the pipeline compiles, :mod:`lidarfeat._compile_helper` compiles
its stages from the last one backwards in a second process (on two cores
or more, where ``sys.executable`` is a Python; ``LIDARFEAT_COMPILE_HELPER=0``
turns it off), which ends when the entry point is compiled or this
process ends.

What keeps the compile short: numba compiles every compiled function a
kernel calls, and every signature it is called with, on its own, and then
the machine code of all of it again for each caller. So ``smooth_scan`` is
the smoothing loop itself rather than a wrapper around it, helpers with one
compiled caller, the small ones called from two places inside loops, and the
circle fit's wrappers are inlined into it (``inline="always"``; inlined at
every call site, the helpers called from many places cost more than they
saved, and ``scan_noise``, which the stage functions also call from Python,
would compile once more for them; the small helpers' calls, with the
reference counts of their array arguments, cost 3 % of the time per scan),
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

import os
import subprocess
import sys
import threading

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


def _python() -> bool:
    """Whether ``sys.executable`` is a Python interpreter (not a frozen application or
    a host that embeds Python, such as uWSGI)."""
    name = os.path.basename(sys.executable or "").lower()
    return not getattr(sys, "frozen", False) and name.startswith(("python", "pypy"))


def _start_helper():
    """:mod:`lidarfeat._compile_helper` in a new process, or None where it cannot help."""
    if os.environ.get("LIDARFEAT_COMPILE_HELPER", "1") == "0" or _cores() < 2 \
            or not _python():
        return None
    # The folder this lidarfeat was imported from, symbolic links kept: numba
    # names its cache folder after the source files' paths, so the helper
    # must import the same files by the same path, and not a `lidarfeat`
    # in its working directory, which `python -c` would put first.
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    code = ("import sys; sys.path[0] = sys.argv[1]; "
            "from lidarfeat._compile_helper import main; sys.exit(main(['--until-eof']))")
    try:
        helper = subprocess.Popen([sys.executable, "-c", code, root],
                                  env={**os.environ, "LIDARFEAT_COMPILE_HELPER": "0"},
                                  stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
    except OSError:
        return None  # the compile goes on in this process alone
    _STARTED.append(helper)
    return helper


#: Every helper started, for :func:`kill_helpers`.
_STARTED: list = []


def kill_helpers() -> None:
    """Kill every helper still running, at once.

    For an interrupted command, which ends with ``os._exit``: a helper
    told to stop, or orphaned, ends only when its watcher thread gets
    Python's lock, and LLVM can hold that for seconds of one compile.
    """
    for helper in _STARTED:
        if helper.poll() is None:
            try:
                helper.kill()
            except OSError:
                pass


def _stop_helper(helper) -> None:
    """End `helper` (what it has not cached yet, this process has), and reap it when it
    has exited, without waiting for it here."""
    if helper is None:
        return
    try:
        helper.stdin.close()
    except OSError:
        pass
    threading.Thread(target=helper.wait, daemon=True).start()


class _Notice(event.Listener):
    """Prints :data:`MESSAGE` at the first compile of a lidarfeat function, and runs
    the compile helper while an entry point of the pipeline compiles."""

    def __init__(self) -> None:
        self.printed = False
        # The entry point whose compile started the helper; set once, as later
        # compiles find the stages it needs in the cache.
        self.entry = None
        self.helper = None

    def on_start(self, ev) -> None:
        function = getattr(ev.data.get("dispatcher"), "py_func", None)
        if self.entry is not None or not getattr(function, "__module__", "").startswith(
                "lidarfeat"):
            return
        if not self.printed:
            print(MESSAGE, file=sys.stderr, flush=True)
            self.printed = True
        if function.__name__ in ENTRY_POINTS:
            self.entry = function
            self.helper = _start_helper()

    def on_end(self, ev) -> None:
        function = getattr(ev.data.get("dispatcher"), "py_func", None)
        if self.entry is not None and function is self.entry:
            # Not unregistered here: numba is going through its listeners,
            # and the next one would miss this event.
            _stop_helper(self.helper)
            self.helper = None


event.register("numba:compile", _Notice())
