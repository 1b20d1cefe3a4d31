"""Marker corrector core: gate, bias-correct and attach uncertainties to detections.

ROS-free (numpy only): the ``dataGetter.py`` node feeds it the markers of each
``/ar_detector/ar_markers`` MarkerArray as ``(id, x, y, z)`` tuples in the
camera optical frame and publishes what comes back, after moving it to
``base_link`` (tf2 gives the rotation R and translation t)::

    position_base  = R @ position_cam + t
    deviation_base = rotate_deviation(R, deviation_cam)[1]

Gating (:meth:`MarkerCorrector.process`)
----------------------------------------
Each detection is accepted or rejected for the first reason that applies, in
this order, and each rejection is counted under its reason:

``'unknown_id'``
    id not in ``accepted_ids`` (the thesis' ``[16 ... 23]``).
``'non_finite'``
    x, y or z (measured or corrected) is NaN or infinite.
``'implausible'``
    the measured position is farther from the camera than ``plausible_range`` (20 m: an
    ArUco marker of the thesis' size is not detected beyond ~10 m), so no calibration
    surface is evaluated where it means nothing (x = 1e9 is not "behind the camera").
``'behind_camera'``
    measured z <= 0 or corrected z <= 0: no real detection is there, and the
    calibration surfaces mean nothing there.
``'out_of_range'``
    corrected z > ``max_range_z`` (4.5 m; the thesis gates on the corrected
    z, ``poly23(polyZ, x, z) <= 4.5``, and so do we).

Carrying a standard deviation through a rotation
------------------------------------------------
The thesis rotates the std-dev vector as if it were a point
(``do_transform_point`` with the translation zeroed): ``R @ sigma``.  That is
not a standard deviation: components can come out negative and, at 45 deg,
(sx + sz)/sqrt(2) replaces the right sqrt((sx**2 + sz**2)/2).  We treat the
per-axis std devs as an axis-aligned Gaussian, covariance ``C = diag(sigma**2)``
in the camera frame, and rotate the covariance: ``C' = R C R^T``.
:func:`rotate_deviation` returns both the full ``C'`` (exact; keep it if the
consumer can use a 3x3 covariance) and ``sqrt(diag(C'))`` (the per-axis std
devs, always >= 0), which is what goes into the ``deviation`` field of
``BetterPoints``: that message carries no correlations, so the off-diagonal
terms of ``C'`` are dropped there.  For the camera mounted level and looking
forward the rotation is a permutation of axes (optical z -> base x, optical
x -> base -y), ``C'`` stays diagonal and nothing is lost.
"""

import collections
import math
import numbers

import numpy as np

from ar_markers_correction.core.calibration_model import CalibrationModel

__all__ = ['MarkerCorrector', 'CorrectedMarker', 'rotate_deviation',
           'transform_marker',
           'DEFAULT_ACCEPTED_IDS', 'DEFAULT_MAX_RANGE_Z', 'DEFAULT_PLAUSIBLE_RANGE',
           'REJECTION_REASONS']

#: The thesis' accepted ArUco ids (``markersAcceptats``).
DEFAULT_ACCEPTED_IDS = (16, 17, 18, 19, 20, 21, 22, 23)
#: Largest accepted corrected z (m).
DEFAULT_MAX_RANGE_Z = 4.5
#: Largest plausible measured distance from the camera (m).
DEFAULT_PLAUSIBLE_RANGE = 20.0
#: Rejection reasons, in the order they are tested.
REJECTION_REASONS = ('unknown_id', 'non_finite', 'implausible', 'behind_camera',
                     'out_of_range')

_CorrectedMarker = collections.namedtuple('CorrectedMarker', ['id', 'position', 'deviation'])


class CorrectedMarker(_CorrectedMarker):
    """One accepted marker.

    Attributes
    ----------
    id : int
        ArUco id.
    position : ndarray, shape (3,)
        Corrected position (m), in the frame of the input (the camera optical
        frame for :meth:`MarkerCorrector.process`).
    deviation : ndarray, shape (3,)
        Standard deviations of x, y, z (m), same frame.
    """

    __slots__ = ()

    @property
    def covariance(self):
        """``diag(deviation**2)``, shape (3, 3) (correlations are not kept)."""
        return np.diag(np.square(self.deviation))


#: the last matrix :func:`_check_rotation` accepted (its bytes): the mount, checked once
_LAST_ROTATION = [None]
_EYE3 = np.eye(3)
#: ``np.allclose(R R^T, I, atol=1e-6)``: |R R^T - I| <= 1e-6 + 1e-5 |I|
_ROTATION_TOL = 1e-6 + 1e-5 * _EYE3


def _check_rotation(R):
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError('rotation: expected a 3x3 matrix, got shape %s' % (R.shape,))
    key = R.tobytes()
    if key == _LAST_ROTATION[0]:
        return R
    if not np.all(np.isfinite(R)):
        raise ValueError('rotation: contains NaN or inf')
    if not np.all(np.abs(R @ R.T - _EYE3) <= _ROTATION_TOL) or np.linalg.det(R) < 0:
        raise ValueError('rotation: not a rotation matrix (R R^T != I or det(R) < 0)')
    _LAST_ROTATION[0] = key
    return R


def rotate_deviation(R, sigma):
    """Carry per-axis standard deviations through a rotation.

    Parameters
    ----------
    R : array_like, shape (3, 3)
        Rotation from the frame of ``sigma`` to the target frame
        (``v_target = R @ v_source``).
    sigma : array_like, shape (3,)
        Standard deviations (m) along the source axes (independent axes).

    Returns
    -------
    cov : ndarray, shape (3, 3)
        ``R diag(sigma**2) R^T``, the covariance in the target frame.
    std : ndarray, shape (3,)
        ``sqrt(diag(cov))``, the per-axis std devs in the target frame.

    Raises
    ------
    ValueError
        If R is not a 3x3 rotation or sigma not 3 finite values >= 0.
    """
    R = _check_rotation(R)
    sigma = np.asarray(sigma, dtype=float)
    if sigma.shape != (3,) or not np.all(np.isfinite(sigma)) or np.any(sigma < 0):
        raise ValueError('rotate_deviation: sigma must be 3 finite values >= 0, got %r'
                         % (sigma,))
    cov = R @ np.diag(sigma ** 2) @ R.T
    cov = 0.5 * (cov + cov.T)
    return cov, np.sqrt(np.clip(np.diag(cov), 0.0, None))


def transform_marker(marker, R, t):
    """Move a :class:`CorrectedMarker` to another frame.

    Parameters
    ----------
    marker : CorrectedMarker
    R : array_like, shape (3, 3)
        Rotation, source -> target.
    t : array_like, shape (3,)
        Translation (m), the source origin in the target frame.

    Returns
    -------
    marker : CorrectedMarker
        ``position = R @ p + t``, ``deviation = rotate_deviation(R, sigma)[1]``.
    cov : ndarray, shape (3, 3)
        The full covariance of the position in the target frame.
    """
    R = _check_rotation(R)
    t0, t1, t2 = np.asarray(t, dtype=float).reshape(3).tolist()
    s0, s1, s2 = _sigma3(marker.deviation)
    p0, p1, p2 = np.asarray(marker.position, dtype=float).reshape(3).tolist()
    # in Python floats (3 x 3: numpy's call overhead is most of the cost): R p + t and
    # R diag(sigma^2) R^T symmetrized, the numbers of rotate_deviation to rounding
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = R.tolist()
    v0, v1, v2 = s0 * s0, s1 * s1, s2 * s2
    ra, rb, rc = (a0 * v0, a1 * v1, a2 * v2), (b0 * v0, b1 * v1, b2 * v2), \
        (c0 * v0, c1 * v1, c2 * v2)
    caa = ra[0] * a0 + ra[1] * a1 + ra[2] * a2
    cbb = rb[0] * b0 + rb[1] * b1 + rb[2] * b2
    ccc = rc[0] * c0 + rc[1] * c1 + rc[2] * c2
    cab = 0.5 * ((ra[0] * b0 + ra[1] * b1 + ra[2] * b2) + (rb[0] * a0 + rb[1] * a1 + rb[2] * a2))
    cac = 0.5 * ((ra[0] * c0 + ra[1] * c1 + ra[2] * c2) + (rc[0] * a0 + rc[1] * a1 + rc[2] * a2))
    cbc = 0.5 * ((rb[0] * c0 + rb[1] * c1 + rb[2] * c2) + (rc[0] * b0 + rc[1] * b1 + rc[2] * b2))
    cov = np.array([[caa, cab, cac], [cab, cbb, cbc], [cac, cbc, ccc]])
    std = np.array([math.sqrt(max(caa, 0.0)), math.sqrt(max(cbb, 0.0)),
                    math.sqrt(max(ccc, 0.0))])
    position = np.array([a0 * p0 + a1 * p1 + a2 * p2 + t0, b0 * p0 + b1 * p1 + b2 * p2 + t1,
                         c0 * p0 + c1 * p1 + c2 * p2 + t2])
    return CorrectedMarker(marker.id, position, std), cov


def _sigma3(sigma):
    """``sigma`` as 3 Python floats, each finite and >= 0 (ValueError otherwise, as
    :func:`rotate_deviation`)."""
    s = np.asarray(sigma, dtype=float)
    if s.shape == (3,):
        s0, s1, s2 = s.tolist()
        if s0 >= 0.0 and s1 >= 0.0 and s2 >= 0.0 and math.isfinite(s0 + s1 + s2):
            return s0, s1, s2
    raise ValueError('rotate_deviation: sigma must be 3 finite values >= 0, got %r' % (s,))


def transform_markers(markers, R, t):
    """Move the markers of one frame to another frame with one transform: for each,
    :func:`transform_marker`'s marker (the same values to rounding), ``R`` checked once.

    The standard deviations are ``sqrt((R∘R) σ²)``, the diagonal of ``R diag(σ²) Rᵀ``.
    Returns a list of :class:`CorrectedMarker` in the input order.

    Raises
    ------
    ValueError
        If R is not a 3x3 rotation or a deviation not 3 finite values >= 0.
    """
    R = _check_rotation(R)
    t = np.asarray(t, dtype=float).reshape(3)
    markers = list(markers)
    if not markers:
        return []
    P = np.array([m.position for m in markers], dtype=float).reshape(-1, 3)
    S = np.array([m.deviation for m in markers], dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(S)) or np.any(S < 0):
        raise ValueError('transform_markers: deviations must be finite values >= 0')
    moved = P.dot(R.T) + t
    std = np.sqrt(np.square(S).dot(np.square(R).T))
    return [CorrectedMarker(m.id, p, s) for m, p, s in zip(markers, moved, std)]


class MarkerCorrector(object):
    """Gate, correct and attach standard deviations to ArUco detections.

    Parameters
    ----------
    model : CalibrationModel, optional
        Bias correction and std-dev model (default: the thesis'; use
        ``CalibrationModel.identity()`` to switch the correction off).
    accepted_ids : iterable of int, optional
        Marker ids to keep (default ``DEFAULT_ACCEPTED_IDS``, 16-23).
    max_range_z : float, optional
        Largest accepted corrected z (m, default 4.5).
    plausible_range : float, optional
        Largest plausible measured distance (m, default 20); farther is ``'implausible'``.

    Attributes
    ----------
    rejected : dict
        Count of rejected detections per reason of ``REJECTION_REASONS``.
    accepted : int
        Count of accepted detections.
    """

    def __init__(self, model=None, accepted_ids=DEFAULT_ACCEPTED_IDS,
                 max_range_z=DEFAULT_MAX_RANGE_Z, plausible_range=DEFAULT_PLAUSIBLE_RANGE):
        self.model = CalibrationModel.thesis_default() if model is None else model
        if not isinstance(self.model, CalibrationModel):
            raise ValueError('MarkerCorrector: model must be a CalibrationModel, got %s'
                             % type(self.model).__name__)
        ids = []
        for i in accepted_ids:
            if isinstance(i, bool) or not isinstance(i, numbers.Integral):
                raise ValueError('MarkerCorrector: accepted_ids must be integers, got %r' % (i,))
            ids.append(int(i))
        self.accepted_ids = frozenset(ids)
        if (isinstance(max_range_z, bool) or not isinstance(max_range_z, numbers.Real)
                or not max_range_z > 0 or not math.isfinite(max_range_z)):
            raise ValueError('MarkerCorrector: max_range_z must be a finite number > 0 (m), '
                             'got %r' % (max_range_z,))
        self.max_range_z = float(max_range_z)
        if (isinstance(plausible_range, bool) or not isinstance(plausible_range, numbers.Real)
                or not plausible_range > 0 or not math.isfinite(plausible_range)):
            raise ValueError('MarkerCorrector: plausible_range must be a finite number > 0 '
                             '(m), got %r' % (plausible_range,))
        self.plausible_range = float(plausible_range)
        self.reset_counters()

    def reset_counters(self):
        """Set all counters to 0."""
        self.rejected = dict((r, 0) for r in REJECTION_REASONS)
        self.accepted = 0

    def classify(self, marker_id, x, y, z):
        """Correct one detection, or say why it is rejected (no counting).

        Returns
        -------
        (CorrectedMarker or None, str or None)
            The accepted marker and None, or None and the rejection reason.
        """
        try:
            mid = int(marker_id)
            if mid != marker_id:
                raise ValueError
        except (TypeError, ValueError, OverflowError):
            return None, 'unknown_id'
        if mid not in self.accepted_ids:
            return None, 'unknown_id'
        try:
            rx, ry, rz = float(x), float(y), float(z)
        except (TypeError, ValueError):
            return None, 'non_finite'
        if not (math.isfinite(rx) and math.isfinite(ry) and math.isfinite(rz)):
            return None, 'non_finite'
        if max(abs(rx), abs(ry), abs(rz)) > self.plausible_range:
            return None, 'implausible'
        if rz <= 0.0:
            return None, 'behind_camera'
        try:
            xc, yc, zc = self.model.correct(rx, ry, rz)
        except OverflowError:  # Python floats raise instead of giving inf
            return None, 'non_finite'
        xc, yc, zc = float(xc), float(yc), float(zc)
        if not (math.isfinite(xc) and math.isfinite(yc) and math.isfinite(zc)):
            return None, 'non_finite'
        if zc <= 0.0:
            return None, 'behind_camera'
        if zc > self.max_range_z:
            return None, 'out_of_range'
        deviation = np.array(self.model.deviation(xc, zc), dtype=float)
        return CorrectedMarker(mid, np.array([xc, yc, zc]), deviation), None

    def select(self, ids, limit):
        """Indices of the detections (by their ``ids``) to correct in a frame: those with an
        accepted id, the first ``limit`` of them; ``(indices, how many were cut)``. The
        others are counted as ``'unknown_id'``. Cheap, so that a frame of thousands of
        markers costs a bounded time."""
        keep = []
        for k, i in enumerate(ids):
            try:
                known = i in self.accepted_ids
            except TypeError:
                known = False
            if known:
                keep.append(k)
            else:
                self.rejected['unknown_id'] += 1
        limit = max(0, int(limit))
        return keep[:limit], max(0, len(keep) - limit)

    def process(self, detections):
        """Correct the detections of one image.

        Parameters
        ----------
        detections : iterable of (id, x, y, z)
            ArUco id and measured position (m) in the camera optical frame.

        Returns
        -------
        list of CorrectedMarker
            The accepted markers, in input order, still in the camera frame.
            The rejected ones are counted in :attr:`rejected`.
        """
        out = []
        for det in detections:
            marker, reason = self.classify(*det)
            if marker is None:
                self.rejected[reason] += 1
            else:
                self.accepted += 1
                out.append(marker)
        return out
