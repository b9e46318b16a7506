"""A second process that compiles the detector's stages from the last one backwards.

The first call of :func:`lidarfeat.extract` on a machine without numba's
cache compiles every stage of the pipeline, one after the other, in the
order :func:`lidarfeat.pipeline._detect` calls them (about 25 s on one
core). numba compiles on one thread, but it caches each compiled stage on
disk as soon as it is done (``cache=True``), and a process that needs a
stage loads it from there when it is present. So when the compile of
``_detect`` starts, :mod:`lidarfeat._compile_notice` starts this module in a
second process, which compiles the stages in :data:`STAGES`, last stage
first, while the first process compiles them first stage first. Each
finds the other's half in the cache; the two meet in the middle, and the
first run takes 0.6-0.75 of the time on two cores.

The signatures in :data:`STAGES` are the types ``_detect`` calls each stage
with; a stage listed with other types compiles once more, for nothing.
``tests/test_compile_helper.py`` holds them to the pipeline's. Set
``LIDARFEAT_COMPILE_HELPER=0`` to compile in one process only.

Run as ``python -m lidarfeat._compile_helper [--until-eof]``. With
``--until-eof`` it compiles only until its standard input ends: the process
that started it holds the other end of that pipe, and closes it when it
needs no more help, or the system closes it when that process dies, on
every platform. The helper then exits at once, wherever the compile is
(on Linux the kernel also kills it when its parent ends:
:mod:`lidarfeat._lifetime`);
in the rare case that this is while numba writes a cache file, a
``*.tmp.*`` file stays beside the cache, which numba ignores.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

import numba
from numba import types

from ._lifetime import end_with_parent
from .config import Config
from .contours import contour_kernel, free_ends
from .covariance import covariance_kernel
from .localization import (
    isolated_kernel,
    localize_kernel,
    refine_kernel,
    surface_kernel,
)
from .normals import segment_kernel
from .params import Noise, params_of, scan_noise
from .pipeline import _precise
from .smoothing import smooth_scan
from .spacing import merge_kernel
from .suppression import rank_kernel, suppress_kernel
from .tensor import window_kernel

__all__ = ["STAGES", "compile_stages"]

F1, F2, F3 = (types.Array(types.float64, ndim, "C") for ndim in (1, 2, 3))
I1, I2 = (types.Array(types.int64, ndim, "C") for ndim in (1, 2))
B1, B2 = (types.Array(types.boolean, ndim, "C") for ndim in (1, 2))
F, I = types.float64, types.int64
P = numba.typeof(params_of(Config()))
N = numba.typeof(Noise(*(0.0,) * len(Noise._fields)))

#: Each stage of ``_detect`` with the argument types it is called with, last
#: stage first: the order in which the helper compiles them.
STAGES = (
    (_precise, (F2, F1, F1, F3, F1, B1, F, F)),
    (covariance_kernel, (F2, F2, I2, I1, B1, I1, F1, F1, F1, F1, I2, F2, F1, F)),
    (refine_kernel, (F2, B1, I1, I2, I1, F2, F2, F1, F)),
    (suppress_kernel, (F2, F2, F1)),
    (rank_kernel, (F1, F1, F2)),
    (surface_kernel, (F2, B1, B1, I2, F1, F1, F1, F)),
    (isolated_kernel, (F2, B1, B1, F2, F1, F2, I2, I1, I2, B2, F1, F1, F, F, I1, I)),
    (localize_kernel, (F2, F1, F2, I2, F2, F, F)),
    (window_kernel, (F2, F2, F1, F2, I2, B2, P)),
    (free_ends, (F1, I1, I, I2, types.Omitted(0.0))),
    (segment_kernel, (F2,)),
    (smooth_scan, (F1, F1, F1, F1, F1, I2, P, N)),
    (contour_kernel, (F1, F1, F1, F1, I1, P, N, I)),
    (merge_kernel, (F1, F1, I1, I, F, F)),
    (scan_noise, (P, F1, F1, I1)),
)


def compile_stages() -> None:
    """Compile (or load from the cache) every stage of :data:`STAGES`, in its order."""
    for kernel, signature in STAGES:
        kernel.compile(signature)


def _exit_at_eof() -> None:
    sys.stdin.buffer.read()
    # Not an exception: raised in the compiling thread, numba can swallow
    # it (inside llvmlite's callbacks) and compile on.
    os._exit(0)


def main(argv=None) -> int:
    """Compile the stages; with ``--until-eof``, only until standard input ends."""
    argv = sys.argv[1:] if argv is None else argv
    if "--until-eof" in argv:
        # Ctrl-C reaches the whole process group: the parent decides, and
        # this process ends with it: at once where the kernel can see to it,
        # else when the watcher gets Python's lock, which a compile can hold
        # for seconds.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        end_with_parent()
        threading.Thread(target=_exit_at_eof, daemon=True).start()
    compile_stages()
    return 0


if __name__ == "__main__":
    sys.exit(main())
