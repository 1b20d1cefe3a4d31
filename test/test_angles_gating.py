"""Tests of filters.angles and filters.gating (and the EKF's chi-square gate)."""
import math

import numpy as np
import pytest

from ar_markers_correction.filters import (ExtendedKalmanFilter, GateDecision,
                                           chi2_cdf, chi2_threshold, wrap_angle)


# ---------------------------------------------------------------- wrap_angle
@pytest.mark.parametrize('a, expected', [
    (0.0, 0.0),
    (0.5, 0.5),
    (-0.5, -0.5),
    (math.pi, -math.pi),
    (-math.pi, -math.pi),
    (3 * math.pi, -math.pi),
    (2 * math.pi + 0.1, 0.1),
    (-2 * math.pi - 0.1, -0.1),
    (7.0, 7.0 - 2 * math.pi),
])
def test_wrap_angle_values(a, expected):
    assert wrap_angle(a) == pytest.approx(expected, abs=1e-12)


def test_wrap_angle_scalar_returns_float():
    assert isinstance(wrap_angle(1), float)
    assert isinstance(wrap_angle(np.float64(4.0)), float)


def test_wrap_angle_tiny_negative_stays_below_pi():
    # (a + pi) mod 2pi rounds to exactly 2pi here; the result must still be < pi.
    for a in (-1e-17, -1e-300, -2 * math.pi - 1e-17):
        w = wrap_angle(a)
        assert -math.pi <= w < math.pi


def test_wrap_angle_array_range_and_equivalence():
    rng = np.random.RandomState(3)
    a = rng.uniform(-50, 50, size=(7, 11))
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    turns = (a - w) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)


def test_wrap_angle_does_not_modify_input():
    a = np.array([4.0, -4.0])
    wrap_angle(a)
    np.testing.assert_array_equal(a, [4.0, -4.0])


# ---------------------------------------------------------------- chi2
@pytest.mark.parametrize('p, dof, table', [
    (0.95, 2, 5.991),
    (0.99, 2, 9.210),
    (0.95, 3, 7.815),
    (0.99, 3, 11.345),
    (0.95, 1, 3.841),
    (0.99, 1, 6.635),
    (0.95, 10, 18.307),
    (0.025, 120, 91.573),
    (0.975, 120, 152.211),
])
def test_chi2_threshold_matches_tables(p, dof, table):
    assert chi2_threshold(p, dof) == pytest.approx(table, abs=1e-3)


def test_chi2_threshold_two_dof_closed_form():
    for p in (0.1, 0.5, 0.95, 0.99, 0.999):
        assert chi2_threshold(p, 2) == pytest.approx(-2 * math.log(1 - p), rel=1e-14)


def test_chi2_general_path_agrees_with_closed_form():
    # dof = 2 + 1e-9 goes through the incomplete-gamma inversion.
    for p in (0.05, 0.5, 0.95, 0.99):
        assert chi2_threshold(p, 2 + 1e-9) == pytest.approx(-2 * math.log(1 - p), rel=1e-7)


def test_chi2_cdf_inverts_threshold():
    for dof in (1, 2, 3, 5, 17, 150):
        for p in (0.001, 0.025, 0.5, 0.9, 0.975, 0.999):
            assert chi2_cdf(chi2_threshold(p, dof), dof) == pytest.approx(p, abs=1e-12)


def test_chi2_cdf_known_values():
    # F(q; 2) = 1 - exp(-q/2); F(q; 1) = erf(sqrt(q/2)).
    for q in (0.01, 1.0, 4.0, 30.0):
        assert chi2_cdf(q, 2) == pytest.approx(1 - math.exp(-q / 2), abs=1e-14)
        assert chi2_cdf(q, 1) == pytest.approx(math.erf(math.sqrt(q / 2)), abs=1e-14)
    assert chi2_cdf(0.0, 3) == 0.0


def test_chi2_threshold_monotonic():
    ps = np.linspace(0.01, 0.99, 25)
    for dof in (1, 3, 6):
        qs = [chi2_threshold(float(p), dof) for p in ps]
        assert np.all(np.diff(qs) > 0)


@pytest.mark.parametrize('p, dof', [(0.0, 2), (1.0, 2), (-0.1, 3), (1.5, 3),
                                    (0.95, 0), (0.95, -1), (0.95, float('inf'))])
def test_chi2_threshold_rejects_bad_input(p, dof):
    with pytest.raises(ValueError):
        chi2_threshold(p, dof)


def test_gate_decision_fields():
    d = GateDecision(True, 1.0, 9.21, 2, 'accepted')
    assert d._fields == ('accepted', 'mahalanobis_sq', 'threshold', 'dof', 'reason')


# ---------------------------------------------------------------- the EKF gate
def _innovation_at(d2, Z, direction):
    """An innovation with z^T Z^-1 z = d2 exactly (z = sqrt(d2) L e, |e| = 1)."""
    L = np.linalg.cholesky(Z)
    e = np.asarray(direction, dtype=float)
    e = e / np.linalg.norm(e)
    return math.sqrt(d2) * L.dot(e)


@pytest.mark.parametrize('p, threshold', [(0.99, 9.210), (0.95, 5.991)])
def test_compatibility_test_accepts_below_rejects_above(p, threshold):
    ekf = ExtendedKalmanFilter(np.zeros(2), np.eye(2), gate_probability=p)
    Z = np.array([[0.3, 0.1], [0.1, 0.2]])
    for direction in ([1, 0], [0.3, -2.0], [-1, 1]):
        below = _innovation_at(threshold - 0.01, Z, direction)
        above = _innovation_at(threshold + 0.01, Z, direction)
        assert ekf.compatibilityTest(below, Z) is True
        assert ekf.last_gate.accepted and ekf.last_gate.reason == 'accepted'
        assert ekf.last_gate.mahalanobis_sq == pytest.approx(threshold - 0.01, rel=1e-12)
        assert ekf.compatibilityTest(above, Z) is False
        assert not ekf.last_gate.accepted and ekf.last_gate.reason == 'gated'
        assert ekf.last_gate.mahalanobis_sq == pytest.approx(threshold + 0.01, rel=1e-12)
        assert ekf.last_gate.threshold == pytest.approx(threshold, abs=1e-3)
        assert ekf.last_gate.dof == 2


def test_compatibility_test_three_dof_uses_three_dof_threshold():
    ekf = ExtendedKalmanFilter(np.zeros(3), np.eye(3), gate_probability=0.95)
    Z = np.diag([1.0, 2.0, 0.5])
    assert ekf.compatibilityTest(_innovation_at(7.80, Z, [1, 1, 1]), Z)
    assert not ekf.compatibilityTest(_innovation_at(7.83, Z, [1, 1, 1]), Z)
    assert ekf.last_gate.threshold == pytest.approx(7.815, abs=1e-3)


def test_no_gate_accepts_everything_but_records_distance():
    ekf = ExtendedKalmanFilter(np.zeros(2), np.eye(2))
    Z = np.eye(2)
    assert ekf.compatibilityTest(np.array([100.0, 0.0]), Z)
    assert ekf.last_gate.mahalanobis_sq == pytest.approx(1e4)
    assert ekf.last_gate.threshold == float('inf')
