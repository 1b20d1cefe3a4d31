"""Small rigid-body helpers shared by the nodes and tools (ROS-free, numpy only).

Quaternions are ``(x, y, z, w)``, the order of ``geometry_msgs/Quaternion`` and of tf.
SE(2) poses are ``(x, y, yaw)`` with yaw in radians, counter-clockwise (REP 103).
"""
import math

import numpy as np

from ar_markers_correction.filters import mat3
from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.filters.gating import chi2_threshold


def quaternion_to_matrix(q):
    """Rotation matrix (3, 3) of a quaternion ``(x, y, z, w)``; it is normalised first.

    Raises ValueError for a zero-length or non-finite quaternion.
    """
    x, y, z, w = [float(v) for v in q]
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError('quaternion %r has no rotation (zero length or non-finite)' % (tuple(q),))
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def yaw_to_quaternion(yaw):
    """Quaternion ``(x, y, z, w)`` of a rotation of ``yaw`` radians about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def quaternion_to_yaw(q):
    """Yaw (rotation about z, radians in [-pi, pi)) of a quaternion ``(x, y, z, w)``."""
    x, y, z, w = [float(v) for v in q]
    return float(wrap_angle(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))))


def se2_compose(a, b):
    """Pose composition ``a ⊕ b`` of two SE(2) poses ``(x, y, yaw)``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
                     float(wrap_angle(a[2] + b[2]))])


def se2_compose_jacobians(a, b):
    """Jacobians ``(J_a, J_b)``, each (3, 3), of :func:`se2_compose` w.r.t. ``a`` and ``b``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    ja = np.array([[1.0, 0.0, -s * b[0] - c * b[1]],
                   [0.0, 1.0, c * b[0] - s * b[1]],
                   [0.0, 0.0, 1.0]])
    jb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return ja, jb


def se2_compose_covariance(a, Pa, b, Pb):
    """``a ⊕ b`` of two independent uncertain SE(2) poses and its covariance ``J_a Pa J_aᵀ +
    J_b Pb J_bᵀ`` (:func:`se2_compose_jacobians`, symmetrized), in Python floats.

    ``a``, ``b``: 3 numbers; ``Pa``, ``Pb``: their covariances (3 x 3, or 9 row-major).
    Returns ``(pose, cov)`` as tuples (3 and 9, row-major).
    """
    ax, ay, ath = [float(v) for v in a]
    bx, by, bth = [float(v) for v in b]
    c, s = math.cos(ath), math.sin(ath)
    pose = (ax + c * bx - s * by, ay + s * bx + c * by, float(wrap_angle(ath + bth)))
    # J_a = [[1, 0, -s bx - c by], [0, 1, c bx - s by], [0, 0, 1]], J_b = Rot(ath) + 1
    return pose, mat3.symmetric_sum(mat3.sandwich_shear(-s * bx - c * by, c * bx - s * by,
                                                        _nine(Pa)),
                                    mat3.sandwich_rot(c, s, 1.0, _nine(Pb)))


def _nine(m):
    """A 3 x 3 matrix (or 9 numbers, row-major) as 9 Python floats, row-major."""
    if (type(m) is tuple or type(m) is list) and len(m) == 9:
        return m
    if type(m) is np.ndarray and m.dtype == np.float64 and m.size == 9:
        return m.ravel().tolist()
    return np.asarray(m, dtype=float).reshape(9).tolist()


def se2_inverse(a):
    """Inverse ``⊖a`` of an SE(2) pose."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], float(wrap_angle(-a[2]))])


def rpy_matrix(roll, pitch, yaw):
    """Rotation ``Rz(yaw) · Ry(pitch) · Rx(roll)`` (3, 3): fixed axes x, y, z.

    The convention of URDF/SDF ``rpy`` and of tf's ``static_transform_publisher x y z yaw
    pitch roll``.
    """
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def rot2(theta):
    """The 2-D rotation matrix (2, 2) of ``theta`` radians (counter-clockwise)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def se2_transform_point(pose, xy):
    """A point ``xy`` (2,) of the frame of the SE(2) ``pose`` in the parent frame:
    ``p + Rot(ψ) xy`` (array (2,)), the position part of ``pose ⊕ (xy, 0)``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([pose[0] + c * xy[0] - s * xy[1], pose[1] + s * xy[0] + c * xy[1]])


def planar_covariance_6x6(cov3, fixed_variance=1e-9):
    """Row-major 6×6 covariance of ``(x, y, z, roll, pitch, yaw)`` (list of 36 floats, the
    layout of geometry_msgs' PoseWithCovariance / TwistWithCovariance) from a (3, 3)
    covariance of ``(x, y, yaw)``: indices 0, 1, 5; ``z``, roll and pitch, fixed by the planar
    model, get ``fixed_variance`` (0 for a covariance that has no such entries)."""
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = _nine(cov3)
    f = float(fixed_variance)
    return [c00, c01, 0.0, 0.0, 0.0, c02,
            c10, c11, 0.0, 0.0, 0.0, c12,
            0.0, 0.0, f, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, f, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, f, 0.0,
            c20, c21, 0.0, 0.0, 0.0, c22]


def ellipse_points(mean, cov, probability=0.95, n=36):
    """Points (n+1, 2) of the ``probability`` confidence ellipse of a 2-D Gaussian
    ``N(mean, cov)`` (closed: the last point is the first)."""
    k = math.sqrt(chi2_threshold(probability, 2))
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    vals = np.maximum(vals, 0.0)
    t = np.linspace(0.0, 2.0 * math.pi, n + 1)
    circle = np.vstack([np.cos(t), np.sin(t)])
    return (vecs.dot(np.diag(k * np.sqrt(vals))).dot(circle)).T + np.asarray(mean)[None, :]


def matrix_to_quaternion(R):
    """Quaternion ``(x, y, z, w)`` (w >= 0) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float).reshape(3, 3)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s)
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = ((R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s)
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = ((R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = ((R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s)
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    sign = -1.0 if w < 0.0 else 1.0
    return (sign * x / n, sign * y / n, sign * z / n, sign * w / n)
