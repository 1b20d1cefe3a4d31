"""Camera calibration model: bias-correction surfaces and std-dev curves.

ROS-free (numpy and PyYAML only).  This module holds the two polynomial
families of the thesis (§9.6.3 and §9.7), the :class:`CalibrationModel`
that applies them to a marker seen in the camera optical frame, the
least-squares fitters that produce them from measurements, and the reader /
writer of the thesis' measurement files.

Polynomials (the coefficient order, stated once for the whole package)
----------------------------------------------------------------------
``poly23(p, x, y)`` is MATLAB's ``'poly23'`` surface, degree 2 in x and
degree 3 in y, with the coefficients in MATLAB's printed order
(p00, p10, p01, p20, p11, p02, p21, p12, p03)::

    poly23(p, x, y) = p0 + p1*x + p2*y + p3*x**2 + p4*x*y + p5*y**2
                      + p6*x**2*y + p7*x*y**2 + p8*y**3

``poly2(p, v)`` is MATLAB's ``'poly2'`` curve, highest power first::

    poly2(p, v) = p0*v**2 + p1*v + p2

:func:`poly23_terms` and :func:`poly2_terms` build the least-squares design
matrices in exactly these orders.

The correction (SPEC "Corrector node")
--------------------------------------
Measured values in, true values out, with the measured (x, z) of the
camera optical frame (x right, z forward, metres)::

    x' = poly23(polyX, x, z)      y' = y      z' = poly23(polyZ, x, z)

(the thesis' listing calls ``poly23(polyX, x, x)``, a bug; its own Figure 9.7
printout was made with ``(x, z)``).  The standard deviations are::

    sigma_x = max(poly2(polyX_dev, |x'|), sigma_floor)
    sigma_y = sigma_y                       (0.01 m; unused by the 2-D EKF)
    sigma_z = max(poly2(polyZ_dev, |z'|), sigma_floor)

The floor is ours: the thesis' sigma_x curve is 0 at x' = 0 and turns
negative past |x'| = 0.00828 / 0.0016 = 5.175 m, and a zero or negative
standard deviation would make the EKF's R singular or meaningless.

Measurement files (thesis Figure 9.15)
--------------------------------------
One tab-separated file per marker position, named ``<xReal>_<zReal>`` with
``-`` as the decimal point (``1-2_2`` is x = 1.2 m, z = 2 m), holding two
header lines and one data row::

    xReal<TAB>zReal<TAB>x<TAB><TAB>z
    <TAB><TAB>mean<TAB>stdev<TAB>mean<TAB>stdev
    1.2<TAB>2<TAB>1.259745<TAB>0.002552<TAB>2.133567<TAB>0.004443

The thesis only measured the right half (x >= 0), so its names never needed
a minus sign.  Our rule for a name field: an optional leading ``-`` is a
minus sign, then the integer digits, then optionally one ``-`` (or ``.``)
followed by the fractional digits.  So ``-1-2_2`` is (-1.2, 2.0),
``0-5_1`` is (0.5, 1.0) and ``-1_3`` is (-1.0, 3.0).  A field never starts
with its decimal point (the thesis' ``replace('-', '.')`` would read ``-5`` as
``.5``; we read it as -5).  :func:`measurement_name` writes names this way.
"""

import collections
import collections.abc
import math
import numbers
import os
import re

import numpy as np
import yaml

__all__ = [
    'poly23', 'poly23_terms', 'poly2', 'poly2_terms',
    'CalibrationModel', 'FitStatistics', 'MeasurementRow',
    'fit_poly23', 'fit_poly2', 'fit_calibration', 'mirror_right_to_left',
    'read_measurement_file', 'write_measurement_file', 'read_measurement_dir',
    'parse_measurement_name', 'measurement_name',
    'read_calibration_table', 'write_calibration_table', 'calibration_residuals',
    'THESIS_POLY_X', 'THESIS_POLY_Z', 'THESIS_POLY_X_DEV', 'THESIS_POLY_Z_DEV',
    'DEFAULT_SIGMA_Y', 'DEFAULT_SIGMA_FLOOR',
]

#: Thesis Figure 9.20: poly23 coefficients giving the true x (m).
THESIS_POLY_X = (-0.01141, 1.036, 0.01859, 0.003187, -0.04202,
                 -0.00806, -0.00182, 0.00473, 0.001254)
#: Thesis Figure 9.21: poly23 coefficients giving the true z (m).
THESIS_POLY_Z = (0.01062, 0.0008652, 0.9775, -0.007451, -0.0006507,
                 -0.01042, -0.003513, 0.0001064, 0.0003376)
#: Thesis Figure 9.23 (fitted constant -1e-05 forced to 0): sigma_x(|x'|).
THESIS_POLY_X_DEV = (-0.0016, 0.00828, 0.0)
#: Thesis Figure 9.24 (fitted constant -0.0001086 forced to 0): sigma_z(|z'|).
THESIS_POLY_Z_DEV = (0.0009857, 0.006637, 0.0)
#: Standard deviation of y (m), a constant in the thesis (unused by the EKF).
DEFAULT_SIGMA_Y = 0.01
#: Lowest standard deviation (m) the model ever returns.
DEFAULT_SIGMA_FLOOR = 0.001

_POLY23_LEN = 9
_POLY2_LEN = 3


def _as_operand(v):
    """Leave Python / numpy scalars alone (exact thesis arithmetic), else ndarray."""
    if isinstance(v, (numbers.Real, np.generic)):
        return v
    return np.asarray(v, dtype=float)


def poly23(p, x, y):
    """Evaluate the ``poly23`` surface (order in the module docstring).

    Parameters
    ----------
    p : sequence of float, length 9
        Coefficients (p00, p10, p01, p20, p11, p02, p21, p12, p03).
    x, y : float or array_like
        Evaluation points; arrays broadcast against each other.

    Returns
    -------
    float or ndarray
        A scalar for scalar input (evaluated with the same operations, in the
        same order, as the thesis' ``getPoly23``), else an array of the
        broadcast shape.
    """
    x = _as_operand(x)
    y = _as_operand(y)
    return (p[0] + p[1] * x + p[2] * y + p[3] * x ** 2 + p[4] * x * y
            + p[5] * y ** 2 + p[6] * x ** 2 * y + p[7] * x * y ** 2
            + p[8] * y ** 3)


def poly23_terms(x, y):
    """Design matrix of :func:`poly23`: ``poly23(p, x, y) == poly23_terms(x, y) @ p``.

    Parameters
    ----------
    x, y : array_like, shape (N,)

    Returns
    -------
    ndarray, shape (N, 9)
        Columns 1, x, y, x², xy, y², x²y, xy², y³.
    """
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    return np.column_stack([np.ones_like(x), x, y, x ** 2, x * y, y ** 2,
                            x ** 2 * y, x * y ** 2, y ** 3])


def poly2(p, v):
    """Evaluate the ``poly2`` curve ``p0*v**2 + p1*v + p2``.

    Parameters
    ----------
    p : sequence of float, length 3
    v : float or array_like

    Returns
    -------
    float or ndarray
    """
    v = _as_operand(v)
    return p[0] * v ** 2 + p[1] * v + p[2]


def poly2_terms(v):
    """Design matrix of :func:`poly2`, shape (N, 3): columns v², v, 1."""
    v = np.asarray(v, dtype=float).ravel()
    return np.column_stack([v ** 2, v, np.ones_like(v)])


# --------------------------------------------------------------------------
# The model

def _check_coefficients(name, value, length):
    """Return ``value`` as a tuple of floats or raise a ValueError naming ``name``."""
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        raise ValueError('calibration key %r: expected a list of %d numbers, got %r'
                         % (name, length, value))
    if len(value) != length:
        raise ValueError('calibration key %r: expected %d coefficients, got %d'
                         % (name, length, len(value)))
    out = []
    for i, c in enumerate(value):
        if isinstance(c, bool) or not isinstance(c, (numbers.Real, np.generic)):
            raise ValueError('calibration key %r[%d]: expected a number, got %r'
                             % (name, i, c))
        c = float(c)
        if not math.isfinite(c):
            raise ValueError('calibration key %r[%d]: not finite (%r)' % (name, i, c))
        out.append(c)
    return tuple(out)


def _check_scalar(name, value, allow_zero):
    """Return ``value`` as a positive (or non-negative) float or raise ValueError."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.generic)):
        raise ValueError('calibration key %r: expected a number (m), got %r' % (name, value))
    value = float(value)
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        raise ValueError('calibration key %r: expected a finite number %s 0 (m), got %r'
                         % (name, '>=' if allow_zero else '>', value))
    return value


class CalibrationModel(object):
    """Bias correction and standard-deviation model of the camera.

    The equations are in the module docstring.  Instances are immutable in
    spirit: the coefficients are stored as tuples of floats.

    Parameters
    ----------
    polyX, polyZ : sequence of float, length 9
        poly23 coefficients giving the true x and z (m) from the measured
        (x, z) (m).
    polyX_dev, polyZ_dev : sequence of float, length 3
        poly2 coefficients giving sigma_x (m) from |x'| and sigma_z (m) from
        |z'|, the corrected coordinates.
    sigma_y : float, optional
        Standard deviation of y (m), a constant (default 0.01).
    sigma_floor : float, optional
        Lowest sigma_x / sigma_z returned (m, default 0.001); must be >= 0.
    description : str, optional
        Free text kept in the YAML file (where the numbers come from).

    Raises
    ------
    ValueError
        If a coefficient list has the wrong length or a value is not a
        finite number; the message names the key.
    """

    KEYS = ('polyX', 'polyZ', 'polyX_dev', 'polyZ_dev', 'sigma_y', 'sigma_floor',
            'description')
    REQUIRED_KEYS = ('polyX', 'polyZ', 'polyX_dev', 'polyZ_dev')

    def __init__(self, polyX, polyZ, polyX_dev, polyZ_dev,
                 sigma_y=DEFAULT_SIGMA_Y, sigma_floor=DEFAULT_SIGMA_FLOOR,
                 description=''):
        self.polyX = _check_coefficients('polyX', polyX, _POLY23_LEN)
        self.polyZ = _check_coefficients('polyZ', polyZ, _POLY23_LEN)
        self.polyX_dev = _check_coefficients('polyX_dev', polyX_dev, _POLY2_LEN)
        self.polyZ_dev = _check_coefficients('polyZ_dev', polyZ_dev, _POLY2_LEN)
        self.sigma_y = _check_scalar('sigma_y', sigma_y, allow_zero=False)
        self.sigma_floor = _check_scalar('sigma_floor', sigma_floor, allow_zero=True)
        if not isinstance(description, str):
            raise ValueError('calibration key %r: expected a string, got %r'
                             % ('description', description))
        self.description = description

    # -- constructors ------------------------------------------------------
    @classmethod
    def thesis_default(cls):
        """The thesis' model (Figures 9.20-9.24, constants forced to 0)."""
        return cls(THESIS_POLY_X, THESIS_POLY_Z, THESIS_POLY_X_DEV, THESIS_POLY_Z_DEV,
                   description='Thesis Figures 9.20-9.24 (poly23 bias correction, '
                               'poly2 std devs with the constants forced to 0).')

    @classmethod
    def identity(cls, polyX_dev=THESIS_POLY_X_DEV, polyZ_dev=THESIS_POLY_Z_DEV,
                 sigma_y=DEFAULT_SIGMA_Y, sigma_floor=DEFAULT_SIGMA_FLOOR):
        """No bias correction (x' = x, z' = z); the thesis' std-dev curves by default.

        For the "correction off" comparisons: the same pipeline, the same
        uncertainties, only the bias surfaces switched off.
        """
        return cls((0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                   (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                   polyX_dev, polyZ_dev, sigma_y, sigma_floor,
                   description='Identity: no bias correction.')

    @classmethod
    def from_dict(cls, data, ignore_unknown=False):
        """Build a model from a mapping with the keys of :attr:`KEYS`.

        Parameters
        ----------
        data : Mapping
            ``polyX``, ``polyZ``, ``polyX_dev``, ``polyZ_dev`` are required;
            ``sigma_y``, ``sigma_floor``, ``description`` are optional.
        ignore_unknown : bool, optional
            Accept (and ignore) other keys, e.g. when the mapping is a node's
            whole private parameter namespace.  By default an unknown key is an
            error, so that a misspelt key is not silently replaced by a default.

        Raises
        ------
        ValueError
            Naming the missing, unknown or malformed key.
        """
        if not isinstance(data, collections.abc.Mapping):
            raise ValueError('calibration: expected a mapping of %s, got %s'
                             % (', '.join(cls.REQUIRED_KEYS), type(data).__name__))
        missing = [k for k in cls.REQUIRED_KEYS if k not in data]
        if missing:
            raise ValueError('calibration: missing key(s) %s (have: %s)'
                             % (', '.join(missing), ', '.join(sorted(map(str, data))) or 'none'))
        unknown = sorted(str(k) for k in data if k not in cls.KEYS)
        if unknown and not ignore_unknown:
            raise ValueError('calibration: unknown key(s) %s (expected: %s)'
                             % (', '.join(unknown), ', '.join(cls.KEYS)))
        kwargs = dict((k, data[k]) for k in cls.KEYS if k in data)
        if kwargs.get('description') is None:
            kwargs.pop('description', None)
        return cls(**kwargs)

    @classmethod
    def from_yaml(cls, source, ignore_unknown=False):
        """Load a model from a YAML file (path) or from an already-parsed mapping.

        Parameters
        ----------
        source : str, os.PathLike or Mapping
            Path of a YAML file (see ``config/calibration_thesis.yaml``) or
            its parsed contents.
        ignore_unknown : bool, optional
            See :meth:`from_dict`.

        Raises
        ------
        ValueError
            If the file is not valid YAML or a key is missing / malformed; the
            message names the file and the key.
        """
        if isinstance(source, collections.abc.Mapping):
            return cls.from_dict(source, ignore_unknown)
        path = os.fspath(source)
        with open(path) as f:
            try:
                data = yaml.safe_load(f)
            except yaml.YAMLError as e:
                raise ValueError('%s: not valid YAML: %s' % (path, e))
        try:
            return cls.from_dict(data if data is not None else {}, ignore_unknown)
        except ValueError as e:
            raise ValueError('%s: %s' % (path, e))

    def to_dict(self):
        """The model as a plain mapping (lists of floats), the YAML layout."""
        return collections.OrderedDict([
            ('description', self.description),
            ('polyX', list(self.polyX)), ('polyZ', list(self.polyZ)),
            ('polyX_dev', list(self.polyX_dev)), ('polyZ_dev', list(self.polyZ_dev)),
            ('sigma_y', self.sigma_y), ('sigma_floor', self.sigma_floor)])

    def to_yaml(self, path):
        """Write the model to ``path``; :meth:`from_yaml` reads it back exactly."""
        lines = [
            '# ar_markers_correction camera calibration (see calibration.py).',
            '# polyX, polyZ: poly23 coefficients (p00 p10 p01 p20 p11 p02 p21 p12 p03),',
            "#   measured (x, z) in m -> true x / z in m (camera optical frame).",
            "# polyX_dev, polyZ_dev: poly2 coefficients (p0 v^2 + p1 v + p2),",
            "#   |x'| / |z'| in m -> standard deviation in m.",
            '# sigma_y: standard deviation of y (m); sigma_floor: lowest std dev (m).',
        ]
        body = []
        d = self.to_dict()
        for key, value in d.items():
            if isinstance(value, list):  # one line per coefficient list
                body.append('%s: %s' % (key, yaml.safe_dump(
                    value, default_flow_style=True, width=1000).strip()))
            else:
                body.append(yaml.safe_dump({key: value}, default_flow_style=False,
                                           width=1000).rstrip('\n'))
        with open(os.fspath(path), 'w') as f:
            f.write('\n'.join(lines + body) + '\n')

    # -- the maths ---------------------------------------------------------
    def correct(self, x, y, z):
        """Remove the camera bias from a measured position (camera optical frame).

        Parameters
        ----------
        x, y, z : float or array_like
            Measured position (m).

        Returns
        -------
        (x', y, z') : tuple of float or ndarray
            ``x' = poly23(polyX, x, z)``, ``z' = poly23(polyZ, x, z)``; y is
            returned unchanged.
        """
        return poly23(self.polyX, x, z), y, poly23(self.polyZ, x, z)

    def deviation(self, xc, zc):
        """Standard deviations (m) at a corrected position.

        Parameters
        ----------
        xc, zc : float or array_like
            Corrected x', z' (m).

        Returns
        -------
        (sigma_x, sigma_y, sigma_z) : tuple of float or ndarray
            ``max(poly2(polyX_dev, |x'|), sigma_floor)``, ``sigma_y`` (broadcast
            to the shape of x'), ``max(poly2(polyZ_dev, |z'|), sigma_floor)``.
        """
        xc = _as_operand(xc)
        zc = _as_operand(zc)
        sx = np.maximum(poly2(self.polyX_dev, abs(xc)), self.sigma_floor)
        sz = np.maximum(poly2(self.polyZ_dev, abs(zc)), self.sigma_floor)
        if np.ndim(sx) == 0 and np.ndim(sz) == 0:
            return float(sx), self.sigma_y, float(sz)
        shape = np.broadcast(sx, sz).shape
        return (np.broadcast_to(sx, shape).copy(), np.full(shape, self.sigma_y),
                np.broadcast_to(sz, shape).copy())

    def __eq__(self, other):
        if not isinstance(other, CalibrationModel):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __ne__(self, other):
        result = self.__eq__(other)
        return result if result is NotImplemented else not result

    def __repr__(self):
        return ('CalibrationModel(polyX=%r, polyZ=%r, polyX_dev=%r, polyZ_dev=%r, '
                'sigma_y=%r, sigma_floor=%r)' % (list(self.polyX), list(self.polyZ),
                                                 list(self.polyX_dev), list(self.polyZ_dev),
                                                 self.sigma_y, self.sigma_floor))


# --------------------------------------------------------------------------
# Fitting

#: Residual statistics of :func:`fit_calibration` (all in m).
FitStatistics = collections.namedtuple('FitStatistics', [
    'n_rows', 'rms_before_x', 'rms_before_z', 'rms_after_x', 'rms_after_z',
    'max_after_x', 'max_after_z'])

#: One measurement file (thesis Figure 9.15), metres.
MeasurementRow = collections.namedtuple('MeasurementRow', [
    'x_real', 'z_real', 'x_mean', 'x_stdev', 'z_mean', 'z_stdev'])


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


def _as_table(rows):
    """Rows -> float ndarray (N, 4): real_x, real_z, meas_x, meas_z.

    Accepts MeasurementRow objects / 6-column rows (x_real, z_real, x_mean,
    x_stdev, z_mean, z_stdev) or 4-column rows (real_x, real_z, meas_x, meas_z).
    """
    a = np.asarray([tuple(r) for r in rows], dtype=float)
    if a.ndim != 2 or a.shape[1] not in (4, 6):
        raise ValueError('calibration rows: expected rows of 4 values (real_x real_z '
                         'meas_x meas_z) or 6 values (MeasurementRow), got shape %s'
                         % (a.shape,))
    if a.shape[1] == 6:
        a = a[:, [0, 1, 2, 4]]
    return a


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
    a = _as_table(rows)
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
    a = _as_table(rows)
    rx, rz, mx, mz = a.T
    cx, _, cz = model.correct(mx, np.zeros_like(mx), mz)
    return FitStatistics(len(a), _rms(mx - rx), _rms(mz - rz), _rms(cx - rx), _rms(cz - rz),
                         float(np.max(np.abs(cx - rx))), float(np.max(np.abs(cz - rz))))



# --------------------------------------------------------------------------
# Measurement files

_NAME_FIELD = re.compile(r'^(-?)([0-9]+)(?:[-.]([0-9]+))?$')
_NAME_EXTENSIONS = ('.csv', '.tsv', '.txt')


def parse_measurement_name(name):
    """Real (x, z) of a measurement file from its name (rule in the module docstring).

    Parameters
    ----------
    name : str
        ``<xReal>_<zReal>``, optionally with a directory and a ``.csv``,
        ``.tsv`` or ``.txt`` extension: ``'1-2_2'``, ``'data/-1-2_2.csv'``.

    Returns
    -------
    (float, float)
        ``parse_measurement_name('1-2_2') == (1.2, 2.0)``,
        ``parse_measurement_name('-1-2_2') == (-1.2, 2.0)``.

    Raises
    ------
    ValueError
        If the name does not follow the rule.
    """
    base = os.path.basename(os.fspath(name))
    stem, ext = os.path.splitext(base)
    if ext.lower() not in _NAME_EXTENSIONS:
        stem = base
    fields = stem.split('_')
    if len(fields) != 2:
        raise ValueError('measurement name %r: expected <xReal>_<zReal> with "-" as the '
                         'decimal point, e.g. "1-2_2" or "-1-2_2"' % (name,))
    values = []
    for field in fields:
        m = _NAME_FIELD.match(field)
        if m is None:
            raise ValueError('measurement name %r: field %r is not [-]digits[-digits] '
                             '(e.g. "1-2" = 1.2, "-1-2" = -1.2)' % (name, field))
        sign, whole, frac = m.groups()
        values.append(float('%s%s.%s' % (sign, whole, frac or '0')))
    return values[0], values[1]


def _format_real(v):
    """Decimal text of a real position for file names and rows: 1.2, 2, -0.5."""
    v = float(v)
    if not math.isfinite(v):
        raise ValueError('measurement position must be finite, got %r' % v)
    text = ('%.6f' % v).rstrip('0').rstrip('.')
    return '0' if text in ('-0', '') else text


def measurement_name(x_real, z_real):
    """File name stem for a position: ``measurement_name(1.2, 2) == '1-2_2'``.

    Negative values get a leading minus sign (``'-1-2_2'``); at most 6
    decimals (micrometres).  Inverse of :func:`parse_measurement_name`.
    """
    return '_'.join(_format_real(v).replace('.', '-') for v in (x_real, z_real))


def write_measurement_file(path, x_real, z_real, xs, zs):
    """Write one measurement file (thesis Figure 9.15) from the raw readings.

    Parameters
    ----------
    path : str or os.PathLike
        Output file, written as given (the thesis appends ``.csv`` to
        :func:`measurement_name`).
    x_real, z_real : float
        Where the marker really is (m).
    xs, zs : array_like, shape (N,)
        The N >= 2 readings of x and z (m); the row holds their mean and
        sample standard deviation (``statistics.stdev``, ddof = 1).

    Returns
    -------
    MeasurementRow
        The row written.
    """
    xs = np.asarray(xs, dtype=float).ravel()
    zs = np.asarray(zs, dtype=float).ravel()
    for name, v in (('xs', xs), ('zs', zs)):
        if v.size < 2:
            raise ValueError('write_measurement_file: %s needs at least 2 readings for a '
                             'standard deviation, got %d' % (name, v.size))
        if not np.all(np.isfinite(v)):
            raise ValueError('write_measurement_file: %s contains NaN or inf' % name)
    row = MeasurementRow(float(_format_real(x_real)), float(_format_real(z_real)),
                         float(np.mean(xs)), float(np.std(xs, ddof=1)),
                         float(np.mean(zs)), float(np.std(zs, ddof=1)))
    with open(os.fspath(path), 'w') as f:
        f.write('xReal\tzReal\tx\t\tz\t\n')
        f.write('\t\tmean\tstdev\tmean\tstdev\n')
        f.write('\t'.join([_format_real(x_real), _format_real(z_real)]
                          + [repr(v) for v in row[2:]]) + '\n')
    return row


def _is_header(tokens):
    return bool(tokens) and tokens[0].lower() in ('xreal', 'mean', 'real_x')


def read_measurement_file(path):
    """Read one measurement file (thesis Figure 9.15).

    Parameters
    ----------
    path : str or os.PathLike
        Tab- (or space-) separated file: the two header lines, then one row
        ``xReal zReal x_mean x_stdev z_mean z_stdev``.

    Returns
    -------
    MeasurementRow

    Raises
    ------
    ValueError
        Naming the file and line if it holds anything else than the header
        and exactly one row of 6 numbers.
    """
    path = os.fspath(path)
    rows = []
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            tokens = line.split()
            if not tokens or _is_header(tokens):
                continue
            if len(tokens) != 6:
                raise ValueError('%s:%d: expected 6 values (xReal zReal x_mean x_stdev z_mean '
                                 'z_stdev), got %d: %r' % (path, lineno, len(tokens), line.rstrip()))
            try:
                rows.append(MeasurementRow(*[float(t) for t in tokens]))
            except ValueError:
                raise ValueError('%s:%d: not numbers: %r' % (path, lineno, line.rstrip()))
    if len(rows) != 1:
        raise ValueError('%s: expected exactly one measurement row, found %d' % (path, len(rows)))
    return rows[0]


def read_measurement_dir(directory, check_names=True):
    """Read every ``*.csv`` measurement file of a directory (sorted by x_real, z_real).

    Parameters
    ----------
    directory : str or os.PathLike
    check_names : bool, optional
        Check that the (xReal, zReal) of each row agrees with its file name
        (to 1e-9 m).

    Returns
    -------
    list of MeasurementRow
    """
    directory = os.fspath(directory)
    rows = []
    for name in sorted(os.listdir(directory)):
        if not name.lower().endswith('.csv'):
            continue
        path = os.path.join(directory, name)
        row = read_measurement_file(path)
        if check_names:
            xn, zn = parse_measurement_name(name)
            if abs(xn - row.x_real) > 1e-9 or abs(zn - row.z_real) > 1e-9:
                raise ValueError('%s: the row says (%g, %g) but the name says (%g, %g)'
                                 % (path, row.x_real, row.z_real, xn, zn))
        rows.append(row)
    rows.sort(key=lambda r: (r.x_real, r.z_real))
    return rows


def read_calibration_table(path):
    """Read a calibration table (thesis Figure 9.17): rows real_x real_z meas_x meas_z.

    Lines starting with ``#`` and a header line starting with ``real_x`` or
    ``Xreal`` are skipped.

    Returns
    -------
    ndarray, shape (N, 4)
    """
    path = os.fspath(path)
    rows = []
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            tokens = line.split('#', 1)[0].split()
            if not tokens or _is_header(tokens):
                continue
            try:
                values = [float(t) for t in tokens]
            except ValueError:
                raise ValueError('%s:%d: not numbers: %r' % (path, lineno, line.rstrip()))
            if len(values) != 4:
                raise ValueError('%s:%d: expected 4 values (real_x real_z meas_x meas_z), '
                                 'got %d' % (path, lineno, len(values)))
            rows.append(values)
    return np.array(rows, dtype=float).reshape(-1, 4)


def write_calibration_table(path, rows):
    """Write rows (real_x real_z meas_x meas_z, or MeasurementRows) as a TSV table."""
    a = _as_table(rows)
    with open(os.fspath(path), 'w') as f:
        f.write('real_x\treal_z\tmeas_x\tmeas_z\n')
        for r in a:
            f.write('\t'.join(repr(float(v)) for v in r) + '\n')
