"""The Intel Research Lab log, the paper's indoor dataset: repeatability at a useful density.

Protocol of ``METHOD.md``: features of scan i mapped into scan i + k with the
corrected poses; of those predicted visible there (field of view, range,
not occluded), the fraction re-detected within 0.3 m. Repeatability means
little without the density beside it (a detector firing everywhere repeats
trivially), so both are checked, and the lift over chance beside them.

The detector achieves 0.795 (k=1) and 0.737 (k=5) at 5.39 features per scan,
lift 2.4 / 2.4 (docs/tuning.md); this file holds it to 0.79 and 0.65 at 5 or
more features per scan, and a lift of at least 2.
"""

import numpy as np
import pytest

import lidarfeat
import lidarfeat.datasets
from lidarfeat.evaluate import evaluate_detector

LOG = "intel-corrected.log.gz"


@pytest.fixture(scope="module")
def intel(data_dir):
    """Every scan of the log and the detector's figures on it (default config)."""
    path = data_dir / LOG
    if not path.is_file():
        pytest.skip(f"{path} not found")
    scans = list(lidarfeat.datasets.open(path))
    figures = evaluate_detector(lidarfeat.StructureTensorDetector(), scans, gaps=(1, 5),
                                epsilons=(0.3,), occlusion=True)
    return scans, figures


def describe(figures):
    rep = figures["repeatability"]
    return (f"repeatability k=1 {rep['1']['0.3']:.3f}, k=5 {rep['5']['0.3']:.3f} at "
            f"{figures['features_per_scan']:.2f} features per scan "
            f"(lift {figures['lift']['1']['0.3']:.2f} / {figures['lift']['5']['0.3']:.2f})")


def test_the_whole_log_is_used(intel):
    scans, figures = intel
    assert figures["scans"] == len(scans) == 910
    assert figures["pairs"] == {"1": 909, "5": 905}


#: What the detector is held to (it achieves 0.795 / 0.737 at 5.39 features
#: per scan).
GUARD = {"1": 0.79, "5": 0.65, "features_per_scan": 5.0}


@pytest.mark.parametrize("gap", ["1", "5"])
def test_repeatability(intel, gap):
    _, figures = intel
    assert figures["repeatability"][gap]["0.3"] >= GUARD[gap], describe(figures)


def test_lift_over_chance(intel):
    _, figures = intel
    assert figures["lift"]["5"]["0.3"] >= 2.0, describe(figures)


def test_features_per_scan(intel):
    _, figures = intel
    assert figures["features_per_scan"] >= GUARD["features_per_scan"], describe(figures)


def test_features_are_finite_on_real_data(intel):
    scans, _ = intel
    for i, scan in enumerate(scans[::10]):
        f = lidarfeat.extract(scan)
        assert np.all(np.isfinite(f.xy)) and np.all(np.isfinite(f.cov)), f"scan {10 * i}"


def _same_points(a, b, tolerance=1e-3):
    """Whether point sets `a` and `b` have the same size and pair up within `tolerance`."""
    if len(a) != len(b):
        return False
    if not len(a):
        return True
    d = np.linalg.norm(a[:, None] - b[None], axis=2)
    return bool(np.all(d.min(axis=1) <= tolerance) and np.all(d.min(axis=0) <= tolerance))


def test_mirrored_and_rotated_scans_give_mirrored_and_rotated_features(intel):
    # A sensor mounted upside down (or scanning clockwise) reads the scan
    # backwards; one mounted at another yaw adds a constant to every bearing.
    scans, _ = intel
    turn = 0.7
    c, s = np.cos(turn), np.sin(turn)
    mirrored, rotated = [], []
    for i, scan in enumerate(scans):
        found = lidarfeat.extract(scan).xy
        back = lidarfeat.Scan(ranges=scan.ranges[::-1], angles=-scan.angles[::-1],
                              beam=scan.n_beams - 1 - scan.beam[::-1], n_beams=scan.n_beams,
                              angle_min=-scan.angle_max, angle_max=-scan.angle_min,
                              range_max=scan.range_max)
        if not _same_points(found, lidarfeat.extract(back).xy * [1.0, -1.0]):
            mirrored.append(i)
        turned = lidarfeat.Scan(ranges=scan.ranges, angles=scan.angles + turn, beam=scan.beam,
                                n_beams=scan.n_beams, angle_min=scan.angle_min + turn,
                                angle_max=scan.angle_max + turn, range_max=scan.range_max)
        if not _same_points(found @ np.array([[c, s], [-s, c]]), lidarfeat.extract(turned).xy):
            rotated.append(i)
    assert mirrored == [] and rotated == []
