"""Error of an estimated landmark map against the true marker map (ROS-free).

Matched ids: RMSE of the position error raw, after the trajectory's alignment, and after the
map's own SE(2) alignment (needs 2 matched landmarks); missing ids (in the truth, not in the
estimate) and extra ids; NEES (2 dof) of each landmark of the final map.
"""
import numpy as np

from ar_markers_correction.evaluation.alignment import align_se2, transform_points
from ar_markers_correction.evaluation.consistency import nees, nees_summary


def map_error(estimate, truth, trajectory_alignment=None, probability=0.95):
    """Error of a landmark map against the true marker map.

    Parameters
    ----------
    estimate : dict
        ``id -> (mean (2,), covariance (2, 2) or None)`` (a tuple), or ``id -> mean``.
    truth : dict
        ``id -> position``, (2,) or (3,) (z ignored), or ``id -> (position, covariance)``.
    trajectory_alignment : tuple (theta, translation), optional
        The trajectory's SE(2) alignment (:func:`ate` with ``align=True``), applied to the
        estimated landmarks for ``rmse_trajectory_aligned``.
    probability : float
        Of the NEES bands.

    Returns
    -------
    dict
        ``matched``, ``missing`` (true ids not estimated), ``extra`` (estimated ids not in the
        truth): sorted id lists; ``rmse_raw``, ``rmse_trajectory_aligned``,
        ``rmse_map_aligned`` (m; NaN when not computable: no match, no trajectory alignment,
        fewer than 2 matches); ``map_alignment`` ({'theta', 'tx', 'ty'} or None);
        ``per_landmark``: ``{id: {'error': m, 'error_map_aligned': m, 'nees': ...}}`` (id as
        a string, JSON-ready); ``nees`` (:func:`nees_summary` over the landmarks with a
        covariance, 2 dof).
    """
    est_by = dict((int(k), v) for k, v in estimate.items())
    true_by = dict((int(k), v) for k, v in truth.items())
    matched = sorted(set(est_by) & set(true_by))
    nan = float('nan')
    out = {'matched': matched, 'missing': sorted(set(true_by) - set(est_by)),
           'extra': sorted(set(est_by) - set(true_by)), 'rmse_raw': nan,
           'rmse_trajectory_aligned': nan, 'rmse_map_aligned': nan, 'map_alignment': None,
           'per_landmark': {}, 'nees': nees_summary([], 2, probability)}
    if not matched:
        return out
    e_xy = np.array([landmark_position(est_by[i]) for i in matched])
    t_xy = np.array([landmark_position(true_by[i]) for i in matched])
    err = np.hypot(*(e_xy - t_xy).T)
    out['rmse_raw'] = float(np.sqrt(np.mean(err ** 2)))
    if trajectory_alignment is not None:
        moved = transform_points(e_xy, trajectory_alignment[0], trajectory_alignment[1])
        out['rmse_trajectory_aligned'] = float(np.sqrt(np.mean(np.sum((moved - t_xy) ** 2, 1))))
    err_map = np.full(len(matched), nan)
    if len(matched) >= 2:
        th, tr = align_se2(e_xy, t_xy)
        err_map = np.hypot(*(transform_points(e_xy, th, tr) - t_xy).T)
        out['rmse_map_aligned'] = float(np.sqrt(np.mean(err_map ** 2)))
        out['map_alignment'] = {'theta': th, 'tx': float(tr[0]), 'ty': float(tr[1])}
    covs = [_landmark_covariance(est_by[i]) for i in matched]
    values = _landmark_nees(e_xy - t_xy, covs)
    for k, i in enumerate(matched):
        out['per_landmark'][str(i)] = {'error': float(err[k]),
                                       'error_map_aligned': float(err_map[k]),
                                       'nees': float(values[k])}
    out['nees'] = nees_summary(values, 2, probability)
    return out


def _landmark_nees(errors, covariances):
    """NEES (2 dof) of each landmark error (K, 2) with its (2, 2) covariance; NaN where the
    covariance is None."""
    values = np.full(len(covariances), float('nan'))
    for k, cov in enumerate(covariances):
        if cov is not None:
            values[k] = nees(errors[k][None, :], np.asarray(cov, dtype=float).reshape(1, 2, 2))[0]
    return values


def _is_mean_and_cov(value):
    """True for a map entry ``(mean, cov)``; False for a bare position like ``(x, y)``."""
    return isinstance(value, tuple) and len(value) == 2 and np.ndim(value[0]) >= 1


def landmark_position(value):
    """(2,) position of a map entry: ``(mean, cov)`` or a bare position (2,) / (3,)."""
    if _is_mean_and_cov(value):
        value = value[0]
    return np.asarray(value, dtype=float).reshape(-1)[:2]


def _landmark_covariance(value):
    """(2, 2) covariance of a map entry ``(mean, cov)``, or None."""
    if _is_mean_and_cov(value) and value[1] is not None:
        return np.asarray(value[1], dtype=float).reshape(2, 2)
    return None
