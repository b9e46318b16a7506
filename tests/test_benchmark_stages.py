"""benchmarks/stages.py: the stage-by-stage replay gives exactly what lidarfeat.extract gives."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import lidarfeat
from lidarfeat import simulate


def _benchmark(name):
    spec = importlib.util.spec_from_file_location(
        f"{name}_benchmark", Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # a dataclass in it looks its module up
    spec.loader.exec_module(module)
    return module


stages = _benchmark("stages")
breakdown = _benchmark("repeatability_breakdown")


def _scans():
    # Offices, parks and corridors with recesses: every rule of localization
    # (isolated objects, the surface test) applies somewhere in these.
    out = [simulate.square_room_scan(side=4.0, resolution=np.radians(0.5), noise=0.01, rng=1)]
    for make, noise in ((simulate.office_world, 0.01), (simulate.park_world, 0.03)):
        world = make(0)
        for k, pose in enumerate(simulate.free_poses(world, 4, seed=7, clearance=0.8)):
            out.append(simulate.scan(world, pose, resolution=np.radians(0.5), noise=noise,
                                     rng=k))
    world = simulate.corridor_world(0)
    for k, pose in enumerate(simulate.corridor_poses(world, 12, seed=50)):
        out.append(simulate.scan(world, pose, resolution=np.radians(1.0), noise=0.01, rng=k,
                                 range_max=5.6))
    return out


@pytest.mark.parametrize("config", [lidarfeat.Config(), lidarfeat.Config(sparse_objects=True),
                                    lidarfeat.Config(min_isotropy=0.0, min_information=0.0)],
                         ids=["default", "sparse objects", "no thresholds"])
def test_the_replay_gives_the_features_of_extract(config):
    for scan in _scans():
        want = lidarfeat.extract(scan, config)
        got = stages.replay(scan, config).features
        for field in ("xy", "scale", "strength", "cov", "kind"):
            assert np.array_equal(getattr(got, field), getattr(want, field)), field


def test_every_stage_is_timed_and_the_intermediates_agree():
    scan = _scans()[1]
    times = {}
    run = stages.replay(scan, times=times)
    assert set(times) == set(stages.STAGES) and all(t > 0 for t in times.values())
    # Survivors are valid candidates; the precise ones among them are the features.
    assert run.valid[run.survivors].all()
    assert np.array_equal(run.position[run.survivors][run.precise[:len(run.survivors)]],
                          run.features.xy)
    assert len(run.returns) <= scan.ranges.shape[0]


def test_the_breakdown_names_the_stage_of_a_loss():
    scan = simulate.square_room_scan(side=4.0, resolution=np.radians(0.5), noise=0.01, rng=1)
    runs = (stages.replay(scan), stages.replay(scan, lidarfeat.Config(min_isotropy=0.0)))
    corner = runs[0].features.xy[0]
    assert breakdown.loss_stage(corner, *runs, 0.3) == breakdown.LOSSES[-1]
    assert breakdown.loss_stage(np.array([0.0, 0.0]), *runs, 0.3) == breakdown.LOSSES[0]
    # With the precision filter at its strictest, the corner is dropped there.
    strict = lidarfeat.Config(max_position_std=1e-6)
    runs = (stages.replay(scan, strict), stages.replay(scan, lidarfeat.Config(min_isotropy=0.0)))
    assert breakdown.loss_stage(corner, *runs, 0.3) == breakdown.LOSSES[5]


def test_the_breakdown_draws_a_peers_missed_keypoints(tmp_path):
    scan = simulate.square_room_scan(side=8.0, resolution=np.radians(0.5), noise=0.01, rng=1)
    feats = [lidarfeat.extract(scan)]
    misses = [(0, np.array([3.0, 0.5]), breakdown.LOSSES[2]),
              (0, np.array([0.5, 0.2]), breakdown.LOSSES[0])]  # too near: left out
    out = tmp_path / "missed.png"
    breakdown.draw_peer_misses([scan], feats, misses, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_compiled_replay_times_every_stage_that_calls_a_kernel():
    scan = _scans()[1]
    calls = []
    stages.replay(scan, calls=calls)
    # Each call is recorded under its stage, with copies of what the kernel was given.
    assert {stage for stage, _, _ in calls} == set(stages.STAGES) - {"sparse objects"}
    times = stages.compiled_stage_times([scan], times=2, repeats=1)
    assert set(times) == set(stages.STAGES) and times["sparse objects"] == 0.0
    assert all(times[s] > 0 for s in stages.STAGES if s != "sparse objects")
