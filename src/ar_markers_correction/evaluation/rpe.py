"""Relative pose error of associated poses (ROS-free).

For pairs ``(i, j)`` separated by ``delta`` seconds (``unit='s'``) or by ``delta`` metres of
path travelled along the reference (``unit='m'``), the relative motions ``Q_ij = Q_i^-1 Q_j``
(reference) and ``P_ij = P_i^-1 P_j`` (estimate) are compared through ``E_ij = Q_ij^-1 P_ij``
(TUM RGB-D benchmark / evo): translation error ``||t(E_ij)||``, rotation error
``|angle(E_ij)|``.  A rigid motion of the whole estimate cancels in ``P_i^-1 P_j``, so the RPE
is **alignment-invariant**: it is only reported raw.
"""
import numpy as np

from ar_markers_correction.evaluation.errors import error_stats
from ar_markers_correction.filters.angles import wrap_angle

#: Default relative tolerances on the RPE pair spacing: over a distance, evo's ``--delta_tol``
#: default (path samples are sparse when the robot moves fast); over time, 1 % (10 ms for 1 s:
#: 50 Hz odometry always has a sample that close, and the last ``delta`` of the run does not
#: contribute pairs much shorter than ``delta``).
DEFAULT_RPE_TOL = {'s': 0.01, 'm': 0.1}


def accumulated_distance(xy):
    """Path length (N,) travelled along the points (N, 2) up to each sample; starts at 0."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if xy.shape[0] == 0:
        return np.zeros(0)
    steps = np.hypot(*np.diff(xy, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(steps)])


def relative_pairs(s, delta, rel_tol=0.1):
    """Index pairs ``(i, j)``, ``j > i``, with ``s[j] - s[i]`` closest to ``delta``.

    For each ``i`` the ``j > i`` minimising ``|s[j] - s[i] - delta|`` is taken (the first one on
    ties, as evo's ``--all_pairs`` mode does) and the pair is kept when that mismatch is at most
    ``rel_tol * delta``.

    Parameters
    ----------
    s : array_like, shape (N,)
        Non-decreasing sample coordinate: stamps (s) or accumulated distance (m).
    delta : float
        Spacing wanted, > 0.
    rel_tol : float
        Relative tolerance on the spacing.

    Returns
    -------
    i, j : ndarray of int, shape (P,)
    """
    s = np.asarray(s, dtype=float).reshape(-1)
    if not delta > 0.0:
        raise ValueError('relative_pairs: delta must be > 0, got %r' % (delta,))
    n = s.size
    if n < 2:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    if np.any(np.diff(s) < 0.0):
        raise ValueError('relative_pairs: the coordinate must be non-decreasing')
    i = np.arange(n - 1)
    target = s[i] + delta
    above = np.searchsorted(s, target, side='left')        # first s >= target
    above = np.maximum(above, i + 1)
    below = above - 1                                        # last s < target (if > i)
    cand_hi = np.minimum(above, n - 1)
    err_hi = np.where(above <= n - 1, np.abs(s[cand_hi] - target), np.inf)
    has_lo = below >= i + 1
    below_c = np.where(has_lo, below, i + 1)
    # first index carrying the value s[below] (ties: evo's argmin takes the first), but > i
    below_first = np.maximum(np.searchsorted(s, s[below_c], side='left'), i + 1)
    err_lo = np.where(has_lo, np.abs(s[below_c] - target), np.inf)
    use_lo = err_lo <= err_hi
    j = np.where(use_lo, below_first, cand_hi)
    err = np.abs((s[j] - s[i]) - delta)        # evaluated as evo does
    keep = err <= rel_tol * delta
    return i[keep], j[keep]


def relative_errors(est, ref, i, j):
    """Translation (m) and rotation (rad) parts of ``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``.

    .. math:: e_t = \\| R(\\psi^P_i)^T (p^P_j - p^P_i) - R(\\psi^Q_i)^T (p^Q_j - p^Q_i) \\|,
              \\quad e_r = |\\operatorname{wrap}((\\psi^P_j - \\psi^P_i)
              - (\\psi^Q_j - \\psi^Q_i))|

    Parameters
    ----------
    est, ref : array_like, shape (N, 3)
        Associated estimate (P) and reference (Q) poses.
    i, j : array_like of int, shape (P,)

    Returns
    -------
    trans, rot : ndarray, shape (P,)
    """
    est = np.asarray(est, dtype=float).reshape(-1, 3)
    ref = np.asarray(ref, dtype=float).reshape(-1, 3)

    def local(poses):
        d = poses[j, :2] - poses[i, :2]
        c, s = np.cos(poses[i, 2]), np.sin(poses[i, 2])
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1), \
            poses[j, 2] - poses[i, 2]
    dp, yp = local(est)
    dq, yq = local(ref)
    trans = np.hypot(dp[:, 0] - dq[:, 0], dp[:, 1] - dq[:, 1])
    rot = np.abs(wrap_angle(yp - yq)).reshape(-1)
    return trans, rot


def rpe(t, est, ref, delta=1.0, unit='s', rel_tol=None):
    """Relative pose error over a fixed time or distance (alignment-invariant: raw only).

    Parameters
    ----------
    t : array_like, shape (N,)
        Stamps of the associated samples (s), increasing.
    est, ref : array_like, shape (N, 3)
        Associated estimate and reference poses.
    delta : float
        Pair spacing: seconds (``unit='s'``) or metres travelled along the REFERENCE
        (``unit='m'``).
    unit : {'s', 'm'}
    rel_tol : float, optional
        Relative tolerance on the spacing (see :func:`relative_pairs`); default
        ``DEFAULT_RPE_TOL[unit]``.

    Returns
    -------
    dict
        ``delta``, ``unit``, ``rel_tol``, ``n_pairs``, ``trans`` (:func:`error_stats`, m) and
        ``rot`` (:func:`error_stats`, rad).
    """
    est = np.asarray(est, dtype=float).reshape(-1, 3)
    ref = np.asarray(ref, dtype=float).reshape(-1, 3)
    if unit == 's':
        s = np.asarray(t, dtype=float).reshape(-1)
    elif unit == 'm':
        s = accumulated_distance(ref[:, :2])
    else:
        raise ValueError("rpe: unit must be 's' or 'm', got %r" % (unit,))
    if rel_tol is None:
        rel_tol = DEFAULT_RPE_TOL[unit]
    i, j = relative_pairs(s, delta, rel_tol)
    trans, rot = relative_errors(est, ref, i, j)
    return {'delta': float(delta), 'unit': unit, 'rel_tol': float(rel_tol),
            'n_pairs': int(i.size),
            'trans': error_stats(trans), 'rot': error_stats(rot)}
