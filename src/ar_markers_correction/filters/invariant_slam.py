"""Right-invariant EKF-SLAM of the TurtleBot with 2-D point landmarks.

Barrau & Bonnabel, "An EKF-SLAM algorithm with consistency properties" (arXiv 1510.06263).
The state is a group element ``X`` of ``SE_{1+k}(2)``: the heading ``R`` (SO(2)), the
position ``p`` and the landmarks ``l_1 .. l_k``, as the matrix

.. math::
    X = \\begin{bmatrix} R & p & l_1 & \\cdots & l_k \\\\ 0 & & I_{1+k} & & \\end{bmatrix},
    \\qquad XY = (R_X R_Y,\\; R_X p_Y + p_X,\\; R_X l_{Y,i} + l_{X,i})

The true state is ``X = exp(xi) X_hat`` (the right-invariant error ``X_hat X^{-1} =
exp(-xi)``), ``xi = [v_x, v_y, theta, w_1x, w_1y, ...] ~ N(0, P_e)``, with
``exp(xi) = (Rot(theta), V(theta) v, V(theta) w_i)``, ``V(theta) = (sin theta / theta) I +
((1 - cos theta) / theta) J``, ``J = [[0, -1], [1, 0]]``.

The mean is stored in the usual coordinates ``x = [x, y, psi, l1x, l1y, ...]`` and the
covariance as well: ``P = T(x) P_e T(x)^T`` with ``T(x)`` the Jacobian of the retraction
``xi -> exp(xi) X_hat`` at ``xi = 0``,

.. math::
    T(x) = I + c(x) e_\\psi^T, \\qquad
    c(x) = [J p;\\, 0;\\, J l_1;\\, \\ldots;\\, J l_k], \\qquad
    T(x)^{-1} = I - c(x) e_\\psi^T

so everything that reads ``x`` and ``P`` (the pose, the map, its ellipses, the NEES, the
pipeline's ``set_pose``) reads it as from :class:`~.slam.TurtlebotEkfSlam`.

Prediction, increment ``u = [dx, dy, dpsi]`` with ``u_true = u + n``, ``n ~ N(0, Q)``:
``X <- X U(u)`` (a right multiplication), so ``xi <- xi + Ad_{X+} n'`` with no linearisation
of the estimate (``Phi = I``) and

.. math::
    W_e = \\begin{bmatrix} R & -J p^+ \\\\ 0 & 1 \\\\ 0 & -J l_i \\end{bmatrix}
    \\; (R: \\text{the heading before the step}), \\quad P_e \\leftarrow P_e + W_e Q W_e^T

In the usual coordinates this is exactly the textbook prediction
(``T(x^+) T(x)^{-1} = diag(A_r, I)``, ``T(x^+) W_e = [W_r; 0]``): the structured ``O(n)``
step of :class:`~.slam.TurtlebotEkfSlam` is inherited.

Observation ``y = R^T (l_j - p) + noise`` (robot frame): to first order
``h(exp(xi) X) = h(X) + R^T (w_j - v)``, so ``H_e = R^T [-I, 0, ..., I, ...]`` does not
depend on ``p``, ``l`` (and ``R^T`` can be taken into the innovation). Its null space holds
the global translation (``v = w_i``) and rotation (``theta``) for every landmark and every
estimate, and the prediction keeps it (``Phi = I``): the filter never gains information in
these unobservable directions. In the usual coordinates ``H_e T(x)^{-1}`` is the textbook
``H``; the step differs from the textbook one by the mean update on the group,
``X <- exp(T^{-1} K z) X``, and by the covariance carried to the new estimate:

.. math::
    P^+ = M \\,\\mathrm{Joseph}(P)\\, M^T, \\qquad M = T(x^+) T(x)^{-1} = I + d\\, e_\\psi^T,
    \\quad d = c(x^+) - c(x)

a symmetric rank-2 change ``d q^T + q d^T + q_\\psi d d^T`` (``q = P e_\\psi``), kept with the
Joseph form's rank-4 change as low-rank factors and applied once per frame, ``O(n^2)``.

A new landmark ``l = p + R y`` has ``w_new = v + R dy``: in the usual coordinates the
textbook augmentation, inherited.
"""
import numpy as np

from .angles import wrap_angle
from .ekf import NON_FINITE, _all_finite, _as_square, _as_vector, _symmetrize
from .slam import LANDMARK_DIM, ROBOT_DIM, TurtlebotEkfSlam

#: Index of the heading in the state and in the error ``xi``.
YAW = 2
_J = np.array([[0.0, -1.0], [1.0, 0.0]])


def _points(x):
    """The position and the landmarks of ``x`` as rows, shape (1 + k, 2)."""
    return np.vstack([x[:2], x[ROBOT_DIM:].reshape(-1, LANDMARK_DIM)])


def _with_points(x, pts):
    """``x`` with its position and landmarks replaced by the rows of ``pts``."""
    out = x.copy()
    out[:2] = pts[0]
    out[ROBOT_DIM:] = pts[1:].reshape(-1)
    return out


def retraction_offsets(x):
    """``c(x)``: the heading column of ``T(x) - I``, shape (n,) (``J`` times every point,
    0 at the heading)."""
    c = np.empty(x.shape[0])
    pts = _points(x)
    c[:2] = [-pts[0, 1], pts[0, 0]]
    c[YAW] = 0.0
    c[ROBOT_DIM::2] = -pts[1:, 1]
    c[ROBOT_DIM + 1::2] = pts[1:, 0]
    return c


def retraction_jacobian(x):
    """``T(x) = I + c(x) e_psi^T`` (n, n): usual-coordinate change per error ``xi``."""
    T = np.eye(x.shape[0])
    T[:, YAW] += retraction_offsets(x)
    return T


def _V(theta):
    """``V(theta)`` of the SE(2) exponential, (2, 2) (series below 1e-6 rad)."""
    if abs(theta) < 1e-6:
        a, b = 1.0 - theta * theta / 6.0, 0.5 * theta
    else:
        a, b = np.sin(theta) / theta, (1.0 - np.cos(theta)) / theta
    return np.array([[a, -b], [b, a]])


def retract(x, xi):
    """Usual coordinates of ``exp(xi) X`` for the state ``x`` (n,) and the error ``xi`` (n,):
    every point ``q`` (position, landmarks) goes to ``Rot(theta) q + V(theta) w_q``, the
    heading to ``psi + theta`` (wrapped)."""
    theta = float(xi[YAW])
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    out = _with_points(x, _points(x).dot(rot.T) + _points(xi).dot(_V(theta).T))
    out[YAW] = wrap_angle(x[YAW] + theta)
    return out


def to_invariant(x, P):
    """``P_e = T(x)^{-1} P T(x)^{-T}``: the covariance of the invariant error ``xi``."""
    Ti = np.eye(x.shape[0])
    Ti[:, YAW] -= retraction_offsets(x)
    return _symmetrize(Ti.dot(P).dot(Ti.T))


def from_invariant(x, P_e):
    """``P = T(x) P_e T(x)^T``: the covariance in the usual coordinates."""
    T = retraction_jacobian(x)
    return _symmetrize(T.dot(P_e).dot(T.T))


def invariant_H(x, j):
    """``H_e`` (2, n) of the landmark at state index ``j``: ``R^T [-I, 0, .., I, ..]``."""
    c, s = np.cos(x[YAW]), np.sin(x[YAW])
    Rt = np.array([[c, s], [-s, c]])
    H = np.zeros((LANDMARK_DIM, x.shape[0]))
    H[:, :2] = -Rt
    H[:, j:j + LANDMARK_DIM] = Rt
    return H


def invariant_W(x_before, x_after):
    """``W_e`` (n, 3) of the prediction: the increment noise's effect on ``xi``
    (``x_before``: the state before the step, ``x_after``: after it)."""
    c, s = np.cos(x_before[YAW]), np.sin(x_before[YAW])
    W = np.zeros((x_after.shape[0], ROBOT_DIM))
    W[:2, :2] = [[c, -s], [s, c]]
    W[:, YAW] = -retraction_offsets(x_after)
    W[YAW, YAW] = 1.0
    return W


class InvariantEkfSlam(TurtlebotEkfSlam):
    """Right-invariant EKF-SLAM (see the module docstring), the interface of
    :class:`~.slam.TurtlebotEkfSlam`: ``x``, ``P`` in the usual coordinates,
    :meth:`prediction`, :meth:`update`, :meth:`update_batch` (gate decisions),
    :meth:`state_augmentation`, the χ² gate (``gate_probability``).

    Parameters
    ----------
    x : array_like, shape (3 + 2 k,)
        Initial ``[x, y, psi, l1x, l1y, ...]``.
    P : array_like, shape (3 + 2 k, 3 + 2 k)
        Initial covariance in these coordinates.
    gate_probability : float or None
        As :class:`~.slam.TurtlebotEkfSlam`.
    """

    @property
    def first_estimate_jacobians(self):
        """Always False: the invariant filter has no First-Estimates variant."""
        return False

    @first_estimate_jacobians.setter
    def first_estimate_jacobians(self, value):
        if value:
            raise ValueError('InvariantEkfSlam has no first-estimates option '
                             '(slam_filter: fej is the textbook filter with it)')

    def invariant_covariance(self):
        """``P_e`` (n, n): the covariance of the invariant error ``xi``."""
        return to_invariant(self.x, self.P)

    def _batch_step(self, x, diag, change, P0, y, R, j):
        """One measurement of :meth:`update_batch` (the inherited loop): the current
        covariance is ``P0 + G H^T`` (``change``, a :class:`~.slam.LowRankFactors`); returns
        the decision and, when accepted, the new ``(x, diag)``, the step's columns appended
        to ``change`` (else None). ``diag`` is carried unchanged (unused)."""
        H_c, cols = self._H_compact(x, j)           # = H_e T(x)^{-1}, five columns
        a, Z, z, decision = self._batch_innovation(x, H_c, cols, P0, change, y, R, j)
        if not decision.accepted:
            return decision, None
        K = a.dot(_symmetrize(np.linalg.inv(Z)))
        b = a - 0.5 * K.dot(Z)
        delta = K.dot(z)
        x_new = retract(x, delta - retraction_offsets(x) * delta[YAW])
        d = retraction_offsets(x_new) - retraction_offsets(x)
        # column psi of the Joseph result: P0 + G H^T with the columns [K, b] [-b, -K]^T
        q = P0[:, YAW] + change.row(YAW) - K.dot(b[YAW]) - b.dot(K[YAW])
        e = q + 0.5 * q[YAW] * d
        if not _all_finite(x_new, K, b, d, e):     # (the columns before are finite)
            return decision._replace(accepted=False, reason=NON_FINITE), None
        change.append((K, -b), (b, -K), (d, e), (e, d))
        return decision, (x_new, diag)

    def update_batch(self, ys, Rs, ss):
        """Update with several landmarks seen in one frame, in one call: each measurement
        linearised, gated and applied at the state the previous one left (the same result
        as :meth:`update` per measurement, to rounding); ``O(n^2)`` per frame. Parameters
        and result: those of :meth:`TurtlebotEkfSlam.update_batch`."""
        return self._run_batch(ys, Rs, ss, None)

    # ----------------------------------------------------------- dense filter
    def prediction_dense(self, inc_t=0.0, u=None, Q=None):
        """The prediction in the error coordinates with full matrices,
        ``P_e <- P_e + W_e Q W_e^T``, mapped back with ``T(x^+)`` (``O(n^3)``; reference
        for tests). Returns a bool like :meth:`prediction`."""
        if Q is None:
            raise ValueError('prediction needs the process noise covariance Q')
        u = self._increment(u)
        Q = _as_square(Q, 'Q', ROBOT_DIM)
        x_new = self.x.copy()
        x_new[:ROBOT_DIM] = self._robot_motion(u)
        x_new[YAW] = wrap_angle(x_new[YAW])
        W = invariant_W(self.x, x_new)
        P_e = to_invariant(self.x, self.P) + W.dot(Q).dot(W.T)
        P_new = from_invariant(x_new, P_e)
        if not _all_finite(x_new, P_new):
            self.counts['prediction_non_finite'] += 1
            return False
        self.x, self.P = x_new, np.ascontiguousarray(P_new)
        return True

    def update_dense(self, y, R, s=None):
        """The update in the error coordinates with full matrices: ``H_e``,
        ``K_e = P_e H_e^T Z^{-1}``, ``X <- exp(K_e z) X``, Joseph form on ``P_e``, mapped
        back with ``T(x^+)`` (``O(n^3)``; reference for tests). Returns a
        :class:`GateDecision` like :meth:`update`."""
        j = self._landmark_offset(s)
        y = _as_vector(y, 'y', LANDMARK_DIM)
        R = _as_square(R, 'R', LANDMARK_DIM)
        P_e = to_invariant(self.x, self.P)
        H_e = invariant_H(self.x, j)
        z = self.residual(y, self._h_at(self.x, j))
        Z = _symmetrize(H_e.dot(P_e).dot(H_e.T) + R)
        decision = self._screen(z, Z)
        if not decision.accepted:
            return self._record(decision)
        K = P_e.dot(H_e.T).dot(np.linalg.inv(Z))
        x_new = retract(self.x, K.dot(z))
        I_KH = np.eye(self.x.shape[0]) - K.dot(H_e)
        P_e = I_KH.dot(P_e).dot(I_KH.T) + K.dot(R).dot(K.T)
        self.x, self.P = x_new, np.ascontiguousarray(from_invariant(x_new, P_e))
        return self._record(decision)
