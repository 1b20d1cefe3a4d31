"""Integration of the filtered velocities between two landmark updates
(thesis section 8.5.3).

State ``x = [dx, dy, dpsi]``: the pose increment since the last reset,
expressed in the robot frame at that reset.  Input ``u = [vx, vy, w]`` (the
velocity filter's state), noise ``n`` on ``u`` entering as an acceleration
over the step ``t`` (covariance ``Q``: the node passes the velocity filter's
covariance).  With ``c = cos(dpsi)``, ``s = sin(dpsi)``:

.. math::
    f(x, u, n) = x + B\\,(u + \\tfrac{t}{2} n), \\qquad
    B = \\partial f/\\partial u =
    \\begin{bmatrix} c t & -s t & 0 \\\\ s t & c t & 0 \\\\ 0 & 0 & t \\end{bmatrix}

.. math::
    W = \\partial f/\\partial n = \\tfrac{t}{2} B, \\qquad
    A = \\partial f/\\partial x =
    \\begin{bmatrix} 1 & 0 & -t (s v_x + c v_y) \\\\
                     0 & 1 & t (c v_x - s v_y) \\\\ 0 & 0 & 1 \\end{bmatrix}

Decision on ``A``: the thesis (section 8.5.3.2 and its listing) uses
``A = I``.  That ignores that ``B`` depends on ``dpsi``, i.e. that the
uncertainty of the heading increment rotates the next position increment;
with ``A = I`` the position part of ``P`` grows too slowly during turns.
This module uses the true Jacobian above (it equals ``I`` only when ``u`` has
no linear velocity or ``t = 0``).  ``W = B t / 2`` is kept as the thesis and
the SPEC state it: it is the exact ``df/dn`` of the thesis' noise model.
"""
import collections
import copy
import math

import numpy as np

from .angles import wrap_angle
from .ekf import ExtendedKalmanFilter, PREDICTION_NON_FINITE, _as_square
from .float_state import FloatState, own_hooks
from .mat3 import sandwich_rot, sandwich_shear, symmetric_sum

STATE_DIM = 3
#: The hooks :meth:`VelocityIntegrator.prediction` writes out.
_MODEL_HOOKS = ('calculate_f', 'calculate_A', 'calculate_B', 'calculate_W', '_wrap_state',
                '_input')
#: Initial (and reset) covariance of the increment, as in the thesis.
DEFAULT_P0_SCALE = 0.001


class VelocityIntegrator(FloatState, ExtendedKalmanFilter):
    """Class to integrate the Turtlebot velocities between two time steps.

    Parameters
    ----------
    P0 : array_like, shape (3, 3), optional
        Covariance at start and after :meth:`reset`; default ``0.001 * I``.
        The state starts (and resets) at ``[0, 0, 0]``.
    """

    def __init__(self, P0=None):
        if P0 is None:
            P0 = DEFAULT_P0_SCALE * np.eye(STATE_DIM)
        ExtendedKalmanFilter.__init__(self, np.zeros(STATE_DIM), P0,
                                      normalize_angle=[False, False, True])
        self.P0 = self.get_P()

    def reset(self):
        """Start a new increment: ``x = 0``, ``P = P0``."""
        self.x = np.zeros(STATE_DIM)
        self.P = np.copy(self.P0)

    def clone(self):
        """An independent copy (what :func:`core.rewind.clone` takes): the state tuples
        shared (immutable), the arrays and containers copied; a subclass: ``deepcopy``."""
        if type(self) is not VelocityIntegrator:
            return copy.deepcopy(self)
        out = object.__new__(VelocityIntegrator)
        d = dict(self.__dict__)
        d['counts'] = collections.Counter(self.counts)
        d['gate_log'] = copy.copy(self.gate_log)
        for k in ('_xa', '_Pa'):
            if d.get(k) is not None:
                d[k] = np.array(d[k], dtype=float)
        out.__dict__ = d
        return out

    def _own_model(self):
        """True while the model hooks are this class' (a subclass' own hooks take the
        generic path of :class:`ExtendedKalmanFilter`)."""
        return own_hooks(type(self), VelocityIntegrator, _MODEL_HOOKS)

    def prediction(self, inc_t=0.0, u=None, Q=None):
        """:meth:`ExtendedKalmanFilter.prediction` of this model in Python floats.

        The same ``f``, ``A``, ``W`` (module docstring), ``A P A^T + W Q W^T``, checks and
        refusal, to rounding (3 x 3 products summed in order, not by BLAS); a subclass with
        its own model hooks takes the generic path.
        """
        if not self._own_model() or len(self.floats()[0]) != STATE_DIM:
            return ExtendedKalmanFilter.prediction(self, inc_t, u, Q)
        if Q is None:
            raise ValueError('prediction needs the process noise covariance Q')
        return self.prediction_floats(inc_t, self._input(u).tolist(),
                                      _as_square(Q, 'Q', STATE_DIM).ravel().tolist())

    def prediction_floats(self, inc_t, u, Q):
        """:meth:`prediction` with ``u`` (3 floats) and ``Q`` (9 floats, row-major) as
        Python numbers (the pipeline's per-piece call); a subclass with its own model hooks
        gets its :meth:`prediction` called with arrays."""
        if not self._own_model():
            return self.prediction(inc_t, np.array(u, dtype=float),
                                   np.array(Q, dtype=float).reshape(STATE_DIM, STATE_DIM))
        t = float(inc_t)
        if t < 0.0:
            raise ValueError('inc_t must be >= 0 s, got %r' % t)
        vx, vy, w = u
        (dx, dy, psi), P = self.floats()
        c, s = math.cos(psi), math.sin(psi)
        ct, st, h = c * t, s * t, 0.5 * t
        x_new = (dx + (ct * vx - st * vy), dy + (st * vx + ct * vy), wrap_angle(psi + t * w))
        # A = [[1, 0, a], [0, 1, b], [0, 0, 1]], W = [[ct h, -st h, 0], [st h, ct h, 0],
        # [0, 0, t h]]: mat3.propagate(A, P, W, Q) without its products by 0 and 1
        P_new = symmetric_sum(sandwich_shear(-t * (s * vx + c * vy), t * (c * vx - s * vy), P),
                              sandwich_rot(ct * h, st * h, t * h, Q))
        if not all(map(math.isfinite, x_new + P_new)):
            self.counts[PREDICTION_NON_FINITE] += 1
            return False
        self.set_floats(x_new, P_new)
        return True

    @staticmethod
    def _input(u):
        """``u`` as a float vector ``[vx, vy, w]``."""
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.shape[0] != STATE_DIM:
            raise ValueError('VelocityIntegrator input is [vx, vy, w]: '
                             'u must have length 3, got %d' % u.shape[0])
        return u

    def calculate_f(self, inc_t=0.0, u=None):
        """Computes ``f(x, u) = x + B u``, shape (3,)."""
        return self.x + self.calculate_B(inc_t, u).dot(self._input(u))

    def calculate_A(self, inc_t=0.0, u=None):
        """``A = df/dx`` (true Jacobian, see the module docstring), (3, 3)."""
        vx, vy, _ = self._input(u)
        c, s = np.cos(self.x[2]), np.sin(self.x[2])
        return np.array([[1.0, 0.0, -inc_t * (s * vx + c * vy)],
                         [0.0, 1.0, inc_t * (c * vx - s * vy)],
                         [0.0, 0.0, 1.0]])

    def calculate_B(self, inc_t=0.0, u=None):
        """``B = df/du``, shape (3, 3)."""
        ct = np.cos(self.x[2]) * inc_t
        st = np.sin(self.x[2]) * inc_t
        return np.array([[ct, -st, 0.0],
                         [st, ct, 0.0],
                         [0.0, 0.0, inc_t]])

    def calculate_W(self, inc_t=0.0, u=None):
        """``W = df/dn = B t / 2``, shape (3, 3)."""
        return self.calculate_B(inc_t, u) * (0.5 * inc_t)
