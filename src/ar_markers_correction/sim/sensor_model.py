"""Measurement model of the simulated camera: the RealSense bias and noise the thesis measured.

The thesis' correction surfaces (SPEC, ``poly23``) map a MEASURED optical ``(x, z)`` to the
TRUE one::

    x_true = poly23(poly_x, x_meas, z_meas)
    z_true = poly23(poly_z, x_meas, z_meas)
    y_true = y_meas

(:func:`apply_correction`).  The simulator's bias is the inverse map
(:func:`invert_correction`, Newton iterations on the 2x2 system, per detection), so that
correcting a simulated noiseless measurement with the thesis polynomials gives back the
truth.  Its Gaussian noise has the thesis' standard-deviation model (``poly2``) on the
measured ``x, y, z`` (:func:`sigma_model`)::

    sigma_x = poly2(sigma_x_poly2, |x|),  sigma_y = sigma_y_m,
    sigma_z = poly2(sigma_z_poly2, |z|),  poly2(p, v) = p0 v^2 + p1 v + p2

evaluated at the TRUE ``|x|, |z|`` and clamped below at ``sigma_floor_m``.  The
coefficients come from a :class:`~ar_markers_correction.sim.world.NoiseModel`.

ROS-free, numpy only; nothing here draws random numbers.
"""

import numpy as np

from ar_markers_correction.core.calibration_model import poly2, poly23

__all__ = ['poly23_gradient', 'apply_correction', 'invert_correction', 'sigma_model']


def poly23_gradient(p, x, y):
    """Partial derivatives of ``poly23(p, x, y)``.

    ``d/dx = p1 + 2 p3 x + p4 y + 2 p6 x y + p7 y^2``,
    ``d/dy = p2 + p4 x + 2 p5 y + p6 x^2 + 2 p7 x y + 3 p8 y^2``.

    Parameters
    ----------
    p : array_like, shape (9,)
    x, y : float or ndarray

    Returns
    -------
    (dfdx, dfdy) : tuple of float or ndarray, shaped like ``x``.
    """
    p = np.asarray(p, dtype=float)
    dfdx = p[1] + 2.0 * p[3] * x + p[4] * y + 2.0 * p[6] * x * y + p[7] * y * y
    dfdy = (p[2] + p[4] * x + 2.0 * p[5] * y + p[6] * x * x + 2.0 * p[7] * x * y
            + 3.0 * p[8] * y * y)
    return dfdx, dfdy


def apply_correction(poly_x, poly_z, x, z):
    """The thesis' correction: measured optical ``(x, z)`` -> true ``(x, z)``.

    Parameters
    ----------
    poly_x, poly_z : array_like, shape (9,)
    x, z : float or ndarray

    Returns
    -------
    (x_true, z_true)
    """
    return poly23(poly_x, x, z), poly23(poly_z, x, z)


def invert_correction(poly_x, poly_z, x_true, z_true, tol=1e-12, max_iter=50):
    """Measured ``(x, z)`` whose thesis correction is ``(x_true, z_true)``.

    Solves ``poly23(poly_x, x, z) = x_true, poly23(poly_z, x, z) = z_true`` by Newton
    iterations on the 2x2 system, element by element, starting from the truth.

    Parameters
    ----------
    poly_x, poly_z : array_like, shape (9,)
        Correction surfaces, measured -> true (SPEC order).
    x_true, z_true : float or ndarray
        True optical coordinates, m.
    tol : float
        Stop when every residual is below ``tol`` (m).
    max_iter : int

    Returns
    -------
    (x_meas, z_meas) : ndarray, shaped like the broadcast inputs.

    Raises
    ------
    ArithmeticError
        If the iteration does not converge (outside the region where the surfaces are
        invertible).
    """
    xt = np.asarray(x_true, dtype=float)
    zt = np.asarray(z_true, dtype=float)
    xt, zt = np.broadcast_arrays(xt, zt)
    x = xt.copy()
    z = zt.copy()
    for _ in range(max_iter):
        fx = poly23(poly_x, x, z) - xt
        fz = poly23(poly_z, x, z) - zt
        if x.size == 0 or max(np.max(np.abs(fx)), np.max(np.abs(fz))) < tol:
            return x, z
        a, b = poly23_gradient(poly_x, x, z)
        c, d = poly23_gradient(poly_z, x, z)
        det = a * d - b * c
        x = x - (d * fx - b * fz) / det
        z = z - (a * fz - c * fx) / det
    fx = poly23(poly_x, x, z) - xt
    fz = poly23(poly_z, x, z) - zt
    worst = max(np.max(np.abs(fx)), np.max(np.abs(fz)))
    if not worst < max(tol, 1e-10):
        raise ArithmeticError('invert_correction: no convergence after %d iterations '
                              '(residual %.3g m)' % (max_iter, worst))
    return x, z


def sigma_model(noise, xyz):
    """Standard deviation of the measured optical coordinates (thesis' poly2 model).

    Parameters
    ----------
    noise : NoiseModel
    xyz : ndarray, shape (N, 3)
        Optical positions where the model is evaluated (the true ones), m.

    Returns
    -------
    ndarray, shape (N, 3)
        ``[sigma_x, sigma_y, sigma_z]`` per row, each clamped at ``noise.sigma_floor``.
    """
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    sx = poly2(noise.sigma_x_poly2, np.abs(xyz[:, 0]))
    sz = poly2(noise.sigma_z_poly2, np.abs(xyz[:, 2]))
    sy = np.full(len(xyz), noise.sigma_y)
    return np.maximum(np.column_stack([sx, sy, sz]), noise.sigma_floor)
