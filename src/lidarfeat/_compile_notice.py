"""One line on standard error when the detector's kernels are compiled rather than loaded.

numba compiles the kernels on their first call and caches them on disk
(``cache=True``); later processes load them in well under a second. The
first compile takes 30-50 s on a 2-core machine (``lidarfeat demo --scans
2``, ``benchmarks/cold_start.py``: 29-31 s on a quiet machine, 52 s on the
same machine at another hour), so a user
should know it is happening, and that it happens once.

What keeps it that short: numba compiles every compiled function a kernel
calls, and every signature it is called with, on its own, and then the
machine code of all of it again for each caller. So ``smooth_scan`` is the
smoothing loop itself rather than a wrapper around it, helpers with one
compiled caller and the circle fit's wrappers are inlined into it
(``inline="always"``; inlined at every call site, the helpers called from
many places cost more than they saved, and ``scan_noise``, which the stage
functions also call from Python, would compile once more for them),
``_group_starts`` takes its
direction as a run-time value (a literal ``True`` and ``False`` were two
compiles), the ranking and the noise median are a few lines each rather
than numba's sort and median (each a tree of library functions), and the
sparse objects' kernels compile only for ``Config(sparse_objects=True)``.
``np.linalg`` stays in the circle fit: the elimination written out agreed
with LAPACK's solution to the bit on only 3,448 of 20,000 systems.
"""

from __future__ import annotations

import sys

from numba.core import event

__all__ = ["MESSAGE"]

MESSAGE = "lidarfeat: compiling the detector kernels, first run only (under a minute)"


class _Notice(event.Listener):
    """Prints :data:`MESSAGE` at the first compile of a lidarfeat function, then unregisters."""

    def on_start(self, ev) -> None:
        function = getattr(ev.data.get("dispatcher"), "py_func", None)
        if getattr(function, "__module__", "").startswith("lidarfeat"):
            print(MESSAGE, file=sys.stderr, flush=True)
            event.unregister("numba:compile", self)

    def on_end(self, ev) -> None:
        pass


event.register("numba:compile", _Notice())
