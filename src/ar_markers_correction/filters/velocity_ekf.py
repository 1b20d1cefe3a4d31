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

from .ekf import (ExtendedKalmanFilter, _all_finite, _as_square, _as_vector, _eye, _inv_small,
                  _quiet, _symmetrize, PREDICTION_NON_FINITE, NON_FINITE)

STATE_DIM = 3
#: The hooks :meth:`TurtlebotVelocityEkf.prediction` and ``update`` write out.
_MODEL_HOOKS = ('calculate_f', 'calculate_A', 'calculate_B', 'calculate_W', 'calculate_h',
                'calculate_H', 'residual', '_wrap_state')
#: class -> whether its hooks are all TurtlebotVelocityEkf's
_OWN_MODEL = {}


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

    def _own_model(self):
        """True while the model hooks are this class' (a subclass' own hooks take the
        generic path of :class:`ExtendedKalmanFilter`)."""
        cls = type(self)
        own = _OWN_MODEL.get(cls)
        if own is None:
            own = _OWN_MODEL[cls] = all(getattr(cls, n) is getattr(TurtlebotVelocityEkf, n)
                                        for n in _MODEL_HOOKS)
        return own

    def prediction(self, inc_t=0.0, u=None, Q=None):
        """:meth:`ExtendedKalmanFilter.prediction` with ``A = I``, ``W = t I`` written out:
        ``x`` unchanged, ``P <- P + t Q t`` (the generic products' numbers exactly)."""
        if not self._own_model():
            return ExtendedKalmanFilter.prediction(self, inc_t, u, Q)
        inc_t = float(inc_t)
        if inc_t < 0.0:
            raise ValueError('inc_t must be >= 0 s, got %r' % inc_t)
        if Q is None:
            raise ValueError('prediction needs the process noise covariance Q')
        Q = _as_square(Q, 'Q', STATE_DIM)
        with _quiet():
            P_new = _symmetrize(self.P + (Q * inc_t) * inc_t)
        if not _all_finite(P_new):
            self.counts[PREDICTION_NON_FINITE] += 1
            return False
        self.x = self.x.copy()
        self.P = P_new
        return True

    def update(self, y, R, s=None):
        """:meth:`ExtendedKalmanFilter.update` with ``H = I`` written out (the same gate,
        refusals and Joseph form; the products by ``I`` left out)."""
        if not self._own_model():
            return ExtendedKalmanFilter.update(self, y, R, s)
        y = _as_vector(y, 'y', STATE_DIM)
        R = _as_square(R, 'R', STATE_DIM)
        P = self.P
        with _quiet():
            z = self.residual(y, self.x)
            Z = _symmetrize(P + R)
            decision = self._screen(z, Z)
            if not decision.accepted:
                return self._record(decision)
            K = P.dot(_inv_small(Z))
            x_new = self._wrap_state(self.x + K.dot(z))
            I_K = _eye(STATE_DIM) - K
            P_new = _symmetrize(I_K.dot(P).dot(I_K.T) + K.dot(R).dot(K.T))
        if not _all_finite(x_new, P_new):
            return self._record(decision._replace(accepted=False, reason=NON_FINITE))
        self.x = x_new
        self.P = P_new
        return self._record(decision)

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
