"""Absolute error statistics of associated poses: ATE and heading error (ROS-free).

ATE (:func:`ate`)
    Statistics (RMSE, mean, median, std, min, max) of ``||p_est,k - p_ref,k||`` over the
    associated samples (:func:`~ar_markers_correction.evaluation.association.associate`), raw
    and after SE(2) alignment
    (:func:`~ar_markers_correction.evaluation.alignment.align_se2`).

Heading error (:func:`heading_error`)
    RMS (and mean / max of the absolute value) of ``wrap(yaw_est - yaw_ref)``, raw or with the
    alignment rotation added to the estimate's yaw.
"""
import numpy as np

from ar_markers_correction.evaluation.alignment import align_se2, transform_points
from ar_markers_correction.filters.angles import wrap_angle


def error_stats(values):
    """RMSE, mean, median, std (population), min, max and count of 1-D error values.

    Every statistic is NaN (count 0) for an empty input.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 0:
        nan = float('nan')
        return {'rmse': nan, 'mean': nan, 'median': nan, 'std': nan, 'min': nan, 'max': nan,
                'n': 0}
    return {'rmse': float(np.sqrt(np.mean(v * v))), 'mean': float(np.mean(v)),
            'median': float(np.median(v)), 'std': float(np.std(v)), 'min': float(np.min(v)),
            'max': float(np.max(v)), 'n': int(v.size)}


def pose_errors(est, ref):
    """``est - ref`` per row (N, 3), the yaw difference wrapped to ``[-pi, pi)``."""
    est = np.asarray(est, dtype=float).reshape(-1, 3)
    ref = np.asarray(ref, dtype=float).reshape(-1, 3)
    e = est - ref
    e[:, 2] = wrap_angle(e[:, 2])
    return e


def ate(est, ref, align=False):
    """Absolute trajectory error of associated poses.

    Parameters
    ----------
    est, ref : array_like, shape (N, 3)
        Associated estimate and reference poses (see :func:`associate`).
    align : bool
        Align the estimate's positions onto the reference's first (:func:`align_se2`).

    Returns
    -------
    dict
        :func:`error_stats` of the position error norms (m), plus ``'alignment'``:
        ``{'theta': rad, 'tx': m, 'ty': m}`` (the identity when ``align`` is false).
    """
    est = np.asarray(est, dtype=float).reshape(-1, 3)
    ref = np.asarray(ref, dtype=float).reshape(-1, 3)
    theta, tr = 0.0, np.zeros(2)
    if align and est.shape[0] > 0:
        theta, tr = align_se2(est[:, :2], ref[:, :2])
    xy = transform_points(est[:, :2], theta, tr)
    out = error_stats(np.hypot(xy[:, 0] - ref[:, 0], xy[:, 1] - ref[:, 1]))
    out['alignment'] = {'theta': float(theta), 'tx': float(tr[0]), 'ty': float(tr[1])}
    return out


def heading_error(est, ref, theta=0.0):
    """Heading error of associated poses: ``wrap(yaw_est + theta - yaw_ref)``.

    Returns
    -------
    dict
        ``rms``, ``mean_abs``, ``max_abs`` (rad) and ``n``.
    """
    est = np.asarray(est, dtype=float).reshape(-1, 3)
    ref = np.asarray(ref, dtype=float).reshape(-1, 3)
    d = np.abs(wrap_angle(est[:, 2] + theta - ref[:, 2])).reshape(-1)
    if d.size == 0:
        nan = float('nan')
        return {'rms': nan, 'mean_abs': nan, 'max_abs': nan, 'n': 0}
    return {'rms': float(np.sqrt(np.mean(d * d))), 'mean_abs': float(np.mean(d)),
            'max_abs': float(np.max(d)), 'n': int(d.size)}
