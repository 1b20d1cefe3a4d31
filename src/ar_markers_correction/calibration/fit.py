"""Least-squares fitters of the calibration polynomials (thesis §9.6.3.1 and §9.7.2).

ROS-free.  :func:`fit_poly23` and :func:`fit_poly2` fit the polynomials of
:mod:`ar_markers_correction.core.calibration_model`; :func:`fit_calibration` fits the two
bias-correction surfaces of a
:class:`~ar_markers_correction.core.calibration_model.CalibrationModel` to calibration rows
(:mod:`ar_markers_correction.calibration.measurement_files`).
"""

import collections

import numpy as np

from ar_markers_correction.calibration.measurement_files import (MeasurementRow,
                                                                 as_calibration_table)
from ar_markers_correction.core.calibration_model import (CalibrationModel, poly2_terms,
                                                          poly23_terms)

__all__ = ['FitStatistics', 'fit_poly23', 'fit_poly2', 'mirror_right_to_left',
           'fit_calibration', 'calibration_residuals']

#: Residual statistics of :func:`fit_calibration` (all in m).
FitStatistics = collections.namedtuple('FitStatistics', [
    'n_rows', 'rms_before_x', 'rms_before_z', 'rms_after_x', 'rms_after_z',
    'max_after_x', 'max_after_z'])


def _lstsq(A, b, what):
    """Least squares ``A p = b`` refusing a rank-deficient design."""
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float).ravel()
    if A.shape[0] != b.shape[0]:
        raise ValueError('%s: %d points but %d target values' % (what, A.shape[0], b.shape[0]))
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise ValueError('%s: the data contain NaN or inf' % what)
    if A.shape[0] < A.shape[1]:
        raise ValueError('%s: need at least %d points, got %d' % (what, A.shape[1], A.shape[0]))
    p, _, rank, _ = np.linalg.lstsq(A, b, rcond=None)
    if rank < A.shape[1]:
        raise ValueError('%s: the points do not determine the %d coefficients (rank %d); '
                         'spread them over more x and z values' % (what, A.shape[1], rank))
    return p


def fit_poly23(xm, zm, target):
    """Least-squares poly23 surface ``target ~ poly23(p, xm, zm)``.

    Parameters
    ----------
    xm, zm : array_like, shape (N,)
        Measured x and z (m), N >= 9 spread over enough (x, z) values.
    target : array_like, shape (N,)
        True value to reproduce (x or z, m).

    Returns
    -------
    ndarray, shape (9,)
        Coefficients in :func:`poly23` order.

    Raises
    ------
    ValueError
        Too few points, non-finite data, or a rank-deficient design.
    """
    return _lstsq(poly23_terms(xm, zm), target, 'fit_poly23')


def fit_poly2(v, sigma, force_zero_constant=False, through_origin=False):
    """Least-squares quadratic ``sigma ~ p0*v**2 + p1*v + p2``.

    Parameters
    ----------
    v : array_like, shape (N,)
        Distance (m), N >= 3.
    sigma : array_like, shape (N,)
        Standard deviation measured at ``v`` (m).
    force_zero_constant : bool, optional
        What the thesis did: fit all three coefficients, then set ``p2 = 0``
        (keeping p0 and p1 as fitted) so that sigma is not negative near 0.
    through_origin : bool, optional
        Constrained fit of ``p0*v**2 + p1*v`` only (``p2 = 0`` exactly, p0 and
        p1 refitted); the least-squares optimum under that constraint.

    Returns
    -------
    ndarray, shape (3,)
        (p0, p1, p2) in :func:`poly2` order.
    """
    A = poly2_terms(v)
    if through_origin:
        p = _lstsq(A[:, :2], sigma, 'fit_poly2')
        return np.array([p[0], p[1], 0.0])
    p = _lstsq(A, sigma, 'fit_poly2')
    if force_zero_constant:
        p[2] = 0.0
    return p


def mirror_right_to_left(rows):
    """Add the left half of the field of view by mirroring the right half.

    What the thesis did (§9.6.3.1.2): the marker was only measured at
    x_real >= 0; every row with x_real > 0 is duplicated with x_real and the
    measured x negated (z and the std devs unchanged).  Rows at x_real = 0
    appear once.

    Parameters
    ----------
    rows : sequence
        MeasurementRow objects, or rows of 4 (real_x real_z meas_x meas_z) or 6
        values.  All x_real must be >= 0.

    Returns
    -------
    list of MeasurementRow or ndarray (M, 4 or 6)
        The same kind as the input, sorted by x_real (stable).

    Raises
    ------
    ValueError
        If a row already has x_real < 0 (it would be counted twice).
    """
    rows = list(rows)
    named = bool(rows) and all(isinstance(r, MeasurementRow) for r in rows)
    a = np.asarray([tuple(r) for r in rows], dtype=float)
    if a.size == 0:
        return [] if named else np.zeros((0, 4))
    if a.ndim != 2 or a.shape[1] not in (4, 6):
        raise ValueError('mirror_right_to_left: expected rows of 4 or 6 values, got shape %s'
                         % (a.shape,))
    if np.any(a[:, 0] < 0):
        raise ValueError('mirror_right_to_left: expected the right half only (x_real >= 0); '
                         'row(s) %s have x_real < 0' % np.flatnonzero(a[:, 0] < 0).tolist())
    left = a[a[:, 0] > 0].copy()
    left[:, [0, 2]] *= -1.0
    out = np.concatenate([left, a])
    out = out[np.argsort(out[:, 0], kind='stable')]
    if named:
        return [MeasurementRow(*map(float, r)) for r in out]
    return out


def _rms(e):
    return float(np.sqrt(np.mean(np.square(e))))


def fit_calibration(rows, mirror=False, base=None):
    """Fit the two bias-correction surfaces to calibration measurements.

    Parameters
    ----------
    rows : sequence
        MeasurementRow objects, or rows (real_x, real_z, meas_x, meas_z) as in
        thesis Figure 9.17 (``test/data/fig9_17.tsv``), metres.
    mirror : bool, optional
        Apply :func:`mirror_right_to_left` first (the rows are the right half).
    base : CalibrationModel, optional
        Where the std-dev curves, sigma_y and sigma_floor of the returned model
        come from (default :meth:`CalibrationModel.thesis_default`).

    Returns
    -------
    model : CalibrationModel
        With ``polyX = fit_poly23(meas_x, meas_z, real_x)`` and
        ``polyZ = fit_poly23(meas_x, meas_z, real_z)``.
    stats : FitStatistics
        Row count and the RMS / max absolute error in x and z before (raw
        measurement) and after the correction, on the fitted rows.
    """
    if mirror:
        rows = mirror_right_to_left(rows)
    a = as_calibration_table(rows)
    rx, rz, mx, mz = a.T
    px = fit_poly23(mx, mz, rx)
    pz = fit_poly23(mx, mz, rz)
    base = CalibrationModel.thesis_default() if base is None else base
    model = CalibrationModel(px, pz, base.polyX_dev, base.polyZ_dev, base.sigma_y,
                             base.sigma_floor,
                             description='Least-squares poly23 fit to %d rows%s.'
                                         % (len(a), ' (mirrored)' if mirror else ''))
    return model, calibration_residuals(model, a)


def calibration_residuals(model, rows):
    """Residual statistics of ``model`` on calibration rows (see :func:`fit_calibration`)."""
    a = as_calibration_table(rows)
    rx, rz, mx, mz = a.T
    cx, _, cz = model.correct(mx, np.zeros_like(mx), mz)
    return FitStatistics(len(a), _rms(mx - rx), _rms(mz - rz), _rms(cx - rx), _rms(cz - rz),
                         float(np.max(np.abs(cx - rx))), float(np.max(np.abs(cz - rz))))
