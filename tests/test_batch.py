"""extract_many: the same features as extract, scan by scan, whatever the workers; its
inputs checked; the one parameter object shared by extract and the stage functions."""

import numpy as np
import pytest

import lidarfeat
from lidarfeat import Config, Scan, extract, extract_many, simulate
from lidarfeat.params import noise_terms, params_of


def same(a, b):
    return (np.array_equal(a.xy, b.xy) and np.array_equal(a.cov, b.cov)
            and np.array_equal(a.scale, b.scale) and np.array_equal(a.strength, b.strength)
            and np.array_equal(a.kind, b.kind))


@pytest.fixture(scope="module")
def scans():
    world = simulate.demo_world()
    poses = simulate.free_poses(world, 12, seed=3)
    rng = np.random.default_rng(0)
    out = [simulate.scan(world, pose, resolution=np.radians(0.5), noise=0.01, rng=rng)
           for pose in poses]
    # A scan without returns and one with a single return are scans too.
    out.insert(3, Scan.from_ranges(np.full(50, np.nan), angle_min=0.0, angle_increment=0.01))
    out.append(Scan.from_ranges(np.r_[np.nan, 2.0, np.nan], angle_min=0.0,
                                angle_increment=0.01))
    return out


@pytest.mark.parametrize("config", [Config(), Config(sparse_objects=True, sigma_r=0.01),
                                    Config(max_position_std=0.02, scales=(0.3,))])
@pytest.mark.parametrize("workers", [1, 2, 5])
def test_same_features_as_extract_scan_by_scan(scans, config, workers):
    batch = extract_many(scans, config, workers=workers)
    assert len(batch.features) == len(scans)
    for feats, scan in zip(batch.features, scans):
        assert same(feats, extract(scan, config))
    assert np.array_equal(batch.scan, np.repeat(np.arange(len(scans)),
                                                [len(f) for f in batch.features]))
    assert same(batch.table, lidarfeat.Features(
        *(np.concatenate([getattr(f, k) for f in batch.features])
          for k in ("xy", "scale", "strength", "cov", "kind"))))
    assert len(batch.table) > len(scans)


def test_intel_log_as_extract_gives_it(data_dir):
    path = data_dir / "intel-corrected.log.gz"
    if not path.is_file():
        pytest.skip(f"no Intel log at {path}")
    log = list(lidarfeat.datasets.open(path))[::10]
    batch = extract_many(log, workers=2)
    assert all(same(f, extract(s)) for f, s in zip(batch.features, log))


def test_range_array_reads_each_row_as_scan_from_ranges():
    rng = np.random.default_rng(1)
    one = simulate.square_room_scan(side=5.0, resolution=np.radians(0.5), noise=0.0)
    ranges = one.ranges + 0.01 * rng.standard_normal((6, one.ranges.size))
    # No-returns of every kind: NaN, inf, zero, negative, below range_min, at range_max.
    ranges[0, 3], ranges[1, 10], ranges[2, 20:24], ranges[3, 30] = np.nan, np.inf, 0.0, -1.0
    ranges[4, 40], ranges[5, 50:55] = 0.05, 9.0
    batch = extract_many(ranges, angles=one.angles, range_min=0.1, range_max=9.0, workers=2)
    for row, feats in zip(ranges, batch.features):
        scan = Scan.from_ranges(row, one.angles, range_min=0.1, range_max=9.0)
        assert same(feats, extract(scan))
    assert min(len(f) for f in batch.features) >= 4


def test_empty_inputs():
    assert len(extract_many([]).features) == 0
    assert extract_many([]).table.xy.shape == (0, 2)
    empty = extract_many(np.empty((0, 3)), angles=[0.0, 0.1, 0.2], workers=2)
    assert empty.features == [] and empty.scan.shape == (0,)


@pytest.mark.parametrize("call, error, words", [
    (lambda s: extract_many([s, "scan"]), TypeError, "scans[1] is a str"),
    (lambda s: extract_many([s], {"beta": 1}), TypeError, "needs a lidarfeat.Config"),
    (lambda s: extract_many([s], workers=0), ValueError, "workers must be an integer >= 1"),
    (lambda s: extract_many([s], workers=1.5), ValueError, "workers"),
    (lambda s: extract_many(np.ones(5), angles=np.arange(5.0)), ValueError,
     "two-dimensional"),
    (lambda s: extract_many(np.ones((2, 5))), ValueError, "needs the beams' angles"),
    (lambda s: extract_many(np.ones((2, 5)), angles=np.zeros(5)), ValueError,
     "strictly increasing"),
    (lambda s: extract_many(np.ones((2, 5)), angles=np.arange(4.0)), ValueError,
     "shape"),
])
def test_bad_input_is_named(scans, call, error, words):
    with pytest.raises(error) as info:
        call(scans[0])
    assert words in str(info.value)


def test_params_built_once_per_config_and_shared():
    config = Config(beta=0.05, sigma_r=0.02, prior="turning-angle", robust="quadratic")
    p = params_of(config)
    assert params_of(config) is p
    assert (p.sigma_r, p.beta, p.change, p.huber) == (0.02, 0.05, False, False)
    assert p.scales.tolist() == list(config.scales) and not p.scales.flags.writeable
    noise = noise_terms(p, 0.02)
    assert noise.weight == pytest.approx(0.05 * 0.02**2)
    assert noise.length == pytest.approx((0.05 * 0.02**2) ** 0.25)
    assert noise.threshold == pytest.approx(100.0 * 0.02)
    assert noise.slack == pytest.approx(5 * 0.02)
    # The cache is no field: equality, hashing and repr are the Config's own.
    assert config == Config(beta=0.05, sigma_r=0.02, prior="turning-angle",
                            robust="quadratic")
    assert "_params" not in repr(config)
