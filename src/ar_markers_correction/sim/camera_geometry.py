"""Camera geometry of the simulator: mount transform, optical positions, visibility.

Frames: the world frame (the map), ``base_link`` (on the floor under the robot, x forward,
at pose ``[x, y, yaw]`` in the world), the camera BODY frame (x forward, y left, z up;
placed in ``base_link`` by :class:`~ar_markers_correction.sim.world.CameraModel`'s
``mount_xyz`` and ``mount_rpy``) and the camera OPTICAL frame (x right, y down, z forward;
the body frame turned by the REP-103 optical rotation), in which detections are reported,
metres.  :func:`visibility` decides which markers a pose sees (field of view, range,
viewing angle; no occlusion).

ROS-free, numpy only.
"""

import math

import numpy as np

from ar_markers_correction.core.transforms import rpy_matrix

__all__ = ['camera_mount_matrix', 'optical_positions', 'camera_position', 'visibility']

#: Rotation from the camera body frame (x forward, y left, z up; REP-103) to the
#: optical frame (x right, y down, z forward): columns are the optical axes
#: expressed in the body frame.
_BODY_R_OPTICAL = np.array([[0.0, 0.0, 1.0],
                            [-1.0, 0.0, 0.0],
                            [0.0, -1.0, 0.0]])


def camera_mount_matrix(camera):
    """Homogeneous transform ``base_link <- camera optical frame``.

    Parameters
    ----------
    camera : CameraModel

    Returns
    -------
    ndarray, shape (4, 4)
        ``T`` with ``p_base = T[:3, :3] @ p_optical + T[:3, 3]``.
    """
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(*camera.mount_rpy).dot(_BODY_R_OPTICAL)
    T[:3, 3] = camera.mount_xyz
    return T


def optical_positions(pose, camera, points):
    """Positions of world points in the camera optical frame.

    Parameters
    ----------
    pose : array_like, shape (3,)
        Robot pose ``[x, y, yaw]`` in the world frame (``base_link`` is on the floor).
    camera : CameraModel
    points : ndarray, shape (M, 3)
        World points, m.

    Returns
    -------
    ndarray, shape (M, 3)
        ``[x right, y down, z forward]``, m.
    """
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(points, dtype=float).reshape(-1, 3) - np.array([x, y, 0.0])
    base = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
    T = camera_mount_matrix(camera)
    return (base - T[:3, 3]).dot(T[:3, :3])         # R^T (p - t), row-wise


def camera_position(pose, camera):
    """Camera centre in the world frame for robot pose ``[x, y, yaw]``; shape (3,)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    t = camera.mount_xyz
    return np.array([pose[0] + c * t[0] - s * t[1], pose[1] + s * t[0] + c * t[1], t[2]])


def visibility(pose, camera, positions, normals):
    """Which markers the camera sees from a robot pose, and where.

    A marker is seen when all hold (optical frame ``p = [x, y, z]``):
    ``z > 0``; ``|atan2(x, z)| <= fov_horizontal / 2``; ``|atan2(y, z)| <= fov_vertical / 2``;
    ``min_range <= |p| <= max_range``; and the angle between the marker's face normal and
    the line from the marker to the camera is at most ``max_viewing_angle``.
    Occlusion is not modelled.

    Parameters
    ----------
    pose : array_like, shape (3,)
        ``[x, y, yaw]`` of the robot in the world frame.
    camera : CameraModel
    positions : ndarray, shape (M, 3)
        Marker centres in the world frame.
    normals : ndarray, shape (M, 3)
        Unit face normals in the world frame.

    Returns
    -------
    seen : ndarray of bool, shape (M,)
    optical : ndarray, shape (M, 3)
        Optical-frame positions of all markers (seen or not).
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    normals = np.asarray(normals, dtype=float).reshape(-1, 3)
    p = optical_positions(pose, camera, positions)
    rng = np.sqrt(np.sum(p * p, axis=1))
    to_cam = camera_position(pose, camera) - positions
    dist = np.sqrt(np.sum(to_cam * to_cam, axis=1))
    cos_view = np.sum(to_cam * normals, axis=1) / np.maximum(dist, 1e-12)
    eps = 1e-12
    seen = ((p[:, 2] > 0.0)
            & (np.abs(np.arctan2(p[:, 0], p[:, 2])) <= 0.5 * camera.fov_horizontal + eps)
            & (np.abs(np.arctan2(p[:, 1], p[:, 2])) <= 0.5 * camera.fov_vertical + eps)
            & (rng >= camera.min_range) & (rng <= camera.max_range + eps)
            & (cos_view >= math.cos(camera.max_viewing_angle) - eps))
    return seen, p
