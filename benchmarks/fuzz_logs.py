"""Mutated CARMEN logs built from real lines: each one reads right, or fails naming its line.

Three small logs are built from lines of the shared logs (kept here as
literals, so that nothing needs the datasets): Intel Research Lab FLASER
lines with ODOM and PARAM lines, Freiburg 079 FLASER lines under a stated
``robot_front_laser_max``, and intel-lab-flirt's pose graph (each VERTEX2 just
before its ROBOTLASER1 line). Each fuzzed log is one of them with one to
three lines damaged (:data:`MUTATIONS`: digits flipped, fields deleted or
duplicated, underscores, NaN/inf, huge values, byte order marks, binary
junk, truncation, damaged message names), written plain or gzipped, and
read twice, with and without ``skip_bad``. :func:`check_log` counts as a
failure:

- an exception other than :class:`~lidarfeat.datasets.FormatError`, or any
  exception with ``skip_bad=True``;
- a FormatError that does not start with the file's name, has no line, or
  echoes control characters;
- a scan with a NaN, infinite, non-positive or at-or-beyond-``range_max``
  range, angles not strictly increasing, beam indices out of order, or a
  non-finite pose, odometry or stamp;
- a return at a SICK's no-return codes (81.83 m and up, which every
  template's laser writes);
- a scan of an undamaged line that differs from the clean log's (returns,
  pose, ``range_max``): a phantom return, a moved pose, a changed no-return
  value; a scan of a damaged line whose returns differ in more than one beam;
- an undamaged scan lost, a scan yielded from nowhere, a damaged scan line
  neither yielded nor counted in ``n_bad``, or ``len()`` outside
  [scans yielded, scans yielded + ``n_bad``].

A damaged ``PARAM`` line may change every pose and the no-return value (the
log then states something else) but may add no return, and a damaged
``VERTEX2`` line may leave scans without a reference pose.
Not covered, since no reader can tell: a message name damaged into another
valid laser type, and a laser line cut before the end of its message name.

Run::

    python benchmarks/fuzz_logs.py [--logs 10000] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import functools
import gzip
import logging
import math
import os
import random
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from lidarfeat.datasets import FormatError
from lidarfeat.datasets.carmen import LASER_MESSAGES, OTHER_MESSAGES, CarmenLog

# Lines of intel-corrected.log.gz (the PARAMs, two ODOM, four FLASER),
# freiburg-079-corrected.log.gz and intel-lab-flirt.log.gz (four vertex/scan pairs).
INTEL = """\
PARAM robot_frontlaser_offset 0.0 nohost 0
PARAM robot_rearlaser_offset 0.0 nohost 0
ODOM 0.0110024 -0.000972959 -0.006146 0 0 0 27.9892 pippo 27.9892
ODOM 0.0500023 -0.000877097 -0.018437 0 0 0 28.1472 pippo 28.1472
FLASER 180 1.09 1.08 1.08 1.07 1.06 1.05 1.05 1.04 1.04 1.03 1.03 1.02 1.02 1.02 1.01 1.01 1.01 1 1 1 1 1 1 0.99 1 1 1 1 1 1 1 1 1.01 1.02 1.02 1.02 1.02 1.03 1.04 1.04 1.05 1.06 1.06 1.07 1.08 1.09 1.09 1.09 1.1 1.11 1.13 1.14 1.15 1.17 1.18 1.19 1.2 1.22 1.24 1.25 1.27 1.29 1.31 1.32 1.33 1.36 1.38 1.41 1.43 1.46 1.49 1.52 1.55 1.58 1.62 1.67 1.7 1.73 1.78 1.82 1.88 1.93 1.99 2.04 2.11 2.18 2.26 2.33 2.43 2.53 2.63 2.74 2.87 3.02 3.16 3.32 3.52 3.74 3.99 4.28 4.63 5.02 5.5 17.51 10.16 10.13 10.01 13.71 10.91 14.41 81.83 81.83 81.83 81.83 8.59 81.83 81.83 81.83 81.83 81.83 81.83 7.73 81.83 81.83 81.83 81.83 81.83 6.93 6.97 7.03 7.04 3.56 3.39 3.23 3.08 2.95 2.83 2.72 2.62 2.52 2.44 2.37 2.29 2.22 2.16 2.1 2.05 1.99 1.94 1.88 1.83 1.8 1.76 1.72 1.68 1.64 1.62 1.58 1.56 1.53 1.5 1.49 1.46 1.45 1.5 1.47 1.38 1.36 1.34 1.33 1.32 1.3 1.29 1.27 1.26 1.24 1.23 1.24 1.22 1.23 0.600266 -0.0320327 -0.354665 0.600266 -0.0320327 -0.354665 32.9068 pippo 32.9068
FLASER 180 1.72 1.66 1.64 1.6 1.57 1.53 1.51 1.47 1.44 1.42 1.4 1.37 1.34 1.32 1.3 1.28 1.26 1.24 1.22 1.2 1.18 1.17 1.17 1.15 1.13 1.12 1.1 1.09 1.09 1.07 1.07 1.05 1.04 1.02 1.02 1.01 1.02 1.01 1 1 0.99 0.98 0.98 0.98 0.98 0.97 0.96 0.97 0.96 0.96 0.96 0.95 0.95 0.95 0.95 0.95 0.96 0.95 0.96 0.95 0.96 0.96 0.96 0.96 0.96 0.96 0.96 0.97 0.97 0.98 0.98 0.98 0.98 0.99 0.99 1 1.01 1.02 1.02 1.03 1.04 1.05 1.06 1.07 1.08 1.09 1.1 1.11 1.12 1.13 1.15 1.17 1.18 1.19 1.21 1.23 1.25 1.27 1.29 1.31 1.33 1.34 1.38 1.4 1.42 1.45 1.49 1.52 1.56 1.59 1.62 1.66 1.7 1.75 1.8 1.84 1.9 1.96 2.03 2.09 2.16 2.24 2.33 2.43 2.52 2.64 2.76 2.89 3.05 3.2 3.39 3.61 3.87 4.16 4.49 4.89 5.34 10.52 10.17 10.16 10.04 13.75 10.93 13.31 16.44 81.83 81.83 81.83 8.55 81.83 81.83 81.83 81.83 81.83 81.83 7.78 81.83 81.83 81.83 81.83 81.83 6.98 7.02 7.06 7.1 7.11 3.45 3.28 3.13 3 2.89 2.78 2.68 2.58 2.48 2.42 2.35 2.28 2.2 2.15 0.68231 -0.100086 -0.938803 0.68231 -0.100086 -0.938803 35.1051 pippo 35.1051
FLASER 180 4.07 4 4.02 4.08 4.13 4.18 4.23 4.29 4.35 4.37 4.33 4.26 4.3 4.29 3.16 3.21 3.28 3.32 3.34 3.36 3.4 3.46 3.48 3.42 81.83 81.83 81.83 81.83 3.55 1.71 1.68 1.64 1.59 1.57 1.53 1.5 1.48 1.44 1.42 1.39 1.37 1.34 1.31 1.3 1.27 1.26 1.24 1.22 1.2 1.19 1.18 1.16 1.15 1.13 1.11 1.1 1.09 1.09 1.07 1.07 1.06 1.04 1.04 1.03 1.02 1.02 1.01 1 0.99 0.99 0.98 0.98 0.98 0.97 0.97 0.96 0.96 0.96 0.96 0.95 0.95 0.95 0.95 0.95 0.95 0.94 0.94 0.94 0.94 0.94 0.94 0.95 0.95 0.95 0.95 0.96 0.96 0.96 0.97 0.97 0.98 0.98 0.98 0.99 1 1 1.01 1.02 1.02 1.03 1.04 1.05 1.06 1.07 1.09 1.09 1.09 1.11 1.12 1.14 1.15 1.18 1.19 1.2 1.22 1.24 1.27 1.28 1.3 1.31 1.34 1.37 1.4 1.42 1.45 1.48 1.52 1.55 1.57 1.61 1.66 1.7 1.74 1.79 1.84 1.9 1.95 2.01 2.08 2.13 2.22 2.29 2.39 2.5 2.6 2.72 2.85 3 3.17 3.35 3.57 3.81 4.08 4.4 4.79 5.23 5.73 10.23 10.2 10.11 10.22 10.98 81.83 9.43 81.83 81.83 81.83 8.7 8.82 81.83 0.697411 -0.0946492 -1.44586 0.697411 -0.0946492 -1.44586 36.46 pippo 36.46
FLASER 180 3 3.14 3.27 3.43 3.63 3.83 4.03 4.29 4.56 4.89 5.28 5.7 6.25 6.85 8.57 8.5 8.47 8.44 8.44 8.42 8.42 8.41 8.41 8.4 8.41 8.41 8.42 4.09 3.99 3.98 4.01 4.06 4.12 4.16 4.23 4.28 4.32 4.34 4.29 4.28 4.26 4.27 3.14 3.18 3.27 3.28 3.31 3.35 3.4 3.44 3.48 3.42 81.83 81.83 81.83 81.83 3.54 1.73 1.68 1.64 1.61 1.58 1.54 1.51 1.48 1.45 1.43 1.4 1.37 1.35 1.33 1.32 1.29 1.27 1.25 1.23 1.22 1.2 1.19 1.18 1.15 1.14 1.13 1.12 1.11 1.1 1.09 1.08 1.07 1.06 1.05 1.04 1.03 1.02 1.02 1.02 1 1 1 0.99 0.99 0.99 0.99 0.98 0.98 0.97 0.97 0.97 0.97 0.96 0.96 0.96 0.96 0.96 0.96 0.96 0.96 0.96 0.97 0.97 0.97 0.97 0.98 0.98 0.99 0.99 0.99 1 1 1.01 1.01 1.02 1.03 1.03 1.04 1.05 1.06 1.07 1.09 1.1 1.1 1.1 1.11 1.13 1.14 1.16 1.18 1.19 1.2 1.22 1.24 1.26 1.28 1.28 1.31 1.32 1.35 1.37 1.4 1.43 1.45 1.47 1.51 1.53 1.57 1.6 1.65 1.68 1.72 1.77 1.81 1.87 1.92 1.98 2.03 2.12 2.17 2.25 2.33 2.42 0.67925 -0.0698662 -1.92604 0.67925 -0.0698662 -1.92604 38.4407 pippo 38.4407
"""

FREIBURG = """\
PARAM robot_frontlaser_offset -0.04 1071078718.462495 merci 1071078718.462494
PARAM robot_front_laser_max 80.99 1071078718.462518 merci 1071078718.462517
FLASER 360 0.97 0.99 1 1.01 1.02 1.03 1.03 1.05 1.04 1.06 1.07 1.09 1.09 1.1 1.11 1.12 1.12 1.13 1.14 1.17 1.17 1.18 1.19 1.25 1.26 1.31 1.31 1.32 1.32 1.32 1.32 1.33 1.33 1.33 1.33 1.33 1.33 1.34 1.34 1.34 1.34 1.35 1.35 1.36 1.36 1.37 1.37 1.38 1.38 1.39 1.39 1.4 1.4 1.4 1.41 1.41 1.42 1.42 1.43 1.44 1.44 1.45 1.45 1.47 1.48 1.48 1.49 1.51 1.51 1.5 1.51 1.51 1.52 1.59 1.6 1.61 1.62 1.62 1.63 4.11 81.91 5.28 81.91 81.91 81.91 81.91 8.48 3.8 3.8 3.76 3.62 3.39 3.38 3.41 3.45 81.91 81.91 81.91 3.57 3.51 3.49 3.46 3.45 3.42 3.42 2.15 2.11 2.09 2.11 2.15 2.17 2.18 2.17 2.16 2.19 2.18 81.91 81.91 2.71 2.69 2.65 2.57 2.55 2.52 2.53 2.55 2.59 2.57 2.56 2.54 2.54 2.52 2.52 2.56 2.61 2.66 2.76 3.16 3.2 3.44 4.6 4.58 4.58 4.56 4.55 4.53 4.23 4.14 4.11 4.13 4.45 4.59 4.72 4.86 5.02 5.2 5.42 5.46 5.46 6.21 6.56 6.75 6.8 6.79 6.61 6.65 6.68 6.53 9.68 6.66 6.74 11.26 11.33 11.45 12.85 13.47 14.9 16.94 17.17 17.2 17.2 17.2 17.2 17.19 17.2 17.2 17.21 17.2 17.21 17.2 17.24 17.34 17.28 16.02 14.34 11.47 11.35 11.31 11.28 10.02 9.88 9.36 8.53 7.03 6.88 6.88 6.88 6.82 6.9 6.9 6.66 6.23 5.5 5.47 5.36 5.17 5.01 4.86 4.72 4.58 4.45 4.16 4.15 4.17 4.2 4.34 4.37 4.38 4.58 4.77 4.77 3.3 3.26 3.24 2.81 2.69 2.64 2.6 2.52 2.46 2.41 2.37 2.32 2.3 2.31 2.31 2.32 2.32 2.35 2.35 2.38 2.38 2.4 2.4 2.4 2.38 2.35 2.31 2.31 2.32 2.62 2.71 2.74 2.75 2.79 2.81 2.83 2.84 2.88 2.89 2.92 2.93 2.97 2.99 1.75 1.66 1.59 1.58 1.58 1.56 1.55 1.52 1.5 1.51 1.5 1.49 1.48 1.47 1.45 1.44 1.43 1.42 1.42 1.42 1.41 1.39 1.39 1.37 1.36 1.36 1.35 1.34 1.34 1.33 1.32 1.32 1.31 1.3 1.29 1.29 1.28 1.27 1.27 1.26 1.26 1.26 1.25 1.25 1.24 1.24 1.24 1.23 1.23 1.22 1.22 1.21 1.21 1.2 1.19 1.2 1.19 1.19 1.18 1.19 1.19 1.19 1.18 1.17 1.17 1.18 1.17 1.17 1.17 1.17 1.17 1.16 1.16 1.16 1.16 1.15 1.15 1.15 1.15 1.15 1.15 1.14 1.14 1.14 1.14 1.14 -7.03299 0.228012 3.02097 -7.03299 0.228012 3.02097 66.3793 pippo 66.3793
FLASER 360 1.07 1.09 1.09 1.1 1.1 1.11 1.11 1.12 1.13 1.15 1.16 1.18 1.18 1.2 1.23 1.29 1.29 1.29 1.29 1.3 1.3 1.3 1.3 1.3 1.31 1.31 1.31 1.31 1.31 1.31 1.32 1.32 1.32 1.32 1.33 1.33 1.33 1.33 1.34 1.34 1.35 1.35 1.35 1.35 1.35 1.36 1.37 1.37 1.38 1.38 1.39 1.4 1.4 1.4 1.41 1.41 1.41 1.42 1.42 1.43 1.44 1.44 1.44 1.43 1.43 1.44 1.48 1.53 1.54 1.54 1.56 1.56 1.57 4.6 4.61 4.14 4.12 4.06 81.91 81.91 81.91 5.3 81.91 81.91 81.91 3.73 3.71 3.7 3.41 3.3 3.31 3.34 3.37 81.91 81.91 81.91 3.49 3.43 3.4 3.37 3.37 3.35 2.06 2.02 2.02 2.02 2.06 2.09 2.1 2.08 2.07 2.09 2.1 81.91 81.91 81.91 2.61 2.58 2.54 2.46 2.45 2.43 2.42 2.45 2.5 2.47 2.46 2.44 2.44 2.42 2.41 2.44 2.5 2.54 2.59 2.72 3.1 3.11 3.31 4.51 4.5 4.47 4.47 4.45 4.44 4.33 4.08 4.03 4.03 4.11 4.39 4.53 4.66 4.79 4.94 5.13 5.33 5.36 5.38 6.09 6.45 6.62 6.7 6.69 6.74 6.58 6.62 8.4 8.67 6.27 6.63 6.61 11.2 11.3 12.73 12.95 14.64 16.65 16.89 17.1 17.09 17.09 17.09 17.09 17.09 17.08 17.1 17.1 17.1 17.1 17.11 17.18 17.21 16.84 15.76 14.28 11.26 11.23 11.18 11.18 9.85 9.74 8.49 6.97 6.86 6.76 6.78 6.75 6.72 6.8 6.77 6.53 6.02 5.38 5.38 5.27 5.08 4.93 4.78 4.66 4.52 4.4 4.1 4.04 4.06 4.08 4.25 4.26 4.28 4.33 4.66 4.67 7.49 3.22 3.14 3.15 2.77 2.65 2.57 2.52 2.47 2.42 2.37 2.32 2.28 2.24 2.21 2.21 2.23 2.23 2.25 2.26 2.27 2.27 2.3 2.3 2.3 2.31 2.31 2.29 2.25 2.22 2.23 2.25 2.62 2.64 2.67 2.68 2.72 2.74 2.77 2.78 2.82 2.82 2.86 2.88 2.92 2.93 2.95 2.97 1.58 1.63 1.53 1.52 1.5 1.5 1.49 1.48 1.45 1.42 1.44 1.43 1.43 1.42 1.41 1.4 1.39 1.39 1.38 1.36 1.36 1.36 1.34 1.35 1.33 1.32 1.31 1.31 1.3 1.3 1.29 1.29 1.28 1.27 1.26 1.26 1.26 1.26 1.25 1.25 1.24 1.24 1.23 1.23 1.22 1.22 1.21 1.21 1.21 1.2 1.2 1.2 1.18 1.19 1.18 1.18 1.18 1.19 1.19 1.17 1.18 1.18 1.17 1.17 1.17 1.16 1.17 1.16 1.16 1.16 1.16 1.15 1.15 1.15 1.15 1.15 1.15 1.14 1.14 1.14 -7.14523 0.240925 3.01822 -7.14523 0.240925 3.01822 66.5974 pippo 66.5974
FLASER 360 1.15 1.17 1.17 1.19 1.18 1.27 1.27 1.27 1.27 1.28 1.28 1.28 1.28 1.28 1.28 1.28 1.29 1.29 1.29 1.29 1.3 1.29 1.3 1.3 1.3 1.3 1.3 1.3 1.31 1.31 1.31 1.31 1.32 1.32 1.32 1.32 1.33 1.33 1.33 1.33 1.34 1.34 1.35 1.35 1.35 1.35 1.36 1.36 1.37 1.38 1.38 1.39 1.39 1.4 1.42 1.38 1.39 1.39 1.39 1.43 1.46 1.48 1.48 1.49 1.5 1.51 1.52 4.13 4.08 4.12 4.23 4.54 4.55 4.08 4.05 4 81.91 81.91 81.91 81.91 81.91 8.75 8.77 3.66 3.65 3.64 3.33 3.23 3.23 3.26 3.3 81.91 81.91 81.91 3.41 3.36 3.34 3.3 2 1.95 1.94 1.94 1.97 1.97 2 2.01 1.99 1.98 2.01 2 2.01 7.61 7.6 81.91 2.54 2.49 2.44 2.37 2.36 2.33 2.32 2.34 2.39 2.37 2.37 2.34 2.34 2.33 2.33 2.32 2.37 2.4 2.45 2.51 2.65 3 3 3.02 4.49 4.41 4.39 4.38 4.37 4.34 4.34 4.05 3.96 3.91 3.92 4.1 4.29 4.41 4.55 4.69 4.83 4.98 5.19 5.25 5.24 5.92 6.26 6.47 6.61 6.6 6.62 6.48 6.47 6.54 8.32 9.51 6.6 6.53 11.06 11.1 11.27 12.63 13.26 14.67 16.73 16.93 16.99 16.98 16.98 16.97 16.98 16.97 16.98 16.98 17 16.99 17 17.01 17.1 17.08 16.64 15.64 14.1 11.15 11.13 11.08 11.07 9.73 9.56 8.37 6.89 6.76 6.67 6.67 6.66 6.6 6.69 6.69 6.44 6.06 5.29 5.27 5.26 5.06 4.9 4.76 4.61 4.49 4.37 4.26 3.98 3.94 3.97 3.98 4.15 4.15 4.17 4.26 4.57 4.59 7.4 7.43 3.07 3.05 3.05 2.66 2.53 2.47 2.43 2.39 2.33 2.3 2.25 2.22 2.17 2.14 2.12 2.12 2.14 2.14 2.17 2.16 2.19 2.19 2.21 2.22 2.22 2.23 2.23 2.21 2.18 2.16 2.14 2.14 2.35 2.57 2.59 2.61 2.66 2.67 2.69 2.71 2.75 2.76 2.79 2.81 2.84 2.86 2.89 2.91 2.95 2.97 3.01 3.03 1.53 1.46 1.45 1.44 1.43 1.43 1.42 1.42 1.38 1.37 1.39 1.38 1.36 1.36 1.35 1.35 1.34 1.33 1.32 1.32 1.31 1.3 1.29 1.29 1.28 1.28 1.27 1.27 1.27 1.27 1.26 1.26 1.25 1.24 1.24 1.24 1.23 1.23 1.22 1.22 1.22 1.21 1.21 1.2 1.2 1.2 1.19 1.19 1.18 1.19 1.19 1.19 1.19 1.17 1.17 1.17 1.17 1.17 1.16 1.17 1.17 1.16 1.16 1.16 1.16 1.16 1.15 1.15 1.15 1.15 1.15 1.15 -7.23695 0.235346 3.00707 -7.23695 0.235346 3.00707 66.8546 pippo 66.8546
"""

FLIRT = """\
VERTEX2 20 6.664002 -8.328058 -0.825636
ROBOTLASER1 0 -1.570796 3.141593 0.017453 50.000000 0.100000 0 180 1.50 1.35 1.34 1.47 2.70 2.73 2.74 2.76 2.78 2.80 2.83 2.86 2.89 2.92 2.95 2.99 3.02 3.05 3.09 3.13 3.18 3.24 3.28 3.33 3.39 3.43 3.37 3.30 3.25 3.20 2.62 2.37 2.32 2.29 2.28 2.31 2.36 2.41 2.47 2.53 2.59 2.73 1.11 1.11 1.15 1.14 1.14 1.13 1.14 1.14 1.13 1.14 1.14 1.15 1.14 1.11 1.12 1.12 1.14 1.16 1.16 1.49 2.38 2.37 2.37 2.36 2.35 2.44 2.43 2.43 2.43 2.43 2.42 1.94 2.43 2.43 2.43 2.44 2.44 2.44 2.45 2.45 2.46 2.46 2.47 2.48 2.49 2.35 2.38 2.11 1.94 1.89 1.86 1.82 1.78 1.77 1.77 1.84 1.93 1.96 1.90 1.84 1.83 1.86 1.88 1.90 1.91 1.93 1.97 2.01 2.03 2.39 2.91 2.97 3.01 3.07 3.08 3.08 3.10 3.11 2.51 2.35 2.34 2.35 3.32 3.36 3.32 3.37 3.67 2.77 2.52 2.09 2.11 3.41 2.84 2.80 2.78 2.73 2.77 2.85 2.19 2.21 2.23 3.20 3.17 3.15 3.14 3.14 3.11 3.10 2.34 2.33 2.32 2.31 2.32 2.30 2.26 2.28 2.29 2.29 2.23 2.06 2.00 2.01 2.00 2.01 2.00 2.00 2.01 2.07 2.40 3.04 3.06 3.07 3.08 3.10 3.11 3.12 3.14 3.16  0 6.664002 -8.328058 -0.825636 6.664002 -8.328058 -0.825636 0.000000 0.000000 0.000000 0.000000 0.000000 976053570.379467 x 713.042183
VERTEX2 21 6.780008 -8.457081 -0.801004
ROBOTLASER1 0 -1.570796 3.141593 0.017453 50.000000 0.100000 0 180 1.54 1.58 2.77 2.77 2.78 2.80 2.82 2.84 2.88 2.89 2.92 2.95 2.98 3.00 3.04 3.01 3.13 3.17 3.20 3.26 3.29 3.36 3.33 3.27 3.20 3.14 2.30 2.26 2.22 2.14 2.19 2.25 2.28 2.32 1.05 1.03 1.01 1.00 0.99 0.99 0.99 1.00 1.02 1.03 1.03 1.01 1.02 1.02 1.01 1.01 1.01 1.02 1.01 0.98 0.99 1.00 2.25 2.25 2.23 2.23 2.22 2.22 2.23 2.19 2.29 2.29 2.28 2.28 2.27 2.27 2.20 1.78 2.27 2.27 2.27 2.28 2.28 2.28 2.28 2.29 2.29 2.29 2.30 2.31 2.32 2.33 2.19 2.22 2.01 1.78 1.73 1.71 1.66 1.65 1.61 1.61 1.63 1.89 1.65 1.78 1.74 1.68 1.64 1.69 1.71 1.73 1.76 1.78 1.80 1.84 1.85 1.88 2.76 2.81 2.86 2.92 2.93 2.93 2.95 2.27 2.08 2.05 2.05 2.07 3.08 3.16 3.15 3.19 2.42 2.35 2.35 2.37 3.40 1.99 2.00 2.95 2.71 2.68 2.66 2.61 2.70 2.80 2.15 2.21 3.12 3.09 3.08 3.06 3.05 3.03 3.02 3.02 2.31 2.24 2.22 2.22 2.21 2.23 2.24 2.24 2.23 2.23 2.23 2.24 2.03 1.95 1.95 1.96 1.96 1.97 1.98 1.98 2.02 2.32 3.04 3.05 3.07 3.08 3.10 3.11  0 6.780008 -8.457081 -0.801004 6.780008 -8.457081 -0.801004 0.000000 0.000000 0.000000 0.000000 0.000000 976053570.839892 x 713.502608
VERTEX2 22 6.903533 -8.584505 -0.795423
ROBOTLASER1 0 -1.570796 3.141593 0.017453 50.000000 0.100000 0 180 2.81 2.81 2.83 2.84 2.87 2.89 2.91 2.93 2.95 2.98 2.95 3.04 3.08 3.12 3.15 3.19 3.24 3.29 3.27 3.20 3.14 2.23 2.17 2.12 1.19 0.94 0.94 0.94 0.93 0.92 0.92 0.91 0.90 0.89 0.89 0.88 0.87 0.86 0.86 0.87 0.88 0.89 0.89 0.87 0.87 0.88 0.88 0.88 0.92 2.14 2.13 2.12 2.11 2.10 2.09 2.08 2.07 2.06 2.06 2.06 2.04 2.13 2.12 2.11 2.11 2.11 2.10 1.92 1.61 2.09 2.09 2.10 2.10 2.10 2.10 2.10 2.11 2.11 2.12 2.12 2.13 2.14 2.14 2.15 2.13 2.03 2.04 1.66 1.60 1.55 1.52 1.50 1.48 1.45 1.43 1.43 1.46 1.71 1.46 1.61 1.56 1.53 1.46 1.51 1.54 1.56 1.57 1.59 1.62 1.63 1.66 1.69 1.72 2.63 2.67 2.73 2.77 2.78 2.79 2.80 2.05 1.82 1.82 1.82 1.82 2.06 3.13 3.09 2.24 2.17 2.17 2.19 2.22 3.28 3.26 1.88 1.82 2.06 2.59 2.57 2.54 2.49 2.15 2.17 2.57 3.02 3.01 2.99 2.98 2.97 2.96 2.95 2.95 2.94 2.94 2.17 2.18 2.19 2.19 2.18 2.18 2.18 2.18 2.19 2.19 2.16 2.16 2.05 1.97 1.92 1.94 1.94 1.95 1.96 1.98 1.98 2.03 3.04 3.05 3.08  0 6.903533 -8.584505 -0.795423 6.903533 -8.584505 -0.795423 0.000000 0.000000 0.000000 0.000000 0.000000 976053571.453513 x 714.116229
VERTEX2 23 6.976523 -8.707178 -0.736500
ROBOTLASER1 0 -1.570796 3.141593 0.017453 50.000000 0.100000 0 180 2.89 2.91 2.93 2.94 2.97 2.93 3.03 3.05 3.08 3.11 3.13 3.17 3.22 0.90 0.89 0.88 0.86 0.85 0.84 0.83 0.83 0.82 0.82 0.82 0.80 0.80 0.79 0.78 0.78 0.77 0.76 0.76 0.76 0.75 0.74 0.73 0.74 0.75 0.77 0.94 1.52 2.06 2.05 2.03 2.01 2.00 1.98 1.98 1.95 1.96 1.95 1.93 1.93 1.92 1.91 1.91 1.90 1.98 1.97 1.96 1.96 1.95 1.95 1.48 1.94 1.94 1.94 1.94 1.94 1.94 1.94 1.94 1.94 1.94 1.95 1.95 1.95 1.96 1.97 1.97 1.98 1.99 1.84 1.87 1.87 1.47 1.43 1.38 1.36 1.33 1.32 1.29 1.26 1.27 1.26 1.34 1.54 1.33 1.45 1.42 1.38 1.35 1.31 1.35 1.37 1.39 1.41 1.44 1.46 1.47 1.51 1.54 1.55 1.70 2.54 2.58 2.62 2.63 2.65 2.66 2.67 2.69 1.90 1.84 1.81 1.81 1.83 3.05 2.94 2.98 3.25 3.22 2.36 2.14 2.13 2.14 2.18 2.01 1.70 1.78 2.45 2.43 2.42 2.46 2.60 2.73 2.93 2.01 1.94 1.99 2.89 2.89 2.88 2.88 2.88 2.87 2.87 2.15 2.12 2.12 2.12 2.14 2.15 2.13 2.11 2.11 2.12 2.14 2.15 2.15 1.99 1.94 1.90 1.93 1.94 1.96 1.96 1.98 2.00 2.02  0 6.976523 -8.707178 -0.736500 6.976523 -8.707178 -0.736500 0.000000 0.000000 0.000000 0.000000 0.000000 976053572.575060 x 715.237776
"""


#: The kinds of damage :func:`mutate` does to a line.
MUTATIONS = ("flip digit", "delete field", "duplicate field", "underscore", "non-finite",
             "huge", "byte order mark", "binary junk", "truncate", "message name")

NON_FINITE = ("nan", "NaN", "inf", "-inf", "+inf", "Infinity")
HUGE = ("1e6", "99999", "1e308", "1e309", "-1e6", "123456789012345678901234567890")


@dataclass(frozen=True)
class Template:
    """A clean log: its lines, which of them are scans, and which are vertices of which scan."""

    name: str
    lines: tuple[str, ...]
    scan_lines: tuple[int, ...]  # line index (0-based) of scan i
    vertex_scan: tuple[tuple[int, int], ...]  # (line index of a vertex, its scan)


def _restamp(line: str, stamp: float) -> str:
    """The line with its ipc and logger time stamps set to `stamp`.

    The stamps of a log (1000 + 11 i) differ in two digits at least, so that
    one flipped digit cannot make a scan pass for another.
    """
    tok = line.split()
    tok[-3] = tok[-1] = f"{stamp:.6f}"
    return " ".join(tok)


def _flaser_template(name: str, text: str, n_scans: int) -> Template:
    real = text.splitlines()
    header = [line for line in real if line.startswith("PARAM")]
    odom = [line for line in real if line.startswith("ODOM")]
    scans = [line for line in real if line.startswith("FLASER")]
    lines, scan_lines = list(header), []
    for i in range(n_scans):
        lines.extend(odom)
        scan_lines.append(len(lines))
        lines.append(_restamp(scans[i % len(scans)], 1000.0 + 11 * i))
    return Template(name, tuple(lines), tuple(scan_lines), ())


def _pose_graph_template(name: str, text: str, n_scans: int) -> Template:
    real = text.splitlines()
    vertices = [line.split() for line in real if line.startswith("VERTEX2")]
    scans = [line for line in real if line.startswith("ROBOTLASER1")]
    lines, scan_lines, vertex_scan = [], [], []
    for i in range(n_scans):
        _, _, x, y, theta = vertices[i % len(vertices)]
        vertex_scan.append((len(lines), i))
        lines.append(f"VERTEX2 {i} {float(x) + 0.5 * i:.6f} {y} {theta}")
        scan_lines.append(len(lines))
        lines.append(_restamp(scans[i % len(scans)], 2000.0 + 11 * i))
    return Template(name, tuple(lines), tuple(scan_lines), tuple(vertex_scan))


TEMPLATES = (
    _flaser_template("intel", INTEL, 12),
    _flaser_template("freiburg-079", FREIBURG, 9),
    _pose_graph_template("intel-lab-flirt", FLIRT, 10),
)

#: Every template is a SICK's: readings from here up are no-returns, damaged or not.
SICK_NO_RETURN = 81.83

#: The no-return threshold each clean log must read with (docs/datasets.md).
EXPECTED_RANGE_MAX = {"intel": 81.83, "freiburg-079": 80.99, "intel-lab-flirt": 50.0}


def write_log(path: str, data: bytes) -> None:
    if path.endswith(".gz"):
        with gzip.open(path, "wb") as f:
            f.write(data)
    else:
        with open(path, "wb") as f:
            f.write(data)


@functools.lru_cache(maxsize=None)
def reference(template: Template) -> tuple:
    """The scans of the clean log (checked against what the real log reads as)."""
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, f"{template.name}.log")
        write_log(path, ("\n".join(template.lines) + "\n").encode())
        log = CarmenLog(path)
        scans = tuple(log)
        assert len(scans) == len(template.scan_lines) == len(log)
    assert {s.range_max for s in scans} == {EXPECTED_RANGE_MAX[template.name]}
    assert all(inconsistency(s) is None and s.pose is not None for s in scans)
    return scans


def _damaged_word(word: str, rng: random.Random) -> str:
    """The message word with one letter changed, lost, added or lower-cased; never a known type."""
    known = set(LASER_MESSAGES) | OTHER_MESSAGES
    while True:
        i = rng.randrange(len(word))
        how = rng.randrange(4)
        letter = rng.choice("ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")
        if how == 0:
            new = word[:i] + letter + word[i + 1:]
        elif how == 1:
            new = word[:i] + word[i + 1:]
        elif how == 2:
            new = word[:i] + letter + word[i:]
        else:
            new = word.lower()
        if new and new not in known:
            return new


def mutate(line: str, rng: random.Random, kind: str | None = None) -> tuple[str, bytes]:
    """One damaged copy of `line` (bytes, as a file would hold it) and the kind of damage."""
    kind = kind or rng.choice(MUTATIONS)
    tok = line.split(" ")
    numeric = [i for i in range(1, len(tok)) if any(c.isdigit() for c in tok[i])] or [0]
    if kind == "flip digit":
        i = rng.choice(numeric)
        digits = [k for k, c in enumerate(tok[i]) if c.isdigit()]
        if digits:
            k = rng.choice(digits)
            tok[i] = tok[i][:k] + rng.choice("0123456789".replace(tok[i][k], "")) + tok[i][k + 1:]
    elif kind == "delete field":
        del tok[rng.randrange(len(tok))]
    elif kind == "duplicate field":
        i = rng.randrange(len(tok))
        tok.insert(i, tok[i])
    elif kind == "underscore":
        i = rng.choice(numeric)
        k = rng.randrange(1, len(tok[i])) if len(tok[i]) > 1 else 1
        tok[i] = tok[i][:k] + "_" + tok[i][k:]
    elif kind == "non-finite":
        tok[rng.choice(numeric)] = rng.choice(NON_FINITE)
    elif kind == "huge":
        tok[rng.choice(numeric)] = rng.choice(HUGE)
    elif kind == "byte order mark":
        tok[0] = "\ufeff" + tok[0]
    elif kind == "message name":
        tok[0] = _damaged_word(tok[0], rng)
    text = " ".join(tok)
    data = text.encode()
    if kind == "binary junk":
        at = rng.randrange(len(data) + 1)
        data = data[:at] + bytes(rng.randrange(256) for _ in range(rng.randint(1, 16))) + data[at:]
    elif kind == "truncate":
        # Cut after the message name: a line cut within it cannot be told from none.
        data = data[:rng.randrange(len(tok[0]) + 1, len(data))]
    return kind, data


def damaged_log(template: Template, rng: random.Random,
                kinds: list[str] | None = None) -> tuple[bytes, dict[int, str]]:
    """The template's lines with one to three of them damaged: (file content, line -> damage)."""
    count = len(kinds) if kinds else rng.randint(1, 3)
    where = rng.sample(range(len(template.lines)), count)
    out = [line.encode() for line in template.lines]
    damage = {}
    for k, i in enumerate(where):
        damage[i], out[i] = mutate(template.lines[i], rng, kinds[k] if kinds else None)
    return b"\n".join(out) + b"\n", damage


def inconsistency(scan) -> str | None:
    """What is wrong with a scan as a reader yields it, or None."""
    r, a, b = scan.ranges, scan.angles, scan.beam
    if not r.shape == a.shape == b.shape:
        return "ranges, angles and beams of different lengths"
    if not np.all(np.isfinite(r)):
        return "NaN or infinite range"
    if np.any(r <= 0):
        return "range not positive"
    if not scan.range_max > 0 or np.any(r >= scan.range_max):
        return "range at or beyond range_max"
    if not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0):
        return "angles not finite and increasing"
    if b.size and (b[0] < 0 or b[-1] >= scan.n_beams or np.any(np.diff(b) <= 0)):
        return "beam indices out of order"
    for pose in (scan.pose, scan.odometry):
        if pose is not None and not np.all(np.isfinite(pose)):
            return "pose not finite"
    if scan.stamp is not None and not math.isfinite(scan.stamp):
        return "stamp not finite"
    return None


def _sweep(scan) -> np.ndarray:
    full = np.full(scan.n_beams, np.nan)
    full[scan.beam] = scan.ranges
    return full


def _error_failure(err: FormatError, path: str) -> str | None:
    if not str(err).startswith(path) or not (isinstance(err.line, int) and err.line >= 1):
        return "FormatError without file or line"
    if not err.reason.isprintable():
        return "FormatError echoes control characters"
    return None


def check_log(path: str, template: Template, damage: dict[int, str]) -> collections.Counter:
    """Failures of the reader on one damaged copy of `template` (empty: all is well)."""
    failures: collections.Counter = collections.Counter()
    ref = reference(template)
    scan_of_line = {line: i for i, line in enumerate(template.scan_lines)}
    touched = {scan_of_line[i] for i in damage if i in scan_of_line}
    vertex_scan = dict(template.vertex_scan)
    moved = {vertex_scan[i] for i in damage if i in vertex_scan}  # their vertex is damaged
    param = any(template.lines[i].startswith("PARAM") for i in damage)
    by_stamp = {s.stamp: i for i, s in enumerate(ref)}
    try:
        log = CarmenLog(path, skip_bad=True)
        got = list(log)
        length = len(log)
    except FormatError:
        failures["FormatError with skip_bad=True"] += 1
        return failures
    except Exception as exc:  # the failure this benchmark looks for
        failures[f"{type(exc).__name__} with skip_bad=True"] += 1
        return failures
    for err in log.bad:
        if why := _error_failure(err, path):
            failures[why] += 1
    matched, extra = set(), 0
    for scan in got:
        if why := inconsistency(scan):
            failures[f"inconsistent scan: {why}"] += 1
        if np.any(scan.ranges >= SICK_NO_RETURN):
            failures["phantom return at a SICK's no-return code"] += 1
        i = by_stamp.get(scan.stamp)
        if i is None or i in matched:
            extra += 1
            continue
        matched.add(i)
        old = ref[i]
        if i in touched:
            if scan.n_beams == old.n_beams and np.count_nonzero(
                    ~np.isclose(_sweep(scan), _sweep(old), rtol=0, atol=0, equal_nan=True)) > 1:
                failures["damaged line changed more than one beam"] += 1
            continue
        if param:
            # The log now states another mounting or maximum: poses may move and
            # returns may go, but no return may appear.
            kept = np.isin(scan.beam, old.beam)
            if not (kept.all() and np.array_equal(scan.ranges, _sweep(old)[scan.beam])):
                failures["undamaged scan gained a return"] += 1
            continue
        if not (np.array_equal(scan.ranges, old.ranges) and np.array_equal(scan.beam, old.beam)):
            failures["undamaged scan changed: returns"] += 1
        if scan.range_max != old.range_max:
            failures["undamaged scan changed: range_max"] += 1
        if scan.pose is None:
            if not moved:
                failures["undamaged scan lost its pose"] += 1
        elif i not in moved and not np.array_equal(scan.pose, old.pose):
            failures["undamaged scan changed: pose"] += 1
    if any(i not in matched for i in range(len(ref)) if i not in touched):
        failures["undamaged scan lost"] += 1
    if extra > len(touched - matched):
        failures["scan from nowhere"] += 1
    if len(ref) > len(got) + log.n_bad:
        failures["damaged scan dropped without being counted"] += 1
    if not len(got) <= length <= len(got) + log.n_bad:
        failures["len() disagrees with iteration"] += 1
    try:
        strict = list(CarmenLog(path))
    except FormatError as err:
        if why := _error_failure(err, path):
            failures[why] += 1
    except Exception as exc:  # the failure this benchmark looks for
        failures[f"{type(exc).__name__} without skip_bad"] += 1
    else:
        if log.n_bad or len(strict) != len(got):
            failures["a bad record passed without skip_bad"] += 1
    return failures


def fuzz_logs(n: int, seed: int) -> collections.Counter:
    """Failures over `n` damaged logs (see the module docstring); empty when all is well.

    Examples
    --------
    >>> fuzz_logs(20, seed=1)
    Counter()
    """
    rng = random.Random(seed)
    failures: collections.Counter = collections.Counter()
    carmen_log = logging.getLogger("lidarfeat.datasets.carmen")
    level = carmen_log.level
    carmen_log.setLevel(logging.ERROR)  # one note per log would flood the terminal
    try:
        with tempfile.TemporaryDirectory() as folder:
            for k in range(n):
                template = rng.choice(TEMPLATES)
                data, damage = damaged_log(template, rng)
                path = os.path.join(folder, f"log{k}.log" + (".gz" if rng.random() < 0.2 else ""))
                write_log(path, data)
                failures += check_log(path, template, damage)
                os.remove(path)
    finally:
        carmen_log.setLevel(level)
    return failures


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=10_000, help="damaged logs (default 10000)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    failures = fuzz_logs(args.logs, args.seed)
    elapsed = time.perf_counter() - start
    print(f"{args.logs} damaged CARMEN logs (seed {args.seed}): "
          f"{sum(failures.values())} failures, {elapsed:.1f} s")
    for kind, count in failures.most_common():
        print(f"  {count:6d}  {kind}")


if __name__ == "__main__":
    main()
