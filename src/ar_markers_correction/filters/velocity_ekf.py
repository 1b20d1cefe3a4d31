"""Velocity filter of the TurtleBot (thesis section 8.5.2).

State ``x = [vx, vy, w]`` (m/s, m/s, rad/s), constant-velocity model driven
by white noise ``n ~ N(0, Q)`` integrated over the time step ``t``; no input
(``u`` is empty):

.. math::
    f(x, u, n) = x + t\\,n, \\qquad A = \\partial f/\\partial x = I_3,
    \\qquad W = \\partial f/\\partial n = t\\,I_3

Observed directly (the ``/odomNoise`` twist):

.. math:: h(x) = H x, \\qquad H = I_3
"""
import numpy as np

from .ekf import ExtendedKalmanFilter, _eye

STATE_DIM = 3


class TurtlebotVelocityEkf(ExtendedKalmanFilter):
    """Class to estimate the Turtlebot linear and angular velocities.

    Parameters
    ----------
    x : array_like, shape (3,)
        Initial ``[vx, vy, w]``.
    P : array_like, shape (3, 3)
        Initial covariance (the node uses ``0.05 * I``).
    gate_probability : float, optional
        Chi-square gate of the twist measurement; None accepts everything.
    """

    def __init__(self, x, P, gate_probability=None):
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape[0] != STATE_DIM:
            raise ValueError('TurtlebotVelocityEkf state is [vx, vy, w]: '
                             'x must have length 3, got %d' % x.shape[0])
        ExtendedKalmanFilter.__init__(self, x, P,
                                      gate_probability=gate_probability)

    def calculate_f(self, inc_t=0.0, u=None):
        """Computes ``f(x, u) = A x + B u = x`` (no input), shape (3,)."""
        return self.calculate_A(inc_t, u).dot(self.x)

    def calculate_A(self, inc_t=0.0, u=None):
        """``A = df/dx = I``, shape (3, 3)."""
        return _eye(STATE_DIM).copy()

    def calculate_B(self, inc_t=0.0, u=None):
        """``B = df/du``: the model has no input, shape (3, 0)."""
        return np.zeros((STATE_DIM, 0))

    def calculate_W(self, inc_t=0.0, u=None):
        """``W = df/dn = t I``, shape (3, 3)."""
        return inc_t * _eye(STATE_DIM)

    def calculate_h(self, s=None):
        """``h(x) = H x``, shape (3,)."""
        return self.calculate_H(s).dot(self.x)

    def calculate_H(self, s=None):
        """``H = dh/dx = I``, shape (3, 3)."""
        return _eye(STATE_DIM).copy()
