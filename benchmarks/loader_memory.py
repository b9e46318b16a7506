"""Peak memory of each loader on a long synthetic log: it must stay flat.

Writes a log of ``--scans`` synthetic scans (default 100,000, 180 beams) in
each format to a temporary folder, then reads it in a fresh process per
format and prints the peak resident memory after the first 1,000 scans and
after the last. Streaming loaders show the same peak at both points, whatever
the length of the log.

Run::

    python benchmarks/loader_memory.py                 # all formats, 100k scans
    python benchmarks/loader_memory.py --formats carmen csv --scans 200000
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import resource
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

BEAMS = 180


def _ranges(i: int, beams: int = BEAMS) -> np.ndarray:
    # A room seen from a slowly moving pose: cheap, varied, deterministic.
    bearings = -math.pi / 2 + math.pi * np.arange(beams) / beams + 0.001 * i
    c, s = np.abs(np.cos(bearings)), np.abs(np.sin(bearings))
    with np.errstate(divide="ignore"):
        return np.round(np.minimum(4.0 / np.maximum(c, 1e-9), 3.0 / np.maximum(s, 1e-9)), 2)


def write_carmen(path: Path, n: int) -> None:
    with gzip.open(path, "wt", compresslevel=1) as f:
        f.write("PARAM robot_frontlaser_offset 0.0 nohost 0\n")
        for i in range(n):
            r = " ".join(map(str, np.minimum(_ranges(i), 81.83)))
            pose = f"{0.01 * i:.3f} 0 0"
            f.write(f"FLASER {BEAMS} {r} {pose} {pose} {0.1 * i:.1f} host {0.1 * i:.1f}\n")


def write_csv(path: Path, n: int) -> None:
    with gzip.open(path, "wt", compresslevel=1) as f:
        f.write("stamp,angle_min,angle_increment," + ",".join(f"r{k}" for k in range(BEAMS)) + "\n")
        step = math.pi / BEAMS
        for i in range(n):
            f.write(f"{0.1 * i:.1f},{-math.pi / 2!r},{step!r}," + ",".join(map(str, _ranges(i))) + "\n")


def write_victoria_park(path: Path, n: int) -> None:
    with open(path, "w") as f:
        for i in range(n):
            t = 1000 + 200 * i
            words = ", ".join(str(int(v)) for v in np.minimum(_ranges(i, 361) * 100, 8191))
            f.write(f"odo,{t - 100},0.01,2.0\n")
            f.write(f'laser,{t},"[{words}]"\n')


def write_npz(path: Path, n: int) -> None:
    # Streamed into the archive a block at a time, like the loader reads it.
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
        with zf.open("ranges.npy", "w", force_zip64=True) as out:
            np.lib.format.write_array_header_1_0(out, {"descr": "<f4", "fortran_order": False,
                                                       "shape": (n, BEAMS)})
            for start in range(0, n, 1000):
                block = np.stack([_ranges(i) for i in range(start, min(n, start + 1000))])
                out.write(block.astype("<f4").tobytes())
        for name, value in (("angle_min", -math.pi / 2), ("angle_increment", math.pi / BEAMS)):
            with zf.open(f"{name}.npy", "w") as out:
                np.lib.format.write_array(out, np.float64(value))


def write_rosbag(path: Path, n: int) -> None:
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types
    msgtype = "sensor_msgs/msg/LaserScan"
    with Writer(path, version=9) as writer:
        conn = writer.add_connection("/scan", msgtype, typestore=store)
        for i in range(n):
            msg = T[msgtype](
                header=T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](sec=i // 10, nanosec=(i % 10) * 10**8),
                    frame_id="laser"),
                angle_min=-math.pi / 2, angle_max=math.pi / 2 - math.pi / BEAMS,
                angle_increment=math.pi / BEAMS, time_increment=0.0, scan_time=0.1,
                range_min=0.05, range_max=80.0, ranges=_ranges(i).astype(np.float32),
                intensities=np.array([], dtype=np.float32))
            writer.write(conn, i * 10**8, store.serialize_cdr(msg, msgtype))


WRITERS = {"carmen": ("log.log.gz", write_carmen), "csv": ("scans.csv.gz", write_csv),
           "victoria-park": ("vp.csv", write_victoria_park), "npz": ("scans.npz", write_npz),
           "rosbag": ("bag", write_rosbag)}


def measure(path: str, fmt: str) -> dict:
    """Read every scan of `path`; peak RSS (MiB) after 1,000 scans and at the end."""
    import lidarfeat.datasets as ds

    def peak_mib():
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux

    start = time.perf_counter()
    log = ds.open(path, format=fmt)
    n, early, beams = 0, None, 0
    for scan in log:
        n += 1
        beams += len(scan)
        if n == 1000:
            early = peak_mib()
    return {"format": fmt, "scans": n, "valid_returns": beams, "peak_mib_at_1000": early,
            "peak_mib_at_end": peak_mib(), "seconds": time.perf_counter() - start}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scans", type=int, default=100_000)
    p.add_argument("--formats", nargs="+", choices=list(WRITERS), default=list(WRITERS))
    p.add_argument("--measure", nargs=2, metavar=("PATH", "FORMAT"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.measure:
        print(json.dumps(measure(*args.measure)))
        return 0
    print(f"{'format':<14} {'scans':>8} {'file MiB':>9} {'peak MiB @1000':>15} "
          f"{'peak MiB @end':>14} {'s':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in args.formats:
            name, write = WRITERS[fmt]
            path = Path(tmp) / name
            write(path, args.scans)
            size = sum(f.stat().st_size for f in ([path] if path.is_file() else path.rglob("*")))
            out = subprocess.run([sys.executable, __file__, "--measure", str(path), fmt],
                                 check=True, capture_output=True, text=True)
            r = json.loads(out.stdout)
            print(f"{fmt:<14} {r['scans']:>8} {size / 2**20:>9.1f} {r['peak_mib_at_1000']:>15.1f} "
                  f"{r['peak_mib_at_end']:>14.1f} {r['seconds']:>6.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
