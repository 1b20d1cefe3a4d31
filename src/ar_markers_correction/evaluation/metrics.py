"""Accuracy and consistency metrics of planar trajectories and landmark maps (ROS-free, numpy).

Conventions
-----------
A trajectory is a pair ``(t, poses)``: ``t`` (N,) stamps in seconds, strictly increasing, and
``poses`` (N, 3) rows ``(x, y, yaw)`` in metres and radians.  The *reference* is the ground
truth (``/odom`` in the thesis' runs), the *estimate* the filter's output (or the noisy
odometry).  Both must be expressed in frames that share their origin (``map``, ``odom`` and
``odom_noise`` coincide at the start of a run); SE(2) alignment removes what they do not share.

Association (:func:`associate`)
    The reference is interpolated linearly at each estimate stamp, the yaw on the circle
    (along the shorter arc).  An estimate stamp is kept only when it lies inside the reference's
    time span and the two reference samples around it are at most ``max_gap`` seconds apart (an
    exact stamp match is always kept).

Alignment (:func:`align_se2`)
    The closed-form least-squares rigid motion (rotation + translation, no scale) that maps the
    estimated positions onto the reference ones -- Horn's / Umeyama's solution written out in
    2-D: with centred points ``a_k`` (estimate) and ``b_k`` (reference),

    .. math:: \\theta = \\operatorname{atan2}\\Big(\\sum_k a_k \\times b_k,\\;
              \\sum_k a_k \\cdot b_k\\Big), \\qquad t = \\bar b - R(\\theta)\\, \\bar a

    It is always a proper rotation (no reflection).  The estimate's yaw turns by ``theta``.

ATE (:func:`ate`)
    Statistics (RMSE, mean, median, std, min, max) of ``||p_est,k - p_ref,k||`` over the
    associated samples, raw and after alignment.

Heading error (:func:`heading_error`)
    RMS (and mean / max of the absolute value) of ``wrap(yaw_est - yaw_ref)``, raw or with the
    alignment rotation added to the estimate's yaw.

RPE (:func:`rpe`)
    For pairs ``(i, j)`` separated by ``delta`` seconds (``unit='s'``) or by ``delta`` metres of
    path travelled along the reference (``unit='m'``), the relative motions
    ``Q_ij = Q_i^-1 Q_j`` (reference) and ``P_ij = P_i^-1 P_j`` (estimate) are compared through
    ``E_ij = Q_ij^-1 P_ij`` (TUM RGB-D benchmark / evo): translation error ``||t(E_ij)||``, rotation
    error ``|angle(E_ij)|``.  A rigid motion of the whole estimate cancels in ``P_i^-1 P_j``,
    so the RPE is **alignment-invariant**: it is only reported raw.

NEES (:func:`nees`, :func:`nees_summary`, :func:`nees_band`)
    ``e_k^T P_k^-1 e_k`` with the raw error ``e_k = (x, y, wrap(yaw))_est - (x, y, yaw)_ref``
    (the covariance is about the ``map`` frame, which the truth shares; aligning would remove
    the very error the covariance must account for).  A consistent filter has
    ``E[NEES] = dof`` (3 for the pose, 2 for a landmark).  The band of the MEAN of ``N``
    independent samples is ``[chi2_{(1-p)/2}(dof N), chi2_{(1+p)/2}(dof N)] / N``.  Consecutive
    poses of a filter are strongly correlated (the effective number of independent samples is
    far below ``N``), so for a trajectory that band is indicative only: it is much too narrow.

Landmark map (:func:`map_error`)
    Matched ids: RMSE of the position error raw, after the trajectory's alignment, and after the
    map's own SE(2) alignment (needs 2 matched landmarks); missing ids (in the truth, not in the
    estimate) and extra ids; NEES (2 dof) of each landmark of the final map.

TUM files (:func:`write_tum`, :func:`read_tum`)
    ``timestamp tx ty tz qx qy qz qw`` per line, ``z = 0`` and the quaternion of the yaw.
"""
import collections
import math

import numpy as np

from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.filters.gating import chi2_threshold

#: Default largest spacing (s) of the two reference samples an estimate stamp is interpolated
#: between; 0.2 s is ten periods of the Kobuki's 50 Hz odometry.
DEFAULT_MAX_GAP = 0.2
#: Default relative tolerances on the RPE pair spacing: over a distance, evo's ``--delta_tol``
#: default (path samples are sparse when the robot moves fast); over time, 1 % (10 ms for 1 s:
#: 50 Hz odometry always has a sample that close, and the last ``delta`` of the run does not
#: contribute pairs much shorter than ``delta``).
DEFAULT_RPE_TOL = {'s': 0.01, 'm': 0.1}

#: Result of :func:`associate`: ``t`` (M,) the estimate stamps kept, ``est`` (M, 3) the estimate
#: there, ``ref`` (M, 3) the reference interpolated there, ``index`` (M,) their indices in the
#: estimate arrays (to pick covariances or other per-sample data).
Association = collections.namedtuple('Association', ['t', 'est', 'ref', 'index'])


# ----------------------------------------------------------------------------------------
# Input checks and association
# ----------------------------------------------------------------------------------------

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


# ----------------------------------------------------------------------------------------
# SE(2) alignment
# ----------------------------------------------------------------------------------------

def rotation_matrix(theta):
    """The (2, 2) rotation by ``theta`` radians."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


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
    translation = mb - rotation_matrix(theta).dot(ma)
    return theta, translation


def transform_points(xy, theta, translation):
    """``R(theta) p + t`` for every row of ``xy`` (N, 2); returns (N, 2)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return xy.dot(rotation_matrix(theta).T) + np.asarray(translation, dtype=float)[None, :]


def transform_poses(poses, theta, translation):
    """Apply the rigid motion ``(theta, translation)`` to poses (N, 3): positions moved, yaw
    turned by ``theta`` and wrapped; returns (N, 3)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    out = np.empty_like(poses)
    out[:, :2] = transform_points(poses[:, :2], theta, translation)
    out[:, 2] = wrap_angle(poses[:, 2] + theta)
    return out


# ----------------------------------------------------------------------------------------
# Error statistics
# ----------------------------------------------------------------------------------------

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


# ----------------------------------------------------------------------------------------
# Relative pose error
# ----------------------------------------------------------------------------------------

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
        ``delta``, ``unit``, ``rel_tol``, ``n_pairs``, ``trans`` (:func:`error_stats`, m) and ``rot``
        (:func:`error_stats`, rad).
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


# ----------------------------------------------------------------------------------------
# Consistency: NEES
# ----------------------------------------------------------------------------------------

def nees(errors, covariances, rcond=1e-12):
    """Normalised estimation error squared ``e_k^T P_k^-1 e_k`` of each sample.

    Parameters
    ----------
    errors : array_like, shape (N, d)
        Estimate minus truth (angles already wrapped, see :func:`pose_errors`).
    covariances : array_like, shape (N, d, d)
        The estimate's covariances.
    rcond : float
        A covariance whose smallest eigenvalue is not above ``rcond`` times its largest (or
        that is not finite) is not positive definite: its sample gives NaN.

    Returns
    -------
    ndarray, shape (N,)
    """
    e = np.asarray(errors, dtype=float)
    e = e.reshape(e.shape[0], -1) if e.ndim else e.reshape(1, 1)
    n, d = e.shape
    p = np.asarray(covariances, dtype=float).reshape(n, d, d)
    out = np.full(n, np.nan)
    good = np.all(np.isfinite(p.reshape(n, -1)), axis=1) & np.all(np.isfinite(e), axis=1)
    if not np.any(good):
        return out
    ps = 0.5 * (p[good] + np.transpose(p[good], (0, 2, 1)))
    w, v = np.linalg.eigh(ps)
    pd = w[:, 0] > rcond * np.maximum(w[:, -1], 0.0)
    pd &= w[:, -1] > 0.0
    proj = np.einsum('nji,nj->ni', v, e[good])               # V^T e
    val = np.sum(proj * proj / np.where(w > 0.0, w, np.inf), axis=1)
    idx = np.flatnonzero(good)
    out[idx[pd]] = val[pd]
    return out


def nees_band(n, dof, probability=0.95):
    """Two-sided ``probability`` band of the MEAN of ``n`` independent chi2(``dof``) values.

    ``n * mean ~ chi2(dof * n)``, so the band is
    ``[chi2_{(1-p)/2}(dof n) / n, chi2_{(1+p)/2}(dof n) / n]``.  For correlated samples
    (consecutive filter poses) it is too narrow: indicative only.

    Returns
    -------
    lo, hi : float
        NaN, NaN when ``n < 1``.
    """
    n = int(n)
    if n < 1:
        return float('nan'), float('nan')
    a = (1.0 - probability) / 2.0
    k = dof * n
    return chi2_threshold(a, k) / n, chi2_threshold(1.0 - a, k) / n


def nees_summary(values, dof, probability=0.95):
    """Summary of NEES values (NaN entries are counted as invalid and left out).

    Returns
    -------
    dict
        ``dof``, ``n`` (valid samples), ``n_invalid``, ``mean``, ``median``,
        ``band`` ([lo, hi] of the mean, :func:`nees_band`), ``mean_in_band`` (bool),
        ``sample_band`` ([lo, hi] of one sample) and ``fraction_in_sample_band``.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    ok = v[np.isfinite(v)]
    lo, hi = nees_band(ok.size, dof, probability)
    s_lo, s_hi = nees_band(1, dof, probability)
    nan = float('nan')
    mean = float(np.mean(ok)) if ok.size else nan
    return {'dof': int(dof), 'probability': float(probability), 'n': int(ok.size),
            'n_invalid': int(v.size - ok.size), 'mean': mean,
            'median': float(np.median(ok)) if ok.size else nan,
            'band': [lo, hi], 'mean_in_band': bool(ok.size and lo <= mean <= hi),
            'sample_band': [s_lo, s_hi],
            'fraction_in_sample_band': (float(np.mean((ok >= s_lo) & (ok <= s_hi)))
                                        if ok.size else nan)}


# ----------------------------------------------------------------------------------------
# Trajectory report
# ----------------------------------------------------------------------------------------

def evaluate_trajectory(t_est, est, t_ref, ref, covariances=None, max_gap=DEFAULT_MAX_GAP,
                        rpe_delta_s=1.0, rpe_delta_m=1.0, probability=0.95):
    """Every trajectory metric of one estimate against the reference.

    Parameters
    ----------
    t_est : array_like, shape (N,)
    est : array_like, shape (N, 3)
    t_ref : array_like, shape (K,)
    ref : array_like, shape (K, 3)
    covariances : array_like, shape (N, 3, 3), optional
        Covariance of (x, y, yaw) at each estimate sample, for the NEES.
    max_gap : float
        See :func:`associate`.
    rpe_delta_s, rpe_delta_m : float or None
        RPE spacing in seconds / metres (None skips it); tolerances ``DEFAULT_RPE_TOL``.
    probability : float
        Of the NEES bands.

    Returns
    -------
    dict
        ``n_estimate``, ``n_associated``, ``duration`` (s), ``path_length`` (m, reference),
        ``ate_raw``, ``ate_aligned`` (:func:`ate`), ``heading_raw``, ``heading_aligned``
        (:func:`heading_error`), ``rpe_time``, ``rpe_distance`` (:func:`rpe`; None when
        skipped), ``nees`` (:func:`nees_summary`; None without covariances).

    Raises
    ------
    ValueError
        When no estimate sample can be associated.
    """
    t_est, est = check_trajectory(t_est, est, 'estimate')
    t_ref, ref = check_trajectory(t_ref, ref, 'reference')
    a = associate(t_est, est, t_ref, ref, max_gap)
    if a.t.size == 0:
        raise ValueError(
            'no estimate sample could be associated with the reference: estimate %s, reference '
            '%s, max_gap %.3f s' % (_span(t_est), _span(t_ref), max_gap))
    raw = ate(a.est, a.ref)
    aligned = ate(a.est, a.ref, align=True)
    theta = aligned['alignment']['theta']
    out = {
        'n_estimate': int(t_est.size), 'n_associated': int(a.t.size),
        'duration': float(a.t[-1] - a.t[0]),
        'path_length': float(accumulated_distance(a.ref[:, :2])[-1]),
        'ate_raw': raw, 'ate_aligned': aligned,
        'heading_raw': heading_error(a.est, a.ref),
        'heading_aligned': heading_error(a.est, a.ref, theta),
        'rpe_time': None if rpe_delta_s is None else rpe(a.t, a.est, a.ref, rpe_delta_s, 's'),
        'rpe_distance': None if rpe_delta_m is None else rpe(a.t, a.est, a.ref, rpe_delta_m,
                                                             'm'),
        'nees': None,
    }
    if covariances is not None:
        cov = np.asarray(covariances, dtype=float).reshape(-1, 3, 3)
        if cov.shape[0] != t_est.size:
            raise ValueError('covariances: %d for %d estimate samples' % (cov.shape[0], t_est.size))
        out['nees'] = nees_summary(nees(pose_errors(a.est, a.ref), cov[a.index]), 3,
                                   probability)
    return out


def _span(t):
    return '[%.3f, %.3f] s (%d samples)' % (t[0], t[-1], t.size) if t.size else '(empty)'


# ----------------------------------------------------------------------------------------
# Landmark map
# ----------------------------------------------------------------------------------------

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
    est_ids = set(int(k) for k in estimate)
    true_ids = set(int(k) for k in truth)
    matched = sorted(est_ids & true_ids)
    est_by = dict((int(k), v) for k, v in estimate.items())
    true_by = dict((int(k), v) for k, v in truth.items())
    nan = float('nan')
    out = {'matched': matched, 'missing': sorted(true_ids - est_ids),
           'extra': sorted(est_ids - true_ids), 'rmse_raw': nan,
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
    values = np.full(len(matched), nan)
    for k, i in enumerate(matched):
        cov = _landmark_covariance(est_by[i])
        if cov is not None:
            values[k] = nees((e_xy[k] - t_xy[k])[None, :],
                             np.asarray(cov, dtype=float).reshape(1, 2, 2))[0]
        out['per_landmark'][str(i)] = {'error': float(err[k]),
                                       'error_map_aligned': float(err_map[k]),
                                       'nees': float(values[k])}
    out['nees'] = nees_summary(values, 2, probability)
    return out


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


# ----------------------------------------------------------------------------------------
# TUM files
# ----------------------------------------------------------------------------------------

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
