"""One line on standard error when the detector's kernels are compiled rather than loaded.

numba compiles the kernels on their first call and caches them on disk
(``cache=True``); later processes load them in well under a second. The
first compile takes about a minute on a small machine, so a user should
know it is happening, and that it happens once.
"""

from __future__ import annotations

import sys

from numba.core import event

__all__ = ["MESSAGE"]

MESSAGE = "lidarfeat: compiling the detector kernels, first run only (about a minute)"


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
