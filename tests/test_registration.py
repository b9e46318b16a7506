"""Registration: exact on clean features, consistent under noise, "no match" when unsure."""

import numpy as np
import pytest

from lidarfeat import Features
from lidarfeat.registration import (
    RegistrationConfig,
    _as_set,
    _candidates,
    refine,
    register,
)


def _world_to(pose, xy):
    """Points of the world frame seen from a sensor at `pose`."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return (np.asarray(xy) - pose[:2]) @ np.array([[c, -s], [s, c]])


def _constellation(n=12, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform([-1, -6], [12, 6], (n, 2))


def _features(xy, sigmas, kind="corner"):
    cov = np.array([np.diag(s ** 2) for s in sigmas])
    return Features.from_xy(xy, cov=cov, kind=kind)


@pytest.mark.parametrize("pose", [(0.3, -0.2, 0.1), (2.0, 1.0, -2.5), (0.0, 0.0, 0.0)])
def test_exact_recovery_without_and_with_prior(pose):
    pose = np.array(pose)
    world = _constellation()
    sig = np.full((len(world), 2), 0.02)
    target, source = _features(world, sig), _features(_world_to(pose, world), sig)
    r = register(source, target)
    assert r.success, r.reason
    np.testing.assert_allclose(r.pose, pose, atol=1e-9)
    assert len(r.pairs) == len(world) and np.all(r.pairs[:, 0] == r.pairs[:, 1])
    r = register(source, target, prior=pose + [0.2, -0.1, 0.05],
                 prior_cov=np.diag([0.3, 0.3, 0.1]) ** 2)
    assert r.success
    np.testing.assert_allclose(r.pose, pose, atol=1e-9)


def test_plain_arrays_use_the_default_sigma():
    world = _constellation()
    pose = np.array([1.0, 0.5, 0.3])
    r1 = register(_world_to(pose, world), world)
    r2 = register(_world_to(pose, world), world, config=RegistrationConfig(default_sigma=0.1))
    assert r1.success and r2.success
    # Covariance scales with the assumed feature variance (plus the fixed floor).
    ratio = r2.cov[0, 0] / r1.cov[0, 0]
    assert ratio == pytest.approx((0.1 ** 2 + 0.01 ** 2) / (0.05 ** 2 + 0.01 ** 2), rel=1e-6)


def test_covariance_is_consistent_under_noise():
    """Pose NEES averages 3 (3 DoF) when the features' noise matches their covariances."""
    rng = np.random.default_rng(3)
    world = _constellation(15, seed=1)
    nees = []
    for _ in range(300):
        pose = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)])
        sig_t = rng.uniform(0.01, 0.06, (len(world), 2))
        sig_s = rng.uniform(0.01, 0.06, (len(world), 2))
        target = world + rng.normal(0, sig_t)
        source = _world_to(pose, world) + rng.normal(0, sig_s)
        # The floor (min_sigma) is part of the covariance the registration uses.
        cfg = RegistrationConfig(min_sigma=1e-6)
        r = register(_features(source, sig_s), _features(target, sig_t), config=cfg)
        assert r.success, r.reason
        e = r.pose - pose
        nees.append(e @ np.linalg.solve(r.cov, e))
    assert 2.5 < np.mean(nees) < 3.5


def test_too_few_features_is_no_match():
    world = _constellation(2)
    r = register(_world_to(np.array([0.1, 0.0, 0.0]), world), world)
    assert not r.success and r.reason.startswith("too few")
    assert np.all(np.isinf(np.diag(r.cov)))


def test_symmetric_corridor_is_no_match():
    """Two walls of evenly spaced door frames: every shift by one spacing fits as well."""
    x = np.arange(0.0, 20.0, 2.0)
    world = np.concatenate((np.column_stack((x, np.full_like(x, 1.0))),
                            np.column_stack((x, np.full_like(x, -1.0)))))
    source = _world_to(np.array([0.4, 0.0, 0.0]), world[2:-2])
    r = register(source, world)
    assert not r.success and r.reason.startswith("ambiguous")
    # With a tight prior the aliases fall outside the gate: the match is unique again.
    r = register(source, world, prior=[0.35, 0.02, 0.0], prior_cov=np.diag([0.1, 0.1, 0.02]) ** 2)
    assert r.success
    np.testing.assert_allclose(r.pose, [0.4, 0.0, 0.0], atol=1e-9)


def test_repeated_structure_and_a_wrong_prior_are_no_match():
    grid = np.array([(i * 1.5, j * 1.5) for i in range(5) for j in range(4)], float)
    r = register(_world_to(np.array([0.2, 0.1, 0.0]), grid), grid)
    assert not r.success
    world = _constellation()
    pose = np.array([0.5, 0.0, 0.2])
    # A prior far from the truth with a tight covariance gates out the true pairs.
    r = register(_world_to(pose, world), world, prior=[3.0, 2.0, -1.0],
                 prior_cov=np.diag([0.1, 0.1, 0.05]) ** 2)
    assert not r.success


def test_kinds_must_agree():
    world = _constellation()
    sig = np.full((len(world), 2), 0.02)
    pose = np.array([0.5, 0.2, 0.1])
    target = _features(world, sig, kind="corner")
    source = _features(_world_to(pose, world), sig, kind="circle")
    assert not register(source, target).success


def test_strengths_must_agree():
    """Only features of like strength pair, in the global search and in a prior's gate."""
    world = _constellation()
    cov = np.tile(np.eye(2) * 0.02 ** 2, (len(world), 1, 1))
    strength = np.random.default_rng(4).uniform(0.05, 0.6, len(world))
    pose = np.array([0.5, 0.2, 0.1])
    target = Features.from_xy(world, cov=cov, strength=strength, kind="corner")

    def source(factor):
        return Features.from_xy(_world_to(pose, world), cov=cov, strength=factor * strength,
                                kind="corner")

    assert register(source(1.9), target).success
    assert not register(source(2.1), target).success
    # Not one true pair is a candidate: the failure is the strength test's.
    cfg = RegistrationConfig()
    ci, cj = _candidates(_as_set(source(2.1), cfg, "source"), _as_set(target, cfg, "target"),
                         cfg, None, None)
    assert not np.any(ci == cj)
    assert register(source(2.1), target,
                    config=RegistrationConfig(strength_ratio=float("inf"))).success
    prior = {"prior": pose, "prior_cov": np.diag([0.1, 0.1, 0.05]) ** 2}
    r = register(source(1.9), target, **prior)
    assert r.success
    np.testing.assert_allclose(r.pose, pose, atol=1e-9)
    assert not register(source(2.1), target, **prior).success


def test_features_without_a_positive_strength_are_not_tested():
    """Sparse objects (strength 0) and missing strengths pair with any strength."""
    world = _constellation()
    cov = np.tile(np.eye(2) * 0.02 ** 2, (len(world), 1, 1))
    pose = np.array([0.5, 0.2, 0.1])
    target = Features.from_xy(world, cov=cov, strength=np.full(len(world), 0.3), kind="circle")
    for strength in (0.0, np.nan):
        source = Features.from_xy(_world_to(pose, world), cov=cov,
                                  strength=np.full(len(world), strength), kind="circle")
        r = register(source, target, config=RegistrationConfig(strength_ratio=1))
        assert r.success, r.reason
        np.testing.assert_allclose(r.pose, pose, atol=1e-9)


@pytest.mark.parametrize("value", [0.5, float("nan"), True, "2"])
def test_strength_ratio_is_checked(value):
    with pytest.raises(ValueError, match="strength_ratio must be a number >= 1"):
        RegistrationConfig(strength_ratio=value)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="source must be Features or an"):
        register(np.zeros((3, 3)), np.zeros((3, 2)))
    with pytest.raises(TypeError, match=r"target must be Features or an \(N, 2\) array, got NoneType"):
        register(np.zeros((3, 2)), None)
    with pytest.raises(ValueError, match="prior_cov is required"):
        register(np.zeros((3, 2)), np.zeros((3, 2)), prior=[0, 0, 0])


def test_refine_without_prior_recovers_the_pose_and_with_one_keeps_the_rest():
    target = _constellation(6)
    pose = np.array([0.4, -0.3, 0.2])
    source = _world_to(pose, target)
    cov = np.tile(np.eye(2) * 1e-4, (6, 1, 1))
    p, c, rmse = refine(source, cov, target, cov, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(p, pose, atol=1e-9)
    assert rmse < 1e-9 and np.all(np.linalg.eigvalsh(c) > 0)
    # One match and a heading known to a microradian: the heading stays, the position moves.
    start = pose + [0.2, 0.1, 0.0]
    p, c, _ = refine(source[:1], cov[:1], target[:1], cov[:1], start,
                     prior_cov=np.diag([1.0, 1.0, 1e-12]))
    assert abs(p[2] - pose[2]) < 1e-6 and np.hypot(*(p[:2] - pose[:2])) < 1e-3
    assert c[0, 0] < 1e-3 and c[1, 1] < 1e-3
