"""Finite differences shared by the Jacobian tests (not a test module)."""
import numpy as np


def numerical_jacobian(fun, x0, eps=1e-6):
    """Central finite differences of ``fun`` (R^n -> R^m) at ``x0``: (m, n)."""
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for i in range(x0.shape[0]):
        d = np.zeros_like(x0)
        d[i] = eps
        cols.append((np.asarray(fun(x0 + d)) - np.asarray(fun(x0 - d))) / (2 * eps))
    return np.array(cols).T
