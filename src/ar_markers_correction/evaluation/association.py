"""Input checks of planar trajectories and their association with a reference (ROS-free).

A trajectory is a pair ``(t, poses)``: ``t`` (N,) stamps in seconds, strictly increasing, and
``poses`` (N, 3) rows ``(x, y, yaw)`` in metres and radians (the conventions of
:mod:`ar_markers_correction.evaluation.metrics`).

Association (:func:`associate`)
    The reference is interpolated linearly at each estimate stamp, the yaw on the circle
    (along the shorter arc).  An estimate stamp is kept only when it lies inside the reference's
    time span and the two reference samples around it are at most ``max_gap`` seconds apart (an
    exact stamp match is always kept).
"""
import collections

import numpy as np

from ar_markers_correction.filters.angles import wrap_angle

#: Default largest spacing (s) of the two reference samples an estimate stamp is interpolated
#: between; 0.2 s is ten periods of the Kobuki's 50 Hz odometry.
DEFAULT_MAX_GAP = 0.2

#: Result of :func:`associate`: ``t`` (M,) the estimate stamps kept, ``est`` (M, 3) the estimate
#: there, ``ref`` (M, 3) the reference interpolated there, ``index`` (M,) their indices in the
#: estimate arrays (to pick covariances or other per-sample data).
Association = collections.namedtuple('Association', ['t', 'est', 'ref', 'index'])


def check_trajectory(t, poses, name='trajectory'):
    """Validate a trajectory and return it as float arrays.

    Parameters
    ----------
    t : array_like, shape (N,)
        Stamps (s), strictly increasing, finite.
    poses : array_like, shape (N, 3)
        ``(x, y, yaw)`` rows, finite.
    name : str
        Used in the error messages.

    Returns
    -------
    t : ndarray, shape (N,)
    poses : ndarray, shape (N, 3)

    Raises
    ------
    ValueError
        On a shape mismatch, a non-finite value or stamps that do not increase.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError('%s: poses must have shape (N, 3) (x, y, yaw), got %s'
                         % (name, poses.shape))
    if poses.shape[0] != t.shape[0]:
        raise ValueError('%s: %d stamps but %d poses' % (name, t.shape[0], poses.shape[0]))
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(poses))):
        raise ValueError('%s: non-finite stamps or poses' % name)
    if t.size > 1 and not np.all(np.diff(t) > 0.0):
        k = int(np.argmin(np.diff(t)))
        raise ValueError('%s: stamps must increase strictly (t[%d] = %.9f, t[%d] = %.9f); '
                         'use sort_trajectory() first' % (name, k, t[k], k + 1, t[k + 1]))
    return t, poses


def sort_trajectory(t, poses, *extra):
    """Sort samples by stamp (stable) and keep the LAST sample of each repeated stamp.

    A filter may publish twice at one stamp (prediction, then update) or slightly out of order
    (marker frames older than the last odometry); the last one published is its final word.

    Parameters
    ----------
    t : array_like, shape (N,)
    poses : array_like, shape (N, 3)
    *extra : array_like, each with a first dimension N
        Per-sample data sorted alongside (e.g. covariances (N, 3, 3)); ``None`` passes through.

    Returns
    -------
    tuple
        ``(t, poses, *extra)`` sorted, duplicates removed; NaN / inf samples dropped too.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    finite = np.isfinite(t) & np.all(np.isfinite(poses), axis=1)
    order = np.argsort(t, kind='mergesort')
    order = order[finite[order]]
    ts = t[order]
    keep = np.ones(ts.size, dtype=bool)
    keep[:-1] = ts[1:] != ts[:-1]          # last of each run of equal stamps
    idx = order[keep]
    out = [t[idx], poses[idx]]
    for e in extra:
        out.append(None if e is None else np.asarray(e)[idx])
    return tuple(out)


def interpolate_poses(t_ref, ref, t_query, max_gap=DEFAULT_MAX_GAP):
    """Reference poses at the stamps ``t_query`` by linear interpolation (yaw on the circle).

    .. math:: p(t) = p_k + \\alpha (p_{k+1} - p_k), \\quad
              \\psi(t) = \\operatorname{wrap}(\\psi_k + \\alpha\\,
              \\operatorname{wrap}(\\psi_{k+1} - \\psi_k)), \\quad
              \\alpha = \\frac{t - t_k}{t_{k+1} - t_k}

    Parameters
    ----------
    t_ref : array_like, shape (N,)
        Reference stamps (s), strictly increasing.
    ref : array_like, shape (N, 3)
        Reference poses.
    t_query : array_like, shape (M,)
        Stamps to interpolate at (any order).
    max_gap : float
        Largest spacing (s) of the two reference samples around a query stamp; a query that
        coincides with a reference stamp is always valid.

    Returns
    -------
    poses : ndarray, shape (M, 3)
        Interpolated poses, NaN where not valid.
    valid : ndarray of bool, shape (M,)
    """
    t_ref, ref = check_trajectory(t_ref, ref, 'reference')
    tq = np.asarray(t_query, dtype=float).reshape(-1)
    out = np.full((tq.size, 3), np.nan)
    valid = np.zeros(tq.size, dtype=bool)
    if t_ref.size == 0 or tq.size == 0:
        return out, valid
    hi = np.searchsorted(t_ref, tq, side='left')          # first t_ref >= tq
    inside = np.isfinite(tq) & (tq >= t_ref[0]) & (tq <= t_ref[-1])
    hi_c = np.clip(hi, 0, t_ref.size - 1)
    exact = inside & (t_ref[hi_c] == tq)
    out[exact] = ref[hi_c[exact]]
    valid[exact] = True
    between = inside & ~exact & (hi >= 1) & (hi < t_ref.size)
    k1 = hi[between]
    k0 = k1 - 1
    gap = t_ref[k1] - t_ref[k0]
    ok = gap <= max_gap
    sel = np.flatnonzero(between)[ok]
    k0, k1 = k0[ok], k1[ok]
    alpha = (tq[sel] - t_ref[k0]) / (t_ref[k1] - t_ref[k0])
    p0, p1 = ref[k0], ref[k1]
    out[sel, :2] = p0[:, :2] + alpha[:, None] * (p1[:, :2] - p0[:, :2])
    out[sel, 2] = wrap_angle(p0[:, 2] + alpha * wrap_angle(p1[:, 2] - p0[:, 2]))
    valid[sel] = True
    return out, valid


def associate(t_est, est, t_ref, ref, max_gap=DEFAULT_MAX_GAP):
    """Pair each estimate sample with the reference interpolated at its stamp.

    Parameters
    ----------
    t_est : array_like, shape (N,)
        Estimate stamps (s), strictly increasing.
    est : array_like, shape (N, 3)
    t_ref : array_like, shape (K,)
        Reference stamps (s), strictly increasing.
    ref : array_like, shape (K, 3)
    max_gap : float
        See :func:`interpolate_poses`.

    Returns
    -------
    Association
        ``(t, est, ref, index)``, M <= N samples.
    """
    t_est, est = check_trajectory(t_est, est, 'estimate')
    ref_q, valid = interpolate_poses(t_ref, ref, t_est, max_gap)
    idx = np.flatnonzero(valid)
    return Association(t_est[idx], est[idx], ref_q[idx], idx)
