"""core.measurement_model directly: the base-frame R (scale², symmetrised, σ floor) and the
ray R = Rot(b) diag(σ_along², σ_across²) Rot(b)ᵀ written out by hand."""
import math

import numpy as np
import pytest

from ar_markers_correction.core import measurement_model as mm
from ar_markers_correction.core.measurement_model import (BaseFrameCovariance, RayCovariance,
                                                          measurement_model)


def _params(**kw):
    return mm.OPTIONS.merge(kw)


def _ray_by_hand(a, d, x, y):
    """Rot(b) diag(a, d) Rot(b)ᵀ with b = atan2(y, x), multiplied out."""
    r = math.hypot(x, y)
    c, s = x / r, y / r
    return np.array([[c * c * a + s * s * d, c * s * (a - d)],
                     [c * s * (a - d), s * s * a + c * c * d]])


def test_model_is_chosen_by_measurement_cov_frame():
    assert type(measurement_model(_params())) is BaseFrameCovariance
    assert type(measurement_model(_params(measurement_cov_frame='base'))) is BaseFrameCovariance
    assert type(measurement_model(_params(measurement_cov_frame='ray'))) is RayCovariance


def test_base_r_is_the_corrector_covariance_when_above_the_floor():
    cov = np.array([[0.0016, 0.0003], [0.0003, 0.0009]])       # σ 0.04, 0.03 > 0.02
    np.testing.assert_array_equal(measurement_model(_params())(cov, [1.0, 0.0]), cov)


def test_base_r_is_scaled_by_the_square_of_measurement_sigma_scale():
    cov = np.array([[0.0016, 0.0003], [0.0003, 0.0009]])
    R = measurement_model(_params(measurement_sigma_scale=3.0))(cov)
    np.testing.assert_allclose(R, 9.0 * cov, rtol=1e-15)


def test_base_r_is_symmetrised():
    cov = np.array([[0.01, 0.002], [0.004, 0.02]])
    R = measurement_model(_params())(cov)
    np.testing.assert_allclose(R, [[0.01, 0.003], [0.003, 0.02]], rtol=1e-15)
    assert R[0, 1] == R[1, 0]


def test_base_r_floors_each_variance_at_floor_squared_and_keeps_the_covariance_term():
    cov = np.array([[1e-6, 1e-7], [1e-7, 0.01]])
    R = measurement_model(_params(measurement_sigma_floor=0.02))(cov)
    np.testing.assert_allclose(R, [[0.02 ** 2, 1e-7], [1e-7, 0.01]], rtol=1e-15)


def test_base_r_floors_both_variances_of_a_zero_covariance():
    R = measurement_model(_params(measurement_sigma_floor=0.005))(np.zeros((2, 2)))
    np.testing.assert_allclose(R, np.eye(2) * 0.005 ** 2, rtol=1e-15)


def test_floor_applies_after_the_scale():
    # σ 0.015 scaled by 2 is 0.03 > 0.02 (kept); σ 0.005 scaled by 2 is 0.01 < 0.02 (floored)
    cov = np.diag([0.015 ** 2, 0.005 ** 2])
    R = measurement_model(_params(measurement_sigma_scale=2.0,
                                  measurement_sigma_floor=0.02))(cov)
    np.testing.assert_allclose(R, np.diag([0.03 ** 2, 0.02 ** 2]), rtol=1e-14)


def test_base_r_does_not_depend_on_the_position():
    rng = np.random.default_rng(1)
    model = measurement_model(_params())
    cov = np.array([[0.003, 0.001], [0.001, 0.002]])
    for xy in rng.normal(size=(5, 2)) * 3.0:
        np.testing.assert_array_equal(model(cov, xy), model(cov))


def test_base_r_does_not_modify_its_input():
    cov = np.array([[1e-6, 2e-7], [0.0, 1e-6]])
    keep = cov.copy()
    measurement_model(_params(measurement_sigma_scale=2.0))(cov)
    np.testing.assert_array_equal(cov, keep)


def test_ray_r_matches_the_rotation_written_out_for_random_positions():
    rng = np.random.default_rng(2)
    model = measurement_model(_params(measurement_cov_frame='ray',
                                      measurement_sigma_floor=0.01))
    for _ in range(200):
        x, y = rng.uniform(-4.0, 4.0, size=2)
        a, d = rng.uniform(0.01, 0.2, size=2) ** 2
        cov = np.array([[a, 0.0], [0.0, d]])
        np.testing.assert_allclose(model(cov, [x, y]), _ray_by_hand(a, d, x, y),
                                   rtol=0, atol=1e-15)


def test_ray_r_ignores_the_off_diagonal_term_of_the_corrector():
    rng = np.random.default_rng(3)
    model = measurement_model(_params(measurement_cov_frame='ray'))
    for _ in range(20):
        x, y = rng.uniform(-4.0, 4.0, size=2)
        a, d = 0.05 ** 2, 0.03 ** 2
        off = rng.uniform(-0.5, 0.5) * math.sqrt(a * d)
        R = model(np.array([[a, off], [off, d]]), [x, y])
        np.testing.assert_allclose(R, _ray_by_hand(a, d, x, y), rtol=0, atol=1e-15)


def test_ray_r_has_the_along_variance_on_the_line_of_sight():
    # eigen-decomposition: R u = σ_along² u, R n = σ_across² n with u = xy/|xy| and n ⟂ u
    rng = np.random.default_rng(4)
    model = measurement_model(_params(measurement_cov_frame='ray'))
    a, d = 0.08 ** 2, 0.03 ** 2
    for _ in range(50):
        xy = rng.normal(size=2) * 2.0
        u = xy / np.linalg.norm(xy)
        n = np.array([-u[1], u[0]])
        R = model(np.diag([a, d]), xy)
        np.testing.assert_allclose(R.dot(u), a * u, rtol=0, atol=1e-15)
        np.testing.assert_allclose(R.dot(n), d * n, rtol=0, atol=1e-15)


def test_ray_r_on_the_axes_is_diagonal_or_swapped():
    model = measurement_model(_params(measurement_cov_frame='ray'))
    a, d = 0.05 ** 2, 0.025 ** 2
    np.testing.assert_allclose(model(np.diag([a, d]), [2.0, 0.0]), np.diag([a, d]), atol=1e-18)
    np.testing.assert_allclose(model(np.diag([a, d]), [0.0, 2.0]), np.diag([d, a]), atol=1e-18)
    np.testing.assert_allclose(model(np.diag([a, d]), [-2.0, 0.0]), np.diag([a, d]), atol=1e-18)


def test_ray_r_does_not_depend_on_the_range():
    model = measurement_model(_params(measurement_cov_frame='ray'))
    cov = np.diag([0.05 ** 2, 0.03 ** 2])
    np.testing.assert_allclose(model(cov, [0.3, 0.4]), model(cov, [3.0, 4.0]), atol=1e-18)


def test_ray_r_floors_the_variances_before_rotating():
    model = measurement_model(_params(measurement_cov_frame='ray', measurement_sigma_floor=0.02))
    cov = np.diag([1e-6, 0.05 ** 2])
    x, y = 1.0, 1.0
    np.testing.assert_allclose(model(cov, [x, y]), _ray_by_hand(0.02 ** 2, 0.05 ** 2, x, y),
                               rtol=0, atol=1e-15)


def test_ray_r_scales_the_variances():
    model = measurement_model(_params(measurement_cov_frame='ray', measurement_sigma_scale=2.0,
                                      measurement_sigma_floor=0.001))
    a, d = 0.04 ** 2, 0.02 ** 2
    np.testing.assert_allclose(model(np.diag([a, d]), [1.0, -2.0]),
                               _ray_by_hand(4 * a, 4 * d, 1.0, -2.0), rtol=0, atol=1e-15)


def test_ray_r_is_exactly_symmetric():
    rng = np.random.default_rng(5)
    model = measurement_model(_params(measurement_cov_frame='ray'))
    for _ in range(50):
        R = model(np.diag(rng.uniform(0.02, 0.2, size=2) ** 2), rng.normal(size=2))
        assert R[0, 1] == R[1, 0]


def test_ray_r_without_a_position_is_the_base_frame_r():
    cov = np.array([[1e-6, 3e-5], [3e-5, 0.004]])
    ray = measurement_model(_params(measurement_cov_frame='ray'))(cov)
    np.testing.assert_allclose(ray, [[0.02 ** 2, 3e-5], [3e-5, 0.004]], rtol=1e-15)


@pytest.mark.parametrize('frame', ['base', 'ray'])
def test_r_is_positive_definite_for_random_corrector_covariances(frame):
    rng = np.random.default_rng(6)
    model = measurement_model(_params(measurement_cov_frame=frame))
    for _ in range(100):
        m = rng.normal(size=(2, 2)) * 0.05
        R = model(m.dot(m.T), rng.normal(size=2) * 3.0)
        assert np.linalg.eigvalsh(R).min() > 0.0
        # base: each variance floored; ray: c²a + s²d >= min(a, d), both floored
        assert min(R[0, 0], R[1, 1]) >= 0.02 ** 2 * (1 - 1e-12)
