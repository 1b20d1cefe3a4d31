"""Tests of filters.ekf (generic EKF) and filters.velocity_ekf."""
import math

import numpy as np
import pytest

from ar_markers_correction.filters import ExtendedKalmanFilter, TurtlebotVelocityEkf
from numdiff import numerical_jacobian


class LinearEkf(ExtendedKalmanFilter):
    """x' = F x + B u + G n,  y = C x + v: the EKF must reduce to the Kalman filter."""

    def __init__(self, x, P, F, B, G, C, **kw):
        ExtendedKalmanFilter.__init__(self, x, P, **kw)
        self.F, self.B, self.G, self.C = F, B, G, C

    def calculate_f(self, inc_t=0.0, u=None):
        return self.F.dot(self.x) + self.B.dot(u)

    def calculate_A(self, inc_t=0.0, u=None):
        return self.F

    def calculate_B(self, inc_t=0.0, u=None):
        return self.B

    def calculate_W(self, inc_t=0.0, u=None):
        return self.G

    def calculate_h(self, s=None):
        return self.C.dot(self.x)

    def calculate_H(self, s=None):
        return self.C


class AngleEkf(ExtendedKalmanFilter):
    """State [heading, rate]; measures the heading directly (an angle)."""

    innovation_angle = [True]

    def __init__(self, x, P):
        ExtendedKalmanFilter.__init__(self, x, P, normalize_angle=[True, False])

    def calculate_f(self, inc_t=0.0, u=None):
        return np.array([self.x[0] + inc_t * self.x[1], self.x[1]])

    def calculate_A(self, inc_t=0.0, u=None):
        return np.array([[1.0, inc_t], [0.0, 1.0]])

    def calculate_W(self, inc_t=0.0, u=None):
        return np.array([[inc_t], [1.0]])

    def calculate_h(self, s=None):
        return self.x[:1].copy()

    def calculate_H(self, s=None):
        return np.array([[1.0, 0.0]])


def _linear_system(rng):
    dt = 0.1
    F = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    B = np.array([[0.5 * dt ** 2, 0], [0, 0.5 * dt ** 2], [dt, 0], [0, dt]])
    G = B.copy()
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    return F, B, G, C


def test_linear_case_equals_closed_form_kalman_filter():
    rng = np.random.RandomState(7)
    F, B, G, C = _linear_system(rng)
    Q = np.diag([0.3, 0.2])
    R = np.array([[0.05, 0.01], [0.01, 0.04]])
    x = np.array([1.0, -2.0, 0.5, 0.1])
    M = rng.randn(4, 4)
    P = M.dot(M.T) + np.eye(4)
    ekf = LinearEkf(x, P, F, B, G, C)
    # Independent textbook Kalman filter (standard covariance form).
    xk, Pk = x.copy(), P.copy()
    for _ in range(30):
        u = rng.randn(2)
        y = rng.randn(2) * 3
        assert ekf.prediction(0.1, u, Q) is True
        xk = F @ xk + B @ u
        Pk = F @ Pk @ F.T + G @ Q @ G.T
        np.testing.assert_allclose(ekf.x, xk, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ekf.P, Pk, rtol=0, atol=1e-10)
        d = ekf.update(y, R)
        assert d.accepted and d.reason == 'accepted'
        S = C @ Pk @ C.T + R
        Kk = Pk @ C.T @ np.linalg.inv(S)
        innov = y - C @ xk
        assert d.mahalanobis_sq == pytest.approx(innov @ np.linalg.solve(S, innov), rel=1e-9)
        xk = xk + Kk @ innov
        Pk = (np.eye(4) - Kk @ C) @ Pk
        np.testing.assert_allclose(ekf.x, xk, rtol=0, atol=1e-10)
        np.testing.assert_allclose(ekf.P, Pk, rtol=0, atol=1e-10)
        assert np.array_equal(ekf.P, ekf.P.T)


def test_update_records_decision_log_and_counts():
    rng = np.random.RandomState(1)
    F, B, G, C = _linear_system(rng)
    ekf = LinearEkf(np.zeros(4), np.eye(4), F, B, G, C, gate_probability=0.99)
    R = np.eye(2)
    d_ok = ekf.update([0.1, 0.1], R)
    x_before, P_before = ekf.get_x(), ekf.get_P()
    d_bad = ekf.update([100.0, 100.0], R)
    assert d_ok.accepted and not d_bad.accepted and d_bad.reason == 'gated'
    assert d_bad.mahalanobis_sq > d_bad.threshold
    assert ekf.last_gate == d_bad
    assert list(ekf.gate_log) == [d_ok, d_bad]
    assert ekf.counts['accepted'] == 1 and ekf.counts['gated'] == 1
    np.testing.assert_array_equal(ekf.x, x_before)
    np.testing.assert_array_equal(ekf.P, P_before)


@pytest.mark.parametrize('y, R', [
    ([float('nan'), 0.0], np.eye(2)),
    ([0.0, 0.0], np.diag([float('inf'), 1.0])),
    ([1e308, -1e308], np.eye(2) * 1e-300),   # z^T Z^-1 z overflows
])
def test_non_finite_update_refused(y, R):
    rng = np.random.RandomState(2)
    F, B, G, C = _linear_system(rng)
    ekf = LinearEkf(np.ones(4), np.eye(4) * 1e300, F, B, G, C)
    x_before, P_before = ekf.get_x(), ekf.get_P()
    d = ekf.update(y, R)
    assert not d.accepted
    assert d.reason == 'non_finite'
    assert ekf.counts['non_finite'] == 1
    np.testing.assert_array_equal(ekf.x, x_before)
    np.testing.assert_array_equal(ekf.P, P_before)


def test_update_whose_result_overflows_is_refused():
    rng = np.random.RandomState(2)
    F, B, G, C = _linear_system(rng)
    # h = x / 2, so K = 2 and x + K z overflows although y, z and d^2 are finite.
    ekf = LinearEkf(np.array([1.75e308, 0, 0, 0]), np.eye(4) * 1e307, F, B, G, 0.5 * C)
    x_before, P_before = ekf.get_x(), ekf.get_P()
    d = ekf.update([0.875e308 + 1e307, 0.0], np.eye(2))
    assert np.isfinite(d.mahalanobis_sq)
    assert not d.accepted and d.reason == 'non_finite'
    np.testing.assert_array_equal(ekf.x, x_before)
    np.testing.assert_array_equal(ekf.P, P_before)


def test_singular_innovation_covariance_refused():
    rng = np.random.RandomState(2)
    F, B, G, C = _linear_system(rng)
    ekf = LinearEkf(np.ones(4), np.zeros((4, 4)), F, B, G, C)
    d = ekf.update([2.0, 2.0], np.zeros((2, 2)))
    assert not d.accepted and d.reason == 'singular'
    np.testing.assert_array_equal(ekf.x, np.ones(4))


def test_non_finite_prediction_refused():
    rng = np.random.RandomState(2)
    F, B, G, C = _linear_system(rng)
    ekf = LinearEkf(np.ones(4), np.eye(4), F, B, G, C)
    assert ekf.prediction(0.1, [float('nan'), 0.0], np.eye(2)) is False
    assert ekf.prediction(0.1, [0.0, 0.0], np.diag([float('inf'), 0.0])) is False
    assert ekf.counts['prediction_non_finite'] == 2
    np.testing.assert_array_equal(ekf.x, np.ones(4))
    np.testing.assert_array_equal(ekf.P, np.eye(4))


def test_prediction_argument_errors():
    rng = np.random.RandomState(2)
    F, B, G, C = _linear_system(rng)
    ekf = LinearEkf(np.ones(4), np.eye(4), F, B, G, C)
    with pytest.raises(ValueError):
        ekf.prediction(-0.1, [0.0, 0.0], np.eye(2))
    with pytest.raises(ValueError):
        ekf.prediction(0.1, [0.0, 0.0], None)
    with pytest.raises(ValueError):
        ekf.prediction(0.1, [0.0, 0.0], np.eye(3))


def test_constructor_validates_shapes():
    with pytest.raises(ValueError):
        ExtendedKalmanFilter(np.zeros(3), np.eye(2))
    with pytest.raises(ValueError):
        ExtendedKalmanFilter(np.zeros(2), np.eye(2), normalize_angle=[True])
    with pytest.raises(ValueError):
        ExtendedKalmanFilter(np.zeros(2), np.eye(2), gate_probability=1.5)
    with pytest.raises(ValueError):
        ExtendedKalmanFilter([0.0, float('nan')], np.eye(2))


def test_hooks_are_abstract():
    ekf = ExtendedKalmanFilter(np.zeros(2), np.eye(2))
    with pytest.raises(NotImplementedError):
        ekf.prediction(0.1, None, np.eye(2))
    with pytest.raises(NotImplementedError):
        ekf.update([0.0, 0.0], np.eye(2))


def test_copies_and_symmetrized_input():
    P = np.array([[1.0, 0.2], [0.0, 1.0]])
    x = np.array([1.0, 2.0])
    ekf = ExtendedKalmanFilter(x, P)
    assert np.array_equal(ekf.P, ekf.P.T)
    x[0] = 99.0
    assert ekf.x[0] == 1.0
    got = ekf.get_x()
    got[0] = 5.0
    assert ekf.x[0] == 1.0
    gotP = ekf.get_P()
    gotP[0, 0] = 5.0
    assert ekf.P[0, 0] == 1.0


def test_state_angle_wrapped_in_prediction_and_constructor():
    ekf = AngleEkf([4.0, 1.0], np.eye(2) * 0.01)
    assert ekf.x[0] == pytest.approx(4.0 - 2 * math.pi)
    ekf.x[0] = 3.1
    ekf.prediction(0.1, None, np.array([[0.01]]))
    assert ekf.x[0] == pytest.approx(3.2 - 2 * math.pi)
    assert -math.pi <= ekf.x[0] < math.pi


def test_angle_innovation_wrapped_by_residual():
    ekf = AngleEkf([3.1, 0.0], np.diag([0.01, 0.01]))
    d = ekf.update([-3.1], np.array([[0.01]]))
    # The innovation is 2pi - 6.2 = +0.0832, not -6.2: a small correction upward
    # across the +-pi seam, and a small Mahalanobis distance.
    z = 2 * math.pi - 6.2
    assert d.mahalanobis_sq == pytest.approx(z * z / 0.02, rel=1e-9)
    expected = 3.1 + 0.5 * z
    assert ekf.x[0] == pytest.approx(expected - 2 * math.pi if expected >= math.pi else expected)
    assert -math.pi <= ekf.x[0] < math.pi


def test_state_angle_wrapped_after_update():
    ekf = AngleEkf([3.1, 0.0], np.diag([1.0, 0.01]))
    ekf.innovation_angle = None  # plain subtraction: innovation +0.2
    ekf.update([3.3], np.array([[1e-6]]))
    assert -math.pi <= ekf.x[0] < math.pi
    assert ekf.x[0] == pytest.approx(3.3 - 2 * math.pi, abs=1e-5)


# ---------------------------------------------------------------- velocity filter
def test_velocity_ekf_jacobians_against_finite_differences():
    t = 0.07
    ekf = TurtlebotVelocityEkf(np.array([0.3, -0.1, 0.5]), np.eye(3) * 0.05)
    x0 = ekf.get_x()

    def f_of_x(x):
        ekf.x = x
        return ekf.calculate_f(t, None)

    np.testing.assert_allclose(ekf.calculate_A(t), numerical_jacobian(f_of_x, x0), atol=1e-9)
    ekf.x = x0.copy()

    def f_noise(n):  # thesis model: v = v + n t
        return x0 + n * t

    np.testing.assert_allclose(ekf.calculate_W(t), numerical_jacobian(f_noise, np.zeros(3)),
                               atol=1e-9)

    def h_of_x(x):
        ekf.x = x
        return ekf.calculate_h()

    np.testing.assert_allclose(ekf.calculate_H(), numerical_jacobian(h_of_x, x0), atol=1e-9)
    assert ekf.calculate_B(t).shape == (3, 0)


def test_velocity_ekf_predict_update_closed_form():
    P0 = np.eye(3) * 0.05
    Q = np.eye(3) * 0.02
    R = np.eye(3) * 0.001
    t = 0.02
    ekf = TurtlebotVelocityEkf(np.zeros(3), P0)
    ekf.prediction(t, None, Q)
    np.testing.assert_array_equal(ekf.x, np.zeros(3))
    np.testing.assert_allclose(ekf.P, P0 + t * t * Q, atol=1e-15)
    y = np.array([0.2, 0.0, -0.4])
    Pp = ekf.get_P()
    d = ekf.update(y, R)
    assert d.accepted
    gain = Pp[0, 0] / (Pp[0, 0] + R[0, 0])
    np.testing.assert_allclose(ekf.x, gain * y, atol=1e-12)
    np.testing.assert_allclose(np.diag(ekf.P), (1 - gain) * Pp[0, 0], atol=1e-12)


def test_velocity_ekf_rejects_wrong_state_size():
    with pytest.raises(ValueError):
        TurtlebotVelocityEkf(np.zeros(2), np.eye(2))


def test_compatibility_test_refuses_a_singular_innovation_covariance():
    """A Z that numpy cannot solve is a refusal ('singular'), never an exception."""
    f = ExtendedKalmanFilter(np.zeros(2), np.eye(2), gate_probability=0.99)
    assert f.compatibilityTest(np.array([1.0, 1.0]), np.zeros((2, 2))) is False
    assert f.last_gate.reason == 'singular' and not f.last_gate.accepted
