"""Unit tests of ar_markers_correction.vision.marker_pose (pose of one marker from its corners,
Rodrigues conversions) and of core.transforms.matrix_to_quaternion."""
import numpy as np
import pytest

cv2 = pytest.importorskip('cv2')

from ar_markers_correction.core.transforms import (matrix_to_quaternion,  # noqa: E402
                                                   quaternion_to_matrix)
from ar_markers_correction.vision.marker_pose import (camera_matrix,  # noqa: E402
                                                      marker_object_points, rvec_to_matrix,
                                                      rvec_to_quaternion, solve_marker_pose)


def test_object_points_are_arucos_convention():
    np.testing.assert_array_equal(marker_object_points(0.2), [[-0.1, 0.1, 0], [0.1, 0.1, 0],
                                                              [0.1, -0.1, 0], [-0.1, -0.1, 0]])


def test_pose_of_projected_corners_is_recovered():
    K = camera_matrix(900.0, 910.0, 320.0, 240.0)
    np.testing.assert_array_equal(K, [[900, 0, 320], [0, 910, 240], [0, 0, 1]])
    for rv, tv in (([0.1, -0.3, 0.05], [0.2, -0.1, 1.5]), ([3.0, 0.1, 0.0], [-0.3, 0.0, 3.0])):
        rv, tv = np.array(rv), np.array(tv)
        img, _ = cv2.projectPoints(marker_object_points(0.15), rv, tv, K, np.zeros(5))
        r2, t2 = solve_marker_pose(img.reshape(4, 2), 0.15, K)
        np.testing.assert_allclose(t2, tv, atol=1e-9)
        np.testing.assert_allclose(rvec_to_matrix(r2), rvec_to_matrix(rv), atol=1e-9)
        r3, t3 = solve_marker_pose(img.reshape(4, 2), 0.15, K, D=[])
        np.testing.assert_array_equal(r3, r2)
        np.testing.assert_array_equal(t3, t2)


def test_matrix_to_quaternion_all_branches():
    rng = np.random.default_rng(1)
    for _ in range(200):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        R = quaternion_to_matrix(q)
        q2 = matrix_to_quaternion(R)
        np.testing.assert_allclose(quaternion_to_matrix(q2), R, atol=1e-9)
        assert q2[3] >= 0.0
    assert rvec_to_quaternion([np.nan, 0, 0]) == (0.0, 0.0, 0.0, 1.0)


def test_rvec_to_quaternion_matches_the_matrix():
    rv = np.array([0.3, -1.2, 0.7])
    np.testing.assert_allclose(quaternion_to_matrix(rvec_to_quaternion(rv)), rvec_to_matrix(rv),
                               atol=1e-12)
    np.testing.assert_allclose(rvec_to_matrix([0.0, 0.0, 0.0]), np.eye(3))
