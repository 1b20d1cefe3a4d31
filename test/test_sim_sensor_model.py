"""Unit tests of ar_markers_correction.sim.sensor_model (ROS-free; no roscore): the inverse of the
thesis' correction, the gradient of poly23 and the standard-deviation model."""

import os

import numpy as np
import pytest

from ar_markers_correction.core import calibration_model as calibration
from ar_markers_correction.sim.sensor_model import invert_correction, poly23_gradient, sigma_model
from ar_markers_correction.sim.world import load_world

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WORLDS = os.path.join(ROOT, 'config', 'worlds')
CIRS = os.path.join(WORLDS, 'cirs_real.yaml')


@pytest.fixture(scope='module')
def cirs():
    return load_world(CIRS)


def test_invert_correction_on_a_grid():
    px, pz = calibration.THESIS_POLY_X, calibration.THESIS_POLY_Z
    xt, zt = np.meshgrid(np.linspace(-2.7, 2.7, 41), np.linspace(0.15, 4.5, 41))
    xm, zm = invert_correction(px, pz, xt, zt)
    np.testing.assert_allclose(calibration.poly23(px, xm, zm), xt, atol=1e-10, rtol=0)
    np.testing.assert_allclose(calibration.poly23(pz, xm, zm), zt, atol=1e-10, rtol=0)
    # the bias is real: up to tens of centimetres in z far away (thesis: raw error 0.2 m)
    assert np.max(np.abs(zm - zt)) > 0.1
    # scalars work too
    x1, z1 = invert_correction(px, pz, 0.5, 2.0)
    assert calibration.poly23(px, x1, z1) == pytest.approx(0.5, abs=1e-10)


def test_invert_correction_reproduces_the_spec_regression_vector():
    # SPEC: measured (0.07983572036027908, ., 3.1474907398223877) corrects to
    # (0.08223086916809581, ., 2.9944629432260492); inverting gives the measured value back
    xm, zm = invert_correction(calibration.THESIS_POLY_X, calibration.THESIS_POLY_Z,
                               0.08223086916809581, 2.9944629432260492)
    assert float(xm) == pytest.approx(0.07983572036027908, abs=1e-9)
    assert float(zm) == pytest.approx(3.1474907398223877, abs=1e-9)


def test_poly23_gradient_matches_finite_differences():
    p = calibration.THESIS_POLY_X
    x, y, h = 0.7, 2.3, 1e-6
    dx, dy = poly23_gradient(p, x, y)
    assert dx == pytest.approx((calibration.poly23(p, x + h, y) - calibration.poly23(p, x - h, y))
                               / (2 * h), abs=1e-8)
    assert dy == pytest.approx((calibration.poly23(p, x, y + h) - calibration.poly23(p, x, y - h))
                               / (2 * h), abs=1e-8)


def test_sigma_model_is_the_thesis_poly2(cirs):
    s = sigma_model(cirs.noise, np.array([[1.0, 0.3, 2.0], [-1.5, 0.0, 4.0],
                                          [0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(s[0], [-0.0016 + 0.00828, 0.01, 4 * 0.0009857 + 2 * 0.006637])
    np.testing.assert_allclose(s[1], [-0.0016 * 2.25 + 0.00828 * 1.5, 0.01,
                                      16 * 0.0009857 + 4 * 0.006637])
    np.testing.assert_allclose(s[2], [0.001, 0.01, 0.001])              # the floor
