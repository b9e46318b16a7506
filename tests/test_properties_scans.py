"""Properties of the detector on any scan: it refuses bad arguments by name or gives
finite features with symmetric positive definite covariances, rotates with the scan,
and gives bitwise the same features in another process."""

import pickle
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import lidarfeat
from lidarfeat import Scan, simulate

SETTINGS = settings(max_examples=200, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

HOSTILE = st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 0.0, 1e-300, 1e-9, 1e-3, 0.02,
                           1e300, 2e6])


@st.composite
def raw_scans(draw, noisy=False):
    """(ranges, angles or None, from_ranges keywords): a scene at any resolution, damaged.

    With `noisy`, every scene has 1 cm of range noise: none is exactly
    symmetric about the sensor.
    """
    size = draw(st.integers(0, 24))
    if size == 24:
        n = 100_000  # rare: a few examples in a run
    elif size >= 20:
        n = draw(st.sampled_from([1081, 3600, 20_000]))
    else:
        n = draw(st.integers(0, 720))
    scene = draw(st.sampled_from(["room", "room", "flat", "steps"]))
    seed = draw(st.integers(0, 2**16))
    noise = 0.01 if noisy else draw(st.sampled_from([0.0, 0.01]))
    if scene == "room" and n >= 4:
        scan = simulate.square_room_scan(side=draw(st.floats(0.5, 20)),
                                         resolution=2 * np.pi / n, noise=noise, rng=seed)
        r = np.full(n, np.nan)
        keep = scan.beam < n
        r[scan.beam[keep]] = scan.ranges[keep]
    else:
        if scene == "steps":
            levels = np.array(draw(st.lists(st.floats(1e-3, 50), min_size=1, max_size=5)))
            r = np.repeat(levels, -(-max(n, 1) // levels.size))[:n]
        else:
            r = np.full(n, draw(st.floats(1e-3, 50)))
        r = r + np.random.default_rng(seed).normal(0, noise, n)
    for _ in range(draw(st.integers(0, 3))):
        if n:
            a = draw(st.integers(0, n - 1))
            r[a:a + draw(st.integers(1, 6))] = draw(HOSTILE)
    if draw(st.booleans()):
        steps = np.array(draw(st.lists(st.sampled_from([2.5e-10, 1e-6, 1e-3, 0.02]),
                                       min_size=1, max_size=4)))
        angles = draw(st.floats(-4, 4)) + np.cumsum(np.resize(steps, n))
        kwargs = {}
    else:
        angles = None
        kwargs = dict(angle_min=draw(st.floats(-4, 4)),
                      angle_increment=draw(st.sampled_from(
                          [2.5e-10, 1e-6, 2 * np.pi / max(n, 1), np.radians(0.5)])))
    form = draw(st.sampled_from(["float64", "float32", "list", "strided", "read-only"]))
    if form == "float32":
        with np.errstate(over="ignore"):
            r = r.astype(np.float32)
    elif form == "list":
        r = r.tolist()
    elif form == "strided":
        r = np.repeat(r, 2)[::2]
    elif form == "read-only":
        r.flags.writeable = False
    return r, angles, kwargs


def build(raw):
    r, angles, kwargs = raw
    return Scan.from_ranges(r, angles, **kwargs)


@SETTINGS
@given(raw_scans())
def test_extract_gives_finite_features_with_positive_definite_covariances(raw):
    try:
        scan = build(raw)
    except (ValueError, TypeError) as exc:
        # The only refusals: a bad argument, named.
        assert any(name in str(exc) for name in ("angles", "angle_increment", "angle_min"))
        return
    feats = lidarfeat.extract(scan)
    assert np.all(np.isfinite(feats.xy)) and np.all(np.isfinite(feats.cov))
    assert np.all(np.isfinite(feats.scale)) and np.all(np.isfinite(feats.strength))
    np.testing.assert_array_equal(feats.cov, np.swapaxes(feats.cov, 1, 2))
    if len(feats):
        assert np.all(np.linalg.eigvalsh(feats.cov) > 0)


def _rotated(scan, turn):
    return Scan.from_ranges(scan.ranges, scan.angles + turn)


def check_rotation(raw, turn, skip=assume):
    try:
        scan = build(raw)
        turned = _rotated(scan, turn)
        plain = Scan.from_ranges(scan.ranges, scan.angles)
    except (ValueError, TypeError):
        return  # refused (checked above), or bearings that a turn makes collide
    # A sweep of several revolutions lays the same surface down again and
    # again: windows on it tie exactly, and a rotation's rounding picks
    # other, equally good, ones. No sensor sweeps more than once.
    skip(len(scan) < 2 or scan.angles[-1] - scan.angles[0] <= 2 * np.pi)
    before = lidarfeat.extract(plain)
    after = lidarfeat.extract(turned)
    assert len(before) == len(after)
    c, s = np.cos(turn), np.sin(turn)
    expected = before.xy @ np.array([[c, s], [-s, c]])
    if len(before):
        d = np.linalg.norm(after.xy[:, None] - expected[None], axis=2).min(axis=0)
        assert d.max() < 1e-3


@settings(SETTINGS, max_examples=150)
@given(raw_scans(noisy=True), st.floats(-np.pi, np.pi))
def test_rotating_a_scan_rotates_its_features(raw, turn):
    # Noise-free shapes symmetric about the sensor, whose windows tie, are the next test's.
    check_rotation(raw, turn)


@pytest.mark.parametrize("make_world, noise", [(simulate.office_world, 0.01),
                                               (simulate.park_world, 0.03)],
                         ids=["office", "park"])
def test_rotating_simulated_scans_rotates_their_features(make_world, noise):
    world = make_world(0)
    rng = np.random.default_rng(7)
    total = 0
    for k, pose in enumerate(simulate.free_poses(world, 20, seed=5, clearance=0.8)):
        scan = simulate.scan(world, pose, resolution=np.radians(0.5), noise=noise, rng=k)
        raw = (scan.ranges, scan.angles, {})
        check_rotation(raw, float(rng.uniform(-np.pi, np.pi)), skip=lambda ok: None)
        total += len(lidarfeat.extract(scan))
    assert total > 20  # the check had features to rotate


def _round_room():
    return np.ones(1081), None, dict(angle_min=0.0, angle_increment=2 * np.pi / 1081)


def _repeating_ranges():
    # A 2 m square room's ranges laid at 1 mrad: a shape that repeats every 0.9 rad.
    room = simulate.square_room_scan(side=2.0, resolution=2 * np.pi / 3600)
    return room.ranges, np.cumsum(np.full(3600, 0.001)), {}


@pytest.mark.parametrize("raw", [_round_room(), _repeating_ranges()],
                         ids=["round-room", "repeating-ranges"])
def test_rotating_a_symmetric_scan_rotates_its_features(raw):
    # Many windows alike (a noise-free wall centred on the sensor, ranges
    # repeating in bearing): which survive is decided by the tie-breaks of the
    # local maxima and of the ranking, which do not depend on the bearings.
    check_rotation(raw, 1.0, skip=lambda ok: None)


_CHILD = """
import pickle, sys
import lidarfeat
for scan in pickle.load(sys.stdin.buffer):
    f = lidarfeat.extract(scan)
    sys.stdout.buffer.write(f.xy.tobytes() + f.cov.tobytes() + f.scale.tobytes())
"""


def test_the_same_scans_give_bitwise_the_same_features_in_another_process():
    scans = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        n = int(rng.choice([90, 361, 3600, 20000]))
        scan = simulate.square_room_scan(side=rng.uniform(2, 12), resolution=2 * np.pi / n,
                                         noise=rng.choice([0.0, 0.01, 0.03]), rng=seed)
        r = np.full(scan.n_beams, np.nan)
        r[scan.beam] = scan.ranges
        r[rng.integers(0, n, 6)] = rng.choice([0.001, 0.01, np.nan], 6)
        scans.append(Scan.from_ranges(r, angle_min=scan.angle_min,
                                      angle_increment=2 * np.pi / n))
    here = b"".join(f.xy.tobytes() + f.cov.tobytes() + f.scale.tobytes()
                    for f in map(lidarfeat.extract, scans))
    there = subprocess.run([sys.executable, "-c", _CHILD], input=pickle.dumps(scans),
                           capture_output=True, check=True, timeout=300).stdout
    assert there == here


@pytest.mark.parametrize("bad", [dict(ranges=["a"] * 3), dict(ranges=np.ones(3) * 1j),
                                 dict(ranges=np.ones((3, 2)))])
def test_refusals_name_the_argument(bad):
    with pytest.raises((ValueError, TypeError), match="ranges"):
        Scan.from_ranges(bad["ranges"], angle_min=0.0, angle_increment=0.1)
