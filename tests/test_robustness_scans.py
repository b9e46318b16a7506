"""Scans a real sensor produces, and inputs the API must refuse: the detector never raises
an undocumented error and never returns NaN."""

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest

import lidarfeat
from lidarfeat import Config, Scan, simulate
from lidarfeat.spacing import merge_close_returns, min_spacing

ROOM_CORNERS = np.array([[3.0, 3.0], [-3.0, 3.0], [-3.0, -3.0], [3.0, -3.0]])


def assert_sane(feats):
    assert np.all(np.isfinite(feats.xy)) and np.all(np.isfinite(feats.cov))
    np.testing.assert_array_equal(feats.cov, np.swapaxes(feats.cov, 1, 2))
    assert np.all(np.linalg.eigvalsh(feats.cov) > 0)


def half_circle(ranges):
    return Scan.from_ranges(ranges, angle_min=-np.pi / 2, angle_increment=np.pi / 180)


@pytest.mark.parametrize("near", [0.001, 0.005, 0.02])
@pytest.mark.parametrize("count", [4, 5])
def test_returns_millimetres_from_the_sensor_leave_the_rest_of_the_scan_intact(near, count):
    # Dust on the window: returns so close that the smoothing's prior rows are
    # huge, where a factorisation can meet a zero pivot (or turn the contour
    # into NaN).
    r = np.full(181, 3.0)
    r[60:60 + count] = near
    feats = lidarfeat.extract(half_circle(r))
    assert_sane(feats)
    clean = lidarfeat.extract(half_circle(np.where(r < 1, np.nan, r)))
    assert len(feats) == len(clean)


def test_near_duplicate_bearings_are_merged_not_divided_by():
    scan = Scan.from_ranges([10, 10, 10, 10, 0.0029], np.arange(5) * 2.5e-10)
    assert_sane(lidarfeat.extract(scan))
    merged, count = merge_close_returns(scan, Config())
    assert count.tolist() == [4.0, 1.0] and merged.n_beams == 2


def test_a_huge_prior_weight_and_noise_give_finite_features():
    for scan in (simulate.square_room_scan(noise=0.01, rng=0),
                 half_circle(np.r_[np.full(90, 3.0), np.full(91, 5.0)])):
        assert_sane(lidarfeat.extract(scan, Config(beta=1e9, sigma_r=10)))


def test_returns_at_one_bearing_with_a_too_small_sigma_r_give_finite_features():
    # 361 beams 2.5e-10 rad apart with ranges 1 cm apart (found by
    # benchmarks/fuzz_scans.py), and a sigma_r of 0.1 mm that forbids merging
    # them: the smoothing's averaged geometry had points 1e-6 m apart, and a
    # zero pivot.
    data = np.load(Path(__file__).parent / "data" / "one_bearing_scan.npz")
    raw = np.full(int(data["n_beams"]), np.nan)
    raw[data["beam"]] = data["ranges"]
    scan = Scan.from_ranges(raw, angle_min=-3.532449708577908, angle_increment=2.5e-10)
    np.testing.assert_array_equal(scan.angles, data["angles"])
    assert_sane(lidarfeat.extract(scan, Config(sigma_r=1e-4)))


def test_merged_returns_keep_gaps_and_the_field_of_view():
    r = np.r_[np.full(50, 2.0), np.nan, np.nan, np.full(50, 2.0)]
    scan = Scan.from_ranges(r, angle_min=0.0, angle_increment=1e-4)
    merged, count = merge_close_returns(scan, Config(sigma_r=0.01))
    assert count.sum() == 100 and len(merged) < 100
    # The two no-returns stay two beams between the merged runs.
    gap = np.flatnonzero(np.diff(merged.beam) > 1)
    assert gap.size == 1 and np.diff(merged.beam)[gap[0]] == 3
    assert merged.n_beams == len(merged) + 2
    assert merged.angle_min == scan.angle_min and merged.angle_max == scan.angle_max
    assert np.all(np.diff(merged.angles) > 0)


def test_a_depth_jump_is_never_averaged_away():
    r = np.r_[np.full(30, 1.0), np.full(30, 3.0)]
    scan = Scan.from_ranges(r, angle_min=0.0, angle_increment=1e-5)
    merged, _ = merge_close_returns(scan, Config(sigma_r=0.01))
    assert set(np.round(merged.ranges, 6)) == {1.0, 3.0}


def test_ordinary_spacing_is_left_alone():
    scan = simulate.square_room_scan(resolution=np.radians(0.5), noise=0.01, rng=0)
    merged, count = merge_close_returns(scan, Config())
    assert merged.ranges is scan.ranges and np.all(count == 1)


def test_the_minimum_spacing_follows_noise_and_smoothing_length():
    assert min_spacing(0.01, 0.03, True) == pytest.approx(0.01)
    # A huge prior weight smooths over metres: its points must be further apart.
    assert min_spacing(0.01, 1e9, True) == pytest.approx((1e9 * 1e-4) ** (1 / 6) / 100)


def room_error(feats):
    """Largest distance of a feature to its nearest room corner, or inf if not 4 corners."""
    if len(feats) != 4:
        return np.inf
    d = np.linalg.norm(feats.xy[:, None] - ROOM_CORNERS[None], axis=2)
    if sorted(d.argmin(axis=1)) != [0, 1, 2, 3]:
        return np.inf
    return float(d.min(axis=1).max())


@pytest.mark.parametrize("beams", [90, 360, 1440, 3600, 5000, 10000, 40000, 100_000])
@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_a_dense_room_gives_its_four_corners(beams, noise):
    # At 4 degrees (90 beams) returns lie 30-40 cm apart at the corners, and
    # no beam hits a vertex: the junction leaves out the chord that cuts it
    # and places the vertex where the arms meet. Over 100 such scans at 1 cm
    # noise the error has a median of 1.2 cm and a 99th percentile of 3.0 cm
    # (6 of 400 corners beyond 3 cm, the worst 4.1 cm; a junction that kept
    # the chord: a median of 2.1 cm, 18 % beyond). Without noise the corners
    # lie on their vertex from 90 beams (the chord would move them 1.9 cm)
    # to 100,000.
    tolerance = 0.03 if noise > 0 else 0.002
    for seed in range(2):
        scan = simulate.square_room_scan(resolution=2 * np.pi / beams, noise=noise, rng=seed)
        feats = lidarfeat.extract(scan)
        assert_sane(feats)
        assert room_error(feats) < tolerance, (beams, noise, seed, feats.xy)


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_a_100000_beam_room_is_fast_and_right(noise):
    scan = simulate.square_room_scan(resolution=2 * np.pi / 100_000, noise=noise, rng=3)
    t = time.perf_counter()
    feats = lidarfeat.extract(scan)
    assert time.perf_counter() - t < 3.0
    assert room_error(feats) < 0.03


@pytest.mark.parametrize("field, value", [
    ("min_contour_points", 2**63), ("min_window_points", 2**64), ("smoothing_iterations", 2**63),
    ("max_position_std", 10**400), ("beta", 10**400), ("max_position_std", np.nan)])
def test_config_values_that_would_crash_extraction_are_refused(field, value):
    with pytest.raises(ValueError, match=rf"Config\.{field}\b"):
        Config(**{field: value})


def test_a_huge_max_position_std_keeps_every_feature():
    scan = simulate.square_room_scan(noise=0.01, rng=0)
    assert len(lidarfeat.extract(scan, Config(max_position_std=1e200))) == len(
        lidarfeat.extract(scan, Config(max_position_std=np.inf)))


def test_masked_ranges_are_no_returns():
    r = np.ma.masked_array(np.full(50, 2.0), mask=np.arange(50) % 3 == 0)
    scan = Scan.from_ranges(r, angle_min=0.0, angle_increment=0.01)
    assert len(scan) == 50 - 17
    assert not np.any(np.isin(scan.beam, np.flatnonzero(r.mask)))


def test_masked_angles_are_an_error():
    a = np.ma.masked_array(np.arange(5) * 0.1, mask=[0, 1, 0, 0, 0])
    with pytest.raises(ValueError, match="angles"):
        Scan.from_ranges(np.ones(5), a)


@pytest.mark.parametrize("ranges, name", [
    (np.ones(5) + 1j, "ranges"), (["1.0"] * 5, "ranges"), (np.ones(5, dtype=bool), "ranges"),
    ([1.0, None, 1.0, 1.0, 1.0], "ranges")])
def test_ranges_that_are_not_real_numbers_are_an_error(ranges, name):
    with pytest.raises(TypeError, match=name):
        Scan.from_ranges(ranges, angle_min=0.0, angle_increment=0.1)


@pytest.mark.parametrize("kwargs, name", [
    (dict(angle_min="0", angle_increment=0.1), "angle_min"),
    (dict(angle_min=0.0, angle_increment="0.1"), "angle_increment"),
    (dict(angle_min=0.0, angle_increment=True), "angle_increment"),
    (dict(angle_min=0.0, angle_increment=0.1, range_max="30"), "range_max"),
    (dict(angle_min=0.0, angle_increment=0.1, stamp="noon"), "stamp")])
def test_scalars_that_are_not_numbers_are_an_error_naming_them(kwargs, name):
    with pytest.raises(TypeError, match=name):
        Scan.from_ranges(np.ones(5), **kwargs)


def test_complex_angles_are_an_error():
    with pytest.raises(TypeError, match="angles"):
        Scan.from_ranges(np.ones(5), np.arange(5) * (0.1 + 0j))


def test_ranges_beyond_any_sensor_are_no_returns():
    scan = Scan.from_ranges([1.0, 1e300, 2.0], angle_min=0.0, angle_increment=0.1)
    assert scan.ranges.tolist() == [1.0, 2.0]


@pytest.mark.parametrize("change, match", [
    (lambda s: dict(beam=s.beam[:5]), "one length"),
    (lambda s: dict(beam=s.beam + 1000), "beam"),
    (lambda s: dict(beam=s.beam[::-1].copy()), "beam"),
    (lambda s: dict(n_beams=3), "n_beams"),
    (lambda s: dict(ranges=-s.ranges), "ranges"),
    (lambda s: dict(ranges=np.where(s.beam == 7, np.nan, s.ranges)), "ranges"),
    (lambda s: dict(angles=s.angles[::-1].copy()), "angles"),
    (lambda s: dict(angle_max=s.angle_min - 1), "angle"),
    (lambda s: dict(angles=s.angles + 10.0), "angles"),
    (lambda s: dict(ranges=s.ranges.astype(complex)), "ranges")])
def test_a_hand_built_scan_is_checked(change, match):
    scan = simulate.square_room_scan()
    with pytest.raises((ValueError, TypeError), match=match):
        dataclasses.replace(scan, **change(scan))


def test_a_hand_built_scan_gets_contiguous_float64_arrays():
    scan = simulate.square_room_scan(noise=0.01, rng=0)
    ranges = np.repeat(scan.ranges.astype(np.float32), 2)[::2]
    ranges.flags.writeable = False
    built = dataclasses.replace(scan, ranges=ranges)
    assert built.ranges.dtype == np.float64 and built.ranges.flags.c_contiguous
    assert built.ranges.flags.writeable
    assert len(lidarfeat.extract(built)) == 4


def test_no_feature_in_front_of_an_object_against_the_window():
    # A box corner 6-9 cm from a 0.1 degree scanner (something held against
    # it): its corner is found, and no feature lies nearer than its returns.
    rng = np.random.default_rng(1)
    found = 0
    for _ in range(30):
        c, ang, turn = rng.uniform(0.06, 0.09), rng.uniform(-1, 1), rng.uniform(-0.4, 0.4)
        p = c * np.array([np.cos(ang), np.sin(ang)])
        arms = [np.array([np.cos(ang + s * 0.75 * np.pi + turn),
                          np.sin(ang + s * 0.75 * np.pi + turn)]) for s in (1, -1)]
        box = simulate.World([[p + 0.3 * arms[0], p], [p, p + 0.3 * arms[1]]], np.empty((0, 3)))
        scan = simulate.scan(box, (0.0, 0.0, 0.0), resolution=np.radians(0.1),
                             fov=np.radians(275.0), noise=0.003, rng=rng)
        feats = lidarfeat.extract(scan)
        assert np.all(np.hypot(*feats.xy.T) >= scan.ranges.min() - 0.005), feats.xy
        found += np.any(np.hypot(*(feats.xy - p).T) < 0.01)
    assert found >= 27
