"""Scan and Config: what bad input does (dropped returns, errors that name the problem)."""

import math

import numpy as np
import pytest

import lidarfeat
from lidarfeat import Config, Scan


def test_invalid_ranges_are_dropped_and_their_beams_remembered():
    raw = [1.0, np.nan, np.inf, -np.inf, -1.0, 0.0, 5.0, 30.0, 31.0, 2.0]
    scan = Scan.from_ranges(raw, angle_min=0.0, angle_increment=0.01, range_max=30.0)
    assert scan.ranges.tolist() == [1.0, 5.0, 2.0]
    assert scan.beam.tolist() == [0, 6, 9]
    assert scan.n_beams == len(raw)
    np.testing.assert_allclose(scan.angles, [0.0, 0.06, 0.09])
    # The field of view is the sweep's, not that of the valid returns.
    assert scan.angle_min == 0.0 and scan.angle_max == pytest.approx(0.09)


def test_range_min_drops_short_returns():
    scan = Scan.from_ranges([0.05, 0.2, 1.0], angle_min=0.0, angle_increment=0.1,
                            range_min=0.1)
    assert scan.ranges.tolist() == [0.2, 1.0]


def test_a_scan_without_valid_returns_gives_no_features():
    scan = Scan.from_ranges(np.full(181, np.nan), angle_min=-math.pi / 2,
                            angle_increment=math.pi / 180)
    assert len(scan) == 0
    assert len(lidarfeat.extract(scan)) == 0


@pytest.mark.parametrize("angles", [[0.0, 0.1, 0.1, 0.2], [0.0, 0.2, 0.1, 0.3],
                                    [0.3, 0.2, 0.1, 0.0]],
                         ids=["repeated", "out-of-order", "decreasing"])
def test_non_increasing_angles_are_an_error(angles):
    with pytest.raises(ValueError, match="strictly increasing"):
        Scan.from_ranges([1.0] * 4, angles)


def test_the_bearing_order_error_names_the_beam_and_its_values_as_numbers():
    with pytest.raises(ValueError, match=r"beam 2: 0\.1 after 0\.2\)$"):
        Scan.from_ranges([1.0] * 4, [0.0, 0.2, 0.1, 0.3])


@pytest.mark.parametrize("increment", [0.0, -0.01, np.nan])
def test_a_non_positive_increment_is_an_error(increment):
    with pytest.raises(ValueError, match="angle_increment"):
        Scan.from_ranges([1.0] * 4, angle_min=0.0, angle_increment=increment)


def test_angles_of_the_wrong_length_are_an_error():
    with pytest.raises(ValueError, match="shape"):
        Scan.from_ranges([1.0] * 4, [0.0, 0.1, 0.2])


def test_extract_rejects_what_is_not_a_scan_or_config():
    with pytest.raises(TypeError, match="Scan"):
        lidarfeat.extract(np.ones(10))
    with pytest.raises(TypeError, match="Config"):
        lidarfeat.extract(lidarfeat.simulate.square_room_scan(), {"beta": 0.1})


def test_stage_functions_estimate_or_ask_for_the_noise_when_sigma_r_is_unset():
    from lidarfeat.contours import find_contours
    from lidarfeat.noise import estimate_range_noise
    from lidarfeat.smoothing import smooth_ranges
    scan = lidarfeat.simulate.square_room_scan(side=6.0, noise=0.03, rng=2)
    measured = Config(sigma_r=estimate_range_noise(scan))
    assert find_contours(scan, Config()).tolist() == find_contours(scan, measured).tolist()
    with pytest.raises(ValueError, match="sigma_r"):
        smooth_ranges(scan.ranges, scan.angles, find_contours(scan, measured), Config())


@pytest.mark.parametrize("field, value", [
    ("sigma_r", -0.01), ("sigma_r", 0.0), ("sigma_r", math.nan), ("sigma_r", math.inf),
    ("sigma_r", "0.01"),
    ("beta", -1.0), ("beta", math.nan), ("beta", math.inf),
    ("prior", "spline"), ("robust", "cauchy"),
    ("huber_threshold", 0.0), ("huber_threshold", -1.0),
    ("smoothing_iterations", 0), ("smoothing_iterations", 2.5),
    ("join_angle", 0.0), ("join_angle", math.pi / 2), ("join_angle", math.nan),
    ("join_min", 0.0), ("join_min", math.nan),
    ("min_contour_points", 0),
    ("scales", ()), ("scales", (0.2, -0.4)), ("scales", (0.2, math.inf)), ("scales", "0.2"),
    ("scales", (0.2, 0.4, 0.2)),
    ("min_isotropy", -0.1), ("min_isotropy", math.nan),
    ("min_information", -1.0), ("min_information", math.nan), ("min_information", math.inf),
    ("min_window_points", 0), ("min_arc", -1.0), ("min_arc", math.nan),
    ("free_ends", 1), ("sparse_objects", "yes"),
])
def test_bad_config_values_are_an_error_naming_the_field(field, value):
    # An infinite noise or smoothing weight is not a setting: the detector
    # would silently find nothing.
    with pytest.raises(ValueError, match=rf"Config\.{field}\b"):
        Config(**{field: value})


def test_numpy_scalars_are_good_config_values():
    # Parameters often come out of arrays (sweeps, loaded files).
    config = Config(sigma_r=np.float64(0.01), min_window_points=np.int64(6),
                    scales=np.array([0.4, 0.2]))
    assert config.min_window_points == 6
    assert config.scales == (0.2, 0.4)


def test_config_from_mapping_rejects_unknown_keys_by_name():
    with pytest.raises(ValueError, match=r"my\.toml: unknown config key\(s\) 'scale'") as info:
        Config.from_mapping({"scale": [0.3], "beta": 0.1}, source="my.toml")
    assert "scales" in str(info.value)  # the known keys are listed


def test_config_from_mapping_reports_bad_values_with_the_source():
    with pytest.raises(ValueError, match=r"run\.toml: Config\.beta must be a finite number >= 0"):
        Config.from_mapping({"beta": -1}, source="run.toml")


def test_config_from_mapping_takes_every_field():
    config = Config.from_mapping({"min_isotropy": 0.1, "scales": [0.6, 0.3], "sigma_r": 0.02})
    assert (config.min_isotropy, config.scales, config.sigma_r) == (0.1, (0.3, 0.6), 0.02)
