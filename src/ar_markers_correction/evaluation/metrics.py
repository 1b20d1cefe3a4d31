"""Every accuracy and consistency metric of one planar trajectory against the truth (ROS-free).

Conventions
-----------
A trajectory is a pair ``(t, poses)``: ``t`` (N,) stamps in seconds, strictly increasing, and
``poses`` (N, 3) rows ``(x, y, yaw)`` in metres and radians.  The *reference* is the ground
truth (``/odom`` in the thesis' runs), the *estimate* the filter's output (or the noisy
odometry).  Both must be expressed in frames that share their origin (``map``, ``odom`` and
``odom_noise`` coincide at the start of a run); SE(2) alignment removes what they do not share.

The metrics, one module each (their docstrings give the definitions)
--------------------------------------------------------------------
:mod:`~ar_markers_correction.evaluation.association`
    Input checks, sorting, interpolation of the reference at the estimate stamps.
:mod:`~ar_markers_correction.evaluation.alignment`
    The least-squares SE(2) alignment (2-D Horn / Umeyama) and rigid motions of points, poses.
:mod:`~ar_markers_correction.evaluation.errors`
    ATE and heading error, raw and aligned.
:mod:`~ar_markers_correction.evaluation.rpe`
    Relative pose error over a time or a distance (alignment-invariant).
:mod:`~ar_markers_correction.evaluation.consistency`
    NEES and the chi-square bands of its mean.
:mod:`~ar_markers_correction.evaluation.landmark_map`
    Error and NEES of a landmark map against the true markers.
:mod:`~ar_markers_correction.evaluation.tum`
    TUM trajectory files.

This module combines them: :func:`evaluate_trajectory`.
"""
import numpy as np

from ar_markers_correction.evaluation.association import (
    DEFAULT_MAX_GAP, associate, check_trajectory)
from ar_markers_correction.evaluation.consistency import nees, nees_summary
from ar_markers_correction.evaluation.errors import ate, heading_error, pose_errors
from ar_markers_correction.evaluation.rpe import accumulated_distance, rpe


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
    out = {'n_estimate': int(t_est.size)}
    out.update(_accuracy(a, rpe_delta_s, rpe_delta_m))
    out['nees'] = None
    if covariances is not None:
        out['nees'] = _pose_nees(a, covariances, t_est.size, probability)
    return out


def _accuracy(a, rpe_delta_s, rpe_delta_m):
    """The ATE, heading and RPE entries of :func:`evaluate_trajectory` for the association
    ``a`` (:class:`~ar_markers_correction.evaluation.association.Association`)."""
    raw = ate(a.est, a.ref)
    aligned = ate(a.est, a.ref, align=True)
    theta = aligned['alignment']['theta']
    return {
        'n_associated': int(a.t.size),
        'duration': float(a.t[-1] - a.t[0]),
        'path_length': float(accumulated_distance(a.ref[:, :2])[-1]),
        'ate_raw': raw, 'ate_aligned': aligned,
        'heading_raw': heading_error(a.est, a.ref),
        'heading_aligned': heading_error(a.est, a.ref, theta),
        'rpe_time': None if rpe_delta_s is None else rpe(a.t, a.est, a.ref, rpe_delta_s, 's'),
        'rpe_distance': None if rpe_delta_m is None else rpe(a.t, a.est, a.ref, rpe_delta_m,
                                                             'm'),
    }


def _pose_nees(a, covariances, n_estimate, probability):
    """:func:`nees_summary` (3 dof) of the associated poses ``a`` with their covariances
    (``covariances`` (N, 3, 3), one per estimate sample)."""
    cov = np.asarray(covariances, dtype=float).reshape(-1, 3, 3)
    if cov.shape[0] != n_estimate:
        raise ValueError('covariances: %d for %d estimate samples' % (cov.shape[0], n_estimate))
    return nees_summary(nees(pose_errors(a.est, a.ref), cov[a.index]), 3, probability)


def _span(t):
    return '[%.3f, %.3f] s (%d samples)' % (t[0], t[-1], t.size) if t.size else '(empty)'
