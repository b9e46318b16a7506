"""Planar trajectories in the TUM format that evo and most SLAM tools read.

One line per pose, ``t x y z qx qy qz qw`` (seconds, metres, unit
quaternion); a planar pose ``(x, y, theta)`` has ``z = 0`` and the
quaternion of a rotation by theta about z, ``(0, 0, sin(theta/2),
cos(theta/2))``. Lines starting with ``#`` are comments.
"""

from __future__ import annotations

import io

import numpy as np

from .writers import atomic_file

__all__ = ["write_tum", "read_tum", "format_tum"]


def format_tum(stamps, poses) -> str:
    """The TUM text of planar poses ``(x, y, theta)`` at `stamps` (seconds).

    Examples
    --------
    >>> print(format_tum([0.5], [[1.0, 2.0, np.pi]]), end="")
    0.500000 1.000000 2.000000 0 0 0 1.000000 0.000000
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if len(t) != len(p):
        raise ValueError(f"{len(t)} stamps for {len(p)} poses")
    out = io.StringIO()
    for ti, (x, y, th) in zip(t, p):
        out.write(f"{ti:.6f} {x:.6f} {y:.6f} 0 0 0 {np.sin(th / 2):.6f} {np.cos(th / 2):.6f}\n")
    return out.getvalue()


def write_tum(path, stamps, poses) -> None:
    """Write a TUM trajectory file atomically (:func:`lidarfeat.writers.atomic_file`).

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "t.tum")
    >>> write_tum(p, [0.0, 1.0], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.5]])
    >>> read_tum(p)[1].round(6).tolist()
    [[0.0, 0.0, 0.0], [1.0, 0.0, 0.5]]
    """
    text = format_tum(stamps, poses)
    with atomic_file(path) as f:
        f.write(text.encode("ascii"))


def read_tum(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory as stamps (N,) and planar poses (N, 3).

    Raises
    ------
    ValueError
        Naming the file and line of a malformed record, or a pose that is
        not planar (z or a tilt beyond 1 mm / 0.001 of the quaternion).
    """
    stamps, poses = [], []
    with open(path, "rt", encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, start=1):
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            if len(fields) != 8:
                raise ValueError(f"{path}:{lineno}: expected 8 fields 't x y z qx qy qz qw', "
                                 f"got {len(fields)}")
            try:
                t, x, y, z, qx, qy, qz, qw = (float(v) for v in fields)
            except ValueError:
                raise ValueError(f"{path}:{lineno}: not a number in {line.strip()!r}") from None
            q = np.array([qx, qy, qz, qw])
            norm = np.linalg.norm(q)
            if not np.all(np.isfinite([t, x, y, z, norm])) or norm < 1e-9:
                raise ValueError(f"{path}:{lineno}: non-finite value or zero quaternion")
            if abs(z) > 1e-3 or np.hypot(qx, qy) / norm > 1e-3:
                raise ValueError(f"{path}:{lineno}: pose is not planar (z = {z}, "
                                 f"qx = {qx}, qy = {qy})")
            stamps.append(t)
            poses.append((x, y, 2 * np.arctan2(qz, qw)))
    if not poses:
        raise ValueError(f"{path}: no poses")
    p = np.array(poses)
    p[:, 2] = (p[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return np.array(stamps), p
