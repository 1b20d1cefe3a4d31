"""Tests of filters.integrator (VelocityIntegrator)."""
import math

import numpy as np
import pytest

from ar_markers_correction.filters import VelocityIntegrator
from numdiff import numerical_jacobian


def thesis_noise_model(x, u, n, t):
    """Section 8.5.3: the increment with the noise n entering as t^2/2 n."""
    dx, dy, dpsi = x
    vx, vy, w = u
    c, s = math.cos(dpsi), math.sin(dpsi)
    ax = t * vx + 0.5 * t * t * n[0]
    ay = t * vy + 0.5 * t * t * n[1]
    return np.array([dx + c * ax - s * ay,
                     dy + s * ax + c * ay,
                     dpsi + t * w + 0.5 * t * t * n[2]])


STATES = [np.array([0.3, -0.2, 0.7]), np.array([0.0, 0.0, 0.0]),
          np.array([-1.0, 2.0, -2.9])]
INPUTS = [np.array([0.25, 0.05, 0.4]), np.array([0.3, 0.0, -1.0])]


@pytest.mark.parametrize('x0', STATES)
@pytest.mark.parametrize('u', INPUTS)
def test_jacobians_against_finite_differences(x0, u):
    t = 0.08
    integ = VelocityIntegrator()

    def f_of_x(x):
        integ.x = x
        return integ.calculate_f(t, u)

    integ.x = x0.copy()
    A = integ.calculate_A(t, u)
    np.testing.assert_allclose(A, numerical_jacobian(f_of_x, x0), atol=1e-8)
    integ.x = x0.copy()

    def f_of_u(v):
        return integ.calculate_f(t, v)

    np.testing.assert_allclose(integ.calculate_B(t, u), numerical_jacobian(f_of_u, u), atol=1e-8)
    np.testing.assert_allclose(
        integ.calculate_W(t, u),
        numerical_jacobian(lambda n: thesis_noise_model(x0, u, n, t), np.zeros(3)),
        atol=1e-8)
    # f itself is the noise-free thesis model.
    np.testing.assert_allclose(integ.calculate_f(t, u),
                               thesis_noise_model(x0, u, np.zeros(3), t), atol=1e-15)


def test_jacobian_A_is_not_identity_with_linear_velocity():
    integ = VelocityIntegrator()
    integ.x = np.array([0.0, 0.0, 0.5])
    A = integ.calculate_A(0.1, [0.3, 0.0, 0.2])
    assert abs(A[0, 2]) > 1e-3 and abs(A[1, 2]) > 1e-3
    np.testing.assert_array_equal(integ.calculate_A(0.1, [0.0, 0.0, 0.2]), np.eye(3))


def test_W_is_B_times_half_t():
    integ = VelocityIntegrator()
    integ.x = np.array([0.1, 0.2, 1.1])
    t = 0.05
    np.testing.assert_allclose(integ.calculate_W(t), integ.calculate_B(t) * t / 2, atol=0)


def test_prediction_covariance_is_explicit_formula():
    rng = np.random.RandomState(4)
    integ = VelocityIntegrator()
    Q = np.diag([0.07 ** 2, 0.01 ** 2, 0.06 ** 2])
    for _ in range(20):
        t = rng.uniform(0.01, 0.1)
        u = np.array([0.3, 0.0, 0.5]) + 0.05 * rng.randn(3)
        dx, dy, dpsi = integ.x
        c, s = math.cos(dpsi), math.sin(dpsi)
        A = np.array([[1, 0, -t * (s * u[0] + c * u[1])],
                      [0, 1, t * (c * u[0] - s * u[1])],
                      [0, 0, 1.0]])
        B = np.array([[c * t, -s * t, 0], [s * t, c * t, 0], [0, 0, t]])
        W = B * t / 2
        P_expected = A @ integ.P @ A.T + W @ Q @ W.T
        x_expected = integ.x + B @ u
        assert integ.prediction(t, u, Q)
        np.testing.assert_allclose(integ.P, P_expected, atol=1e-15)
        np.testing.assert_allclose(integ.x, x_expected, atol=1e-15)
        assert np.array_equal(integ.P, integ.P.T)


def test_integrates_a_circular_arc():
    v, w, T, dt = 0.2, 0.5, 2.0, 1e-4
    integ = VelocityIntegrator()
    for _ in range(int(round(T / dt))):
        integ.prediction(dt, [v, 0.0, w], np.eye(3))
    exact = np.array([v / w * math.sin(w * T), v / w * (1 - math.cos(w * T)), w * T])
    np.testing.assert_allclose(integ.get_x(), exact, atol=1e-4)


def test_heading_increment_is_wrapped():
    integ = VelocityIntegrator()
    integ.x = np.array([0.0, 0.0, 3.1])
    integ.prediction(0.1, [0.0, 0.0, 1.0], np.eye(3))
    assert integ.x[2] == pytest.approx(3.2 - 2 * math.pi)


def test_default_P0_and_reset():
    integ = VelocityIntegrator()
    np.testing.assert_array_equal(integ.get_x(), np.zeros(3))
    np.testing.assert_array_equal(integ.get_P(), 0.001 * np.eye(3))
    integ.prediction(0.1, [0.3, 0.0, 0.4], np.eye(3))
    assert np.any(integ.x != 0)
    integ.reset()
    np.testing.assert_array_equal(integ.get_x(), np.zeros(3))
    np.testing.assert_array_equal(integ.get_P(), 0.001 * np.eye(3))


def test_custom_P0_is_kept_for_reset():
    P0 = np.diag([1e-4, 2e-4, 3e-4])
    integ = VelocityIntegrator(P0=P0)
    P0[0, 0] = 1.0  # the caller's array is not aliased
    integ.prediction(0.1, [0.3, 0.0, 0.4], np.eye(3))
    integ.reset()
    np.testing.assert_array_equal(integ.get_P(), np.diag([1e-4, 2e-4, 3e-4]))


def test_wrong_input_length_raises():
    integ = VelocityIntegrator()
    with pytest.raises(ValueError):
        integ.prediction(0.1, [0.3, 0.0], np.eye(3))
