"""TUM trajectory files and the yaw <-> quaternion conversions they need (ROS-free).

``timestamp tx ty tz qx qy qz qw`` per line, ``z = 0`` and the quaternion of the yaw.
"""
import numpy as np

from ar_markers_correction.filters.angles import wrap_angle


def yaw_to_quaternions(yaw):
    """Quaternions (N, 4) ``(qx, qy, qz, qw)`` of rotations by ``yaw`` (N,) about z."""
    yaw = np.asarray(yaw, dtype=float).reshape(-1)
    q = np.zeros((yaw.size, 4))
    q[:, 2] = np.sin(0.5 * yaw)
    q[:, 3] = np.cos(0.5 * yaw)
    return q


def quaternions_to_yaw(q):
    """Yaw (N,) in ``[-pi, pi)`` of quaternions (N, 4) ``(qx, qy, qz, qw)`` (any tilt)."""
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    x, y, z, w = q.T
    return wrap_angle(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))).reshape(-1)


def write_tum(path, t, poses):
    """Write a trajectory as a TUM file: ``timestamp tx ty tz qx qy qz qw`` per line, z = 0.

    Stamps with 9 decimals (ns), positions with 9 (nm), quaternions with 15 (the rounding
    of a yaw is then ~1e-15 rad).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if t.size != poses.shape[0]:
        raise ValueError('write_tum: %d stamps but %d poses' % (t.size, poses.shape[0]))
    q = yaw_to_quaternions(poses[:, 2])
    with open(path, 'w') as f:
        f.write('# timestamp tx ty tz qx qy qz qw\n')
        for k in range(t.size):
            f.write('%.9f %.9f %.9f 0 %.15f %.15f %.15f %.15f\n' % (
                t[k], poses[k, 0], poses[k, 1], q[k, 0], q[k, 1], q[k, 2], q[k, 3]))


def read_tum(path):
    """Read a TUM trajectory file (``#`` comments and blank lines skipped, commas allowed).

    Returns
    -------
    t : ndarray, shape (N,)
    poses : ndarray, shape (N, 3)
        ``(tx, ty, yaw)``; tz is ignored, the yaw is that of the quaternion.

    Raises
    ------
    ValueError
        On a line without 8 numbers (the message names the file and line).
    """
    rows = []
    with open(path, 'r') as f:
        for n, line in enumerate(f, 1):
            s = line.strip()
            if not s or s.startswith('#'):
                continue
            parts = s.replace(',', ' ').split()
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                vals = []
            if len(vals) != 8:
                raise ValueError('%s:%d: expected 8 numbers (timestamp tx ty tz qx qy qz qw), '
                                 'got %r' % (path, n, s))
            rows.append(vals)
    a = np.array(rows, dtype=float).reshape(-1, 8)
    poses = np.column_stack([a[:, 1], a[:, 2], quaternions_to_yaw(a[:, 4:8])])
    return a[:, 0].copy(), poses.reshape(-1, 3)
