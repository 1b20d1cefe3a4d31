"""The motion side of the pipeline: odometry twist → velocity filter → pose increments.

Every odometry twist ``[vx, vy, w]`` (scaled by ``odom_twist_scale``) updates the velocity
filter (state ``[vx, vy, w]``); the filtered twist is integrated, piece by piece between
odometry stamps, into the increment ``[Δx, Δy, Δψ]`` the SLAM filter predicts with
(SPEC "EKF node"). :class:`MotionModel` owns the velocity filter and the two choices made
once at construction: which twist holds over a piece (:data:`TWIST_HOLD`) and the process
noise of a piece (:data:`INCREMENT_NOISE`). Why the defaults are what they are:
``docs/decisions.md`` ("Process noise of the increments", "How much the velocity filter
smooths", "Motion-model options").
"""
import numpy as np

from ar_markers_correction.core.options import OptionTable, option
from ar_markers_correction.core.rewind import clone
from ar_markers_correction.filters.float_state import FloatState, floats_of

OPTIONS = OptionTable('motion model', [
    option('velocity_P0', 0.05, 'initial variance of the velocity filter, (m/s)² and (rad/s)²',
           group='velocity filter'),
    option('velocity_Q', [100.0, 100.0, 100.0],
           'random-walk intensity of [vx, vy, w] (thesis: 0.02, which lags ~0.5 s)',
           shape=3, group='velocity filter'),
    option('velocity_R', [0.0049, 1e-4, 0.0036],
           'twist variance [vx, vy, w]: σv 0.07 m/s, σvy 0.01 m/s (slip), σw 0.06 rad/s',
           shape=3, group='velocity filter'),
    option('integrator_P0', 1e-8, 'initial variance of each increment window (thesis: 0.001)',
           group='integrator'),
    option('integrator_noise', 'twist',
           "a piece's process noise: the measured twist's, the thesis' or speed-proportional",
           choices=('twist', 'thesis', 'velocity'), group='integrator'),
    option('integrator_Q_scale', 1.0, "multiplies the integrator's Q", group='integrator'),
    option('max_dt', 0.1, 's, cap of one odometry step (SPEC)', group='integrator'),
    option('odom_twist_hold', 'previous',
           'a twist holds over the interval ending at its stamp (previous) or until the next '
           '(next)',
           choices=('previous', 'next'), group='motion model'),
    option('odom_delay', 0.0, 's, a twist stamped t acts at t + odom_delay (commands)',
           group='motion model'),
    option('odom_twist_scale', [1.0, 1.0, 1.0], 'multiplies [vx, vy, w] of every message',
           shape=3, group='motion model'),
    option('twist_sigma_linear', [0.0, 0.0, 0.0],
           'integrator_noise velocity: σ per unit of [|vx|, |vx|, |w|]', shape=3,
           group='motion model'),
    option('twist_sigma_constant', [0.07, 0.01, 0.06],
           'integrator_noise velocity: constant σ of [vx, vy, w] (m/s, m/s, rad/s)', shape=3,
           group='motion model'),
    option('twist_noise_averaging', 1.0,
           's, τ: the twist σ is the std of its error averaged over τ', group='motion model'),
])


class TwistNoise(object):
    """``integrator_noise: twist``: a piece of ``dt`` gets ``Q = diag(velocity_R)·(2/dt)²``,
    so that ``W Q Wᵀ = B R Bᵀ`` (``W = B·dt/2``): the covariance of integrating the measured
    twist."""

    def __init__(self, params, velocity_filter):
        self.R = np.diag(params['velocity_R'])
        self._R = tuple(self.R.ravel().tolist())

    def extra(self):
        """What the noise of a piece depends on besides the piece (recorded with it)."""
        return None

    def Q(self, v, dt, extra):
        return self.R * (2.0 / dt) ** 2

    def Q_floats(self, v, dt, extra, scale):
        """``Q(v, dt, extra) * scale`` as 9 Python floats (row-major), the same numbers."""
        k = (2.0 / dt) ** 2
        return tuple((r * k) * scale for r in self._R)


class ThesisNoise(object):
    """``integrator_noise: thesis``: ``Q = diag(P_velocity)`` as the thesis passes it
    (kept for comparisons; ``docs/decisions.md``)."""

    def __init__(self, params, velocity_filter):
        self.velocity_filter = velocity_filter    # a callable: the current velocity filter

    def extra(self):
        return np.diag(self.velocity_filter().get_P()).copy()

    def Q(self, v, dt, extra):
        return np.diag(np.diag(self.velocity_filter().get_P()) if extra is None else extra)


class VelocityNoise(object):
    """``integrator_noise: velocity``: the twist error is white noise whose average over
    ``twist_noise_averaging`` = τ has the std :meth:`sigma`; a piece of ``dt`` adds
    ``B diag(σ²) Bᵀ τ/dt``, i.e. ``Q = diag(σ²)·4τ/dt³``."""

    def __init__(self, params, velocity_filter):
        self.linear = np.asarray(params['twist_sigma_linear'], dtype=float)
        self.constant = np.asarray(params['twist_sigma_constant'], dtype=float)
        self.tau = float(params['twist_noise_averaging'])

    def sigma(self, v):
        """σ (3,) of the twist ``v = [vx, vy, w]``:
        ``twist_sigma_linear · [|vx|, |vx|, |w|] + twist_sigma_constant``."""
        v = np.asarray(v, dtype=float)
        return self.linear * np.abs([v[0], v[0], v[2]]) + self.constant

    def extra(self):
        return None

    def Q(self, v, dt, extra):
        return np.diag(self.sigma(v) ** 2) * (4.0 * self.tau / dt ** 3)


#: ``integrator_noise`` → the class computing a piece's process noise.
INCREMENT_NOISE = {'twist': TwistNoise, 'thesis': ThesisNoise, 'velocity': VelocityNoise}


def _update_then_integrate(velocity, twist, R, integrate):
    """``odom_twist_hold: previous``: the twist describes the interval ending at its stamp."""
    velocity.update(twist, R)
    integrate()


def _integrate_then_update(velocity, twist, R, integrate):
    """``odom_twist_hold: next``: the previous twist held up to this stamp."""
    integrate()
    velocity.update(twist, R)


#: ``odom_twist_hold`` → the order of the velocity update and the integration.
TWIST_HOLD = {'previous': _update_then_integrate, 'next': _integrate_then_update}


class MotionModel(object):
    """Velocity filter + increment integration of the pipeline.

    Parameters
    ----------
    params : dict
        A merged parameter dict with every key of :data:`OPTIONS`.
    velocity_cls, integrator_cls : type
        ``TurtlebotVelocityEkf`` and ``VelocityIntegrator`` (the package's or a student's).
    """

    def __init__(self, params, velocity_cls, integrator_cls):
        self._velocity_cls = velocity_cls
        self._integrator_cls = integrator_cls
        self.P0 = float(params['velocity_P0'])
        self.Q = np.diag(params['velocity_Q'])
        self._Q = tuple(self.Q.ravel().tolist())     # for a FloatState filter
        self.R = np.diag(params['velocity_R'])
        self.integrator_P0 = float(params['integrator_P0'])
        self.Q_scale = float(params['integrator_Q_scale'])
        self.max_dt = float(params['max_dt'])
        self.delay = float(params['odom_delay'])
        self.scale = np.asarray(params['odom_twist_scale'], dtype=float)
        self.noise = INCREMENT_NOISE[params['integrator_noise']](params, lambda: self.velocity)
        self._hold = TWIST_HOLD[params['odom_twist_hold']]
        self.velocity = None
        self._fresh = None            # the fresh integrator new_integrator copies
        self.reset()

    def reset(self):
        """A fresh velocity filter (x = 0, P = velocity_P0 · I)."""
        self.velocity = self._velocity_cls(np.zeros(3), np.eye(3) * self.P0)

    def scaled(self, twist):
        """The message's twist as the filter takes it: ``[vx, vy, w] · odom_twist_scale``."""
        return np.asarray(twist, dtype=float) * self.scale

    def start(self, twist):
        """The first odometry message: the velocity filter is updated, nothing integrated."""
        self.velocity.update(twist, self.R)

    def step(self, dt, twist, integrate):
        """One odometry message ``dt`` seconds after the previous one: predict the velocity
        filter over ``min(dt, max_dt)`` and update it with ``twist``, calling
        ``integrate()`` (the piece up to the message) before or after the update as
        ``odom_twist_hold`` says."""
        self.velocity.prediction(min(dt, self.max_dt), None,
                                 self._Q if isinstance(self.velocity, FloatState) else self.Q)
        self._hold(self.velocity, twist, self.R, integrate)

    def piece(self, start, end):
        """The piece ``(start, end, filtered twist (3,), extra)`` to integrate now
        (``extra``: what its noise depends on besides the piece, for the history)."""
        floats = floats_of(self.velocity)
        v = floats[0] if floats is not None else self.velocity.get_x()
        return (start, end, v, self.noise.extra())

    def integrate_piece(self, integ, a, b, v, extra=None):
        """Integrate the twist ``v`` from ``a`` to ``b`` (s; at most ``max_dt`` of it) into
        the integrator ``integ`` (``extra``: a recorded :meth:`piece` extra; None = the
        filter's current state)."""
        dt = min(b - a, self.max_dt)
        if dt <= 0.0:
            return
        fast = getattr(integ, 'prediction_floats', None)
        if fast is None:
            integ.prediction(dt, np.asarray(v, dtype=float),
                             self.noise.Q(v, dt, extra) * self.Q_scale)
            return
        q = getattr(self.noise, 'Q_floats', None)
        q = q(v, dt, extra, self.Q_scale) if q is not None else \
            tuple((self.noise.Q(v, dt, extra) * self.Q_scale).ravel().tolist())
        fast(dt, tuple(float(c) for c in v) if type(v) is not tuple else v, q)

    def new_integrator(self):
        """A fresh integrator (x = 0, P = integrator_P0 · I), the thesis' window reset (a
        copy of one made once: :func:`rewind.clone`)."""
        if self._fresh is None:
            integ = self._integrator_cls()
            integ.P = np.eye(3) * self.integrator_P0
            self._fresh = integ
        return clone(self._fresh)

    def estimate(self):
        """Filtered twist ``[vx, vy, w]`` (3,) and its covariance (3, 3)."""
        return self.velocity.get_x(), self.velocity.get_P()

    def estimate_floats(self):
        """:meth:`estimate` as tuples of Python floats (3 and 9, row-major)."""
        floats = floats_of(self.velocity)
        if floats is not None:
            return floats
        x, P = self.estimate()
        return tuple(np.ravel(x).tolist()), tuple(np.ravel(P).tolist())
