"""The Schmidt (consider) localizer of core/schmidt.py against independent computations.

* its Jacobians against central finite differences;
* its update against the dense Joseph-form update of the joint state (robot + landmarks) with
  the landmark rows of the gain set to zero — the definition of the Schmidt filter;
* its prediction against the dense one;
* consistency: a robot that sees the same landmarks again and again on a map whose error is
  drawn from its covariance has an average NEES inside the 95 % band; the same filter told the
  map is exact (C = 0) does not — what the consider update is for.
"""
import math

import numpy as np
import pytest

from ar_markers_correction.core.schmidt import (ConsideredMap, SchmidtLocalizer,
                                                motion_jacobians, observation)
from ar_markers_correction.core.transforms import se2_compose
from ar_markers_correction.evaluation.consistency import nees_band
from ar_markers_correction.filters.angles import wrap_angle
from numdiff import numerical_jacobian as jacobian


def random_map(rng, n=4):
    means = rng.uniform(-3.0, 3.0, size=(n, 2))
    A = rng.normal(scale=0.05, size=(2 * n, 2 * n))
    C = A.dot(A.T) + 1e-4 * np.eye(2 * n)
    return ConsideredMap(list(range(10, 10 + n)), means, C)


def random_joint(rng, n=4):
    """``(map, P_rr, P_rL)`` of a random positive definite joint covariance."""
    B = rng.normal(scale=0.1, size=(3 + 2 * n, 3 + 2 * n))
    M = B.dot(B.T) + 1e-3 * np.eye(3 + 2 * n)
    cmap = ConsideredMap(list(range(10, 10 + n)), rng.uniform(-3.0, 3.0, size=(n, 2)),
                         M[3:, 3:])
    return cmap, M[:3, :3], M[:3, 3:]


def test_observation_and_motion_jacobians_match_finite_differences():
    rng = np.random.RandomState(0)
    for _ in range(5):
        pose = rng.uniform(-2, 2, size=3)
        lm = rng.uniform(-3, 3, size=2)
        _, H_r, H_l = observation(pose, lm)
        assert H_r == pytest.approx(jacobian(lambda p: observation(p, lm)[0], pose), abs=1e-7)
        assert H_l == pytest.approx(jacobian(lambda m: observation(pose, m)[0], lm), abs=1e-7)
        u = rng.uniform(-0.3, 0.3, size=3)
        A, W = motion_jacobians(pose, u)
        assert A == pytest.approx(jacobian(lambda p: se2_compose(p, u), pose), abs=1e-7)
        assert W == pytest.approx(jacobian(lambda v: se2_compose(pose, v), u), abs=1e-7)


def dense_schmidt(x, Sigma, y, R, lm, n):
    """The joint state's Joseph update with the gain's landmark rows zeroed."""
    h, H_r, H_l = observation(x, lm[1])
    H = np.zeros((2, 3 + 2 * n))
    H[:, :3] = H_r
    H[:, 3 + 2 * lm[0]:5 + 2 * lm[0]] = H_l
    S = H.dot(Sigma).dot(H.T) + R
    K = Sigma.dot(H.T).dot(np.linalg.inv(S))
    K[3:] = 0.0
    IKH = np.eye(3 + 2 * n) - K.dot(H)
    return x + K[:3].dot(y - h), IKH.dot(Sigma).dot(IKH.T) + K.dot(R).dot(K.T)


def test_update_equals_the_dense_joseph_update_with_zero_landmark_gain():
    rng = np.random.RandomState(1)
    cmap, P_rr, P_rL = random_joint(rng)
    n = len(cmap)
    f = SchmidtLocalizer(cmap, [0.3, -0.2, 0.4], P_rr, P_rL, gate_probability=1.0 - 1e-12)
    for k in (0, 2, 1):
        Sigma = f.joint_covariance()
        x0 = f.x.copy()
        y = observation(x0, cmap.means[k])[0] + rng.normal(scale=0.05, size=2)
        R = np.diag([0.01, 0.02])
        x_ref, S_ref = dense_schmidt(x0, Sigma, y, R, (k, cmap.means[k]), n)
        assert f.update(y, R, 10 + k).accepted
        after = f.joint_covariance()
        assert f.x[:2] == pytest.approx(x_ref[:2], abs=1e-12)
        assert wrap_angle(f.x[2] - x_ref[2]) == pytest.approx(0.0, abs=1e-12)
        assert after[:3] == pytest.approx(S_ref[:3], abs=1e-12)
        assert after[3:, 3:] == pytest.approx(Sigma[3:, 3:], abs=0)   # the map is not touched
        assert np.linalg.eigvalsh(after).min() > -1e-12


def test_prediction_equals_the_dense_prediction():
    rng = np.random.RandomState(2)
    cmap, P_rr, P_rL = random_joint(rng)
    f = SchmidtLocalizer(cmap, [1.0, 2.0, -0.5], P_rr, P_rL)
    Sigma = f.joint_covariance()
    u, Q = np.array([0.2, 0.01, 0.1]), np.diag([1e-4, 4e-5, 2e-4])
    A, W = motion_jacobians(f.x, u)
    F = np.eye(11)
    F[:3, :3] = A
    expected = F.dot(Sigma).dot(F.T)
    expected[:3, :3] += W.dot(Q).dot(W.T)
    x_ref = se2_compose(f.x, u)
    f.prediction(u, Q)
    assert f.x == pytest.approx(x_ref, abs=1e-12)
    assert f.joint_covariance() == pytest.approx(expected, abs=1e-14)


def test_gate_refuses_a_far_sighting_and_leaves_the_state():
    cmap = random_map(np.random.RandomState(3))
    f = SchmidtLocalizer(cmap, [0.0, 0.0, 0.0], 1e-4 * np.eye(3))
    before = f.joint_covariance()
    y = observation(f.x, cmap.means[0])[0] + [2.0, 0.0]
    d = f.update(y, 1e-4 * np.eye(2), 10)
    assert not d.accepted and d.reason == 'gated' and d.mahalanobis_sq > d.threshold
    assert np.array_equal(f.joint_covariance(), before)


def run_static(rng, cmap_true, C, exact_map, frames=25):
    """A robot standing still sees every landmark each frame; the map it is given is the true
    one plus an error drawn from C. Returns the NEES of its final pose."""
    n = len(cmap_true.ids)
    err = np.linalg.cholesky(C).dot(rng.normal(size=2 * n)).reshape(n, 2)
    given = ConsideredMap(cmap_true.ids, cmap_true.means + err, 0.0 * C if exact_map else C)
    truth = np.array([0.5, -0.3, 0.2])
    f = SchmidtLocalizer(given, truth + rng.normal(scale=[0.2, 0.2, 0.1]),
                         np.diag([0.04, 0.04, 0.01]), gate_probability=1.0 - 1e-9)
    R = np.diag([0.02 ** 2, 0.02 ** 2])
    for _ in range(frames):
        f.prediction([0.0, 0.0, 0.0], 1e-8 * np.eye(3))
        for k, mid in enumerate(cmap_true.ids):
            y = observation(truth, cmap_true.means[k])[0] + rng.normal(scale=0.02, size=2)
            f.update(y, R, mid)
    e = f.x - truth
    e[2] = wrap_angle(e[2])
    return float(e.dot(np.linalg.solve(f.P, e)))


@pytest.mark.parametrize('exact_map', [False, True])
def test_consider_update_is_consistent_and_the_exact_map_filter_is_not(exact_map):
    rng = np.random.RandomState(4)
    means = np.array([[2.0, 1.0], [2.5, -1.0], [-1.0, 2.0]])
    A = rng.normal(scale=0.03, size=(6, 6))
    C = A.dot(A.T) + np.kron(np.ones((3, 3)), 0.02 ** 2 * np.eye(2)) + 1e-4 * np.eye(6)
    truth_map = ConsideredMap([1, 2, 3], means, C)
    N = 150
    nees = np.array([run_static(rng, truth_map, C, exact_map) for _ in range(N)])
    lo, hi = nees_band(N, 3)
    if exact_map:
        assert nees.mean() > 3 * hi, nees.mean()
    else:
        assert lo <= nees.mean() <= hi, (nees.mean(), lo, hi)


def test_added_landmark_keeps_the_joint_covariance_positive_semidefinite():
    rng = np.random.RandomState(5)
    cmap, P_rr, P_rL = random_joint(rng, n=3)
    f = SchmidtLocalizer(cmap, [0.0, 0.0, 0.3], P_rr, P_rL)
    f.add_landmark(99, [1.5, 0.5], np.diag([1e-3, 2e-3]))
    J = f.joint_covariance()
    assert J.shape == (11, 11)
    assert np.linalg.eigvalsh(J).min() > -1e-12
    c, s = math.cos(0.3), math.sin(0.3)
    assert cmap.mean(99) == pytest.approx([c * 1.5 - s * 0.5, s * 1.5 + c * 0.5], abs=1e-12)
    assert f.update(observation(f.x, cmap.mean(99))[0], 1e-3 * np.eye(2), 99).accepted
