"""Plausibility of a message before it is used: physical limits, stamps, sightings (ROS-free).

A message that passes the finiteness checks can still be absurd: a twist of 1e9 m/s, a stamp
10⁶ s ahead, a sighting with σ = 1e9 m. Used, one such message moves the state so far that
everything after it is gated or stale. The checks here run before a message touches any
state; a refused message is counted by its consumer and the state stays as it was, so the
next good message is used as if the bad one had never come (no refusal latches).

* **Twist** ``[vx, vy, w]``: ``|vx|``, ``|vy|`` above ``max_linear_speed`` or ``|w|`` above
  ``max_angular_speed`` (:class:`OdometryLimits`).
* **Stamps** (:class:`StampGuard`): a zero stamp (ROS's "not set") after non-zero ones is
  refused, never taken for a jump backwards (a reset); a stamp more than ``max_stamp_jump``
  ahead of the newest accepted one is refused unless ``future_confirmations`` consecutive
  messages continue from it (a real gap in the data or a new recording: the first ones of
  them are lost and counted, the rest is used).
* **Origin**: a message that would become an origin (the first odometry, the first after a
  reset) needs a finite pose (:func:`finite_pose`).
* **Sightings** (:class:`SightingLimits`): a marker farther than ``max_marker_range`` or whose
  covariance has a σ above ``max_marker_sigma`` (or a negative variance) is refused, so that
  such a sighting neither updates the filter nor enters the map as a new landmark.
"""
import math

import numpy as np

from ar_markers_correction.core.options import OptionTable, option
from ar_markers_correction.core.outcomes import Status

#: Odometry limits, shared by the EKF and odomNoise. The defaults are the Kobuki's data sheet
#: (70 cm/s, 180 °/s = 3.14 rad/s) times a margin of 2 for wheel slip and encoder noise on one
#: message; the bundled worlds drive at 0.2 m/s and 0.5 rad/s at most.
ODOM_OPTIONS = OptionTable('odometry plausibility', [
    option('max_linear_speed', 1.4,
           'm/s, |vx| or |vy| above this is refused (Kobuki 0.7 m/s x 2)', group='plausibility'),
    option('max_angular_speed', 6.3,
           'rad/s, |w| above this is refused (Kobuki 3.14 rad/s x 2)', group='plausibility'),
    option('max_stamp_jump', 1.0,
           's, a stamp further ahead of the newest accepted one is refused ...',
           group='plausibility'),
    option('future_confirmations', 2,
           '... unless this many consecutive messages continue from it (a real gap)',
           group='plausibility'),
])

#: Marker-frame limits of the EKF.
FRAME_OPTIONS = OptionTable('marker plausibility', [
    option('max_frame_lead', 10.0,
           's, a marker frame further ahead of the newest odometry is refused (an EKF that '
           'fell behind its odometry queue sees frames ahead by that backlog)',
           group='plausibility'),
    option('max_marker_range', 20.0, 'm, a sighting farther from base_link is refused',
           group='plausibility'),
    option('max_marker_sigma', 5.0, 'm, a sighting whose σ exceeds this is refused',
           group='plausibility'),
    option('max_markers_per_frame', 100,
           'markers of one frame used at most; the rest are cut and counted',
           group='plausibility'),
])


class OdometryLimits(object):
    """``max_linear_speed`` / ``max_angular_speed`` of ``params`` (see :data:`ODOM_OPTIONS`)."""

    def __init__(self, params):
        self.v_max = float(params['max_linear_speed'])
        self.w_max = float(params['max_angular_speed'])

    def twist_ok(self, twist):
        """True for a twist ``[vx, vy, w]`` within the limits (finite is checked elsewhere)."""
        vx, vy, w = (float(c) for c in twist)
        return abs(vx) <= self.v_max and abs(vy) <= self.v_max and abs(w) <= self.w_max


def finite_pose(pose):
    """True when ``pose`` (x, y, yaw; or None: no pose) may become an origin."""
    if pose is None:
        return True
    try:
        p = np.asarray(pose, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return False
    return p.shape == (3,) and bool(np.all(np.isfinite(p)))


class StampGuard(object):
    """Zero and far-future stamps of one input (see the module docstring).

    Parameters
    ----------
    max_jump : float
        s, ``max_stamp_jump``.
    confirmations : int
        ``future_confirmations`` (>= 1; 1 accepts every jump ahead).
    """

    def __init__(self, max_jump, confirmations):
        self.max_jump = float(max_jump)
        self.confirmations = max(1, int(confirmations))
        self.reset()

    def reset(self):
        """Forget a jump ahead that was being confirmed."""
        self._ahead = None      # stamp of the last refused message ahead
        self._count = 0         # consecutive messages continuing from it

    @staticmethod
    def zero_after_nonzero(stamp, last):
        """True for a zero stamp after a non-zero accepted one (``last``, or None)."""
        return stamp == 0.0 and last is not None and last != 0.0

    def check(self, stamp, last):
        """:attr:`Status.ZERO_STAMP`, :attr:`Status.FUTURE` or None (plausible) for a
        message stamped ``stamp`` when the newest accepted stamp is ``last`` (or None).
        Call :meth:`accepted` when the message is then used."""
        if self.zero_after_nonzero(stamp, last):
            return Status.ZERO_STAMP
        if last is None or stamp - last <= self.max_jump:
            return None
        if self._ahead is not None and 0.0 <= stamp - self._ahead <= self.max_jump:
            self._count += 1
        else:
            self._count = 1
        self._ahead = stamp
        if self._count >= self.confirmations:
            return None
        return Status.FUTURE

    def accepted(self):
        """The message checked last was used: a pending jump ahead is forgotten."""
        self.reset()


class SightingLimits(object):
    """``max_marker_range`` / ``max_marker_sigma`` of ``params`` (:data:`FRAME_OPTIONS`)."""

    def __init__(self, params):
        self.range_max = float(params['max_marker_range'])
        self.var_max = float(params['max_marker_sigma']) ** 2

    def ok(self, xy, cov):
        """True for a sighting ``xy`` (2,) with covariance ``cov`` (2, 2) within the limits
        (both finite: checked by the caller)."""
        if math.hypot(float(xy[0]), float(xy[1])) > self.range_max:
            return False
        (a, b), (c, d) = np.asarray(cov, dtype=float).tolist()
        lo, hi = eigenvalues_2x2(a, 0.5 * (b + c), d)
        return bool(lo >= 0.0 and hi <= self.var_max)


def eigenvalues_2x2(a, b, d):
    """``(smaller, larger)`` eigenvalue of the symmetric ``[[a, b], [b, d]]`` in closed form
    (the diagonal itself when ``b`` is 0), what ``np.linalg.eigvalsh`` gives to rounding."""
    if b == 0.0:
        return (a, d) if a <= d else (d, a)
    m, r = 0.5 * (a + d), math.hypot(0.5 * (a - d), b)
    return m - r, m + r


def cap(items, limit):
    """``(the first limit items, how many were cut)`` of a sequence."""
    items = list(items)
    limit = max(0, int(limit))
    return (items[:limit], len(items) - limit) if len(items) > limit else (items, 0)
