"""Fuzzing the detector with hostile scans: every failure, counted by kind.

Scans are drawn with numpy's Generator: simulated rooms and random walls
at any resolution (up to 10^5 beams, rarely), with runs of returns
millimetres from the sensor, NaN, inf, negative, huge and tiny ranges,
near-duplicate bearings, single-precision and integer ranges, lists,
non-contiguous and read-only arrays, masked arrays, and the odd extreme
configuration. A failure is an exception other than the documented
ValueError / TypeError of a bad argument, a non-finite output, or a
covariance that is not symmetric positive definite.

Run::

    python benchmarks/fuzz_scans.py [--scans 100000] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import time
import traceback

import numpy as np

import lidarfeat
from lidarfeat import Config, Scan, simulate

CONFIGS = (Config(), Config(sparse_objects=True), Config(beta=1e9, sigma_r=10.0),
           Config(sigma_r=1e-4), Config(beta=0.0), Config(max_position_std=1e200),
           Config(prior="turning-angle", robust="quadratic"), Config(free_ends=False))


def _ranges(rng: np.random.Generator, n: int) -> np.ndarray:
    """Raw ranges of `n` beams: a scene, then damage."""
    kind = rng.integers(4)
    if kind == 0 and n >= 4:
        r = simulate.square_room_scan(side=rng.uniform(0.5, 30), resolution=2 * np.pi / n,
                                      noise=rng.choice([0.0, 0.01, 0.05]),
                                      rng=rng.integers(2**31))
        out = np.full(n, np.nan)
        out[r.beam[r.beam < n]] = r.ranges[r.beam < n]
        r = out
    elif kind <= 1:
        r = np.full(n, rng.uniform(0.01, 50.0)) + rng.normal(0, rng.choice([0, 0.01, 0.1]), n)
    elif kind == 2:
        steps = rng.integers(1, 6)
        r = np.repeat(rng.uniform(0.001, 30.0, steps), -(-n // steps))[:n]
        r = r + rng.normal(0, 0.01, n)
    else:
        r = np.exp(rng.uniform(-12, 8, n))
    for _ in range(rng.integers(0, 4)):
        a = rng.integers(0, max(n, 1))
        b = a + rng.integers(1, 8)
        r[a:b] = rng.choice([np.nan, np.inf, -np.inf, -1.0, 0.0, 1e-300, 1e-9, 1e-3, 0.02,
                             1e300, 5e5, 2e6, rng.uniform(0.001, 0.02)])
    return r


def random_scan(rng: np.random.Generator):
    """A hostile scan as `from_ranges` arguments: (ranges, angles or None, keywords)."""
    n = int(rng.choice([0, 1, 2, 3, 5, 10, 50, 181, 361, 1081, 3600],
                       p=[.02, .02, .02, .02, .05, .07, .15, .25, .2, .15, .05]))
    if rng.random() < 0.002:
        n = int(rng.integers(10_000, 100_001))
    r = _ranges(rng, n)
    kwargs = {}
    angles = None
    if rng.random() < 0.3:
        steps = rng.choice([2.5e-10, 1e-7, 1e-4, 0.01, 0.05], size=n)
        angles = rng.uniform(-10, 10) + np.cumsum(steps)
    else:
        kwargs = dict(angle_min=float(rng.uniform(-4, 4)),
                      angle_increment=float(rng.choice([2.5e-10, 1e-6, 2 * np.pi / max(n, 1),
                                                        np.radians(0.25), np.radians(1.0)])))
    if rng.random() < 0.2:
        kwargs["range_max"] = float(rng.uniform(1, 100))
    form = rng.integers(7)
    if form == 1:
        with np.errstate(over="ignore"):
            r = r.astype(np.float32)
    elif form == 2:
        r = r.tolist()
    elif form == 3:
        r = np.repeat(r, 2)[::2]  # non-contiguous
    elif form == 4:
        r.flags.writeable = False
    elif form == 5:
        r = np.ma.masked_array(r, mask=rng.random(n) < 0.2)
    elif form == 6:
        r = np.nan_to_num(r, nan=0.0, posinf=0.0, neginf=0.0).clip(0, 60000).astype(np.uint16)
    return r, angles, kwargs


def check(feats) -> str | None:
    """The kind of failure of an output, or None."""
    if not (np.all(np.isfinite(feats.xy)) and np.all(np.isfinite(feats.cov))
            and np.all(np.isfinite(feats.scale)) and np.all(np.isfinite(feats.strength))):
        return "nan output"
    if not np.array_equal(feats.cov, np.swapaxes(feats.cov, 1, 2)):
        return "asymmetric covariance"
    if len(feats) and not np.all(np.linalg.eigvalsh(feats.cov) > 0):
        return "non-PD covariance"
    return None


def _where(exc: BaseException) -> str:
    frame = traceback.extract_tb(exc.__traceback__)[-1]
    return f"{type(exc).__name__} at {frame.filename.rsplit('/', 1)[-1]}:{frame.lineno}"


def case(seed: int, index: int):
    """Scan `index` of run `seed`, as (ranges, angles, from_ranges keywords, config)."""
    rng = np.random.default_rng((seed, index))
    r, angles, kwargs = random_scan(rng)
    config = CONFIGS[rng.integers(len(CONFIGS))] if rng.random() < 0.2 else CONFIGS[0]
    return r, angles, kwargs, config


def run_case(seed: int, index: int) -> str | None:
    """The kind of failure of one scan, or None."""
    r, angles, kwargs, config = case(seed, index)
    try:
        scan = Scan.from_ranges(r, angles, **kwargs)
    except (ValueError, TypeError):
        return None  # a documented refusal of a bad argument
    except Exception as exc:  # noqa: BLE001 - counting is the point
        return _where(exc)
    try:
        return check(lidarfeat.extract(scan, config))
    except Exception as exc:  # noqa: BLE001
        return _where(exc)


def fuzz_scans(n: int, seed: int, examples: dict | None = None) -> collections.Counter:
    """Failures by kind over `n` random hostile scans; empty when all is well.

    Scan i of a run is drawn from ``default_rng((seed, i))`` (:func:`case`),
    so any one replays alone; `examples`, if given, gets the first index of
    each kind of failure.
    """
    failures: collections.Counter = collections.Counter()
    for index in range(n):
        kind = run_case(seed, index)
        if kind:
            failures[kind] += 1
            if examples is not None:
                examples.setdefault(kind, index)
    return failures


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scans", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    lidarfeat.extract(simulate.square_room_scan())  # compile outside the timing
    t = time.perf_counter()
    examples: dict = {}
    failures = fuzz_scans(args.scans, args.seed, examples)
    elapsed = time.perf_counter() - t
    print(f"{args.scans} scans (seed {args.seed}) in {elapsed:.0f} s: "
          f"{sum(failures.values())} failures")
    for kind, count in failures.most_common():
        print(f"  {count:6d}  {kind} (first: case({args.seed}, {examples[kind]}))")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
