"""Odometry noise injector: noisy twist, integrated pose and its covariance.

ROS-free (numpy only) core of the ``odomNoise`` node.  For each ``/odom``
message (stamp t_k, true forward speed v_k, true yaw rate w_k) it

1. adds Gaussian noise to the twist, independently per message::

       v~_k ~ N(v_k, sigma_v**2)      w~_k ~ N(w_k, sigma_w**2)

   (sigma_v = 0.07 m/s, sigma_w = 0.06 rad/s; numpy ``Generator``, seedable);
2. integrates the noisy twist into a pose (x, y, yaw) of the ``odom_noise``
   frame, which starts at (0, 0, 0) on the first message, with the
   ``VelocityIntegrator`` step of the thesis (vy = 0 for the Kobuki), forward
   Euler with the heading at the start of the step::

       x_{k+1}   = x_k + v~_k cos(yaw_k) dt_k
       y_{k+1}   = y_k + v~_k sin(yaw_k) dt_k
       yaw_{k+1} = wrap(yaw_k + w~_k dt_k)                 wrap to [-pi, pi)

   with ``dt_k = min(t_k - t_{k-1}, max_dt)`` from the message stamps (the
   thesis used the wall clock) and dt = 0 on the first message;
3. propagates the pose covariance to first order, the EKF prediction with
   the noise actually injected::

       P_{k+1} = A P_k A^T + W diag(sigma_v**2, sigma_w**2) W^T

       A = d f / d(x, y, yaw) = [[1, 0, -v~ sin(yaw) dt],
                                 [0, 1,  v~ cos(yaw) dt],
                                 [0, 0,  1            ]]
       W = d f / d(v, w)      = [[cos(yaw) dt, 0 ],
                                 [sin(yaw) dt, 0 ],
                                 [0,           dt]]

   linearised at the integrated (noisy) state, as an EKF would be.  P starts
   at ``initial_covariance`` (0: the odom_noise frame is defined by the start
   pose).  This differs from the thesis' node, which ran a VelocityIntegrator
   with Q = I and W = B t / 2, whose covariance bears no relation to the
   noise it injects.

A stamp earlier than the previous one (a bag looped or restarted, sim time
reset) resets the pose, the covariance and the stamp history and is reported
in the result (``reset=True``) and in :attr:`OdomNoiseInjector.resets`.  A
non-finite stamp or twist is refused (``step`` returns None) and counted in
:attr:`OdomNoiseInjector.rejected_non_finite`; the state is left as it was.
"""

import collections
import math
import numbers

import numpy as np

from ar_markers_correction.core import plausibility
from ar_markers_correction.core.options import OptionTable, option
from ar_markers_correction.core.outcomes import Status
from ar_markers_correction.filters.angles import wrap_angle
from ar_markers_correction.filters import mat3

__all__ = ['OdomNoiseInjector', 'OdomNoiseStep', 'motion_model', 'motion_jacobians',
           'propagate_covariance', 'twist_covariance',
           'DEFAULT_SIGMA_V', 'DEFAULT_SIGMA_W', 'DEFAULT_MAX_DT']

#: Standard deviation of the noise added to the forward speed (m/s).
DEFAULT_SIGMA_V = 0.07
#: Standard deviation of the noise added to the yaw rate (rad/s).
DEFAULT_SIGMA_W = 0.06
#: Longest integration step (s).
DEFAULT_MAX_DT = 0.1

#: The injector's options (the ``odomNoise`` node reads each as a ROS parameter).
OPTIONS = OptionTable('noise injector', [
    option('sigma_v', DEFAULT_SIGMA_V,
           'm/s, std dev of the noise added to the forward speed (SPEC)', group='noise injector'),
    option('sigma_w', DEFAULT_SIGMA_W, 'rad/s, std dev of the noise added to the yaw rate (SPEC)',
           group='noise injector'),
    option('seed', -1, 'random seed; -1 = a fresh one at every start (logged)',
           group='noise injector'),
    option('max_dt', DEFAULT_MAX_DT, 's, cap of one integration step (SPEC)',
           group='noise injector'),
    option('reset_jump', 1.0, 's, a larger jump back in stamps restarts the integration',
           group='noise injector'),
    option('start_at_first_odom', True,
           'start the noisy pose at the first /odom pose (0 on a Kobuki)', group='noise injector'),
] + list(plausibility.ODOM_OPTIONS))
#: The defaults of the plausibility limits of :class:`NoisyOdometry`.
LIMIT_DEFAULTS = plausibility.ODOM_OPTIONS.defaults()


def _is_number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def motion_model(pose, v, w, dt):
    """One integration step ``f(pose, (v, w), dt)`` (module docstring, step 2).

    Parameters
    ----------
    pose : array_like, shape (3,)
        x (m), y (m), yaw (rad).
    v, w : float
        Forward speed (m/s) and yaw rate (rad/s) held over the step.
    dt : float
        Step (s).

    Returns
    -------
    ndarray, shape (3,)
    """
    x, y, yaw = (float(c) for c in pose)
    return np.array([x + v * math.cos(yaw) * dt,
                     y + v * math.sin(yaw) * dt,
                     wrap_angle(yaw + w * dt)])


def motion_jacobians(pose, v, w, dt):
    """Jacobians of :func:`motion_model` (module docstring, step 3).

    Returns
    -------
    A : ndarray, shape (3, 3)
        d f / d(x, y, yaw).
    W : ndarray, shape (3, 2)
        d f / d(v, w).
    """
    yaw = float(pose[2])
    c, s = math.cos(yaw), math.sin(yaw)
    A = np.array([[1.0, 0.0, -v * s * dt],
                  [0.0, 1.0, v * c * dt],
                  [0.0, 0.0, 1.0]])
    W = np.array([[c * dt, 0.0],
                  [s * dt, 0.0],
                  [0.0, dt]])
    return A, W


def propagate_covariance(P, pose, v, w, dt, sigma_v, sigma_w):
    """``A P A^T + W diag(sigma_v**2, sigma_w**2) W^T`` at ``pose`` (before the step)."""
    yaw = float(pose[2])
    c, s = math.cos(yaw), math.sin(yaw)
    A = (1.0, 0.0, -v * s * dt, 0.0, 1.0, v * c * dt, 0.0, 0.0, 1.0)  # motion_jacobians'
    W = (c * dt, 0.0, 0.0, s * dt, 0.0, 0.0, 0.0, dt, 0.0)            # W, a zero 3rd column
    Q = (sigma_v ** 2, 0.0, 0.0, 0.0, sigma_w ** 2, 0.0, 0.0, 0.0, 0.0)
    P9 = np.asarray(P, dtype=float).ravel().tolist()
    return np.array(mat3.symmetric_sum(mat3.sandwich_shear(A[2], A[5], P9),  # A's shape
                                       mat3.sandwich(W, Q))).reshape(3, 3)


def twist_covariance(sigma_v, sigma_w):
    """The injected noise as a (3, 3) covariance of ``(vx, vy, w)``: ``diag(σv², 0, σw²)``
    (``transforms.planar_covariance_6x6`` makes the ROS twist covariance of it)."""
    return np.diag([sigma_v ** 2, 0.0, sigma_w ** 2])


_OdomNoiseStep = collections.namedtuple('OdomNoiseStep', [
    'stamp', 'v', 'w', 'x', 'y', 'yaw', 'covariance', 'dt', 'reset'])


class OdomNoiseStep(_OdomNoiseStep):
    """Result of :meth:`OdomNoiseInjector.step`.

    Attributes
    ----------
    stamp : float
        The input stamp (s).
    v, w : float
        Noisy forward speed (m/s) and yaw rate (rad/s): the twist to publish.
    x, y, yaw : float
        Integrated pose in the odom_noise frame (m, m, rad), after this step.
    covariance : ndarray, shape (3, 3)
        Covariance of (x, y, yaw).
    dt : float
        Integration step used (s): 0 on the first message or after a reset,
        capped at max_dt.
    reset : bool
        True if the stamp went backwards and the integration restarted here.
    """

    __slots__ = ()

    @property
    def pose(self):
        """ndarray (3,): x, y, yaw."""
        return np.array([self.x, self.y, self.yaw])


class OdomNoiseInjector(object):
    """Add Gaussian noise to odometry twists and integrate them.

    The equations are in the module docstring.

    Parameters
    ----------
    sigma_v : float, optional
        Std dev of the forward-speed noise (m/s, default 0.07), >= 0.
    sigma_w : float, optional
        Std dev of the yaw-rate noise (rad/s, default 0.06), >= 0.
    seed : int or None, optional
        Seed of ``numpy.random.default_rng`` (None: fresh entropy).
    max_dt : float, optional
        Longest integration step (s, default 0.1), > 0.
    initial_covariance : array_like (3, 3), optional
        Pose covariance at the start and after a reset (default zeros).

    Attributes
    ----------
    steps : int
        Accepted messages.
    resets : int
        Times the stamp went backwards.
    capped : int
        Steps whose dt was cut to max_dt.
    rejected_non_finite : int
        Refused messages (NaN or inf in stamp, v or w).
    """

    def __init__(self, sigma_v=DEFAULT_SIGMA_V, sigma_w=DEFAULT_SIGMA_W, seed=None,
                 max_dt=DEFAULT_MAX_DT, initial_covariance=None):
        for name, value in (('sigma_v', sigma_v), ('sigma_w', sigma_w)):
            if not (_is_number(value) and math.isfinite(value) and value >= 0):
                raise ValueError('OdomNoiseInjector: %s must be a finite number >= 0, got %r'
                                 % (name, value))
        if not (_is_number(max_dt) and math.isfinite(max_dt) and max_dt > 0):
            raise ValueError('OdomNoiseInjector: max_dt must be a finite number > 0 (s), got %r'
                             % (max_dt,))
        if initial_covariance is None:
            P0 = np.zeros((3, 3))
        else:
            P0 = np.array(initial_covariance, dtype=float)
            if (P0.shape != (3, 3) or not np.all(np.isfinite(P0))
                    or not np.allclose(P0, P0.T)
                    or np.min(np.linalg.eigvalsh(0.5 * (P0 + P0.T))) < -1e-12):
                raise ValueError('OdomNoiseInjector: initial_covariance must be a symmetric '
                                 'positive semi-definite 3x3 matrix')
        self.sigma_v = float(sigma_v)
        self.sigma_w = float(sigma_w)
        self.max_dt = float(max_dt)
        self.initial_covariance = P0
        self._rng = np.random.default_rng(seed)
        self.steps = 0
        self.resets = 0
        self.capped = 0
        self.rejected_non_finite = 0
        self.reset()

    @property
    def pose(self):
        """ndarray (3,): the current x, y, yaw."""
        return self._pose.copy()

    @property
    def covariance(self):
        """ndarray (3, 3): the current pose covariance."""
        return self.P.copy()

    @property
    def twist_covariance(self):
        """ndarray (2, 2): ``diag(sigma_v**2, sigma_w**2)``, the injected noise."""
        return np.diag([self.sigma_v ** 2, self.sigma_w ** 2])

    def reset(self):
        """Restart the integration: pose (0, 0, 0), initial covariance, no last stamp."""
        self._pose = np.zeros(3)
        self.P = self.initial_covariance.copy()
        self.last_stamp = None

    def add_noise(self, v, w):
        """Draw ``(v~, w~)``: ``v + sigma_v n1``, ``w + sigma_w n2`` with n ~ N(0, I)."""
        n0, n1 = self._rng.standard_normal(2).tolist()
        return v + self.sigma_v * n0, w + self.sigma_w * n1

    def step(self, stamp, v, w):
        """Process one odometry message.

        Parameters
        ----------
        stamp : float
            Message stamp (s), e.g. ``msg.header.stamp.to_sec()``.
        v : float
            True forward speed (m/s), ``msg.twist.twist.linear.x``.
        w : float
            True yaw rate (rad/s), ``msg.twist.twist.angular.z``.

        Returns
        -------
        OdomNoiseStep or None
            None if an input is not finite (counted, state unchanged).
        """
        try:
            stamp, v, w = float(stamp), float(v), float(w)
        except (TypeError, ValueError):
            self.rejected_non_finite += 1
            return None
        if not (math.isfinite(stamp) and math.isfinite(v) and math.isfinite(w)):
            self.rejected_non_finite += 1
            return None
        was_reset = False
        if self.last_stamp is not None and stamp < self.last_stamp:
            self.reset()
            self.resets += 1
            was_reset = True
        if self.last_stamp is None:
            dt = 0.0
        else:
            dt = stamp - self.last_stamp
            if dt > self.max_dt:
                dt = self.max_dt
                self.capped += 1
        self.last_stamp = stamp
        nv, nw = self.add_noise(v, w)
        if dt > 0.0:
            # covariance first: the Jacobians are taken at the pose before the step
            self.P = propagate_covariance(self.P, self._pose, nv, nw, dt,
                                          self.sigma_v, self.sigma_w)
            self._pose = motion_model(self._pose, nv, nw, dt)
        self.steps += 1
        return OdomNoiseStep(stamp, nv, nw, float(self._pose[0]), float(self._pose[1]),
                             float(self._pose[2]), self.P.copy(), dt, was_reset)


class NoisyOdometry(object):
    """What the ``odomNoise`` node does with each /odom message, without ROS.

    Wraps :class:`OdomNoiseInjector` with the node's input rules, so that the node and the
    offline runner behave the same:

    * a stamp older than the last one by at most ``reset_jump`` seconds is an out-of-order
      message: dropped (``Status.STALE``); older by more is a restart (bag looped): the
      integration restarts (``Status.RESET``);
    * non-finite input is dropped (``Status.NON_FINITE``), and so is a non-finite pose on a
      message that would become the origin (the first, or a restart, with
      ``start_at_first_odom``): the next good message becomes it;
    * implausible input is dropped (:mod:`plausibility`, ``limits``: a dict with the keys
      of ``plausibility.ODOM_OPTIONS``, default :data:`LIMIT_DEFAULTS`): a twist beyond
      ``max_linear_speed`` / ``max_angular_speed`` (``Status.IMPLAUSIBLE``), a zero stamp
      after non-zero ones (``Status.ZERO_STAMP``, never a restart), a stamp more than
      ``max_stamp_jump`` ahead unless ``future_confirmations`` messages continue from it
      (``Status.FUTURE``); each refusal is counted in :attr:`refused` by status;
    * with ``start_at_first_odom`` the noisy pose starts at the pose of the first message
      (and of the first after a restart) instead of the origin: the published pose is
      ``origin ⊕ integrated`` and its covariance ``J P Jᵀ`` with ``J`` the rotation of the
      origin's yaw (the origin itself is known exactly).

    ``process(stamp, v, w, pose)`` returns ``(status, step, pose, covariance)`` with status
    an :class:`outcomes.Status`: OK, RESET, or a refusal (STALE, NON_FINITE, IMPLAUSIBLE,
    ZERO_STAMP, FUTURE: then the other three are None and nothing changed).
    """

    def __init__(self, sigma_v=DEFAULT_SIGMA_V, sigma_w=DEFAULT_SIGMA_W, seed=None,
                 max_dt=DEFAULT_MAX_DT, reset_jump=1.0, start_at_first_odom=True, limits=None):
        self.injector = OdomNoiseInjector(sigma_v, sigma_w, seed, max_dt)
        self.reset_jump = float(reset_jump)
        self.start_at_first_odom = bool(start_at_first_odom)
        lim = dict(LIMIT_DEFAULTS)
        lim.update(limits or {})
        self.limits = plausibility.OdometryLimits(lim)
        self.stamps = plausibility.StampGuard(lim['max_stamp_jump'], lim['future_confirmations'])
        self.refused = dict((s.value, 0) for s in (
            Status.STALE, Status.NON_FINITE, Status.IMPLAUSIBLE, Status.ZERO_STAMP,
            Status.FUTURE))
        self.origin = None

    def refusal(self, stamp, v, w, pose):
        """The status refusing this message (not counted), or None: use it."""
        try:
            stamp, v, w = float(stamp), float(v), float(w)
        except (TypeError, ValueError):
            return Status.NON_FINITE
        if not (math.isfinite(stamp) and math.isfinite(v) and math.isfinite(w)):
            return Status.NON_FINITE
        last = self.injector.last_stamp
        if not self.limits.twist_ok((v, 0.0, w)):
            return Status.IMPLAUSIBLE
        if plausibility.StampGuard.zero_after_nonzero(stamp, last):
            return Status.ZERO_STAMP
        restart = last is not None and last - stamp > self.reset_jump
        if last is not None and stamp < last and not restart:
            return Status.STALE
        if (self.origin is None or restart) and self.start_at_first_odom \
                and not plausibility.finite_pose(pose):
            return Status.NON_FINITE
        if not restart and self.stamps.check(stamp, last) is Status.FUTURE:
            return Status.FUTURE
        return None

    def process(self, stamp, v, w, pose=(0.0, 0.0, 0.0)):
        why = self.refusal(stamp, v, w, pose)
        if why is not None:
            self.refused[why.value] += 1
            if why is Status.NON_FINITE:
                self.injector.rejected_non_finite += 1
            return why, None, None, None
        self.stamps.accepted()
        step = self.injector.step(stamp, v, w)
        if self.origin is None or step.reset:
            self.origin = (np.array(pose, dtype=float) if self.start_at_first_odom
                           else np.zeros(3))
        ox, oy, oyaw = self.origin.tolist()
        c, s = math.cos(oyaw), math.sin(oyaw)
        out = np.array([ox + c * step.x - s * step.y, oy + s * step.x + c * step.y,
                        wrap_angle(oyaw + step.yaw)])
        cov = mat3.sandwich_rot(c, s, 1.0, step.covariance.ravel().tolist())  # J = Rot(oyaw)
        return (Status.RESET if step.reset else Status.OK), step, out, \
            np.array(cov).reshape(3, 3)
