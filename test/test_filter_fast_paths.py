"""The written-out steps of the package's 3-state filters against the generic EKF.

``TurtlebotVelocityEkf.prediction`` / ``update`` and ``VelocityIntegrator.prediction`` are
closed forms of :class:`filters.ekf.ExtendedKalmanFilter`'s generic steps with the classes'
own ``f, A, W, h, H``. Two copies of each filter, one stepped by the generic method
(``ExtendedKalmanFilter.prediction(f, ...)``), one by the class' own, are fed the same seeded
sequences: random twists, steps, process noises, measurements (some far outside the gate),
non-finite and non-positive-definite inputs; the states, covariances, the gate decisions and
the counters must agree (to rounding), every step. A subclass that overrides a model hook
takes the generic path. And ``filters.mat3`` against numpy.
"""
import numpy as np
import pytest

from ar_markers_correction.filters import mat3
from ar_markers_correction.filters.ekf import ExtendedKalmanFilter as Ekf
from ar_markers_correction.filters.integrator import VelocityIntegrator
from ar_markers_correction.filters.velocity_ekf import TurtlebotVelocityEkf


def random_spd(rng, scale):
    a = rng.normal(size=(3, 3))
    return a.dot(a.T) * scale + np.eye(3) * 1e-9


def same(a, b, tol=1e-12):
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=tol)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-12, atol=tol * 1e-3)
    assert a.counts == b.counts


def test_mat3_products_are_numpys():
    rng = np.random.default_rng(2)
    for _ in range(20):
        a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
        v = rng.normal(size=3)
        fa, fb = a.ravel().tolist(), b.ravel().tolist()
        np.testing.assert_allclose(mat3.mul(fa, fb), a.dot(b).ravel(), atol=1e-14)
        np.testing.assert_allclose(mat3.mul_t(fa, fb), a.dot(b.T).ravel(), atol=1e-14)
        np.testing.assert_allclose(mat3.sandwich(fa, fb), a.dot(b).dot(a.T).ravel(), atol=1e-13)
        np.testing.assert_array_equal(mat3.symmetrize(fa), (0.5 * (a + a.T)).ravel())
        np.testing.assert_allclose(mat3.apply(fa, v.tolist()), a.dot(v), atol=1e-14)
        np.testing.assert_array_equal(mat3.add(fa, fb), (a + b).ravel())


def test_velocity_filter_steps_match_the_generic_ones():
    rng = np.random.default_rng(11)
    fast = TurtlebotVelocityEkf(np.zeros(3), np.eye(3) * 0.05, gate_probability=0.999)
    slow = TurtlebotVelocityEkf(np.zeros(3), np.eye(3) * 0.05, gate_probability=0.999)
    reasons = set()
    for k in range(600):
        dt = float(rng.uniform(0.0, 0.1))
        Q = random_spd(rng, 10.0 ** rng.uniform(-4, 0))
        if k % 97 == 5:
            Q[0, 0] = np.inf                                  # a refused prediction
        assert fast.prediction(dt, None, Q) == Ekf.prediction(slow, dt, None, Q)
        same(fast, slow)
        y = fast.x + rng.normal(size=3) * (0.02 if k % 3 else 2.0)   # some gated
        R = random_spd(rng, 10.0 ** rng.uniform(-6, -2))
        if k % 89 == 7:
            y[1] = np.nan                                     # non-finite
        if k % 83 == 11:
            R = -np.eye(3) * 10.0                             # Z not positive definite
        a, b = fast.update(y, R), Ekf.update(slow, y, R)
        assert (a.accepted, a.reason, a.dof) == (b.accepted, b.reason, b.dof)
        assert a.threshold == b.threshold
        if np.isfinite(b.mahalanobis_sq):
            assert a.mahalanobis_sq == pytest.approx(b.mahalanobis_sq, rel=1e-9)
        reasons.add(a.reason)
        same(fast, slow)
        assert fast.last_gate.reason == slow.last_gate.reason
    assert reasons == {'accepted', 'gated', 'non_finite', 'singular'}
    assert fast.counts['prediction_non_finite'] > 0
    with pytest.raises(ValueError):
        fast.prediction(-0.1, None, np.eye(3))
    with pytest.raises(ValueError):
        fast.prediction(0.1, None, np.eye(2))
    with pytest.raises(ValueError):
        fast.update(np.zeros(2), np.eye(3))


def test_integrator_prediction_matches_the_generic_one():
    rng = np.random.default_rng(12)
    fast, slow = VelocityIntegrator(), VelocityIntegrator()
    for k in range(800):
        dt = float(rng.uniform(0.0, 0.1))
        u = rng.normal(size=3) * [0.5, 0.05, 1.5]
        Q = random_spd(rng, 10.0 ** rng.uniform(-5, 1))
        if k % 101 == 3:
            u[2] = np.nan                                     # a refused prediction
        assert fast.prediction(dt, u, Q) == Ekf.prediction(slow, dt, u, Q)
        same(fast, slow, tol=1e-11)
        assert -np.pi <= fast.x[2] < np.pi
        if k % 200 == 150:
            fast.reset()
            slow.reset()
    assert fast.counts['prediction_non_finite'] > 0
    assert abs(slow.x[2]) > 0.1 or np.any(np.abs(slow.x[:2]) > 0.1)
    with pytest.raises(ValueError):
        fast.prediction(0.1, [1.0, 0.0], np.eye(3))
    with pytest.raises(ValueError):
        fast.prediction(0.1, [1.0, 0.0, 0.0], None)


class StudentIntegrator(VelocityIntegrator):
    """An own ``calculate_A`` (the thesis' A = I): the generic path must use it."""

    def calculate_A(self, inc_t=0.0, u=None):
        return np.eye(3)


class StudentVelocity(TurtlebotVelocityEkf):
    """An own ``calculate_H`` (twice the state): the generic update must use it."""

    def calculate_h(self, s=None):
        return 2.0 * self.x

    def calculate_H(self, s=None):
        return 2.0 * np.eye(3)


def test_a_subclass_with_its_own_hooks_takes_the_generic_path():
    u, Q = np.array([0.5, 0.0, 0.8]), np.eye(3) * 1e-3
    own, generic = StudentIntegrator(), StudentIntegrator()
    for _ in range(20):
        own.prediction(0.05, u, Q)
        Ekf.prediction(generic, 0.05, u, Q)
    np.testing.assert_array_equal(own.P, generic.P)
    base = VelocityIntegrator()
    for _ in range(20):
        base.prediction(0.05, u, Q)
    assert np.max(np.abs(base.P - own.P)) > 1e-6       # A = I is a different covariance
    v, w = StudentVelocity(np.zeros(3), np.eye(3)), StudentVelocity(np.zeros(3), np.eye(3))
    y, R = np.array([0.2, 0.0, 0.4]), np.eye(3) * 0.01
    v.update(y, R)
    Ekf.update(w, y, R)
    np.testing.assert_array_equal(v.x, w.x)
    np.testing.assert_allclose(v.x, np.array([0.2, 0.0, 0.4]) * 2.0 / 4.01, rtol=1e-12)
