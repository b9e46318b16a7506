"""benchmarks/repeatability_logs.py: the noise of a change, by a paired bootstrap over blocks."""

import importlib.util
from pathlib import Path

import numpy as np

_SPEC = importlib.util.spec_from_file_location(
    "repeatability_logs_benchmark",
    Path(__file__).resolve().parents[1] / "benchmarks" / "repeatability_logs.py")
bench = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(bench)


def _run(blocks, scans=100):
    return {"scans": scans, "k5_blocks": np.asarray(blocks).tolist()}


def test_the_same_run_twice_has_no_noise_and_a_scattered_change_has_some():
    rng = np.random.default_rng(1)
    visible = rng.integers(20, 60, 20)
    old = np.column_stack((visible, (0.7 * visible).astype(int)))
    assert bench.change_noise(_run(old), _run(old)) == 0.0
    # The same gain on every block is no noise at all; gains that differ by block are.
    same = np.column_stack((visible, old[:, 1] + visible // 10))
    assert bench.change_noise(_run(old), _run(same)) < 0.01
    mixed = old.copy()
    mixed[::2, 1] = np.minimum(mixed[::2, 1] + 8, visible[::2])
    assert bench.change_noise(_run(old), _run(mixed)) > 0.01


def test_runs_without_blocks_or_of_other_scans_have_no_noise_figure():
    assert np.isnan(bench.change_noise({}, _run([[10, 5], [10, 6]])))
    assert np.isnan(bench.change_noise(_run([[10, 5], [10, 6]], scans=400),
                                       _run([[10, 5], [10, 6]], scans=900)))
