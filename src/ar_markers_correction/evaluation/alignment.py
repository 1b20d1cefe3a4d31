"""SE(2) alignment of planar point sets and poses (ROS-free).

:func:`align_se2` is the closed-form least-squares rigid motion (rotation + translation, no
scale) that maps the estimated positions onto the reference ones -- Horn's / Umeyama's solution
written out in 2-D: with centred points ``a_k`` (estimate) and ``b_k`` (reference),

.. math:: \\theta = \\operatorname{atan2}\\Big(\\sum_k a_k \\times b_k,\\;
          \\sum_k a_k \\cdot b_k\\Big), \\qquad t = \\bar b - R(\\theta)\\, \\bar a

It is always a proper rotation (no reflection).  The estimate's yaw turns by ``theta``.
"""
import math

import numpy as np

from ar_markers_correction.core.transforms import rot2
from ar_markers_correction.filters.angles import wrap_angle


def align_se2(source_xy, target_xy):
    """Least-squares rigid motion (no scale) taking ``source_xy`` onto ``target_xy``.

    Minimises :math:`\\sum_k \\| b_k - (R(\\theta) a_k + t) \\|^2`; closed form in the module
    docstring (2-D Horn / Umeyama; always a proper rotation).

    Parameters
    ----------
    source_xy : array_like, shape (N, 2)
        Points to move (the estimate's positions), N >= 1.
    target_xy : array_like, shape (N, 2)
        Points to match (the reference's positions).

    Returns
    -------
    theta : float
        Rotation (rad), in ``[-pi, pi)``; 0 when the source points all coincide (rotation
        undetermined).
    translation : ndarray, shape (2,)
    """
    a = np.asarray(source_xy, dtype=float).reshape(-1, 2)
    b = np.asarray(target_xy, dtype=float).reshape(-1, 2)
    if a.shape != b.shape or a.shape[0] == 0:
        raise ValueError('align_se2: need two (N, 2) point sets with N >= 1, got %s and %s'
                         % (a.shape, b.shape))
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    a0, b0 = a - ma, b - mb
    cross = float(np.sum(a0[:, 0] * b0[:, 1] - a0[:, 1] * b0[:, 0]))
    dot = float(np.sum(a0[:, 0] * b0[:, 0] + a0[:, 1] * b0[:, 1]))
    theta = float(wrap_angle(math.atan2(cross, dot))) if (cross != 0.0 or dot != 0.0) else 0.0
    translation = mb - rot2(theta).dot(ma)
    return theta, translation


def transform_points(xy, theta, translation):
    """``R(theta) p + t`` for every row of ``xy`` (N, 2); returns (N, 2)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return xy.dot(rot2(theta).T) + np.asarray(translation, dtype=float)[None, :]


def transform_poses(poses, theta, translation):
    """Apply the rigid motion ``(theta, translation)`` to poses (N, 3): positions moved, yaw
    turned by ``theta`` and wrapped; returns (N, 3)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    out = np.empty_like(poses)
    out[:, :2] = transform_points(poses[:, :2], theta, translation)
    out[:, 2] = wrap_angle(poses[:, 2] + theta)
    return out
