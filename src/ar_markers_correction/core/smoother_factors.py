"""Residuals, Jacobians and the Huber loss of the smoother's two factor kinds.

Odometry: ``e = (⊖x_a ⊕ x_b) - Δ`` (heading wrapped); sighting: ``e = Rot(ψ)ᵀ (l - p) - y``.
"""
import numpy as np

from ar_markers_correction.filters.angles import wrap_angle

HUBER_K = 1.345           # Huber threshold on the whitened residual norm (95 % efficiency)


def odometry_residuals(xa, xb, inc):
    """``e = (⊖x_a ⊕ x_b) - Δ`` (yaw wrapped) and its Jacobians w.r.t. ``x_a``, ``x_b``.

    Vectorised over rows: ``xa``, ``xb``, ``inc`` (n, 3) → ``e`` (n, 3), ``Ja``, ``Jb``
    (n, 3, 3).
    """
    c, s = np.cos(xa[:, 2]), np.sin(xa[:, 2])
    dx, dy = xb[:, 0] - xa[:, 0], xb[:, 1] - xa[:, 1]
    e = np.stack([c * dx + s * dy - inc[:, 0], -s * dx + c * dy - inc[:, 1],
                  wrap_angle(xb[:, 2] - xa[:, 2] - inc[:, 2])], axis=1)
    n = len(xa)
    Ja = np.zeros((n, 3, 3))
    Jb = np.zeros((n, 3, 3))
    Ja[:, 0, 0], Ja[:, 0, 1], Ja[:, 0, 2] = -c, -s, -s * dx + c * dy
    Ja[:, 1, 0], Ja[:, 1, 1], Ja[:, 1, 2] = s, -c, -c * dx - s * dy
    Ja[:, 2, 2] = -1.0
    Jb[:, 0, 0], Jb[:, 0, 1] = c, s
    Jb[:, 1, 0], Jb[:, 1, 1] = -s, c
    Jb[:, 2, 2] = 1.0
    return e, Ja, Jb


def sighting_residuals(x, lm, y):
    """``e = Rot(ψ)ᵀ (l - p) - y`` (the EKF's ``h``) and its Jacobians w.r.t. the pose
    (n, 2, 3) and the landmark (n, 2, 2); rows vectorised."""
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    dx, dy = lm[:, 0] - x[:, 0], lm[:, 1] - x[:, 1]
    e = np.stack([c * dx + s * dy - y[:, 0], -s * dx + c * dy - y[:, 1]], axis=1)
    n = len(x)
    Jx = np.zeros((n, 2, 3))
    Jl = np.zeros((n, 2, 2))
    Jx[:, 0, 0], Jx[:, 0, 1], Jx[:, 0, 2] = -c, -s, -s * dx + c * dy
    Jx[:, 1, 0], Jx[:, 1, 1], Jx[:, 1, 2] = s, -c, -c * dx - s * dy
    Jl[:, 0, 0], Jl[:, 0, 1] = c, s
    Jl[:, 1, 0], Jl[:, 1, 1] = -s, c
    return e, Jx, Jl


def quadratic_form(e, info):
    return np.einsum('ni,nij,nj->n', e, info, e)


def huber_weights(d, k=HUBER_K):
    """IRLS weights of the whitened residual norms ``d``: 1 inside ``k``, ``k/d`` outside."""
    d = np.asarray(d, dtype=float)
    return np.where(d <= k, 1.0, k / np.maximum(d, 1e-300))


def huber_cost(d, k=HUBER_K):
    """Σ ρ(d): ``d²/2`` inside ``k``, ``k d - k²/2`` outside."""
    d = np.asarray(d, dtype=float)
    return float(np.sum(np.where(d <= k, 0.5 * d * d, k * d - 0.5 * k * k)))
