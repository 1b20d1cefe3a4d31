"""transforms: quaternions, SE(2) composition, its Jacobians, the REP 105 map → odom."""
import math

import numpy as np
import pytest

from ar_markers_correction.core.transforms import (quaternion_to_matrix, quaternion_to_yaw,
                                                   rpy_matrix, se2_compose, se2_compose_jacobians,
                                                   se2_inverse, yaw_to_quaternion)
from numdiff import numerical_jacobian

RNG = np.random.RandomState(5)


def random_pose():
    return np.array([RNG.uniform(-3, 3), RNG.uniform(-3, 3), RNG.uniform(-math.pi, math.pi)])


def test_yaw_quaternion_round_trip_and_matrix():
    for yaw in (-3.1, -1.0, 0.0, 0.5, 3.1):
        q = yaw_to_quaternion(yaw)
        assert math.isclose(quaternion_to_yaw(q), yaw, abs_tol=1e-12)
        R = quaternion_to_matrix(q)
        assert np.allclose(R, [[math.cos(yaw), -math.sin(yaw), 0],
                               [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    with pytest.raises(ValueError):
        quaternion_to_matrix((0, 0, 0, 0))


def test_rpy_matrix_is_z_y_x():
    r, p, y = 0.3, -0.2, 1.1
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    assert np.allclose(rpy_matrix(r, p, y), Rz.dot(Ry).dot(Rx))


def test_compose_inverse_identities():
    for _ in range(20):
        a, b = random_pose(), random_pose()
        ab = se2_compose(a, b)
        # composing with the inverse gives back the other pose
        assert np.allclose(se2_compose(se2_inverse(a), ab), b, atol=1e-12)
        assert np.allclose(se2_compose(a, se2_inverse(a)), 0, atol=1e-12)
        # against homogeneous matrices

        def H(p):
            c, s = math.cos(p[2]), math.sin(p[2])
            return np.array([[c, -s, p[0]], [s, c, p[1]], [0, 0, 1.0]])
        Hab = H(a).dot(H(b))
        assert np.allclose(ab[:2], Hab[:2, 2]) and math.isclose(
            math.cos(ab[2]), Hab[0, 0], abs_tol=1e-12)


def test_compose_jacobians_against_finite_differences():
    for _ in range(10):
        a, b = random_pose(), random_pose()
        ja, jb = se2_compose_jacobians(a, b)
        assert np.allclose(ja, numerical_jacobian(lambda v: se2_compose(v, b), a), atol=1e-7)
        assert np.allclose(jb, numerical_jacobian(lambda v: se2_compose(a, v), b), atol=1e-7)


def test_map_to_odom_completes_the_tree():
    """REP 105: map → odom is the estimate composed with the inverse odometry pose."""
    map_base, odom_base = random_pose(), random_pose()
    map_odom = se2_compose(map_base, se2_inverse(odom_base))
    assert np.allclose(se2_compose(map_odom, odom_base), map_base, atol=1e-12)
