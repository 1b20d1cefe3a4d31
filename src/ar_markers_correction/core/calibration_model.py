"""Camera calibration model: bias-correction surfaces and std-dev curves.

ROS-free (numpy and PyYAML only).  This module holds the two polynomial families of the
thesis (§9.6.3 and §9.7) and the :class:`CalibrationModel` that applies them to a marker seen
in the camera optical frame.  The least-squares fitters that produce them are in
:mod:`ar_markers_correction.calibration.fit`, the measurement files in
:mod:`ar_markers_correction.calibration.measurement_files`.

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
"""

import collections
import collections.abc
import math
import numbers
import os

import numpy as np
import yaml

__all__ = [
    'poly23', 'poly23_terms', 'poly2', 'poly2_terms', 'CalibrationModel',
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
            '# ar_markers_correction camera calibration (see core/calibration_model.py).',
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
        if type(xc) is float and type(zc) is float:     # one marker: Python floats
            sx = poly2(self.polyX_dev, abs(xc))
            sz = poly2(self.polyZ_dev, abs(zc))
            # np.maximum's result: nan stays nan, else the larger
            return (sx if sx != sx or sx >= self.sigma_floor else float(self.sigma_floor),
                    self.sigma_y,
                    sz if sz != sz or sz >= self.sigma_floor else float(self.sigma_floor))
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
