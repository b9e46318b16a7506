"""Trajectory metrics and the TUM format: known errors come out exactly."""

import numpy as np
import pytest

from lidarfeat.evaluate.trajectory import (align, apply_transform, ate, ate_positions,
                                           interpolate, pose_nees, rpe)
from lidarfeat.tum import read_tum, write_tum


def _square_loop(n=80, side=10.0):
    s = np.linspace(0, 4 * side, n, endpoint=False)
    leg = (s // side).astype(int)
    u = s - leg * side
    corners = np.array([(0, 0), (side, 0), (side, side), (0, side)], float)
    dirs = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)], float)
    xy = corners[leg] + u[:, None] * dirs[leg]
    return np.column_stack((xy, np.arctan2(dirs[leg, 1], dirs[leg, 0])))


def test_alignment_removes_any_rigid_transform():
    ref = _square_loop()
    est = apply_transform([5.0, -3.0, 2.0], ref)
    assert ate(est, ref) == pytest.approx(0.0, abs=1e-9)
    assert ate(est, ref, aligned=False) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(apply_transform(align(est, ref), est)[:, :2], ref[:, :2],
                               atol=1e-9)


def test_ate_of_a_constant_offset_and_of_a_heading_error_at_the_start():
    ref = _square_loop()
    rng = np.random.default_rng(0)
    noise = rng.normal(0, 0.1, (len(ref), 2))
    est = ref.copy()
    est[:, :2] += noise - noise.mean(axis=0)
    # Zero-mean noise: alignment cannot do better than (about) the noise itself.
    assert ate(est, ref) == pytest.approx(np.sqrt(np.mean(np.sum(noise_c(noise) ** 2, 1))),
                                          rel=0.05)
    # A heading error at the start swings the whole trajectory: unaligned ATE sees it.
    tilted = apply_transform([0.0, 0.0, 0.1], ref)
    tilted[:, 2] = ref[:, 2]  # same headings, so the start transform is the identity
    assert ate(tilted, ref) == pytest.approx(0.0, abs=1e-9)
    assert ate(tilted, ref, aligned=False) > 0.5


def noise_c(noise):
    return noise - noise.mean(axis=0)


def test_rpe_of_a_scale_error():
    ref = np.column_stack((np.linspace(0, 40, 400), np.zeros(400), np.zeros(400)))
    est = ref.copy()
    est[:, :2] *= 1.02  # 2 % scale: 2 cm per metre, no rotation error
    t1, r1 = rpe(est, ref, 1.0)
    assert t1 == pytest.approx(0.02, rel=0.05) and r1 == pytest.approx(0.0, abs=1e-9)
    t10, _ = rpe(est, ref, 10.0)
    assert t10 == pytest.approx(0.2, rel=0.05)
    assert all(np.isnan(rpe(est, ref, 1000.0)))


def test_pose_nees_is_three_for_consistent_errors():
    rng = np.random.default_rng(1)
    ref = _square_loop(n=4000)
    cov = np.diag([0.04, 0.01, 0.0025])
    err = rng.multivariate_normal(np.zeros(3), cov, len(ref))
    # The error is stated in the estimate's frame: build the estimate from it.
    est = np.empty_like(ref)
    est[:, 2] = ref[:, 2] - err[:, 2]
    c, s = np.cos(est[:, 2]), np.sin(est[:, 2])
    est[:, 0] = ref[:, 0] - (c * err[:, 0] - s * err[:, 1])
    est[:, 1] = ref[:, 1] - (s * err[:, 0] + c * err[:, 1])
    nees = pose_nees(est, np.broadcast_to(cov, (len(ref), 3, 3)), ref)
    assert nees.mean() == pytest.approx(3.0, rel=0.05)


def test_positions_against_gps_like_reference():
    truth = _square_loop()
    rng = np.random.default_rng(5)
    noise = 0.1 * rng.standard_normal((len(truth), 2))
    # A reference of positions only, in another frame, noisy: the fit removes the frame,
    # and what is left is the noise less what a rigid motion of it absorbs.
    gps = apply_transform([30.0, -12.0, 2.0], truth)[:, :2] + noise
    err = ate_positions(truth, gps)
    assert 0.09 < err <= float(np.sqrt(np.mean(np.sum(noise ** 2, axis=1))))
    assert ate_positions(truth[:, :2], gps) == err  # headings play no part
    with pytest.raises(ValueError, match="need 2 or more"):
        ate_positions(truth[:1], gps[:1])
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        ate_positions(truth, truth)


def test_interpolate_between_stamps():
    stamps = np.arange(len(_square_loop())) * 0.5
    poses = _square_loop()
    mid = interpolate(stamps, poses, stamps[:-1] + 0.25)
    np.testing.assert_allclose(mid[:, :2], (poses[:-1, :2] + poses[1:, :2]) / 2, atol=1e-12)
    at = interpolate(stamps, poses, stamps)
    np.testing.assert_allclose(at[:, :2], poses[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.cos(at[:, 2] - poses[:, 2]), 1.0)  # pi and -pi are one heading
    with pytest.raises(ValueError, match="reach outside"):
        interpolate(stamps, poses, [stamps[-1] + 0.1])
    with pytest.raises(ValueError, match="must increase"):
        interpolate(stamps[::-1], poses, [1.0])


def test_bad_shapes_are_named():
    with pytest.raises(ValueError, match="reference has 2"):
        ate(np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        rpe(np.zeros((3, 2)), np.zeros((3, 2)))


def test_tum_round_trip_and_errors(tmp_path):
    ref = _square_loop()
    p = tmp_path / "t.tum"
    write_tum(p, np.arange(len(ref)) * 0.1, ref)
    t, poses = read_tum(p)
    np.testing.assert_allclose(poses[:, :2], ref[:, :2], atol=2e-6)
    np.testing.assert_allclose(np.cos(poses[:, 2] - ref[:, 2]), 1.0, atol=1e-9)
    np.testing.assert_allclose(t, np.arange(len(ref)) * 0.1, atol=1e-6)
    bad = tmp_path / "bad.tum"
    bad.write_text("# header\n0 0 0 0 0 0 0 1\n1 0 0\n")
    with pytest.raises(ValueError, match="bad.tum:3: expected 8 fields"):
        read_tum(bad)
    bad.write_text("0 0 0 0 0.5 0 0 0.866\n")
    with pytest.raises(ValueError, match="not planar"):
        read_tum(bad)
