"""EKF-SLAM of the TurtleBot with point landmarks (thesis section 8.5.4).

State ``x = [x, y, psi, l1x, l1y, ..., lkx, lky]`` (world frame, metres and
radians), ``n = 3 + 2 k``.  Landmark ``s`` (0-based) occupies entries
``j = 3 + 2 s`` and ``j + 1``.  ``c = cos(psi)``, ``s_ = sin(psi)``.

Motion, input ``u = [dx, dy, dpsi]`` (the integrated increment, robot frame),
noise ``n ~ N(0, Q)`` on ``u`` (``Q``: the integrator's covariance):

.. math::
    x \\mathrel{+}= c\\,dx - s_\\,dy, \\quad
    y \\mathrel{+}= s_\\,dx + c\\,dy, \\quad
    \\psi \\mathrel{+}= d\\psi, \\quad l \\text{ unchanged}

.. math::
    A_r = \\begin{bmatrix} 1 & 0 & -s_ dx - c\\,dy \\\\
                           0 & 1 & c\\,dx - s_ dy \\\\ 0 & 0 & 1 \\end{bmatrix},
    \\quad
    W_r = \\begin{bmatrix} c & -s_ & 0 \\\\ s_ & c & 0 \\\\ 0 & 0 & 1 \\end{bmatrix},
    \\quad
    A = \\operatorname{diag}(A_r, I_{2k}), \\quad
    W = \\begin{bmatrix} W_r \\\\ 0_{2k \\times 3} \\end{bmatrix}

(The thesis prints the last row of ``A`` as ``... 1 1``: a typo for the
identity row, used here.)

Observation of landmark ``s`` in the robot frame, with
``dlx = lx - x``, ``dly = ly - y``:

.. math::
    h = \\begin{bmatrix} c\\,dlx + s_\\,dly \\\\ -s_\\,dlx + c\\,dly \\end{bmatrix},
    \\qquad
    H = \\begin{bmatrix}
        -c & -s_ & -s_ dlx + c\\,dly & \\cdots & c & s_ & \\cdots \\\\
        s_ & -c & -c\\,dlx - s_ dly & \\cdots & -s_ & c & \\cdots
    \\end{bmatrix}

``H`` has five non-zero columns: ``0, 1, 2, j, j+1``.

New landmark from a robot-frame sighting ``y_ = [vx, vy]`` (noise ``R``):

.. math::
    g = \\begin{bmatrix} x + c\\,vx - s_ vy \\\\ y + s_ vx + c\\,vy \\end{bmatrix},
    \\quad
    G_R = \\begin{bmatrix} 1 & 0 & -s_ vx - c\\,vy \\\\
                           0 & 1 & c\\,vx - s_ vy \\end{bmatrix},
    \\quad
    G_y = \\begin{bmatrix} c & -s_ \\\\ s_ & c \\end{bmatrix}

.. math::
    P_{LL} = G_R P_{rr} G_R^T + G_y R G_y^T, \\quad
    P_{LR} = G_R P[0{:}3, :], \\quad
    P^+ = \\begin{bmatrix} P & P_{LR}^T \\\\ P_{LR} & P_{LL} \\end{bmatrix}

Two implementations of each filter step
---------------------------------------
``prediction_dense`` / ``update_dense`` are the thesis' formulation: the
generic :class:`~.ekf.ExtendedKalmanFilter` steps with the full ``n x n``
``A``, ``n x 3`` ``W`` and ``2 x n`` ``H`` (``O(n^3)``).

``prediction`` / ``update`` / ``update_batch`` exploit the structure and
give the same ``x`` and ``P`` up to rounding:

* prediction touches only the robot rows and columns, ``O(n)``:
  ``P_rr <- A_r P_rr A_r^T + W_r Q W_r^T``, ``P_rm <- A_r P_rm``,
  ``P_mr = P_rm^T``.
* update reads only the five non-zero columns of ``H`` (``H_c``, 2 x 5, at
  indices ``c``): ``a = P H^T = P[:, c] H_c^T`` (``O(n)``),
  ``Z = H_c a[c] + R``, ``K = a Z^{-1}``.  The Joseph form expands, with
  ``H P = a^T`` and ``H P H^T = Z - R``, to

  .. math::
      (I - K H) P (I - K H)^T + K R K^T
      = P - K a^T - a K^T + K Z K^T
      = P - (K b^T + b K^T), \\qquad b = a - \\tfrac{1}{2} K Z

  a symmetric rank-4 change, applied in ``O(n^2)`` by
  :func:`apply_symmetric_lowrank` (upper blocks computed, mirrored, so ``P``
  stays exactly symmetric).
"""
import math

import numpy as np

from .angles import wrap_angle
from .ekf import (ACCEPTED, ExtendedKalmanFilter, GATED, NON_FINITE, SINGULAR, _all_finite,
                  _as_square, _as_vector, _inv_small, _quiet, _symmetrize)
from .float_state import own_hooks
from .gating import GateDecision
from .joint_update import (block_gate, innovation_covariance, joint_correction, stacked,
                           stacked_model)

ROBOT_DIM = 3
LANDMARK_DIM = 2
DEFAULT_GATE_PROBABILITY = 0.99
#: Block size (rows) of :func:`apply_symmetric_lowrank`; 128-256 is the sweet
#: spot for a 2003 x 2003 ``P`` on a 2-core machine.
LOWRANK_BLOCK = 192
#: ``frame_update`` values: a frame's sightings one after the other, or stacked in one update.
SEQUENTIAL = 'sequential'
JOINT = 'joint'
#: The hooks :meth:`TurtlebotEkfSlam._gate_floats` writes out: a subclass' own take the
#: generic path (its residual, its gate).
_GATE_HOOKS = ('residual', 'compatibilityTest', '_screen', '_threshold', '_h_at',
               '_bearing_floats')
#: Columns of ``G H^T`` one measurement of a batch adds at most (the invariant filter's).
BATCH_COLUMNS = 6
AUGMENTATION_NON_FINITE = 'augmentation_non_finite'


def apply_symmetric_lowrank(P, G, H, block=LOWRANK_BLOCK):
    """Add a symmetric low-rank change to ``P`` in place, keeping it symmetric.

    .. math:: P \\leftarrow P + G H^T

    where ``G H^T`` must be symmetric in exact arithmetic (as the Joseph
    expansion ``-(K b^T + b K^T)`` is, with ``G = [K, b]``, ``H = -[b, K]``).
    Only the blocks on and above the diagonal are computed; each upper block
    is mirrored into its lower twin, and diagonal blocks get
    ``(D + D^T) / 2``, so ``P`` stays *exactly* symmetric (given an exactly
    symmetric ``P``) at about the cost of one ``n x n`` pass.

    Parameters
    ----------
    P : numpy.ndarray, shape (n, n)
        C-contiguous, symmetric; modified in place.
    G, H : numpy.ndarray, shape (n, r)
        Factors of the change.
    block : int
        Block size in rows.
    """
    n = P.shape[0]
    starts = list(range(0, n, block))
    for i in starts:
        rows = slice(i, min(i + block, n))
        D = G[rows].dot(H[rows].T)
        P[rows, rows] += 0.5 * (D + D.T)
        for j in starts:
            if j <= i:
                continue
            cols = slice(j, min(j + block, n))
            upper = P[rows, cols]
            upper += G[rows].dot(H[cols].T)
            P[cols, rows] = upper.T


class LowRankFactors(object):
    """The factors ``G``, ``H`` (n, r) of a covariance change ``G H^T`` that grows a few
    columns at a time (:meth:`TurtlebotEkfSlam.update_batch`).

    The columns are stored as the rows of preallocated ``(capacity, n)`` arrays (doubled
    when full), so appending costs the new columns only, where ``np.hstack`` copied the
    old ones every time (``O(n r)`` per measurement, ``O(n k^2)`` per frame of ``k``).
    ``G`` and ``H`` are views, valid until the next :meth:`append`.
    """

    __slots__ = ('_gt', '_ht', 'rank')

    def __init__(self, n, capacity=8):
        capacity = max(int(capacity), 1)
        self._gt = np.empty((capacity, n))
        self._ht = np.empty((capacity, n))
        self.rank = 0

    @property
    def G(self):
        return self._gt[:self.rank].T

    @property
    def H(self):
        return self._ht[:self.rank].T

    def append(self, *pairs):
        """Append columns: each pair ``(g, h)`` is a column (n,) or a block (n, k) of
        ``G`` and the same of ``H``."""
        for g, h in pairs:
            k = 1 if g.ndim == 1 else g.shape[1]
            end = self.rank + k
            if end > self._gt.shape[0]:
                self._grow(end)
            self._gt[self.rank:end] = g.T
            self._ht[self.rank:end] = h.T
            self.rank = end

    def _grow(self, needed):
        capacity = max(needed, 2 * self._gt.shape[0])
        for name in ('_gt', '_ht'):
            old = getattr(self, name)
            new = np.empty((capacity, old.shape[1]))
            new[:self.rank] = old[:self.rank]
            setattr(self, name, new)

    def times(self, rows, v):
        """``G (H[rows]^T v)``, shape (n,) or (n, m): the change's columns ``rows`` times
        ``v`` (len(rows),) or (len(rows), m), without forming those columns; None while
        empty."""
        if not self.rank:
            return None
        return self._gt[:self.rank].T.dot(self._ht[:self.rank, rows].dot(v))

    def row(self, i):
        """Row (= column) ``i`` of ``G H^T``, shape (n,); zeros while empty."""
        if not self.rank:
            return np.zeros(self._gt.shape[1])
        return self._gt[:self.rank].T.dot(self._ht[:self.rank, i])


class TurtlebotEkfSlam(ExtendedKalmanFilter):
    """Class to estimate the Turtlebot pose and the landmark map (EKF-SLAM).

    Parameters
    ----------
    x : array_like, shape (3 + 2 k,)
        Initial ``[x, y, psi, l1x, l1y, ...]``.
    P : array_like, shape (3 + 2 k, 3 + 2 k)
        Initial covariance.
    gate_probability : float or None
        Probability of the chi-square gate on the 2-dof landmark innovation
        (default 0.99, ``M^2 = 9.210``); None accepts everything.

    Attributes
    ----------
    first_estimate_jacobians : bool
        False (default): the textbook EKF, every Jacobian at the current estimate. True:
        the First-Estimates Jacobian EKF (Huang, Mourikis, Roumeliotis, "Analysis and
        improvement of the consistency of extended Kalman filter based SLAM", ICRA 2008):
        ``H`` at the robot's *predicted* pose of the step and each landmark's *first*
        estimate, and the prediction's ``A_r`` with the displacement between consecutive
        predicted poses instead of the updated one. The linearised system then has the
        unobservable directions of the true one (global translation and heading), so the
        filter does not gain spurious information along them: the textbook EKF-SLAM's
        overconfidence in the heading. The residuals still use the current estimate. Only
        the structured steps (``prediction``, ``update``, ``update_batch``) honour it.
    frame_update : str
        ``'sequential'`` (default): :meth:`update_batch` applies a frame's sightings one
        after the other, each linearised and gated at the state the previous one left;
        ``'joint'``: all linearised and gated at the state before the frame and applied in
        one stacked update (:mod:`.joint_update`; cheaper for many sightings, the same for
        a linear model, second-order different for this one).
    """

    def __init__(self, x, P, gate_probability=DEFAULT_GATE_PROBABILITY):
        x = _as_vector(x, 'x')
        n = x.shape[0]
        if n < ROBOT_DIM or (n - ROBOT_DIM) % LANDMARK_DIM != 0:
            raise ValueError('TurtlebotEkfSlam state is [x, y, psi, l1x, l1y, ...]: '
                             'len(x) must be 3 + 2k, got %d' % n)
        mask = np.zeros(n, dtype=bool)
        mask[2] = True
        ExtendedKalmanFilter.__init__(self, x, P, normalize_angle=mask,
                                      gate_probability=gate_probability)
        self.first_estimate_jacobians = False
        self.frame_update = SEQUENTIAL
        self._robot_prior = self.x[:ROBOT_DIM].copy()     # the last predicted robot pose
        self._first = dict((ROBOT_DIM + LANDMARK_DIM * s, self.x[ROBOT_DIM + LANDMARK_DIM * s:
                                                                 ROBOT_DIM + LANDMARK_DIM * (s + 1)]
                            .copy()) for s in range((n - ROBOT_DIM) // LANDMARK_DIM))

    # ------------------------------------------------------------------ access
    @property
    def num_landmarks(self):
        """Number of landmarks ``k`` in the state."""
        return (self.x.shape[0] - ROBOT_DIM) // LANDMARK_DIM

    def robot_pose(self):
        """Robot pose and its covariance.

        Returns
        -------
        x : numpy.ndarray, shape (3,)
            ``[x, y, psi]``.
        P : numpy.ndarray, shape (3, 3)
        """
        return self.x[:ROBOT_DIM].copy(), self.P[:ROBOT_DIM, :ROBOT_DIM].copy()

    def landmark(self, s):
        """Mean and covariance of landmark ``s`` (0-based).

        Returns
        -------
        mean : numpy.ndarray, shape (2,)
        cov : numpy.ndarray, shape (2, 2)
        """
        j = self._landmark_offset(s)
        return self.x[j:j + 2].copy(), self.P[j:j + 2, j:j + 2].copy()

    def _landmark_offset(self, s):
        """State index ``j = 3 + 2 s`` of landmark ``s``, checked."""
        if s is None or int(s) != s or not 0 <= int(s) < self.num_landmarks:
            raise IndexError('landmark index s must be an integer in [0, %d), got %r'
                             % (self.num_landmarks, s))
        return ROBOT_DIM + LANDMARK_DIM * int(s)

    # ------------------------------------------------------------------ motion
    @staticmethod
    def _increment(u):
        """``u`` as a float vector ``[dx, dy, dpsi]``."""
        if u is None:
            raise ValueError('TurtlebotEkfSlam prediction needs u = [dx, dy, dpsi]')
        return _as_vector(u, 'u', ROBOT_DIM)

    def _robot_motion(self, u):
        """New robot pose ``[x + c dx - s dy, y + s dx + c dy, psi + dpsi]``."""
        dx, dy, dpsi = u
        x, y, psi = self.x[:ROBOT_DIM]
        c, sn = np.cos(psi), np.sin(psi)
        return np.array([x + c * dx - sn * dy, y + sn * dx + c * dy, psi + dpsi])

    def _robot_jacobians(self, u):
        """``A_r`` (3 x 3) and ``W_r`` (3 x 3) of the robot block."""
        dx, dy, _ = u
        psi = self.x[2]
        c, sn = np.cos(psi), np.sin(psi)
        A_r = np.array([[1.0, 0.0, -sn * dx - c * dy],
                        [0.0, 1.0, c * dx - sn * dy],
                        [0.0, 0.0, 1.0]])
        W_r = np.array([[c, -sn, 0.0],
                        [sn, c, 0.0],
                        [0.0, 0.0, 1.0]])
        return A_r, W_r

    def calculate_f(self, inc_t=0.0, u=None):
        """Computes ``f(x, u)``: robot moved by the increment, shape (n,)."""
        f = self.x.copy()
        f[:ROBOT_DIM] = self._robot_motion(self._increment(u))
        return f

    def calculate_A(self, inc_t=0.0, u=None):
        """``A = df/dx = diag(A_r, I)``, shape (n, n) (dense reference)."""
        A = np.eye(self.x.shape[0])
        A[:ROBOT_DIM, :ROBOT_DIM] = self._robot_jacobians(self._increment(u))[0]
        return A

    def calculate_B(self, inc_t=0.0, u=None):
        """``B = df/du``; the noise adds to ``u``, so ``B = W``, shape (n, 3)."""
        return self.calculate_W(inc_t, u)

    def calculate_W(self, inc_t=0.0, u=None):
        """``W = df/dn = [W_r; 0]``, shape (n, 3) (dense reference)."""
        W = np.zeros((self.x.shape[0], ROBOT_DIM))
        W[:ROBOT_DIM] = self._robot_jacobians(self._increment(u))[1]
        return W

    # ------------------------------------------------------------- observation
    @staticmethod
    def _bearing_floats(x, j):
        """``(cos psi, sin psi, dlx, dly)`` of the landmark at state index ``j`` at ``x``,
        Python floats."""
        psi = float(x[2])
        return math.cos(psi), math.sin(psi), float(x[j]) - float(x[0]), \
            float(x[j + 1]) - float(x[1])

    def _h_at(self, x, j):
        """``h`` of the landmark at state index ``j``, evaluated at ``x``."""
        c, sn, dlx, dly = self._bearing_floats(x, j)
        return np.array([c * dlx + sn * dly, -sn * dlx + c * dly])

    def _H_compact(self, x, j):
        """Non-zero columns of ``H`` at ``x``.

        Returns
        -------
        H_c : numpy.ndarray, shape (2, 5)
            Columns ``0, 1, 2, j, j+1`` of ``H``.
        cols : list of int, length 5
        """
        c, sn, dlx, dly = self._bearing_floats(x, j)
        H_c = np.array([[-c, -sn, -sn * dlx + c * dly, c, sn],
                        [sn, -c, -c * dlx - sn * dly, -sn, c]])
        return H_c, [0, 1, 2, j, j + 1]

    def calculate_h(self, s=None):
        """Landmark ``s`` seen from the robot, ``h(x)``, shape (2,)."""
        return self._h_at(self.x, self._landmark_offset(s))

    def calculate_H(self, s=None):
        """``H = dh/dx``, shape (2, n) (dense reference)."""
        H_c, cols = self._H_compact(self.x, self._landmark_offset(s))
        H = np.zeros((LANDMARK_DIM, self.x.shape[0]))
        H[:, cols] = H_c
        return H

    # ------------------------------------------------------------ augmentation
    @staticmethod
    def _sighting(y_):
        return _as_vector(y_, 'y_', LANDMARK_DIM)

    def calculate_g(self, y_):
        """World position ``g(x, y_)`` of a robot-frame sighting, shape (2,)."""
        vx, vy = self._sighting(y_)
        x, y, psi = self.x[:ROBOT_DIM]
        c, sn = np.cos(psi), np.sin(psi)
        return np.array([x + c * vx - sn * vy, y + sn * vx + c * vy])

    def calculate_G_R(self, y_):
        """``G_R = dg/d[x, y, psi]``, shape (2, 3)."""
        vx, vy = self._sighting(y_)
        psi = self.x[2]
        c, sn = np.cos(psi), np.sin(psi)
        return np.array([[1.0, 0.0, -sn * vx - c * vy],
                         [0.0, 1.0, c * vx - sn * vy]])

    def calculate_G_y(self, y_):
        """``G_y = dg/dy_``, shape (2, 2)."""
        psi = self.x[2]
        c, sn = np.cos(psi), np.sin(psi)
        return np.array([[c, -sn], [sn, c]])

    def state_augmentation(self, y_, R):
        """Add a landmark first seen at ``y_`` (robot frame) with noise ``R``.

        .. math::
            x^+ = [x; g], \\quad
            P^+ = \\begin{bmatrix} P & P_{LR}^T \\\\ P_{LR} & P_{LL} \\end{bmatrix},
            \\quad P_{LL} = G_R P_{rr} G_R^T + G_y R G_y^T,
            \\quad P_{LR} = G_R P[0{:}3, :]

        Parameters
        ----------
        y_ : array_like, shape (2,)
            Landmark position in the robot frame ``[vx, vy]`` (m).
        R : array_like, shape (2, 2)
            Its covariance.

        Returns
        -------
        int or None
            Index ``s`` of the new landmark; None when ``y_``, ``R`` or the
            result is not finite (state unchanged,
            ``counts['augmentation_non_finite']`` incremented).
        """
        y_ = self._sighting(y_)
        R = _as_square(R, 'R', LANDMARK_DIM)
        if not _all_finite(y_, R):
            self.counts[AUGMENTATION_NON_FINITE] += 1
            return None
        g = self.calculate_g(y_)
        G_R = self.calculate_G_R(y_)
        G_y = self.calculate_G_y(y_)
        P_LL = _symmetrize(G_R.dot(self.P[:ROBOT_DIM, :ROBOT_DIM]).dot(G_R.T)
                           + G_y.dot(R).dot(G_y.T))
        P_LR = G_R.dot(self.P[:ROBOT_DIM, :])
        if not _all_finite(g, P_LL, P_LR):
            self.counts[AUGMENTATION_NON_FINITE] += 1
            return None
        n = self.x.shape[0]
        P_plus = np.empty((n + LANDMARK_DIM, n + LANDMARK_DIM))
        P_plus[:n, :n] = self.P
        P_plus[n:, :n] = P_LR
        P_plus[:n, n:] = P_LR.T
        P_plus[n:, n:] = P_LL
        self._first[n] = g.copy()
        self.x = np.concatenate([self.x, g])
        self.P = P_plus
        self.normalize_angle = np.concatenate(
            [self.normalize_angle, np.zeros(LANDMARK_DIM, dtype=bool)])
        return self.num_landmarks - 1

    # ------------------------------------------------------------ fast filter
    def prediction(self, inc_t=0.0, u=None, Q=None):
        """Structured prediction, ``O(n)``: only robot rows/columns change.

        .. math::
            P_{rr} \\leftarrow A_r P_{rr} A_r^T + W_r Q W_r^T, \\quad
            P_{rm} \\leftarrow A_r P_{rm}, \\quad P_{mr} = P_{rm}^T

        Same result as :meth:`prediction_dense`.

        Parameters
        ----------
        inc_t : float
            Unused by this model (the increment already integrates time);
            kept for the common signature, must be ``>= 0``.
        u : array_like, shape (3,)
            Increment ``[dx, dy, dpsi]`` in the robot frame.
        Q : array_like, shape (3, 3)
            Covariance of the increment.

        Returns
        -------
        bool
            True when applied, False when refused (non-finite).
        """
        if float(inc_t) < 0.0:
            raise ValueError('inc_t must be >= 0 s, got %r' % inc_t)
        if Q is None:
            raise ValueError('prediction needs the process noise covariance Q')
        u = self._increment(u)
        Q = _as_square(Q, 'Q', ROBOT_DIM)
        P = self.P
        r = ROBOT_DIM
        with _quiet():
            A_r, W_r = self._robot_jacobians(u)
            pose = self._robot_motion(u)
            if self.first_estimate_jacobians:
                # the displacement between the predicted poses of consecutive steps
                A_r[0, 2] = -(pose[1] - self._robot_prior[1])
                A_r[1, 2] = pose[0] - self._robot_prior[0]
            pose[2] = wrap_angle(pose[2])
            P_rr = _symmetrize(A_r.dot(P[:r, :r]).dot(A_r.T) + W_r.dot(Q).dot(W_r.T))
            P_rm = A_r.dot(P[:r, r:])
        if not _all_finite(pose, P_rr, P_rm):
            self.counts['prediction_non_finite'] += 1
            return False
        self.x[:r] = pose
        self._robot_prior = pose.copy()
        P[:r, :r] = P_rr
        P[:r, r:] = P_rm
        P[r:, :r] = P_rm.T
        return True

    def update(self, y, R, s=None):
        """Structured update with landmark ``s``: ``O(n^2)``.

        Same result as :meth:`update_dense` (see the module docstring for the
        expanded Joseph form).

        Parameters
        ----------
        y : array_like, shape (2,)
            Landmark position measured in the robot frame (m).
        R : array_like, shape (2, 2)
            Its covariance.
        s : int
            Landmark index (0-based).

        Returns
        -------
        GateDecision
        """
        if s is None:
            raise IndexError('TurtlebotEkfSlam.update needs the landmark index s')
        return self.update_batch([y], [R], [s])[0]

    def update_batch(self, ys, Rs, ss):
        """Update with several landmarks seen in one frame, in one call.

        The result equals calling :meth:`update` for each ``(y, R, s)`` in
        order (to rounding): every measurement is linearized, gated and
        applied to the mean at the state left by the previous one.  The
        covariance changes are kept as low-rank factors ``G H^T`` meanwhile
        (the columns the next measurement needs are
        ``P[:, c] + G H[c]^T``, ``O(n r)``) and applied to ``P`` once at the
        end, so ``k`` landmarks cost one ``O(n^2)`` pass instead of ``k``.
        With :attr:`frame_update` ``'joint'``: one stacked update instead
        (:meth:`_joint_batch`).

        Parameters
        ----------
        ys : sequence of array_like, each shape (2,)
        Rs : sequence of array_like, each shape (2, 2)
        ss : sequence of int
            Landmark indices (0-based), all validated before any change.

        Returns
        -------
        list of GateDecision
            One per measurement, in order.
        """
        if self.frame_update == JOINT:
            return self._joint_batch(ys, Rs, ss)
        return self._run_batch(ys, Rs, ss, np.diagonal(self.P).copy())

    def _run_batch(self, ys, Rs, ss, diag):
        """The loop of :meth:`update_batch`: the inputs checked (all before any change), each
        measurement given to :meth:`_batch_step` at the state the previous one left, the
        low-rank covariance change applied to ``P`` at the end.

        Parameters
        ----------
        ys, Rs, ss
            As :meth:`update_batch`'s.
        diag : ndarray, shape (n,) or None
            The diagonal of ``P`` for :meth:`_batch_step`, which returns its next value;
            None for a step that does not track it.

        Returns
        -------
        list of GateDecision
        """
        ys, Rs, offsets = self._batch_inputs(ys, Rs, ss)
        P0 = self.P
        x = self.x.copy()
        change = LowRankFactors(x.shape[0], BATCH_COLUMNS * len(ys))
        decisions = []
        for y, R, j in zip(ys, Rs, offsets):
            with _quiet():
                decision, step = self._batch_step(x, diag, change, P0, y, R, j)
            if step is not None:
                x, diag = step
            decisions.append(self._record(decision))
        if change.rank:
            self.x = x
            apply_symmetric_lowrank(self.P, change.G, change.H)
        return decisions

    def _batch_inputs(self, ys, Rs, ss):
        """``(ys, Rs, offsets)`` of a batch, checked (all before any change): vectors (2,),
        matrices (2, 2), the state offsets of the landmark indices ``ss``."""
        ys, Rs, ss = list(ys), list(Rs), list(ss)
        if not len(ys) == len(Rs) == len(ss):
            raise ValueError('update_batch: ys, Rs and ss must have the same length, '
                             'got %d, %d, %d' % (len(ys), len(Rs), len(ss)))
        offsets = [self._landmark_offset(s) for s in ss]
        ys = [_as_vector(y, 'y', LANDMARK_DIM) for y in ys]
        Rs = [_as_square(R, 'R', LANDMARK_DIM) for R in Rs]
        return ys, Rs, offsets

    def _joint_batch(self, ys, Rs, ss):
        """:meth:`update_batch` with ``frame_update`` ``'joint'``: every sighting linearised
        and gated at the state before the frame, the accepted ones applied in one stacked
        update (:mod:`.joint_update`); all of them refused (``non_finite``) when that update
        fails. With the library's own model and gate the sightings are stacked at once
        (:meth:`_joint_gate`), else one by one through the hooks."""
        ys, Rs, offsets = self._batch_inputs(ys, Rs, ss)
        x, P = self.x, self.P
        with _quiet():
            if self.innovation_angle is None and own_hooks(type(self), TurtlebotEkfSlam,
                                                           _GATE_HOOKS + ('_H_compact',)):
                decisions, PHt, S, z = self._joint_gate(ys, Rs, offsets)
            else:
                decisions, PHt, S, z = self._joint_gate_hooks(ys, Rs, offsets)
            rows = [r for k, d in enumerate(decisions) if d.accepted for r in (2 * k, 2 * k + 1)]
            result = None
            if rows:
                if len(rows) < S.shape[0]:
                    PHt, S, z = PHt[:, rows], S[np.ix_(rows, rows)], z[rows]
                result = joint_correction(x, P, PHt, S, z)
        if result is not None:
            self.x, self.P = self._wrap_state(result[0]), result[1]
        elif rows:
            decisions = [d._replace(accepted=False, reason=NON_FINITE) if d.accepted else d
                         for d in decisions]
        return [self._record(d) for d in decisions]

    def _joint_gate(self, ys, Rs, offsets):
        """``(decisions, P H^T, S, z)`` of the stacked sightings (:func:`stacked_model`,
        :func:`block_gate`): the gate of :meth:`_gate_floats` on each one's 2 x 2 block."""
        x, n = self.x, self.x.shape[0]
        idx = np.asarray(offsets)
        L = np.column_stack([x[idx], x[idx + 1]])
        robot_lin, L_lin = x[:ROBOT_DIM], L
        if self.first_estimate_jacobians:
            first = [j in self._first for j in offsets]
            robot_lin = np.array([self._robot_prior if f else x[:ROBOT_DIM] for f in first])
            L_lin = np.array([self._first[j] if f else L[k]
                              for k, (j, f) in enumerate(zip(offsets, first))])
        h, H = stacked_model(x[:ROBOT_DIM], L, robot_lin, L_lin, offsets, n)
        z = (np.asarray(ys) - h).reshape(-1)
        R = np.zeros((H.shape[0], H.shape[0]))
        for k, R_k in enumerate(Rs):
            R[2 * k:2 * k + 2, 2 * k:2 * k + 2] = R_k
        PHt, S = innovation_covariance(self.P, H, R)
        d2, finite, pd = block_gate(S, z)
        thr = self._threshold(LANDMARK_DIM)
        decisions = []
        for d, f, ok in zip(d2.tolist(), finite.tolist(), pd.tolist()):
            if not f or (ok and not math.isfinite(d)):
                decisions.append(GateDecision(False, d, thr, LANDMARK_DIM, NON_FINITE))
            elif not ok:
                decisions.append(GateDecision(False, d, thr, LANDMARK_DIM, SINGULAR))
            else:
                decisions.append(GateDecision(d < thr, d, thr, LANDMARK_DIM,
                                              ACCEPTED if d < thr else GATED))
        return decisions, PHt, S, z

    def _joint_gate_hooks(self, ys, Rs, offsets):
        """:meth:`_joint_gate` through the overridable hooks (``_H_compact``, ``residual``,
        ``_screen``), one sighting at a time."""
        x, P = self.x, self.P
        empty = LowRankFactors(x.shape[0], 1)
        decisions, blocks = [], []
        for y, R, j in zip(ys, Rs, offsets):
            H_c, cols = self._H_compact(self._linearization_point(x, j), j)
            _, _, z, decision = self._batch_innovation(x, H_c, cols, P, empty, y, R, j)
            decisions.append(decision)
            blocks.append((H_c, cols, z, R))
        H, z, R = stacked(blocks, x.shape[0])
        PHt, S = innovation_covariance(P, H, R)
        return decisions, PHt, S, z

    def _linearization_point(self, x, j):
        """Where landmark ``j``'s ``H`` is taken: ``x``, or with the First-Estimates
        Jacobians the robot's predicted pose and the landmark's first estimate."""
        if not (self.first_estimate_jacobians and j in self._first):
            return x
        x_lin = x.copy()
        x_lin[:ROBOT_DIM] = self._robot_prior
        x_lin[j:j + LANDMARK_DIM] = self._first[j]
        return x_lin

    def _batch_innovation(self, x, H_c, cols, P0, change, y, R, j):
        """``(P H^T, S, residual, decision)`` of landmark ``j``'s measurement ``y`` in a
        batch step, the current covariance being ``P0 + G H^T`` (``change``, a
        :class:`LowRankFactors`; only its ``cols`` columns are used) and ``H_c`` the compact
        Jacobian on them. With the library's own residual and gate (:data:`_GATE_HOOKS`,
        no ``innovation_angle``) the 2 x 2 part is written out in floats
        (:meth:`_gate_floats`: the same decisions and numbers, to rounding)."""
        Ht = H_c.T
        a = P0[:, cols].dot(Ht)                    # P H^T, (n, 2)
        more = change.times(cols, Ht)
        if more is not None:
            a += more
        if self.innovation_angle is None and own_hooks(type(self), TurtlebotEkfSlam,
                                                       _GATE_HOOKS):
            return (a,) + self._gate_floats(x, H_c.dot(a[cols]) + R, y, j)
        Z = _symmetrize(H_c.dot(a[cols]) + R)      # H P H^T + R
        z = self.residual(y, self._h_at(x, j))
        return a, Z, z, self._screen(z, Z)

    def _gate_floats(self, x, HPHt_R, y, j):
        """``(Z, z, decision)`` of :meth:`_screen` / :meth:`compatibilityTest` for the
        innovation covariance ``HPHt_R`` (2, 2, symmetrized here) and the residual of
        ``y`` at landmark ``j``, in Python floats (positive definite: ``Z00 > 0`` and
        ``det > 0``; ``d^2`` by the closed-form inverse)."""
        (p, q), (r, t) = HPHt_R.tolist()
        q = 0.5 * (q + r)
        c, sn, dlx, dly = self._bearing_floats(x, j)
        y0, y1 = y.tolist()
        z0, z1 = y0 - (c * dlx + sn * dly), y1 - (-sn * dlx + c * dly)
        Z, z = np.array([[p, q], [q, t]]), np.array([z0, z1])
        thr = self._threshold(LANDMARK_DIM)
        det = p * t - q * q
        if not all(map(math.isfinite, (z0, z1, p, q, t))):
            return Z, z, GateDecision(False, float('nan'), thr, LANDMARK_DIM, NON_FINITE)
        if not (p > 0.0 and det > 0.0 and math.isfinite(det)):
            return Z, z, GateDecision(False, float('nan'), thr, LANDMARK_DIM, SINGULAR)
        d2 = (t * z0 * z0 - 2.0 * q * z0 * z1 + p * z1 * z1) / det
        if not math.isfinite(d2):
            return Z, z, GateDecision(False, d2, thr, LANDMARK_DIM, NON_FINITE)
        accepted = d2 < thr
        return Z, z, GateDecision(accepted, d2, thr, LANDMARK_DIM,
                                  ACCEPTED if accepted else GATED)

    def _batch_step(self, x, diag, change, P0, y, R, j):
        """One measurement of :meth:`update_batch`.

        The current covariance is ``P0 + G H^T`` (``change``, a :class:`LowRankFactors`;
        its diagonal: ``diag``). Returns the decision and, when accepted, the new
        ``(x, diag)``, the step's columns appended to ``change`` (else None).
        """
        H_c, cols = self._H_compact(self._linearization_point(x, j), j)
        a, Z, z, decision = self._batch_innovation(x, H_c, cols, P0, change, y, R, j)
        if decision.accepted:
            Zinv = _symmetrize(_inv_small(Z))
            K = a.dot(Zinv)
            b = a - 0.5 * K.dot(Z)
            x_new = self._wrap_state(x + K.dot(z))
            diag_new = diag - 2.0 * np.einsum('ij,ij->i', K, b)
            if _all_finite(x_new, K, b, diag_new):
                change.append((K, -b), (b, -K))    # the Joseph form's -(K b^T + b K^T)
                return decision, (x_new, diag_new)
            decision = decision._replace(accepted=False, reason=NON_FINITE)
        return decision, None

    # ----------------------------------------------------------- dense filter
    def prediction_dense(self, inc_t=0.0, u=None, Q=None):
        """Thesis formulation with the full ``A`` (n x n) and ``W`` (n x 3).

        .. math:: x \\leftarrow f(x, u), \\quad P \\leftarrow A P A^T + W Q W^T

        ``O(n^3)``; reference for tests and the benchmark.  Returns a bool
        like :meth:`prediction`.
        """
        self._increment(u)
        return ExtendedKalmanFilter.prediction(self, inc_t, u, Q)

    def update_dense(self, y, R, s=None):
        """Generic update with the full ``H`` (2 x n) and the Joseph form.

        ``O(n^3)``; reference for tests and the benchmark.  Returns a
        :class:`GateDecision` like :meth:`update`.
        """
        self._landmark_offset(s)
        return ExtendedKalmanFilter.update(self, y, R, s)
