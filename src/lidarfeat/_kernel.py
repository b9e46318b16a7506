"""The decorator of the detector's compiled functions."""

from __future__ import annotations

import functools

import numba

#: ``numba.njit`` with the detector's options: cached on disk, and numpy's
#: error model, under which a division by zero gives the IEEE infinity or
#: NaN rather than raising Python's ZeroDivisionError. Python's model tests
#: every divisor before the division: 6 % of the time per scan on Intel, for
#: nothing, as every divisor in the kernels is a constant, at least one, or
#: guarded (and a non-finite feature is an error of the precision filter).
kernel = functools.partial(numba.njit, cache=True, error_model="numpy")
