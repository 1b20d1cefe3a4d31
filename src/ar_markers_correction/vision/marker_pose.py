"""Pose of one square marker from its four image corners, and Rodrigues vector conversions.

The pose comes from ``cv2.solvePnP`` on the four corners with ``SOLVEPNP_IPPE_SQUARE`` (the
planar-square solver, OpenCV >= 4.1) when the build has it, else ``SOLVEPNP_ITERATIVE`` — the
same call on every aruco API, so the numbers do not depend on which one is present. The
marker's object points are ArUco's convention (centre at the origin, x right, y up, z out of
the printed face, towards the camera)::

    top-left (-s/2, s/2, 0), top-right (s/2, s/2, 0),
    bottom-right (s/2, -s/2, 0), bottom-left (-s/2, -s/2, 0)

so ``tvec`` is the marker CENTRE in the camera optical frame (x right, y down, z forward,
metres) and ``rvec`` (Rodrigues) rotates marker coordinates into the optical frame.
``marker_size`` is the side of the black square (the printed 900 px of the thesis' tags, the
white border excluded).

:func:`rvec_to_matrix` and :func:`rvec_to_quaternion` turn such a Rodrigues vector into a
rotation matrix (``cv2.Rodrigues``) or a quaternion ``(x, y, z, w)``
(:func:`core.transforms.matrix_to_quaternion`).
"""
import cv2
import numpy as np

from ar_markers_correction.core.transforms import matrix_to_quaternion

__all__ = ['marker_object_points', 'solve_marker_pose', 'camera_matrix', 'rvec_to_matrix',
           'rvec_to_quaternion']


def marker_object_points(marker_size):
    """ndarray (4, 3): the corners of a marker of side ``marker_size`` in its own frame."""
    h = 0.5 * float(marker_size)
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


_PNP_FLAG = int(getattr(cv2, 'SOLVEPNP_IPPE_SQUARE', cv2.SOLVEPNP_ITERATIVE))


def solve_marker_pose(corners, marker_size, K, D=None):
    """Pose of one marker from its four image corners.

    Parameters
    ----------
    corners : array_like, shape (4, 2)
        Image corners, px, in ArUco's order (top-left, top-right, bottom-right, bottom-left
        of the printed marker).
    marker_size : float
        Side of the black square, m.
    K : array_like, shape (3, 3)
        Camera matrix.
    D : array_like or None
        Distortion coefficients (None: none).

    Returns
    -------
    (rvec, tvec) : ndarray (3,), ndarray (3,)
        Rodrigues vector (marker -> optical) and marker centre in the optical frame, m; both
        NaN when solvePnP fails.
    """
    obj = marker_object_points(marker_size)
    img = np.asarray(corners, dtype=np.float64).reshape(4, 1, 2)
    K = np.asarray(K, dtype=np.float64).reshape(3, 3)
    if D is None or len(np.ravel(D)) == 0:
        D = np.zeros(5)
    else:
        D = np.asarray(D, dtype=np.float64).ravel()
    try:
        ok, rvec, tvec = cv2.solvePnP(obj.reshape(4, 1, 3), img, K, D, flags=_PNP_FLAG)
    except cv2.error:
        ok = False
    if not ok and _PNP_FLAG != cv2.SOLVEPNP_ITERATIVE:
        ok, rvec, tvec = cv2.solvePnP(obj.reshape(4, 1, 3), img, K, D, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        return np.full(3, np.nan), np.full(3, np.nan)
    return np.asarray(rvec, dtype=float).reshape(3), np.asarray(tvec, dtype=float).reshape(3)


def camera_matrix(fx, fy, cx, cy):
    """ndarray (3, 3): the pinhole matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def rvec_to_matrix(rvec):
    """ndarray (3, 3): rotation matrix of a Rodrigues vector."""
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))
    return R


def rvec_to_quaternion(rvec):
    """Quaternion ``(x, y, z, w)`` of a Rodrigues vector; identity for a NaN vector."""
    rvec = np.asarray(rvec, dtype=float).reshape(3)
    if not np.all(np.isfinite(rvec)):
        return (0.0, 0.0, 0.0, 1.0)
    return matrix_to_quaternion(rvec_to_matrix(rvec))
