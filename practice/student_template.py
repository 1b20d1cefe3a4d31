"""EKF-SLAM practice: your filter classes (the skeleton to fill in).

Fill in every method whose body is ``pass``; the equations are in the practice notebook
(``practice/ekf_slam_practice.ipynb``) and in the docstrings below.  The class names, method
names and signatures are the ones of the package's filters
(``ar_markers_correction.filters``): keep them, the grader and the robot call exactly these.

Check your work::

    scripts/grade_practice practice/student_template.py      # or your copy of this file

Run it on the robot (the EKF node loads these classes instead of the package's)::

    roslaunch ar_markers_correction corrector.launch filter_file:=/path/to/this_file.py

Only numpy is needed.  The parts marked "given" are done for you.
"""
import collections

import numpy as np

# --------------------------------------------------------------------------------- given
#: Chi-square table: M^2 with Pr[chi2(dof) < M^2] = probability, keyed (dof, probability).
CHI2_TABLE = {
    (1, 0.95): 3.841, (1, 0.99): 6.635,
    (2, 0.95): 5.991, (2, 0.99): 9.210,
    (3, 0.95): 7.815, (3, 0.99): 11.345,
}

#: What ``TurtlebotEkfSlam.update_batch`` reports for each measurement (the pipeline reads
#: ``accepted``).
GateDecision = collections.namedtuple(
    'GateDecision', ['accepted', 'mahalanobis_sq', 'threshold', 'dof', 'reason'])


def wrap_angle(ang):
    """Wrap an angle (rad), or an array of angles, to [-pi, pi)."""
    return (np.asarray(ang, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


class ExtendedKalmanFilter(object):
    """Generic extended Kalman filter.

    State ``x`` (n,), covariance ``P`` (n, n).  Subclasses fill in the model hooks
    ``calculate_f, calculate_A, calculate_B, calculate_W`` (motion) and
    ``calculate_h, calculate_H`` (observation).
    """

    def __init__(self, x, P, normalize_angle=None, gate_probability=None):
        # given
        self.x = np.array(x, dtype=float).reshape(-1)
        self.P = np.array(P, dtype=float)
        n = self.x.shape[0]
        assert self.P.shape == (n, n), 'P must be (%d, %d)' % (n, n)
        if normalize_angle is None:
            self.normalize_angle = np.zeros(n, dtype=bool)
        else:
            self.normalize_angle = np.array(normalize_angle, dtype=bool).reshape(-1)
            assert self.normalize_angle.shape[0] == n
        #: probability of the chi-square gate of compatibilityTest; None: accept everything
        self.gate_probability = gate_probability

    def get_x(self):
        """A copy of the state ``x``, shape (n,)."""
        pass

    def get_P(self):
        """A copy of the covariance ``P``, shape (n, n)."""
        pass

    def prediction(self, inc_t=0.0, u=None, Q=None):
        """Prediction:  x = f(x, u),  P = A P A^T + W Q W^T.

        Compute ``A = calculate_A(inc_t, u)`` and ``W = calculate_W(inc_t, u)`` BEFORE
        ``self.x`` is replaced: the Jacobians belong to the state the motion starts from.
        Wrap the entries of the new ``x`` flagged in ``self.normalize_angle``
        (``wrap_angle``).
        """
        pass

    def update(self, y, R, s=None):
        """Update with measurement ``y`` (m,) of covariance ``R`` (m, m).

        z = y - h(x),  Z = H P H^T + R,  K = P H^T Z^-1  (``h = calculate_h(s)``,
        ``H = calculate_H(s)``); then, if ``self.compatibilityTest(z, Z)``:
        x = x + K z (wrap the angle entries) and the Joseph form
        P = (I - K H) P (I - K H)^T + K R K^T.

        Returns True when the measurement was applied, False when compatibilityTest
        rejected it (x and P unchanged).
        """
        pass

    def compatibilityTest(self, z, Z):
        """Chi-square test of the innovation: True when z^T Z^-1 z < M^2.

        ``M^2 = CHI2_TABLE[(len(z), self.gate_probability)]``; with
        ``self.gate_probability`` None every innovation is compatible (return True).
        """
        pass

    def calculate_f(self, inc_t=0.0, u=None):
        """Motion model f(x, u), shape (n,).  Implement in the inherited class."""
        pass

    def calculate_A(self, inc_t=0.0, u=None):
        """Jacobian df/dx, shape (n, n).  Implement in the inherited class."""
        pass

    def calculate_B(self, inc_t=0.0, u=None):
        """Jacobian df/du, shape (n, p).  Implement in the inherited class."""
        pass

    def calculate_W(self, inc_t=0.0, u=None):
        """Jacobian df/dn, shape (n, q).  Implement in the inherited class."""
        pass

    def calculate_h(self, s=None):
        """Observation model h(x), shape (m,).  Implement in the inherited class."""
        pass

    def calculate_H(self, s=None):
        """Jacobian dh/dx, shape (m, n).  Implement in the inherited class."""
        pass


class TurtlebotVelocityEkf(ExtendedKalmanFilter):
    """Class to estimate the Turtlebot linear and angular velocities.

    State x = [vx, vy, w]; constant-velocity model with the noise n (an acceleration)
    integrated over the step t; no input u; the /odom twist observes the state directly.
    """

    def __init__(self, x, P, gate_probability=None):
        # given
        ExtendedKalmanFilter.__init__(self, x, P, gate_probability=gate_probability)

    def calculate_f(self, inc_t=0.0, u=None):
        """f(x, u) = A x + B u = x (no input), shape (3,)."""
        pass

    def calculate_A(self, inc_t=0.0, u=None):
        """A = df/dx, shape (3, 3)."""
        pass

    def calculate_B(self, inc_t=0.0, u=None):
        """B = df/du: the model has no input, shape (3, 0) (``np.zeros((3, 0))``)."""
        pass

    def calculate_W(self, inc_t=0.0, u=None):
        """W = df/dn = t I, shape (3, 3)."""
        pass

    def calculate_h(self, s=None):
        """h(x) = H x, shape (3,)."""
        pass

    def calculate_H(self, s=None):
        """H = dh/dx, shape (3, 3)."""
        pass


class VelocityIntegrator(ExtendedKalmanFilter):
    """Class to integrate the Turtlebot velocities between two time steps.

    State x = [dx, dy, dpsi], the pose increment since the last reset; input
    u = [vx, vy, w] (the velocity filter's state); noise n on u, as an acceleration.
    """

    def __init__(self, P0=None):
        # given
        if P0 is None:
            P0 = 0.001 * np.eye(3)
        ExtendedKalmanFilter.__init__(self, np.zeros(3), P0,
                                      normalize_angle=[False, False, True])
        self.P0 = np.array(P0, dtype=float)

    def reset(self):
        """Start a new increment: x = 0, P = P0 (given)."""
        self.x = np.zeros(3)
        self.P = np.copy(self.P0)

    def calculate_f(self, inc_t=0.0, u=None):
        """f(x, u) = x + B u, shape (3,)."""
        pass

    def calculate_A(self, inc_t=0.0, u=None):
        """A = df/dx, shape (3, 3): B depends on dpsi, so A is not the identity."""
        pass

    def calculate_B(self, inc_t=0.0, u=None):
        """B = df/du = [[c t, -s t, 0], [s t, c t, 0], [0, 0, t]], c, s of dpsi, (3, 3)."""
        pass

    def calculate_W(self, inc_t=0.0, u=None):
        """W = df/dn = B t / 2, shape (3, 3)."""
        pass


class TurtlebotEkfSlam(ExtendedKalmanFilter):
    """Class to estimate the Turtlebot pose and the landmark map (EKF-SLAM).

    State x = [x, y, psi, l1x, l1y, ..., lkx, lky]; landmark s (0-based) is at
    ``x[3 + 2 s : 5 + 2 s]``.  Input u = [dx, dy, dpsi] (the integrator's state),
    noise n on u (covariance Q: the integrator's P).  A measurement y = [vx, vy] is a
    landmark's position in the robot frame.
    """

    def __init__(self, x, P, gate_probability=0.99):
        # given
        x = np.array(x, dtype=float).reshape(-1)
        normalize_angle = np.zeros(x.shape[0], dtype=bool)
        normalize_angle[2] = True                      # psi is an angle
        ExtendedKalmanFilter.__init__(self, x, P, normalize_angle=normalize_angle,
                                      gate_probability=gate_probability)

    @property
    def num_landmarks(self):
        """Number of landmarks k in the state (given)."""
        return (self.x.shape[0] - 3) // 2

    def calculate_f(self, inc_t=0.0, u=None):
        """The robot moved by the increment u; landmarks unchanged, shape (n,)."""
        pass

    def calculate_A(self, inc_t=0.0, u=None):
        """A = df/dx = diag(A_r, I), shape (n, n)."""
        pass

    def calculate_B(self, inc_t=0.0, u=None):
        """B = df/du; the noise adds to u, so B = W, shape (n, 3)."""
        pass

    def calculate_W(self, inc_t=0.0, u=None):
        """W = df/dn = [W_r; 0], shape (n, 3)."""
        pass

    def calculate_h(self, s=None):
        """Landmark s seen from the robot, h(x), shape (2,)."""
        pass

    def calculate_H(self, s=None):
        """H = dh/dx, shape (2, n): non-zero only in columns 0, 1, 2, 3 + 2 s, 4 + 2 s."""
        pass

    def calculate_g(self, y_):
        """World position g(x, y_) of a landmark seen at y_ = [vx, vy], shape (2,)."""
        pass

    def calculate_G_R(self, y_):
        """G_R = dg/d[x, y, psi], shape (2, 3)."""
        pass

    def calculate_G_y(self, y_):
        """G_y = dg/dy_, shape (2, 2)."""
        pass

    def state_augmentation(self, y_, R):
        """Add a landmark first seen at y_ (robot frame) with covariance R (2, 2).

        x+ = [x; g],  P+ = [[P, P_LR^T], [P_LR, P_LL]],
        P_LL = G_R P[0:3, 0:3] G_R^T + G_y R G_y^T,  P_LR = G_R P[0:3, :].
        Also append two False entries to ``self.normalize_angle`` (landmarks are not
        angles).  Returns the index s of the new landmark (``self.num_landmarks - 1``).
        """
        pass

    def update_batch(self, ys, Rs, ss):
        """Update with the landmarks of one camera frame, one after the other (given).

        The pipeline calls this; it calls your ``update`` for each ``(y, R, s)``.
        """
        decisions = []
        for y, R, s in zip(ys, Rs, ss):
            result = self.update(y, R, s)
            accepted = bool(getattr(result, 'accepted', result))
            decisions.append(GateDecision(accepted, float('nan'), float('nan'), len(y),
                                          'accepted' if accepted else 'gated'))
        return decisions
