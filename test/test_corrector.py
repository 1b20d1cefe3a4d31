"""Unit tests of ar_markers_correction.core.corrector (no ROS)."""

import math

import numpy as np
import pytest

from ar_markers_correction.core.calibration_model import CalibrationModel, poly23, THESIS_POLY_Z
from ar_markers_correction.core.corrector import (CorrectedMarker, MarkerCorrector,
                                                  REJECTION_REASONS, rotate_deviation,
                                                  transform_marker, transform_markers)
from ar_markers_correction.core.transforms import quaternion_to_matrix


def rotation_from_quaternion(x, y, z, w):
    return quaternion_to_matrix((x, y, z, w))


RAW = (0.07983572036027908, -0.019748251885175705, 3.1474907398223877)
CORRECTED = (0.08223086916809581, -0.019748251885175705, 2.9944629432260492)


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def random_rotation(rng):
    q = rng.normal(size=4)
    return rotation_from_quaternion(*q)


# -- gating and counters -----------------------------------------------------

def test_accepts_and_corrects_the_figure_9_7_point():
    corr = MarkerCorrector()
    out = corr.process([(16,) + RAW])
    assert len(out) == 1
    m = out[0]
    assert m.id == 16
    assert tuple(m.position) == CORRECTED
    expected = CalibrationModel.thesis_default().deviation(CORRECTED[0], CORRECTED[2])
    np.testing.assert_array_equal(m.deviation, expected)
    assert corr.accepted == 1 and sum(corr.rejected.values()) == 0


def test_counters_per_reason():
    corr = MarkerCorrector()
    dets = [
        (16, 0.1, 0.0, 2.0),            # ok
        (15, 0.1, 0.0, 2.0),            # unknown id
        (24, 0.1, 0.0, 2.0),            # unknown id (Gazebo world)
        (17, float('nan'), 0.0, 2.0),   # non finite
        (18, 0.1, float('inf'), 2.0),   # non finite
        (19, 0.1, 0.0, -1.0),           # behind the camera
        (20, 0.1, 0.0, 0.0),            # behind the camera
        (21, 0.1, 0.0, 6.0),            # out of range
        (23, -0.5, 0.1, 1.0),           # ok
    ]
    out = corr.process(dets)
    assert [m.id for m in out] == [16, 23]
    assert corr.rejected == {'unknown_id': 2, 'non_finite': 2, 'implausible': 0,
                             'behind_camera': 2, 'out_of_range': 1}
    assert set(corr.rejected) == set(REJECTION_REASONS)
    assert corr.accepted == 2
    corr.process(dets)
    assert corr.rejected['unknown_id'] == 4 and corr.accepted == 4
    corr.reset_counters()
    assert corr.accepted == 0 and not any(corr.rejected.values())


def test_unknown_id_is_tested_first_and_ids_must_be_integral():
    corr = MarkerCorrector()
    corr.process([(99, float('nan'), 0.0, -1.0), (16.5, 0.0, 0.0, 1.0), ('16', 0.0, 0.0, 1.0)])
    assert corr.rejected['unknown_id'] == 3
    assert len(corr.process([(np.int32(16), 0.0, 0.0, 1.0)])) == 1


def test_range_gate_uses_corrected_z():
    # The thesis surface pulls z in: find a raw z above 4.5 whose corrected z is below.
    x = 0.0
    raw_z = 4.7
    assert poly23(THESIS_POLY_Z, x, raw_z) < 4.5
    corr = MarkerCorrector()
    assert len(corr.process([(16, x, 0.0, raw_z)])) == 1
    # and with the correction off the same detection is out of range
    off = MarkerCorrector(CalibrationModel.identity())
    assert off.process([(16, x, 0.0, raw_z)]) == []
    assert off.rejected['out_of_range'] == 1
    # boundary: corrected z == max is accepted, a hair above is not
    edge = MarkerCorrector(CalibrationModel.identity(), max_range_z=3.0)
    assert len(edge.process([(16, 0.0, 0.0, 3.0)])) == 1
    assert edge.process([(16, 0.0, 0.0, 3.0 + 1e-12)]) == []


def test_corrected_z_behind_camera_is_rejected():
    # polyZ with a negative constant puts a tiny raw z behind the camera
    p = list(THESIS_POLY_Z)
    p[0] = -0.1
    model = CalibrationModel(CalibrationModel.thesis_default().polyX, p,
                             (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    corr = MarkerCorrector(model)
    assert corr.process([(16, 0.0, 0.0, 0.05)]) == []
    assert corr.rejected['behind_camera'] == 1


def test_overflowing_correction_is_non_finite():
    corr = MarkerCorrector(max_range_z=1e308, plausible_range=1e308)
    assert corr.process([(16, 1e200, 0.0, 1e200)]) == []
    assert corr.rejected['non_finite'] == 1


def test_custom_ids_and_bad_parameters():
    corr = MarkerCorrector(accepted_ids=[24, 25])
    assert [m.id for m in corr.process([(24, 0, 0, 1.0), (16, 0, 0, 1.0)])] == [24]
    with pytest.raises(ValueError, match='max_range_z'):
        MarkerCorrector(max_range_z=-1)
    with pytest.raises(ValueError, match='accepted_ids'):
        MarkerCorrector(accepted_ids=[16, 'a'])
    with pytest.raises(ValueError, match='CalibrationModel'):
        MarkerCorrector(model={'polyX': []})


# -- deviation through a rotation ---------------------------------------------

def test_rotation_by_90_degrees_swaps_axes():
    sigma = np.array([0.01, 0.02, 0.05])
    cov, std = rotate_deviation(rot_y(math.pi / 2), sigma)
    np.testing.assert_allclose(std, [0.05, 0.02, 0.01], atol=1e-15)
    np.testing.assert_allclose(cov, np.diag([0.05 ** 2, 0.02 ** 2, 0.01 ** 2]), atol=1e-15)


def test_optical_to_base_link_rotation():
    # camera level, looking forward: base x = optical z, base y = -optical x, base z = -optical y
    R = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)
    q = (-0.5, 0.5, -0.5, 0.5)  # the usual optical-frame quaternion
    np.testing.assert_allclose(rotation_from_quaternion(*q), R, atol=1e-15)
    _, std = rotate_deviation(R, [0.003, 0.01, 0.02])
    np.testing.assert_allclose(std, [0.02, 0.003, 0.01], atol=1e-15)


def test_45_degrees_is_not_the_thesis_point_rotation():
    sigma = np.array([0.03, 0.0, 0.01])
    R = rot_y(math.pi / 4)
    _, std = rotate_deviation(R, sigma)
    expected = math.sqrt((0.01 ** 2 + 0.03 ** 2) / 2)
    assert std[0] == pytest.approx(expected, rel=1e-12)
    assert std[2] == pytest.approx(expected, rel=1e-12)
    thesis = R @ sigma  # the thesis' do_transform_point with zero translation
    assert thesis[0] != pytest.approx(expected, rel=1e-3)
    assert thesis[2] < 0  # a negative "standard deviation"
    assert np.all(std >= 0)


def test_rotated_covariance_matches_monte_carlo():
    rng = np.random.default_rng(42)
    sigma = np.array([0.01, 0.004, 0.03])
    R = random_rotation(rng)
    cov, std = rotate_deviation(R, sigma)
    n = 200000
    samples = (rng.normal(size=(n, 3)) * sigma) @ R.T  # R @ e for each sample
    cov_mc = np.cov(samples, rowvar=False)
    # sampling error of a covariance entry ~ sigma_i sigma_j sqrt(2 / n)
    scale = np.outer(sigma.max() * np.ones(3), sigma.max() * np.ones(3))
    np.testing.assert_allclose(cov, cov_mc, atol=0.02 * scale.max())
    np.testing.assert_allclose(std, samples.std(axis=0), rtol=0.01)
    # the answer is not just the diagonal of the input
    assert np.max(np.abs(cov - np.diag(sigma ** 2))) > 0.1 * scale.max()


def test_rotate_deviation_refuses_bad_input():
    with pytest.raises(ValueError, match='3x3'):
        rotate_deviation(np.eye(2), [1, 2, 3])
    with pytest.raises(ValueError, match='not a rotation'):
        rotate_deviation(2 * np.eye(3), [1, 2, 3])
    with pytest.raises(ValueError, match='not a rotation'):
        rotate_deviation(np.diag([1.0, 1.0, -1.0]), [1, 2, 3])
    with pytest.raises(ValueError, match='sigma'):
        rotate_deviation(np.eye(3), [1, -2, 3])


def test_rotation_from_quaternion_against_axis_angle():
    rng = np.random.default_rng(5)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-math.pi, math.pi)
        q = np.r_[axis * math.sin(angle / 2), math.cos(angle / 2)]
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rodrigues = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
        np.testing.assert_allclose(rotation_from_quaternion(*(3.0 * q)), rodrigues, atol=1e-12)


def test_transform_marker():
    m = CorrectedMarker(16, np.array([0.1, -0.2, 2.0]), np.array([0.003, 0.01, 0.02]))
    R = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], dtype=float)
    t = np.array([0.05, 0.0, 0.3])
    out, cov = transform_marker(m, R, t)
    assert out.id == 16
    np.testing.assert_allclose(out.position, [2.05, -0.1, 0.5], atol=1e-15)
    np.testing.assert_allclose(out.deviation, [0.02, 0.003, 0.01], atol=1e-15)
    np.testing.assert_allclose(cov, np.diag(out.deviation ** 2), atol=1e-18)
    np.testing.assert_allclose(m.covariance, np.diag(m.deviation ** 2))


def test_transform_markers_of_a_frame_equal_transform_marker_of_each():
    rng = np.random.default_rng(11)
    q = rng.normal(size=4)
    R = quaternion_to_matrix(q / np.linalg.norm(q))
    t = rng.normal(size=3)
    markers = [CorrectedMarker(i, rng.normal(size=3), rng.uniform(0.001, 0.05, 3))
               for i in range(7)]
    out = transform_markers(markers, R, t)
    assert [m.id for m in out] == list(range(7))
    for m, got in zip(markers, out):
        want, _ = transform_marker(m, R, t)
        np.testing.assert_allclose(got.position, want.position, rtol=0, atol=1e-14)
        np.testing.assert_allclose(got.deviation, want.deviation, rtol=1e-12)
    assert transform_markers([], R, t) == []
    with pytest.raises(ValueError):
        transform_markers(markers, 2.0 * R, t)
    with pytest.raises(ValueError):
        transform_markers([CorrectedMarker(1, np.zeros(3), np.array([0.1, -0.1, 0.1]))], R, t)
