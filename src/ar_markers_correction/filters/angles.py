"""Angle wrapping for the filter states and innovations.

The thesis wraps with ``ang + 2*pi*floor((pi - ang) / (2*pi))``, which maps
onto ``(-pi, pi]``.  This module maps onto the half-open interval
``[-pi, pi)`` instead (so ``pi`` becomes ``-pi``); both represent the same
angle, and a filter only needs *some* fixed representative.
"""
import math

import numpy as np

TWO_PI = 2.0 * np.pi
_PI = math.pi


def wrap_angle(a):
    """Wrap an angle, or every entry of an array of angles, to ``[-pi, pi)``.

    .. math:: \\operatorname{wrap}(a) = ((a + \\pi) \\bmod 2\\pi) - \\pi

    with a final guard for the rounding case where ``(a + pi) mod 2 pi``
    evaluates to exactly ``2 pi`` (e.g. ``a = -1e-17``), so the result is
    always strictly below ``pi``.

    Parameters
    ----------
    a : float or array_like, any shape
        Angle(s) in radians.  Non-finite entries stay non-finite (nan).

    Returns
    -------
    float or numpy.ndarray
        A Python float for a scalar input, otherwise a new float array of the
        same shape as ``a``, every entry in ``[-pi, pi)``.
    """
    if type(a) is float or type(a) is np.float64:
        # a scalar: the same operations in Python floats (``%`` is ``np.mod``), ~10x faster
        w = (a + _PI) % TWO_PI - _PI
        return float(w - TWO_PI if w >= _PI else w)
    arr = np.asarray(a, dtype=float)
    wrapped = np.mod(arr + np.pi, TWO_PI) - np.pi
    wrapped = np.where(wrapped >= np.pi, wrapped - TWO_PI, wrapped)
    if wrapped.ndim == 0:
        return float(wrapped)
    return wrapped
