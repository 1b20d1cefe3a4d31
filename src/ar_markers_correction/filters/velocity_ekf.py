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
import math

import numpy as np

from .ekf import (ACCEPTED, GATED, NON_FINITE, PREDICTION_NON_FINITE, ExtendedKalmanFilter,
                  _as_square, _as_vector, _eye)
from .float_state import FloatState, own_hooks
from .gating import GateDecision
from .mat3 import IDENTITY, add, apply, mul, propagate, symmetrize

STATE_DIM = 3
#: The hooks :meth:`TurtlebotVelocityEkf.prediction` and ``update`` write out.
_MODEL_HOOKS = ('calculate_f', 'calculate_A', 'calculate_B', 'calculate_W', 'calculate_h',
                'calculate_H', 'residual', '_wrap_state', '_screen', 'compatibilityTest',
                '_threshold', '_record')


class TurtlebotVelocityEkf(FloatState, ExtendedKalmanFilter):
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
        return own_hooks(type(self), TurtlebotVelocityEkf, _MODEL_HOOKS)

    def prediction(self, inc_t=0.0, u=None, Q=None):
        """:meth:`ExtendedKalmanFilter.prediction` with ``A = I``, ``W = t I`` written out:
        ``x`` unchanged, ``P <- P + t Q t`` (the generic products' numbers exactly)."""
        nine = type(Q) is tuple and len(Q) == 9          # the pipeline's floats, row-major
        if nine and not self._own_model():
            Q = np.array(Q, dtype=float).reshape(STATE_DIM, STATE_DIM)
        if not self._own_model():
            return ExtendedKalmanFilter.prediction(self, inc_t, u, Q)
        inc_t = float(inc_t)
        if inc_t < 0.0:
            raise ValueError('inc_t must be >= 0 s, got %r' % inc_t)
        if Q is None:
            raise ValueError('prediction needs the process noise covariance Q')
        q = Q if nine else _as_square(Q, 'Q', STATE_DIM).ravel().tolist()
        x, P = self.floats()
        if len(x) != STATE_DIM:
            return ExtendedKalmanFilter.prediction(
                self, inc_t, u, np.array(q, dtype=float).reshape(STATE_DIM, STATE_DIM))
        M = [p + (v * inc_t) * inc_t for p, v in zip(P, q)]
        P_new = tuple(symmetrize(M))
        if not all(map(math.isfinite, P_new)):
            self.counts[PREDICTION_NON_FINITE] += 1
            return False
        self.set_floats(x, P_new)
        return True

    def update(self, y, R, s=None):
        """:meth:`ExtendedKalmanFilter.update` with ``H = I`` written out in Python floats.

        The same gate (``d^2`` of ``Z = P + R``), refusals and Joseph form, to rounding; a
        case the closed forms do not settle (``Z`` not shown positive definite by its minors,
        or its determinant over- or underflowing) and a subclass with its own hooks take the
        generic path.
        """
        if not self._own_model() or self.innovation_angle is not None:
            return ExtendedKalmanFilter.update(self, y, R, s)
        yl = _floats(y, STATE_DIM) or _as_vector(y, 'y', STATE_DIM).tolist()
        r = _floats(R, STATE_DIM * STATE_DIM) or _as_square(R, 'R', STATE_DIM).ravel().tolist()
        x, P = self.floats()
        z = [a - b for a, b in zip(yl, x)]
        Z = symmetrize(add(P, r))
        thr = self._threshold(STATE_DIM)
        if not all(map(math.isfinite, z + Z)):
            return self._record(GateDecision(False, float('nan'), thr, STATE_DIM, NON_FINITE))
        Zi = _inverse_pd(Z)
        if Zi is None:
            return ExtendedKalmanFilter.update(self, y, R, s)
        d2 = _dot(z, apply(Zi, z))
        if not math.isfinite(d2):
            return self._record(GateDecision(False, d2, thr, STATE_DIM, NON_FINITE))
        accepted = bool(d2 < thr)
        decision = GateDecision(accepted, d2, thr, STATE_DIM, ACCEPTED if accepted else GATED)
        if not accepted:
            return self._record(decision)
        K = mul(P, Zi)
        x_new = add(x, apply(K, z))
        if self.normalize_angle.any():
            x_new = self._wrap_state(np.array(x_new)).tolist()
        P_new = propagate([a - k for a, k in zip(IDENTITY, K)], P, K, r)
        if not all(map(math.isfinite, x_new + list(P_new))):
            return self._record(decision._replace(accepted=False, reason=NON_FINITE))
        self.set_floats(tuple(x_new), P_new)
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


def _floats(a, n):
    """The float64 array ``a`` of ``n`` entries (a (3,) vector, a (3, 3) matrix) as a list
    of Python floats, row-major; None for anything else (the caller checks it)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.size == n and (
            a.shape == (n,) if n == STATE_DIM else a.shape == (STATE_DIM, STATE_DIM)):
        return a.ravel().tolist()
    return None


def _dot(a, b):
    """``a . b`` of two 3-vectors."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _inverse_pd(Z):
    """Inverse (row-major 9) of the symmetric 3 x 3 ``Z`` when its leading minors show it
    positive definite and its determinant is finite and non-zero; None otherwise."""
    a, b, c, d, e, f, g, h, i = Z
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    m2 = a * e - b * d
    if not (a > 0.0 and m2 > 0.0 and det > 0.0 and math.isfinite(a) and math.isfinite(m2)
            and math.isfinite(det)):
        return None
    return [A / det, (c * h - b * i) / det, (b * f - c * e) / det,
            B / det, (a * i - c * g) / det, (c * d - a * f) / det,
            C / det, (b * g - a * h) / det, (a * e - b * d) / det]
