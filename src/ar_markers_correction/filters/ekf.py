"""Generic extended Kalman filter (thesis section 8.5.1), ROS-free.

Subclasses fill in the model hooks ``calculate_f, calculate_A, calculate_B,
calculate_W`` (motion) and ``calculate_h, calculate_H`` (observation), with
the thesis' signatures ``(self, inc_t=0.0, u=None)`` and ``(self, s=None)``.

Prediction (``x`` is the state, ``u`` the input, ``n ~ N(0, Q)`` the process
noise):

.. math::
    x \\leftarrow f(x, u), \\qquad
    P \\leftarrow A P A^T + W Q W^T, \\qquad
    A = \\partial f / \\partial x, \\; W = \\partial f / \\partial n

Update with measurement ``y ~ N(h(x), R)``:

.. math::
    z = y - h(x), \\quad Z = H P H^T + R, \\quad K = P H^T Z^{-1}

and, if ``compatibilityTest(z, Z)`` accepts,

.. math::
    x \\leftarrow x + K z, \\qquad
    P \\leftarrow (I - K H) P (I - K H)^T + K R K^T

(Joseph form; in exact arithmetic it equals the thesis' ``P - K Z K^T``, but it
stays symmetric positive semi-definite under rounding and for a sub-optimal
``K``).

Differences from the thesis' listing, all deliberate:

* ``A`` and ``W`` are evaluated at the state *before* ``x`` is replaced by
  ``f(x, u)`` (the thesis computes ``x = f`` first, which evaluates the
  Jacobians at the wrong point for any model whose Jacobian depends on ``x``).
* Entries flagged in ``normalize_angle`` are wrapped to ``[-pi, pi)`` whenever
  they enter the state, and the innovation goes through the :meth:`residual`
  hook (which wraps the entries flagged in ``innovation_angle``).
* ``P`` is kept exactly symmetric (``(P + P^T) / 2`` after every change).
* A prediction or update whose input or result is not finite, or whose ``Z``
  is not positive definite, is refused: the state is left unchanged, the
  refusal is counted in :attr:`counts` and reported in the returned
  :class:`~.gating.GateDecision`.
"""
import collections
import math

import numpy as np

from .angles import wrap_angle
from .gating import GateDecision, chi2_threshold

ACCEPTED = 'accepted'
GATED = 'gated'
NON_FINITE = 'non_finite'
SINGULAR = 'singular'
PREDICTION_NON_FINITE = 'prediction_non_finite'


try:                                  # numpy < 2: the error state as one C object
    from numpy.core.umath import geterrobj as _geterrobj, seterrobj as _seterrobj
    _QUIET_MASK = ~((7 << 3) | (7 << 9))  # overflow and invalid: 'ignore' (0)
except ImportError:                   # pragma: no cover - numpy 2
    _geterrobj = _seterrobj = None


class _QuietFloats(object):
    """``np.errstate(over='ignore', invalid='ignore')`` at the cost of two C calls.

    numpy < 2 keeps the (thread-local) error state in one object, ``umath.geterrobj()``;
    this context clears the overflow and invalid bits of its mask and restores the object
    on exit, the same as ``np.errstate`` without its ``np.seterr`` calls (on numpy 2 it
    is ``np.errstate``). One instance per use: it must not be nested.
    """

    __slots__ = ('_old', '_errstate')

    def __enter__(self):
        if _geterrobj is None:
            self._errstate = np.errstate(over='ignore', invalid='ignore')
            self._errstate.__enter__()
            return self
        old = _geterrobj()
        self._old = old
        _seterrobj([old[0], old[1] & _QUIET_MASK, old[2]])
        return self

    def __exit__(self, *exc):
        if _geterrobj is None:
            return self._errstate.__exit__(*exc)
        _seterrobj(self._old)
        return False


def _quiet():
    """Context silencing overflow/invalid warnings: such results are
    expected on refused steps, where they are detected and reported.  (A new
    context per use: one instance must not be nested.)"""
    return _QuietFloats()


def _all_finite(*arrays):
    """True when every entry of every array is finite."""
    with _QuietFloats():
        for a in arrays:
            # a finite sum has finite terms (one reduction); else look at each entry (the
            # sum of finite entries can overflow)
            if not math.isfinite(np.add.reduce(a, axis=None)) and not np.isfinite(a).all():
                return False
    return True


_IDENTITY = {}
#: ``normalize_angle`` mask (its bytes) -> indices of its angles
_ANGLE_INDEX = {}


def _eye(n):
    """The (n, n) identity, shared and read-only (copy it to change it)."""
    eye = _IDENTITY.get(n)
    if eye is None:
        eye = np.eye(n)
        eye.setflags(write=False)
        _IDENTITY[n] = eye
    return eye


def _inv_small(Z):
    """Inverse of a square matrix; closed form (adjugate / determinant) up to 3 x 3.

    For the innovation covariances of the filters (2 x 2, 3 x 3), where LAPACK's call
    overhead is many times the arithmetic. When the determinant is zero or not finite
    (over- or underflow of an extreme scale) and for larger matrices: ``np.linalg.inv``
    (``np.linalg.LinAlgError`` for a singular matrix).
    """
    m = Z.shape[0]
    if m == 2:
        (a, b), (c, d) = Z.tolist()
        det = a * d - b * c
        if det != 0.0 and math.isfinite(det):
            return np.array([[d / det, -b / det], [-c / det, a / det]])
    elif m == 3:
        (a, b, c), (d, e, f), (g, h, i) = Z.tolist()
        A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
        det = a * A + b * B + c * C
        if det != 0.0 and math.isfinite(det):
            return np.array([[A, c * h - b * i, b * f - c * e],
                             [B, a * i - c * g, c * d - a * f],
                             [C, b * g - a * h, a * e - b * d]]) / det
    return np.linalg.inv(Z)


def _positive_definite(Z):
    """True when the symmetric ``Z`` is positive definite, as ``np.linalg.cholesky``
    succeeding says; up to 3 x 3 finite positive leading minors say so at once (other
    cases are left to ``cholesky``)."""
    m = Z.shape[0]
    if m <= 3:
        v = Z.tolist()
        minors = [v[0][0]]
        if m >= 2:
            minors.append(v[0][0] * v[1][1] - v[0][1] * v[1][0])
        if m == 3:
            minors.append(v[0][0] * (v[1][1] * v[2][2] - v[1][2] * v[2][1])
                          - v[0][1] * (v[1][0] * v[2][2] - v[1][2] * v[2][0])
                          + v[0][2] * (v[1][0] * v[2][1] - v[1][1] * v[2][0]))
        if all(x > 0.0 and math.isfinite(x) for x in minors):
            return True
    try:
        np.linalg.cholesky(Z)
    except np.linalg.LinAlgError:
        return False
    return True


def _as_vector(value, name, length=None):
    """Return ``value`` as a new 1-D float array, checking its length."""
    v = np.array(value, dtype=float)
    if v.ndim == 0:
        v = v.reshape(1)
    if v.ndim != 1:
        raise ValueError('%s must be a vector, got an array of shape %s'
                         % (name, v.shape))
    if length is not None and v.shape[0] != length:
        raise ValueError('%s must have length %d, got %d'
                         % (name, length, v.shape[0]))
    return v


def _as_square(value, name, size):
    """Return ``value`` as a new (size, size) float array."""
    m = np.array(value, dtype=float)
    if m.ndim == 0 and size == 1:
        m = m.reshape(1, 1)
    if m.shape != (size, size):
        raise ValueError('%s must have shape (%d, %d), got %s'
                         % (name, size, size, m.shape))
    return m


def _symmetrize(m):
    """``(m + m^T) / 2``: exactly symmetric."""
    return 0.5 * (m + m.T)


class ExtendedKalmanFilter(object):
    """Generic extended Kalman filter.

    Parameters
    ----------
    x : array_like, shape (n,)
        Initial state mean (copied).
    P : array_like, shape (n, n)
        Initial state covariance (copied and symmetrized).
    normalize_angle : sequence of bool, length n, optional
        ``True`` for the state entries that are angles, wrapped to
        ``[-pi, pi)`` whenever they enter the state.  Default: none.
    gate_probability : float in (0, 1), optional
        Probability of the chi-square gate of :meth:`compatibilityTest`.
        ``None`` (default) accepts every innovation, but still records its
        squared Mahalanobis distance.

    Attributes
    ----------
    x : numpy.ndarray, shape (n,)
        State mean.
    P : numpy.ndarray, shape (n, n)
        State covariance.
    normalize_angle : numpy.ndarray of bool, shape (n,)
        Angle mask of the state.
    innovation_angle : numpy.ndarray of bool, shape (m,), or None
        Angle mask of the innovation used by the default :meth:`residual`
        (class attribute, ``None``: no angle in the measurement).
    last_gate : GateDecision or None
        Decision of the most recent update.
    gate_log : collections.deque of GateDecision
        The last :attr:`GATE_LOG_SIZE` decisions.
    counts : collections.Counter
        Number of updates per ``reason`` (``'accepted'``, ``'gated'``,
        ``'non_finite'``, ``'singular'``), plus ``'prediction_non_finite'``
        for refused predictions.
    """

    #: Number of recent update decisions kept in :attr:`gate_log`.
    GATE_LOG_SIZE = 200

    innovation_angle = None

    def __init__(self, x, P, normalize_angle=None, gate_probability=None):
        x = _as_vector(x, 'x')
        n = x.shape[0]
        P = _as_square(P, 'P', n)
        if not _all_finite(x, P):
            raise ValueError('x and P must be finite')
        self.x = x
        self.P = np.ascontiguousarray(_symmetrize(P))
        if normalize_angle is None:
            self.normalize_angle = np.zeros(n, dtype=bool)
        else:
            mask = np.array(normalize_angle, dtype=bool).reshape(-1)
            if mask.shape[0] != n:
                raise ValueError('normalize_angle must have length %d (len(x)), '
                                 'got %d' % (n, mask.shape[0]))
            self.normalize_angle = mask
        if gate_probability is not None:
            chi2_threshold(gate_probability, 1)  # validates the probability
        self.gate_probability = gate_probability
        self.last_gate = None
        self.gate_log = collections.deque(maxlen=self.GATE_LOG_SIZE)
        self.counts = collections.Counter()
        self._wrap_state(self.x)

    # ------------------------------------------------------------------ access
    def get_x(self):
        """Copy of the state mean, shape (n,)."""
        return np.copy(self.x)

    def get_P(self):
        """Copy of the state covariance, shape (n, n)."""
        return np.copy(self.P)

    # ------------------------------------------------------------------ helpers
    def _wrap_state(self, x):
        """Wrap, in place, the entries of ``x`` flagged in ``normalize_angle``."""
        mask = np.asarray(self.normalize_angle, dtype=bool)
        key = mask.tobytes()
        index = _ANGLE_INDEX.get(key)
        if index is None:
            index = _ANGLE_INDEX[key] = np.flatnonzero(mask).tolist()
        for i in index:                 # one Python float each: wrap_angle's fast path
            x[i] = wrap_angle(float(x[i]))
        return x

    def _record(self, decision):
        """Store ``decision`` as the last one, log it and count its reason."""
        self.last_gate = decision
        self.gate_log.append(decision)
        self.counts[decision.reason] += 1
        return decision

    def _threshold(self, dof):
        """Chi-square gate for ``dof`` degrees of freedom (inf: no gate)."""
        if self.gate_probability is None:
            return float('inf')
        return chi2_threshold(self.gate_probability, dof)

    def _screen(self, z, Z):
        """Checks shared by every update before the gain is computed.

        Returns a refusing :class:`GateDecision` when ``z`` or ``Z`` is not
        finite, when ``Z`` is not positive definite, or when
        :meth:`compatibilityTest` rejects ``z``; otherwise returns the
        accepting decision of the compatibility test.
        """
        dof = int(z.shape[0])
        thr = self._threshold(dof)
        nan = float('nan')
        if not _all_finite(z, Z):
            return GateDecision(False, nan, thr, dof, NON_FINITE)
        if not _positive_definite(Z):
            return GateDecision(False, nan, thr, dof, SINGULAR)
        self.last_gate = None
        accepted = bool(self.compatibilityTest(z, Z))
        decision = self.last_gate
        if decision is None:  # an overriding compatibilityTest did not record
            d2 = float(z.dot(_inv_small(Z).dot(z)))
            decision = GateDecision(accepted, d2, thr, dof,
                                    ACCEPTED if accepted else GATED)
        elif decision.accepted != accepted:
            decision = decision._replace(accepted=accepted,
                                         reason=ACCEPTED if accepted else GATED)
        return decision

    # ------------------------------------------------------------------ filter
    def prediction(self, inc_t=0.0, u=None, Q=None):
        """Propagate the state through the motion model.

        .. math:: x \\leftarrow f(x, u), \\qquad P \\leftarrow A P A^T + W Q W^T

        ``A = calculate_A`` and ``W = calculate_W`` are evaluated at the
        state before the prediction.

        Parameters
        ----------
        inc_t : float
            Time step ``t`` in seconds, ``>= 0``.
        u : array_like, shape (p,), optional
            Input of the motion model (model-specific; may be None).
        Q : array_like, shape (q, q)
            Covariance of the process noise ``n`` (``W`` has shape (n, q)).

        Returns
        -------
        bool
            True when applied; False when the result was not finite (the
            state is then unchanged and ``counts['prediction_non_finite']``
            is incremented).

        Raises
        ------
        ValueError
            If ``inc_t`` is negative or ``Q`` is missing or mis-shaped.
        """
        inc_t = float(inc_t)
        if inc_t < 0.0:
            raise ValueError('inc_t must be >= 0 s, got %r' % inc_t)
        if Q is None:
            raise ValueError('prediction needs the process noise covariance Q')
        A = np.asarray(self.calculate_A(inc_t, u), dtype=float)
        W = np.asarray(self.calculate_W(inc_t, u), dtype=float)
        Q = _as_square(Q, 'Q', W.shape[1])
        with _quiet():
            x_new = np.array(self.calculate_f(inc_t, u), dtype=float).reshape(-1)
            self._wrap_state(x_new)
            P_new = _symmetrize(A.dot(self.P).dot(A.T) + W.dot(Q).dot(W.T))
        if not _all_finite(x_new, P_new):
            self.counts[PREDICTION_NON_FINITE] += 1
            return False
        self.x = x_new
        self.P = P_new
        return True

    def residual(self, y, h):
        """Innovation ``z = y - h``, angle entries wrapped to ``[-pi, pi)``.

        Override for other measurement spaces; the default wraps the entries
        flagged in :attr:`innovation_angle` (if set).

        Parameters
        ----------
        y : numpy.ndarray, shape (m,)
            Measurement.
        h : numpy.ndarray, shape (m,)
            Predicted measurement ``h(x)``.

        Returns
        -------
        numpy.ndarray, shape (m,)
        """
        z = y - h
        mask = self.innovation_angle
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != z.shape:
                raise ValueError('innovation_angle must have length %d, got %s'
                                 % (z.shape[0], mask.shape))
            z[mask] = wrap_angle(z[mask])
        return z

    def update(self, y, R, s=None):
        """Correct the state with a measurement.

        .. math::
            z = y - h(x), \\quad Z = H P H^T + R, \\quad K = P H^T Z^{-1}

        and, if :meth:`compatibilityTest` accepts,
        ``x <- x + K z`` and the Joseph form
        ``P <- (I - K H) P (I - K H)^T + K R K^T``.

        Parameters
        ----------
        y : array_like, shape (m,)
            Measurement.
        R : array_like, shape (m, m)
            Measurement noise covariance.
        s : optional
            Passed to ``calculate_h(s)`` / ``calculate_H(s)`` (e.g. a landmark
            index).

        Returns
        -------
        GateDecision
            ``accepted`` tells whether the state changed; ``reason`` is
            ``'accepted'``, ``'gated'``, ``'non_finite'`` or ``'singular'``.
        """
        h = np.array(self.calculate_h(s), dtype=float).reshape(-1)
        m = h.shape[0]
        y = _as_vector(y, 'y', m)
        R = _as_square(R, 'R', m)
        H = np.asarray(self.calculate_H(s), dtype=float)
        with _quiet():
            z = self.residual(y, h)
            PHt = self.P.dot(H.T)
            Z = _symmetrize(H.dot(PHt) + R)
            decision = self._screen(z, Z)
            if not decision.accepted:
                return self._record(decision)
            K = PHt.dot(_inv_small(Z))
            x_new = self._wrap_state(self.x + K.dot(z))
            I_KH = _eye(self.x.shape[0]) - K.dot(H)
            P_new = _symmetrize(I_KH.dot(self.P).dot(I_KH.T) + K.dot(R).dot(K.T))
        if not _all_finite(x_new, P_new):
            return self._record(decision._replace(accepted=False,
                                                  reason=NON_FINITE))
        self.x = x_new
        self.P = P_new
        return self._record(decision)

    def compatibilityTest(self, z, Z):
        """Chi-square test of an innovation (thesis section 8.5.4.1).

        .. math:: d^2 = z^T Z^{-1} z < M^2 = \\chi^2_{\\mathrm{len}(z)}(p)

        With ``gate_probability`` None every innovation with a finite ``d^2``
        is accepted.  The decision (with ``d^2``) is stored in
        :attr:`last_gate`; a non-finite ``d^2`` (overflow) is rejected with
        reason ``'non_finite'``.

        Parameters
        ----------
        z : numpy.ndarray, shape (m,)
            Innovation.
        Z : numpy.ndarray, shape (m, m)
            Innovation covariance (positive definite).

        Returns
        -------
        bool
            True when compatible.
        """
        z = np.asarray(z, dtype=float).reshape(-1)
        Z = np.asarray(Z, dtype=float)
        dof = int(z.shape[0])
        thr = self._threshold(dof)
        try:
            with _quiet():
                d2 = float(z.dot(_inv_small(Z).dot(z)))
        except np.linalg.LinAlgError:  # Z singular to working precision: refuse, never raise
            self.last_gate = GateDecision(False, float('inf'), thr, dof, SINGULAR)
            return False
        if not np.isfinite(d2):  # overflow: a numeric failure, not a gate
            self.last_gate = GateDecision(False, d2, thr, dof, NON_FINITE)
            return False
        accepted = bool(d2 < thr)
        self.last_gate = GateDecision(accepted, d2, thr, dof,
                                      ACCEPTED if accepted else GATED)
        return accepted

    # ------------------------------------------------------------------ hooks
    def calculate_f(self, inc_t=0.0, u=None):
        """Motion model ``f(x, u)``, shape (n,).  Implement in a subclass."""
        raise NotImplementedError('calculate_f is implemented by subclasses')

    def calculate_A(self, inc_t=0.0, u=None):
        """Jacobian ``df/dx``, shape (n, n).  Implement in a subclass."""
        raise NotImplementedError('calculate_A is implemented by subclasses')

    def calculate_B(self, inc_t=0.0, u=None):
        """Jacobian ``df/du``, shape (n, p).  Implement in a subclass."""
        raise NotImplementedError('calculate_B is implemented by subclasses')

    def calculate_W(self, inc_t=0.0, u=None):
        """Jacobian ``df/dn``, shape (n, q).  Implement in a subclass."""
        raise NotImplementedError('calculate_W is implemented by subclasses')

    def calculate_h(self, s=None):
        """Observation model ``h(x)``, shape (m,).  Implement in a subclass."""
        raise NotImplementedError('calculate_h is implemented by subclasses')

    def calculate_H(self, s=None):
        """Jacobian ``dh/dx``, shape (m, n).  Implement in a subclass."""
        raise NotImplementedError('calculate_H is implemented by subclasses')
